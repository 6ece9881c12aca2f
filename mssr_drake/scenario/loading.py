"""The Scenario's root, its validation and its YAML: loading, overrides, text in and out.

Loaded as Drake's ``examples/hardware_sim`` does: a YAML file holds named scenarios; one is
chosen by name, then command-line YAML overrides are applied on top. Each step is checked
twice: the YAML against the schema (:func:`check_yaml_against_schema`: the key's full path
in the message), then the values (:func:`validate_scenario`: every field's bounds, from its
metadata, and the rules that relate two fields).
"""

import dataclasses as dc
import math
import re
import types
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from mssr_drake.inputs import (
    InputError,
    Yaml12Loader,
    check_yaml_bounds,
    quoted,
    read_text,
    shortened,
)
from mssr_drake.resources import SCENARIOS_FILE
from mssr_drake.scenario.fields import ScenarioError, check_fields, one_of, within
from mssr_drake.scenario.hardware import DEVICE_NAMES, SRF08_ADDRESSES, HardwareParams
from mssr_drake.scenario.navigation import (
    EkfParams,
    LocalizationParams,
    LyapunovControllerParams,
    MapParams,
    NavigationParams,
)
from mssr_drake.scenario.station import (
    LMS_VARIANTS,
    MAX_PEOPLE,
    MIN_PERIOD,
    LaserScannerParams,
    PeopleParams,
    Pose2d,
    PoseSensorParams,
    RobotParams,
    SensorParams,
)

#: The scenario file that ships with the package.
DEFAULT_SCENARIO_FILE = SCENARIOS_FILE
DEFAULT_SCENARIO_NAME = "default"
#: The built-in default scenario of ``mssr navigate`` (and of ``make demo``).
DEFAULT_NAVIGATION_SCENARIO = "navigate"


# ---------------------------------------------------------------------------
# The root


def _default_simulator_config() -> SimulatorConfig:
    # A fixed-step RK3 whose step is the controller's period: the plant's input
    # is piecewise constant between controller updates, so the steps land on
    # the update times and the integration error is O(h⁴) per step.
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        max_step_size=0.02,
        use_error_control=False,
        target_realtime_rate=0.0,
        publish_every_time_step=False,
    )


#: Drake's SimulatorConfig is no dataclass: its fields' metadata (of the same form) is here.
SIMULATOR_CONFIG_FIELDS = {
    "integration_scheme": one_of(GetIntegrationSchemes()),
    "max_step_size": within(1e-6, 10.0, "s"),
    "accuracy": within(0.0, 1.0, "a relative accuracy"),
    "use_error_control": {},
    "start_time": within(-1e6, 1e6, "s"),
    "target_realtime_rate": within(0.0, 1e6, "a factor, 0 = as fast as it goes"),
    "publish_every_time_step": {},
}


@dc.dataclass
class Scenario:
    """Everything one run needs, loaded from ``models/*.scenarios.yaml``."""

    # The seed of the diagram's random context (docs/architecture.md, conventions).
    random_seed: int = dc.field(default=0, metadata=within(0, 2**32 - 1, "a seed",
                                                           text="in [0, 2**32)"))
    # How long to simulate at most [s]; a pose-control run stops at its goal.
    simulation_duration: float = dc.field(default=60.0,
                                          metadata=within(0.0, 1e6, "s", low_open=True))
    # Stop the simulation as soon as the controller reports the goal reached.
    stop_at_goal: bool = True
    simulator_config: SimulatorConfig = dc.field(default_factory=_default_simulator_config)
    # The period at which signals are logged to log.csv [s].
    log_period: float = dc.field(default=0.02, metadata=within(MIN_PERIOD, 1e4, "s"))
    initial_pose: Pose2d = dc.field(default_factory=Pose2d)
    goal_pose: Pose2d = dc.field(default_factory=lambda: Pose2d(2.0, 2.0, 90.0))
    # Reference poses O₁, O₂, … driven through before the goal (§5); passed
    # once within waypoint_tolerance [m].
    waypoints: list[Pose2d] = dc.field(default_factory=list)
    waypoint_tolerance: float = dc.field(default=0.15, metadata=within(1e-3, 100.0, "m"))
    robot: RobotParams = dc.field(default_factory=RobotParams)
    controller: LyapunovControllerParams = dc.field(default_factory=LyapunovControllerParams)
    pose_sensor: PoseSensorParams = dc.field(default_factory=PoseSensorParams)
    # The world (an SDF file: a path, or the name of one in models/worlds/);
    # None: an empty plane (no scanner is built).
    world: str | None = None
    scanner: LaserScannerParams = dc.field(default_factory=LaserScannerParams)
    map: MapParams = dc.field(default_factory=MapParams)
    sensors: SensorParams = dc.field(default_factory=SensorParams)
    ekf: EkfParams = dc.field(default_factory=EkfParams)
    navigation: NavigationParams = dc.field(default_factory=NavigationParams)
    localization: LocalizationParams = dc.field(default_factory=LocalizationParams)
    hardware: HardwareParams = dc.field(default_factory=HardwareParams)
    # People walking in the simulated world (none by default).
    people: PeopleParams = dc.field(default_factory=PeopleParams)


