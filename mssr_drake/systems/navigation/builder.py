"""The navigation diagram: the half that thinks (docs/architecture.md).

``MakeNavigation(scenario)`` builds it, one stage at a time: each ``_Add*`` helper
below adds one stage (or one group of them) and returns the ports it provides, as
manipulation's ``_ApplyDriverConfig*`` functions do. Its input ports carry the
names of the station's output ports they read, and its ``base.wheel_speed_command``
output the name of the station's input it drives, so that
:func:`mssr_drake.diagram.ConnectToStation` wires the two halves by name and by
nothing else.

Which stages, and so which ports, a scenario gets:

============================  ===========================================================
always                        the Lyapunov controller. In: ``goal_pose`` (unless waypoints
                              or the planner feed it). Out: ``base.wheel_speed_command``
                              (ω_R, ω_L), ``twist_command`` (v, ω), ``controller_status``
                              (a :class:`~mssr_drake.messages.ControllerStatus`).
``ekf.enabled`` (a world)     the laser landmark detector and the EKF, whose estimate
                              feeds every stage. In: ``encoders.wheel_speed``,
                              ``compass.heading``, ``camera.bearings``, ``scanner.scan``.
                              Out: ``pose_estimate``, ``ekf.state`` (the ``EkfState``),
                              ``ekf.covariance``. Each extra filter of ``extra_ekfs``
                              (fig. 11's configurations, on the same measurements) adds
                              ``ekf.<name>.pose_estimate``, ``ekf.<name>.state`` and
                              ``ekf.<name>.covariance``.
otherwise                     In: ``base.pose_measured``, the pose every stage is fed.
a world                       the HeightBandProjector. In: ``scanner.scan``. Out:
                              ``navigation_map`` (the ``OccupancyGrid``), ``point_cloud``.
``waypoints``                 a WaypointSequencer feeds the controller the waypoints and
                              then the goal (no ``goal_pose`` input). Out:
                              ``waypoint_index``.
``navigation.enabled``        the GlobalPlanner (on ``navigation_map`` from the start's 3D
(a world)                     scan to ``scenario.goal_pose``: no ``goal_pose`` input), the
                              PotentialField (laser, and sonar in: ``sonar.ranges``,
                              ``sonar.times``) and the SafetyArbiter, which then drives
                              ``base.wheel_speed_command`` and ``twist_command``. Out:
                              ``planner_status``, ``plan`` (the ``PlannerState``),
                              ``field_status``, ``safety_status``, ``obstacles``.
============================  ===========================================================

A scenario that asks for what cannot be built (an EKF or navigation without a
world, waypoints with the planner) is refused with a :class:`ScenarioError`.
"""

import dataclasses as dc
import functools
import math
from pathlib import Path

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort

from mssr_drake.lms import frame_period
from mssr_drake.maps import FREE, OCCUPIED, cells_at, read_known_map
from mssr_drake.messages import OccupancyGrid
from mssr_drake.scenario import EkfParams, Scenario, ScenarioError
from mssr_drake.systems.navigation.ekf import Ekf
from mssr_drake.systems.navigation.landmarks import LaserLandmarkDetector
from mssr_drake.systems.navigation.localization import MapLocalizer
from mssr_drake.systems.navigation.localization_math import LikelihoodField, likelihood_field
from mssr_drake.systems.navigation.lyapunov import LyapunovPoseController
from mssr_drake.systems.navigation.planner import GlobalPlanner
from mssr_drake.systems.navigation.potential_field import PotentialField
from mssr_drake.systems.navigation.projection import HeightBandProjector
from mssr_drake.systems.navigation.safety import SafetyArbiter
from mssr_drake.systems.navigation.waypoints import WaypointSequencer
from mssr_drake.world import (
    RobotGeometry,
    World,
    load_robot_geometry,
    load_world,
    resolve_world_path,
)

CONTROLLER = "lyapunov_controller"
PROJECTOR = "height_band_projector"


