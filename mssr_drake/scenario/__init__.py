"""The Scenario: one dataclass tree that configures a whole run.

Loaded as Drake's ``examples/hardware_sim`` does: a YAML file holds named
scenarios; one is chosen by name, then command-line YAML overrides are applied
on top (``--set 'controller: {k_v: 0.4}'``). Every paper parameter is a field
whose default is the paper's value, with the paper's equation in its comment;
every robot parameter the paper does not give is a documented assumption.

Every number's bounds and unit sit beside it, in its field's metadata
(:func:`~mssr_drake.scenario.fields.within`); one walk checks them all, and the few rules
that relate two fields are stated once, in :func:`validate_scenario`. Bad input is refused
with :class:`ScenarioError`, whose one-line message names the offending key
(``controller.k_v``), the scenario and the file. :func:`scenario_to_text` and
:func:`scenario_from_text` carry a whole scenario as YAML (to a Monte Carlo worker, into a
hardware recording, into a study's folder).

The schema by part: :mod:`~mssr_drake.scenario.station` (the base, the pose sensor, the
sensors, the LMS), :mod:`~mssr_drake.scenario.navigation` (the controller, the EKF, the
localizer, the map, the planner and the field), :mod:`~mssr_drake.scenario.hardware` (the
serial devices); :mod:`~mssr_drake.scenario.loading` holds the root, the validation and the
YAML; :mod:`~mssr_drake.scenario.fields` the metadata and the walk that reads it.
"""

from mssr_drake.scenario.fields import Bounds, ScenarioError, bounds_of, one_of, within
from mssr_drake.scenario.hardware import (
    BAUD_RATES,
    DEVICE_NAMES,
    SRF08_ADDRESSES,
    HardwareParams,
)
from mssr_drake.scenario.loading import (
    DEFAULT_NAVIGATION_SCENARIO,
    DEFAULT_SCENARIO_FILE,
    DEFAULT_SCENARIO_NAME,
    MAX_MAP_CELLS,
    SIMULATOR_CONFIG_FIELDS,
    Scenario,
    check_map_size,
    check_yaml_against_schema,
    load_scenario,
    scenario_from_text,
    scenario_to_text,
    validate_scenario,
)
from mssr_drake.scenario.navigation import (
    LOCALIZATION_MODES,
    LYAPUNOV_LAWS,
    MAP_FRAMES,
    TIME_LIMITS,
    EkfParams,
    LocalizationParams,
    LyapunovControllerParams,
    MapParams,
    NavigationParams,
)
from mssr_drake.scenario.station import (
    LASER_MODES,
    LMS_BAUD_RATES,
    LMS_VARIANTS,
    MAX_PEOPLE,
    POSITION_LIMIT,
    CameraParams,
    CompassParams,
    EncoderParams,
    LaserLandmarkParams,
    LaserScannerParams,
    PeopleParams,
    PersonRoute,
    Point2d,
    Pose2d,
    PoseSensorParams,
    RobotParams,
    SensorParams,
    SonarParams,
)

__all__ = [
    "BAUD_RATES", "DEFAULT_NAVIGATION_SCENARIO", "DEFAULT_SCENARIO_FILE", "DEFAULT_SCENARIO_NAME",
    "DEVICE_NAMES",
    "LASER_MODES", "LMS_BAUD_RATES", "LMS_VARIANTS", "LOCALIZATION_MODES", "LYAPUNOV_LAWS",
    "MAP_FRAMES", "MAX_MAP_CELLS", "MAX_PEOPLE", "POSITION_LIMIT", "SIMULATOR_CONFIG_FIELDS",
    "SRF08_ADDRESSES", "TIME_LIMITS",
    "Bounds", "CameraParams", "CompassParams", "EkfParams", "EncoderParams", "HardwareParams",
    "LaserLandmarkParams", "LaserScannerParams", "LocalizationParams",
    "LyapunovControllerParams", "MapParams", "NavigationParams", "PeopleParams",
    "PersonRoute", "Point2d", "Pose2d", "PoseSensorParams",
    "RobotParams", "Scenario", "ScenarioError", "SensorParams", "SonarParams", "bounds_of",
    "check_map_size", "check_yaml_against_schema", "load_scenario", "one_of",
    "scenario_from_text", "scenario_to_text", "validate_scenario", "within",
]