# ---------------------------------------------------------------------------
# Validation


def validate_scenario(scenario: Scenario, *, where: str = "scenario") -> None:
    """Checks the values that the YAML schema alone cannot, the whole tree, the hardware
    block included, at load time: every field against its metadata (finite, within its
    bounds, one of its choices), then the rules that relate fields."""
    check_fields(scenario, where=where, structs={SimulatorConfig: SIMULATOR_CONFIG_FIELDS})
    _check_rules(scenario, where)


def _ordered(where: str, block: str, low_key: str, high_key: str, params, *,
             strict: bool = True) -> None:
    low, high = getattr(params, low_key), getattr(params, high_key)
    if not (low < high if strict else low <= high):
        raise ScenarioError(f"{where}: {block}.{low_key} must be {'below' if strict else 'at most'}"
                            f" {block}.{high_key} ({low:g}, {high:g})")


def _check_rules(s: Scenario, where: str) -> None:
    """The rules that relate two fields (or look inside a list or a string), each once."""
    # --- the station
    _ordered(where, "sensors.sonar", "min_range", "max_range", s.sensors.sonar)
    _ordered(where, "people", "speed_min", "speed_max", s.people, strict=False)
    _ordered(where, "people", "pause_min", "pause_max", s.people, strict=False)
    if s.people.speed_max <= 0 and (s.people.count or s.people.routes):
        raise ScenarioError(f"{where}: people.speed_max must be above 0 for people to walk")
    for k, route in enumerate(s.people.routes):
        if len(route.waypoints) < 1:
            raise ScenarioError(f"{where}: people.routes[{k}] has no waypoints")
    if s.people.count + len(s.people.routes) > MAX_PEOPLE:
        raise ScenarioError(f"{where}: people: {s.people.count} walkers and "
                            f"{len(s.people.routes)} routes, more than {MAX_PEOPLE} people")
    scanner = s.scanner
    if (scanner.field_of_view_deg, scanner.angular_resolution_deg) not in LMS_VARIANTS:
        extra = (" (the LMS offers 0.25° only with the 100° field)"
                 if scanner.angular_resolution_deg == 0.25 else "")
        raise ScenarioError(
            f"{where}: scanner: {scanner.field_of_view_deg:g}° at "
            f"{scanner.angular_resolution_deg:g}° is not an LMS 2xx variant{extra}; it offers "
            + ", ".join(f"{f:g}°/{r:g}°" for f, r in LMS_VARIANTS))
    _ordered(where, "scanner", "pitch_min_deg", "pitch_max_deg", scanner)
    if s.ekf.enabled and s.world is None:
        raise ScenarioError(f"{where}: ekf.enabled needs a world (its sensors and landmarks): "
                            "set world, e.g. --set 'world: lab'")
    # --- the navigation
    if len(s.ekf.initial_estimate_offset) != 3:
        raise ScenarioError(f"{where}: ekf.initial_estimate_offset must be [x, y, theta]")
    if len(s.localization.odometry_alphas) != 4:
        raise ScenarioError(f"{where}: localization.odometry_alphas must be [α₁, α₂, α₃, α₄]")
    loc = s.localization
    _ordered(where, "localization", "height_band_min", "height_band_max", loc)
    _ordered(where, "localization", "window_min", "window_max", loc, strict=False)
    _ordered(where, "localization", "window_angle_min_deg", "window_angle_max_deg", loc,
             strict=False)
    _ordered(where, "localization", "min_points", "max_points", loc, strict=False)
    _ordered(where, "localization", "min_particles", "max_particles", loc, strict=False)
    _ordered(where, "map", "height_band_min", "height_band_max", s.map)
    if (s.map.origin_x is None) != (s.map.origin_y is None):
        raise ScenarioError(f"{where}: map.origin_x and map.origin_y go together")
    if s.map.origin_x is None and s.map.extent == "known_map" and s.localization.map is None:
        raise ScenarioError(f"{where}: map.extent known_map needs localization.map (the "
                            "building's map_server YAML)")
    if s.map.origin_x is None and s.map.extent == "world" and s.world is None:
        raise ScenarioError(f"{where}: map.extent world needs a world")
    check_map_size(s.map, where=where)
    # --- the hardware: refused before a port is opened
    hw = s.hardware
    for device in DEVICE_NAMES:
        if not getattr(hw, f"{device}_port").strip():
            raise ScenarioError(f"{where}: hardware.{device}_port is empty (a tty, socket://"
                                "host:port or rfc2217://...)")
    addresses = hw.sonar_addresses
    if not addresses:
        raise ScenarioError(f"{where}: hardware.sonar_addresses is empty (the SRF08s' "
                            "addresses, e.g. [0xE0, 0xE2])")
    bad = [a for a in addresses if a not in SRF08_ADDRESSES]
    if bad:
        raise ScenarioError(f"{where}: hardware.sonar_addresses: {bad[0]:#x} is not an SRF08 "
                            "address (0xE0, 0xE2, … 0xFE)")
    if len(set(addresses)) != len(addresses):
        raise ScenarioError(f"{where}: hardware.sonar_addresses names an address twice")
    for code, landmark in hw.camera_colour_codes.items():
        if not (2 <= len(code) <= 5 and set(code) <= set("1234567")):
            raise ScenarioError(f"{where}: hardware.camera_colour_codes: {code!r} is not a "
                                "colour code (2 to 5 signatures 1-7, e.g. '12')")
        if not (isinstance(landmark, int) and 0 <= landmark <= MAX_LANDMARK_INDEX):
            raise ScenarioError(f"{where}: hardware.camera_colour_codes: {code!r} -> "
                                f"{landmark!r} is not a landmark index (0, 1, … "
                                f"{MAX_LANDMARK_INDEX})")