#: ``map.extent: world``: the margin round the world's bounds [m].
WORLD_MARGIN = 1.0


def map_extent(scenario: Scenario) -> tuple[float, float, float, float]:
    """(x0, y0, width, height) [m] of the navigation map: at ``map.origin_x, origin_y`` where
    they are set, else where ``map.extent`` puts it (refused, as a ScenarioError, where that
    makes more than 10⁸ cells)."""
    from mssr_drake.scenario import check_map_size

    m = scenario.map
    if m.origin_x is not None and m.origin_y is not None:
        return float(m.origin_x), float(m.origin_y), float(m.width), float(m.height)
    extent = m.extent
    if extent == "auto":
        extent = "known_map" if scenario.localization.map is not None else "start"
    if extent == "start":
        return (scenario.initial_pose.x - m.width / 2, scenario.initial_pose.y - m.height / 2,
                float(m.width), float(m.height))
    if extent == "known_map":
        corners = read_known_map(scenario.localization.map).world_corners()
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        where = f"the navigation map of {scenario.localization.map}"
    else:
        lo, hi = load_world(resolve_world_path(scenario.world)).xy_bounds(WORLD_MARGIN)
        where = (f"the map of {Path(str(scenario.world)).name} (its bounds + "
                 f"{WORLD_MARGIN:g} m)")
    x0, y0, width, height = (float(lo[0]), float(lo[1]), float(hi[0] - lo[0]),
                             float(hi[1] - lo[1]))
    check_map_size(dc.replace(m, width=width, height=height), where=where)
    return x0, y0, width, height


def initial_grid(scenario: Scenario) -> OccupancyGrid:
    """The grid of ``scenario.map`` before the laser has seen anything: where
    :func:`map_extent` puts it; empty, or with a known map (``localization.map``) its static
    layer (Nav2's word): the known map's occupied cells occupied (``hit_threshold`` returns each,
    which the laser's can only add to), its free cells free in every layer of the band, its
    unknown ones unknown, each cell as the known map has it at the cell's centre."""
    m = scenario.map
    x0, y0, width, height = map_extent(scenario)
    grid = OccupancyGrid.empty((x0, y0), m.resolution, width, height, m.hit_threshold,
                               band=(m.height_band_min, m.height_band_max),
                               layer_height=m.layer_height, max_unseen_gap=m.max_unseen_gap,
                               clear_moved=m.clear_moved, moved_decay=m.moved_decay)
    if scenario.localization.map is not None:
        xs, ys = grid.cell_centres()
        cells = cells_at(read_known_map(scenario.localization.map),
                         np.stack(np.meshgrid(xs, ys), axis=-1))
        grid.set_counts(hits=np.where(cells == OCCUPIED, grid.hit_threshold, 0),
                        free=np.broadcast_to((cells == FREE)[None], (grid.layers,) + grid.shape))
    return grid


@functools.lru_cache(maxsize=4)
def _field(path: str, mtime_ns: int, sigma: float, z_hit: float, z_rand: float,
           max_range: float) -> LikelihoodField:
    ros_map = read_known_map(path)
    if ros_map.origin[2] != 0.0:
        raise ScenarioError(f"localization.map {path}: its origin is turned by "
                            f"{ros_map.origin[2]:g} rad; the localizer takes a map whose rows "
                            "run along the world's x (turn the map's image instead)")
    return likelihood_field(ros_map.cells == OCCUPIED, ros_map.cells == FREE,
                            ros_map.origin[:2], ros_map.resolution, sigma=sigma, z_hit=z_hit,
                            z_rand=z_rand, max_range=max_range)


def known_map_field(scenario: Scenario) -> LikelihoodField:
    """The likelihood field of the known map (``localization.map``), made once per map file
    and parameters in a process (a Monte Carlo worker's samples share it)."""
    loc = scenario.localization
    path = Path(loc.map).resolve()
    return _field(str(path), path.stat().st_mtime_ns, loc.sigma_hit, loc.z_hit, loc.z_rand,
                  scenario.scanner.max_range)


