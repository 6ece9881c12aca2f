"""mssr-drake: the MSSR navigation stack as a Drake systems diagram.

The diagram has two halves (docs/architecture.md). The **station** is the robot: simulated
(:mod:`mssr_drake.systems.station`: the plant, the sensors, the tilting laser, the
sonar, all reading one SDF world) or real (:mod:`mssr_drake.hw`: the six serial
devices), behind the same port names. The **navigation**
(:mod:`mssr_drake.systems.navigation`) is what thinks: the height-band map, the EKF,
the planner, the potential field, the Lyapunov controller and the safety limits. They
exchange the :mod:`mssr_drake.messages` over ports that :mod:`mssr_drake.diagram`
connects by name; nothing else joins them.

::

    station (sim: systems.station | hw: hw)  --messages-->  navigation (systems.navigation)
                         ^                                            |
                         +------------ base.wheel_speed_command ------+
                            diagram.AddClosedLoop / build_closed_loop

Each stage is a thin LeafSystem (``<stage>.py``) beside the plain functions of its math
(``<stage>_math.py``); a law that runs on floats in the diagram, on arrays in the
analyses and on AutoDiffXd or symbols in the proofs is written once, over a
:mod:`mssr_drake.numeric` namespace.

Layers, from the bottom. A module imports only from its own layer and from those below
it, never in a cycle; the station and the navigation never import each other, and the
hardware never imports the navigation (``tests/test_layers.py`` holds the package to
this table)::

    0  foundation     errors, numeric, copying, results, resources, progress, inputs
    1  models         scenario, scenario.*, messages, kinematics, lms, raycast,
                      raycast_grid, world, maps, map_world, plotting, viz,
                      grid_search, rosbag
    2  systems        systems, systems.*
    3  hardware       hw, hw.*
    4  diagram        diagram, live_view, diagram_svg, compiled, realtime
    5  analysis       analysis, analysis.*
    6  applications   experiments, experiments.*
    7  command line   cli, cli.*

- foundation: the error base class, angles and numeric helpers, cheap copies, atomic
  result files, the package's data files (the models), progress bars;
- models: the Scenario (YAML in and out), the messages, the kinematics (eq. 2, 18),
  the LMS's data sheet, the worlds and their ray caster, map files, figures;
- systems: the two halves' LeafSystems and their builders
  (``systems.station.builder``, ``systems.navigation.builder``);
- hardware: one package per device (its protocol, driver, LeafSystem and emulator), the
  hardware station, the emulated robot;
- diagram: the station of a scenario (simulated or hardware) joined to its navigation,
  the live view in Meshcat that watches both, and a live run's real-time pacing (its
  compiled kernels loaded first);
- analysis: the stability analysis, the batch closed loop, the Monte Carlo engine and
  its Dask trust policy, metrics;
- applications: the paper's experiments and the Monte Carlo studies, and on the robot
  ``mssr hw run`` and ``replay`` (``experiments.hardware``), ``probe`` and ``emulate``
  (``experiments.devices``);
- command line: ``mssr``, one module per command group (and this package, whose API
  sits on top of everything).

The API, for scripts (each name is imported from its module on first use)::

    import mssr_drake as mssr
    scenario = mssr.load_scenario(scenario_name="navigate",
                                  scenario_text=["controller: {k_v: 0.4}"])
    loop = mssr.MakeClosedLoop(scenario)              # station + navigation, connected
    simulator = mssr.make_simulator(scenario, loop)
    simulator.AdvanceTo(scenario.simulation_duration)

``examples/`` has three whole scripts: the navigation diagram built by hand, the same
diagram on the hardware station against the device emulators, and a closed-loop
analysis (Drake's ``Linearize``, a small Monte Carlo study).
"""

from importlib import import_module as _import_module
from importlib.metadata import PackageNotFoundError as _PackageNotFoundError
from importlib.metadata import version as _version

try:
    __version__ = _version("mssr-drake")
except _PackageNotFoundError:   # imported from a source tree that was never installed
    __version__ = "0+unknown"

#: The library API: what a script needs, each name from the module that defines it,
#: imported on first use (``import mssr_drake`` stays cheap; pydrake loads when a
#: name that needs it is first touched).
_API = {
    # scenarios: one dataclass tree, YAML in and out
    "Scenario": "scenario", "load_scenario": "scenario", "scenario_to_text": "scenario",
    "scenario_from_text": "scenario", "ScenarioError": "scenario",
    "MssrError": "errors",
    # the two halves and the diagram that joins them
    "MakeStation": "diagram", "MakeSimulatedStation": "systems.station.builder",
    "MakeHardwareStation": "hw.station", "MakeNavigation": "systems.navigation.builder",
    "ConnectToStation": "diagram", "AddClosedLoop": "diagram", "ClosedLoop": "diagram",
    "MakeClosedLoop": "diagram", "make_simulator": "diagram", "advance": "diagram",
    "build_closed_loop": "diagram",          # (MakeClosedLoop's old name, kept for a release)
    # what the loop's status ports hold: named fields and codes, not raw vectors
    "PlannerStatus": "messages", "ControllerStatus": "messages", "FieldStatus": "messages",
    "SafetyStatus": "messages", "LocalizationStatus": "messages",
    "STATUS_NAMES": "messages", "WAITING": "messages", "FOLLOWING": "messages",
    "REACHED": "messages", "FAILED": "messages", "LOCALIZATION_NAMES": "messages",
    "TRACKING": "messages", "GLOBAL": "messages", "AMBIGUOUS": "messages", "LOST": "messages",
    # the analyses' closed loop (eq. 19), as Drake's Linearize and the proofs take it
    "NavigationClosedLoop": "analysis.stability", "LINEARIZATION_RHO": "analysis.stability",
    # the device emulators, to drive the hardware diagram without the robot
    "EmulatedRobot": "hw.emulators.robot", "stop_base": "hw.station",
    # worlds
    "load_world": "world", "resolve_world_path": "world", "world_from_map": "map_world",
    "read_ros_map": "maps",
    # the paper's experiments and the commands' runners
    "run_fig5": "experiments.mapping", "run_map": "experiments.mapping",
    "run_fig11": "experiments.localization", "run_localization": "experiments.localization",
    "run_fig12": "experiments.pose_control",
    "simulate_pose_control": "experiments.pose_control",
    "run_fig13": "experiments.navigation", "run_navigate": "experiments.navigation",
    "run_navigation": "experiments.navigation",
    "navigation_scenario": "experiments.navigation",
    "run_stability_analysis": "analysis.stability",
    # localization on a building's map: the localizer stage, and the map files
    "MapLocalizer": "systems.navigation.localization", "read_known_map": "maps",
    # Monte Carlo studies: the engine and the shipped studies
    "run_study": "analysis.montecarlo", "write_study": "analysis.montecarlo",
    "local_executor": "analysis.montecarlo", "STUDIES": "experiments.studies",
    # the real robot
    "run_hardware": "experiments.hardware", "replay_recording": "experiments.hardware",
    # progress bars on stderr, and the live view in Meshcat, as the commands show them
    "show_progress": "progress", "live_meshcat": "live_view",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'mssr_drake' has no attribute {name!r}")
    value = getattr(_import_module(f"mssr_drake.{module}"), name)
    globals()[name] = value          # looked up once
    return value


def __dir__():
    return sorted(set(globals()) | set(_API))