#: The largest landmark index a colour code may name.
MAX_LANDMARK_INDEX = 10_000
#: The most cells a map may have, its band's layers counted.
MAX_MAP_CELLS = 100_000_000


def check_map_size(params: MapParams, *, where: str = "map") -> None:
    """Refuses a grid of more than 10⁸ cells (with its band's layers), in floating point, so
    that a world 100 km wide or a resolution of 5e-324 m is a message, not an overflow."""
    layers = max(1.0, math.ceil((params.height_band_max - params.height_band_min)
                                / params.layer_height - 1e-9))
    cells = (math.ceil(params.width / params.resolution)
             * math.ceil(params.height / params.resolution) * layers)
    if not cells <= MAX_MAP_CELLS:
        raise ScenarioError(
            f"{where}: a map of {params.width:g} m × {params.height:g} m at "
            f"{params.resolution:g} m (and {layers:g} band layers) makes {cells:.3g} cells; "
            "at most 1e8 (a coarser "
            "map.resolution, or a smaller map: map.origin_x, origin_y, width, height)")


# ---------------------------------------------------------------------------
# Loading


def _yaml_error_to_key(message: str) -> str:
    """Turns the YAML reader's message into a short one line."""
    text = " ".join(message.split())
    text = re.sub(r"^YAML file [^:]*:\d+:\d+:\s*", "", text)
    return text


def _schema_fields(schema) -> dict[str, object] | None:
    """The field name -> type map of a dataclass or a pybind11 config struct."""
    if dc.is_dataclass(schema):
        return typing.get_type_hints(schema)
    fields = getattr(schema, "__fields__", None)
    if fields is not None:
        return {f.name: f.type for f in fields}
    return None


def _type_name(schema) -> str:
    return getattr(schema, "__name__", str(schema))


def check_yaml_against_schema(node, schema, *, path: str = "") -> None:
    """Raises ScenarioError naming the first key of ``node`` that ``schema`` refuses.

    The YAML reader itself refuses the same things, but without the key's full
    path; this walk gives the user ``controller.k_v: expected a number``.
    """
    where = path or "(top level)"
    fields = _schema_fields(schema)
    if fields is not None:
        if not isinstance(node, dict):
            raise ScenarioError(
                f"{where}: expected a mapping of {_type_name(schema)} fields, "
                f"got {_short(node)}"
            )
        for key, value in node.items():
            key_path = f"{path}.{key}" if path else str(key)
            if key not in fields:
                raise ScenarioError(
                    f"{key_path}: unknown key (known here: {', '.join(fields)})"
                )
            check_yaml_against_schema(value, fields[key], path=key_path)
        return
    origin = typing.get_origin(schema)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(schema)
        if node is None and type(None) in args:
            return
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                check_yaml_against_schema(node, arg, path=path)
                return
            except ScenarioError as e:
                errors.append(str(e))
        raise ScenarioError(errors[0])
    if origin is list:
        if not isinstance(node, list):
            raise ScenarioError(f"{where}: expected a list, got {_short(node)}")
        (item,) = typing.get_args(schema)
        for i, value in enumerate(node):
            check_yaml_against_schema(value, item, path=f"{path}[{i}]")
        return
    if origin is dict:
        if not isinstance(node, dict):
            raise ScenarioError(f"{where}: expected a mapping, got {_short(node)}")
        _, item = typing.get_args(schema)
        for key, value in node.items():
            check_yaml_against_schema(value, item, path=f"{path}.{key}")
        return
    if schema is float:
        if isinstance(node, bool) or not isinstance(node, (int, float)):
            raise ScenarioError(f"{where}: expected a number, got {_short(node)}")
    elif schema is int:
        if isinstance(node, bool) or not isinstance(node, int):
            raise ScenarioError(f"{where}: expected an integer, got {_short(node)}")
    elif schema is bool:
        if not isinstance(node, bool):
            raise ScenarioError(f"{where}: expected true or false, got {_short(node)}")
    elif schema is str:
        if not isinstance(node, str):
            raise ScenarioError(f"{where}: expected a string, got {_short(node)}")