def plan_time(scenario: Scenario) -> float:
    """When the planner plans: once the start's 3D sweep is in the map (a sweeping scanner,
    once or continuously, and ``navigation.plan_after_sweep``), else after the first few
    fixed frames."""
    p = scenario.scanner
    period = frame_period(p)
    if p.mode in ("sweep", "continuous") and scenario.navigation.plan_after_sweep:
        return p.sweep_start_time + (p.sweep_frames - 1) * period + 1.5 * period
    return 3.5 * period


@dc.dataclass
class _Inputs:
    """The navigation diagram's inputs, by the station port name they read: the first stage
    that reads one exports it, the others are connected to the same exported input."""

    builder: DiagramBuilder
    exported: dict = dc.field(default_factory=dict)

    def connect(self, name: str, port) -> None:
        if name in self.exported:
            self.builder.ConnectInput(self.exported[name], port)
        else:
            self.exported[name] = self.builder.ExportInput(port, name)


@dc.dataclass
class _Pose:
    """Where the stages read the pose they work with: the EKF's estimate, or the station's
    ``base.pose_measured``."""

    builder: DiagramBuilder
    inputs: _Inputs
    estimate: OutputPort | None = None

    def connect(self, port) -> None:
        if self.estimate is not None:
            self.builder.Connect(self.estimate, port)
        else:
            self.inputs.connect("base.pose_measured", port)


def _check(scenario: Scenario, extra_ekfs) -> None:
    if (scenario.ekf.enabled or extra_ekfs) and scenario.world is None:
        raise ScenarioError("MakeNavigation: the EKF needs a world (its landmarks)")
    if scenario.navigation.enabled and scenario.world is None:
        raise ScenarioError("MakeNavigation: navigation needs a world (its map and sensors)")
    if scenario.navigation.enabled and scenario.waypoints:
        raise ScenarioError("MakeNavigation: navigation plans its own waypoints; "
                            "leave scenario.waypoints empty")
    if scenario.localization.map is not None and not scenario.ekf.enabled:
        raise ScenarioError("MakeNavigation: localization on a map needs the EKF "
                            "(ekf.enabled), which fuses its matches")


def _AddController(builder: DiagramBuilder, scenario: Scenario) -> LyapunovPoseController:
    """The Lyapunov pose controller; exports ``controller_status``."""
    controller = builder.AddNamedSystem(
        CONTROLLER, LyapunovPoseController(controller=scenario.controller, robot=scenario.robot))
    builder.ExportOutput(controller.get_status_output_port(), "controller_status")
    return controller