def _short(node) -> str:
    """A YAML node for a message: its repr, a line of it at most."""
    return shortened(repr(node))


def _parse_yaml(text: str, *, what: str):
    try:
        check_yaml_bounds(text, what=what)        # (before anything is built of it)
    except InputError as e:
        raise ScenarioError(str(e)) from None
    try:
        return yaml.load(text, Loader=Yaml12Loader)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{what}: not valid YAML: {_yaml_error_to_key(str(e))}") from None


def load_scenario(
    *,
    filename: str | Path | None = None,
    scenario_name: str | None = None,
    scenario_text: str | list[str] = "{}",
) -> Scenario:
    """Loads a Scenario: the named one from ``filename``, then the overrides.

    ``scenario_text`` is YAML (or a list of YAML strings, applied in order)
    whose keys override the file's, as ``hardware_sim.py`` does with
    ``--scenario_text``. Raises :class:`ScenarioError` naming the bad key.
    """
    filename = Path(filename) if filename is not None else DEFAULT_SCENARIO_FILE
    scenario_name = scenario_name or DEFAULT_SCENARIO_NAME
    if not filename.exists():
        raise ScenarioError(f"scenario file not found: {filename}")
    try:
        text = read_text(filename, what="scenario file")
    except InputError as e:
        raise ScenarioError(str(e)) from None
    document = _parse_yaml(text, what=str(filename))
    if not isinstance(document, dict) or scenario_name not in document:
        names = list(document) if isinstance(document, dict) else []
        raise ScenarioError(
            f"{filename}: no scenario named '{scenario_name}' "
            f"(it has: {', '.join(map(str, names))})"
        )
    where = f"{filename} [{scenario_name}]"
    node = document[scenario_name]
    scenario = Scenario()
    if node is not None:  # an empty scenario is the defaults
        try:
            check_yaml_against_schema(node, Scenario)
        except ScenarioError as e:
            raise ScenarioError(f"{where}: {e}") from None
        try:
            scenario = yaml_load_typed(schema=Scenario, filename=str(filename),
                                       child_name=scenario_name, defaults=scenario)
        except Exception as e:  # The YAML reader raises RuntimeError, TypeError, ...
            raise ScenarioError(f"{where}: {_yaml_error_to_key(str(e))}") from None
    validate_scenario(scenario, where=where)
    texts = [scenario_text] if isinstance(scenario_text, str) else list(scenario_text)
    for text in texts:
        what = f"override {quoted(text)}"
        node = _parse_yaml(text, what=what)
        if node is None:  # an empty override changes nothing
            continue
        try:
            check_yaml_against_schema(node, Scenario)
        except ScenarioError as e:
            raise ScenarioError(f"{what}: {e}") from None
        try:
            scenario = yaml_load_typed(schema=Scenario, data=text, defaults=scenario)
        except Exception as e:
            raise ScenarioError(f"{what}: {_yaml_error_to_key(str(e))}") from None
        validate_scenario(scenario, where=what)
    return scenario



# ---------------------------------------------------------------------------
# (De)serialisation


def scenario_to_text(scenario: Scenario) -> str:
    """The whole scenario as YAML (every key, defaults included): what a Monte Carlo worker
    is sent (pybind structs do not all pickle), and what a recording and a study keep."""
    return yaml_dump_typed(scenario)


def scenario_from_text(text: str, *, where: str = "scenario text") -> Scenario:
    """The scenario :func:`scenario_to_text` wrote, checked as a loaded one is (``where``
    names it in a :class:`ScenarioError`: a recording's scenario, a study's)."""
    node = _parse_yaml(text, what=where)
    if node is not None:
        try:
            check_yaml_against_schema(node, Scenario)
        except ScenarioError as e:
            raise ScenarioError(f"{where}: {e}") from None
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())
    except Exception as e:
        raise ScenarioError(f"{where}: {_yaml_error_to_key(str(e))}") from None
    validate_scenario(scenario, where=where)
    return scenario