def _AddLocalization(builder: DiagramBuilder, scenario: Scenario, inputs: _Inputs, world: World,
                     geometry: RobotGeometry, extra_ekfs: dict) -> dict[str, Ekf]:
    """The laser landmark detector and one EKF per configuration (the scenario's, named "",
    if enabled, then ``extra_ekfs``), all on the same measurements; exports each filter's
    estimate, covariance and state. Returns the filters by name."""
    variants = dict(extra_ekfs)
    if scenario.ekf.enabled:
        variants = {"": scenario.ekf, **variants}
    detector = builder.AddNamedSystem("laser_landmarks", LaserLandmarkDetector(
        params=scenario.sensors.laser_landmarks, period=frame_period(scenario.scanner),
        geometry=geometry, reference=geometry.laser_offset_xy(),
        range_noise_std=scenario.scanner.range_noise_std))
    inputs.connect("scanner.scan", detector.GetInputPort("scan"))
    ekfs = {}
    x0 = np.add(scenario.initial_pose.to_vector(), scenario.ekf.initial_estimate_offset)
    initial_std = None
    loc = scenario.localization
    if loc.map is not None and loc.mode == "global":
        # Not told where it starts: the estimate at the map's centre, as uncertain as the map
        # is large, facing anywhere (the localizer finds it and sets it).
        field = known_map_field(scenario)
        ny, nx = field.shape
        size = field.resolution * np.array([nx, ny])
        x0 = [*(field.origin + size / 2), 0.0]
        initial_std = (float(np.hypot(*size)) / 2, math.pi)
    for name, params in variants.items():
        ekf = builder.AddNamedSystem(f"ekf{'_' + name if name else ''}", Ekf(
            params=params, robot=scenario.robot,
            period=1.0 / scenario.sensors.encoders.rate_hz,
            x0=(x0 if name == "" else
                np.add(scenario.initial_pose.to_vector(), params.initial_estimate_offset)),
            reflectors=world.reflector_positions(),
            camera_landmarks=[m["p_W"] for m in world.landmarks],
            laser_offset=geometry.laser_offset_xy(), camera_offset=geometry.camera_offset[:2],
            map_match=name == "" and loc.map is not None,
            initial_std=initial_std if name == "" else None,
            landmark_radius=scenario.sensors.laser_landmarks.landmark_radius))
        for port, station_port in (("wheel_speed_measured", "encoders.wheel_speed"),
                                   ("heading", "compass.heading"),
                                   ("bearings", "camera.bearings")):
            inputs.connect(station_port, ekf.GetInputPort(port))
        builder.Connect(detector.GetOutputPort("landmarks"), ekf.GetInputPort("landmarks"))
        prefix = "ekf." + (name + "." if name else "")
        builder.ExportOutput(ekf.GetOutputPort("state"), prefix + "state")
        builder.ExportOutput(ekf.GetOutputPort("covariance"), prefix + "covariance")
        builder.ExportOutput(ekf.GetOutputPort("pose_estimate"),
                             prefix + "pose_estimate" if name else "pose_estimate")
        ekfs[name] = ekf
    return ekfs


def _AddMapLocalizer(builder: DiagramBuilder, scenario: Scenario, inputs: _Inputs,
                     geometry: RobotGeometry, ekf: Ekf) -> MapLocalizer:
    """The MapLocalizer on the known map between the scanner and the EKF; exports
    ``localization_status`` and ``localizer_state``."""
    period = frame_period(scenario.scanner)
    start = scenario.scanner.sweep_start_time if scenario.scanner.mode != "fixed" else 0.0
    localizer = builder.AddNamedSystem("localizer", MapLocalizer(
        field=known_map_field(scenario), params=scenario.localization, geometry=geometry,
        period=period, offset=start + period / 2, max_range=scenario.scanner.max_range,
        range_noise_std=scenario.scanner.range_noise_std, mode=scenario.localization.mode,
        seed=scenario.random_seed,
        wants_match=ekf.wants_map_match if ekf.enabled["map_match"] else None))
    inputs.connect("scanner.scan", localizer.GetInputPort("scan"))
    builder.Connect(ekf.GetOutputPort("state"), localizer.GetInputPort("ekf_state"))
    builder.Connect(localizer.GetOutputPort("map_match"), ekf.GetInputPort("map_match"))
    builder.Connect(localizer.GetOutputPort("relocalization"),
                    ekf.GetInputPort("relocalization"))
    for name in ("localization_status", "localizer_state", "map_match"):
        builder.ExportOutput(localizer.GetOutputPort(name), name)
    return localizer


def _AddMapping(builder: DiagramBuilder, scenario: Scenario, inputs: _Inputs, pose: _Pose,
                geometry: RobotGeometry) -> HeightBandProjector:
    """The HeightBandProjector on the scanner's frames; exports ``navigation_map`` and
    ``point_cloud``."""
    offset = scenario.scanner.sweep_start_time if scenario.scanner.mode != "fixed" else 0.0
    projector = builder.AddNamedSystem(PROJECTOR, HeightBandProjector(
        geometry=geometry, params=scenario.map, grid=initial_grid(scenario),
        period=frame_period(scenario.scanner), offset=offset,
        max_range=scenario.scanner.max_range))
    inputs.connect("scanner.scan", projector.GetInputPort("scan"))
    pose.connect(projector.GetInputPort("pose"))
    builder.ExportOutput(projector.GetOutputPort("occupancy_grid"), "navigation_map")
    builder.ExportOutput(projector.GetOutputPort("point_cloud"), "point_cloud")
    return projector


def _AddWaypoints(builder: DiagramBuilder, scenario: Scenario, pose: _Pose, goal_port) -> None:
    """A WaypointSequencer that drives ``goal_port`` through the waypoints and then the goal;
    exports ``waypoint_index``."""
    route = [w.to_vector() for w in scenario.waypoints] + [scenario.goal_pose.to_vector()]
    sequencer = builder.AddNamedSystem("waypoints", WaypointSequencer(
        waypoints=route, tolerance=scenario.waypoint_tolerance,
        period=scenario.controller.update_period))
    pose.connect(sequencer.GetInputPort("pose"))
    builder.Connect(sequencer.GetOutputPort("goal_pose"), goal_port)
    builder.ExportOutput(sequencer.GetOutputPort("waypoint_index"), "waypoint_index")


def _AddMapNavigation(builder: DiagramBuilder, scenario: Scenario, inputs: _Inputs, pose: _Pose,
                      geometry: RobotGeometry, controller: LyapunovPoseController,
                      projector: HeightBandProjector, ekf: Ekf | None,
                      localizer: MapLocalizer | None = None):
    """The GlobalPlanner, the PotentialField and the SafetyArbiter between the controller and
    the wheels (the planner told the localizer's state, where there is one); exports their
    status and the plan. Returns the arbiter's (wheel_speed_command, twist_command) ports."""
    nav = scenario.navigation
    period = scenario.controller.update_period
    planner = builder.AddNamedSystem("planner", GlobalPlanner(
        goal_pose=scenario.goal_pose.to_vector(), period=5 * period,
        plan_time=plan_time(scenario),
        robot_radius=geometry.footprint_radius + nav.inflation_margin, margin=nav.planner_margin,
        waypoint_tolerance=nav.waypoint_tolerance, replan_period=nav.replan_period,
        unknown_is_free=nav.unknown_is_free, block_distance=geometry.footprint_radius,
        face_goal=nav.face_goal_before_scan, recent_memory=nav.recent_memory,
        # blocked within the half width (straight through a door), dear within the circle
        lethal_radius=(geometry.half_width + nav.inflation_margin
                       if nav.narrow_passages else None),
        controller=scenario.controller, robot=scenario.robot, patience=nav.blocked_patience,
        corner_turn=math.radians(nav.corner_turn_deg),
        static_grid=(projector.initial_grid if scenario.localization.map is not None
                     else None)))
    field = builder.AddNamedSystem("potential_field", PotentialField(
        params=nav, robot=scenario.robot, geometry=geometry, period=nav.field_period,
        path_clearance=geometry.half_width if nav.narrow_passages else None))
    safety = builder.AddNamedSystem("safety", SafetyArbiter(
        params=nav, robot=scenario.robot, geometry=geometry, period=period))
    for system in (planner, field, safety):
        pose.connect(system.GetInputPort("pose"))
    builder.Connect(projector.GetOutputPort("occupancy_grid"),
                    planner.GetInputPort("navigation_map"))
    builder.Connect(field.GetOutputPort("laser_obstacles"), planner.GetInputPort("obstacles"))
    builder.Connect(field.GetOutputPort("status"), planner.GetInputPort("field_status"))
    builder.Connect(controller.get_status_output_port(), planner.GetInputPort("controller_status"))
    builder.Connect(safety.GetOutputPort("safety_status"), planner.GetInputPort("safety_status"))
    builder.Connect(planner.GetOutputPort("reference_pose"), controller.get_goal_pose_input_port())
    builder.Connect(planner.GetOutputPort("reference_pose"), field.GetInputPort("reference_pose"))
    builder.Connect(planner.GetOutputPort("plan"), field.GetInputPort("plan"))
    builder.Connect(planner.GetOutputPort("plan"), projector.GetInputPort("planner"))
    inputs.connect("scanner.scan", field.GetInputPort("scan"))
    inputs.connect("sonar.ranges", field.GetInputPort("sonar_ranges"))
    inputs.connect("sonar.times", field.GetInputPort("sonar_times"))
    builder.Connect(controller.get_twist_command_output_port(),
                    safety.GetInputPort("controller_twist"))
    builder.Connect(field.GetOutputPort("twist"), safety.GetInputPort("field_twist"))
    builder.Connect(field.GetOutputPort("status"), safety.GetInputPort("field_status"))
    builder.Connect(field.GetOutputPort("obstacles"), safety.GetInputPort("obstacles"))
    builder.Connect(projector.GetOutputPort("occupancy_grid"),
                    safety.GetInputPort("navigation_map"))
    if ekf is not None:
        builder.Connect(ekf.GetOutputPort("estimate_time"), safety.GetInputPort("estimate_time"))
    if localizer is not None:
        builder.Connect(localizer.GetOutputPort("localization_status"),
                        planner.GetInputPort("localization_status"))
        builder.Connect(localizer.GetOutputPort("localization_status"),
                        safety.GetInputPort("localization_status"))
    builder.ExportOutput(safety.GetOutputPort("safety_status"), "safety_status")
    builder.ExportOutput(field.GetOutputPort("status"), "field_status")
    builder.ExportOutput(field.GetOutputPort("obstacles"), "obstacles")
    builder.ExportOutput(planner.GetOutputPort("planner_status"), "planner_status")
    builder.ExportOutput(planner.GetOutputPort("plan"), "plan")
    return safety.GetOutputPort("wheel_speed_command"), safety.GetOutputPort("twist_command")


def MakeNavigation(scenario: Scenario, *,
                   extra_ekfs: dict[str, EkfParams] | None = None) -> Diagram:
    """Builds the navigation Diagram for ``scenario``; see the module docstring for which
    stages and ports it has."""
    extra_ekfs = dict(extra_ekfs or {})
    _check(scenario, extra_ekfs)
    builder = DiagramBuilder()
    inputs = _Inputs(builder)
    pose = _Pose(builder, inputs)
    geometry = load_robot_geometry()
    world = load_world(resolve_world_path(scenario.world)) if scenario.world is not None else None

    controller = _AddController(builder, scenario)
    ekfs = {}
    if scenario.ekf.enabled or extra_ekfs:
        ekfs = _AddLocalization(builder, scenario, inputs, world, geometry, extra_ekfs)
    if scenario.ekf.enabled:
        pose.estimate = ekfs[""].GetOutputPort("pose_estimate")
    localizer = None
    if scenario.ekf.enabled and scenario.localization.map is not None:
        localizer = _AddMapLocalizer(builder, scenario, inputs, geometry, ekfs[""])
    pose.connect(controller.get_pose_input_port())
    projector = _AddMapping(builder, scenario, inputs, pose, geometry) if world else None
    if localizer is not None and projector is not None:
        builder.Connect(localizer.GetOutputPort("localization_status"),
                        projector.GetInputPort("localization_status"))

    command = (controller.get_wheel_speed_command_output_port(),
               controller.get_twist_command_output_port())
    if scenario.navigation.enabled:
        command = _AddMapNavigation(builder, scenario, inputs, pose, geometry, controller,
                                    projector, ekfs.get(""), localizer)
    elif scenario.waypoints:
        _AddWaypoints(builder, scenario, pose, controller.get_goal_pose_input_port())
    else:
        builder.ExportInput(controller.get_goal_pose_input_port(), "goal_pose")
    builder.ExportOutput(command[0], "base.wheel_speed_command")
    builder.ExportOutput(command[1], "twist_command")
    diagram = builder.Build()
    diagram.set_name("navigation")
    return diagram
