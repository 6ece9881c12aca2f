"""The navigation diagram: the half that thinks (DESIGN.md §1).

``MakeNavigation(scenario)`` builds it. Its input ports carry the names of the
station's output ports they read, and its ``base.wheel_speed_command`` output
the name of the station's input it drives, so that :func:`ConnectToStation`
wires the two halves by name and by nothing else. For now it holds the
Lyapunov pose controller; the EKF, the map, the planner, the potential field
and the safety stages are added here by the later issues.

Ports:

- ``base.pose_measured`` (in): the pose the controller is fed.
- ``goal_pose`` (in): (x, y, θ) of the goal.
- ``base.wheel_speed_command`` (out): (ω_R, ω_L) [rad/s].
- ``twist_command`` (out): (v, ω) of that command.
- ``controller_status`` (out): (at_goal, invalid_input, time_goal_reached).

With a world (the station has a scanner):

- ``scanner.scan`` (in): the LMS frames.
- ``navigation_map`` (out): the 2D ``OccupancyGrid`` from the height band.
- ``point_cloud`` (out): the 3D ``PointCloud`` of the sweep.

With ``scenario.ekf.enabled`` the controller is fed the EKF's estimate
instead of ``base.pose_measured``:

- ``encoders.wheel_speed``, ``compass.heading``, ``camera.bearings`` (in).
- ``pose_estimate`` (out) and ``ekf.state`` (out, the ``EkfState``); each
  extra filter of ``extra_ekfs`` (fig. 11's configurations, on the same
  measurements) adds ``ekf.<name>.pose_estimate`` and ``ekf.<name>.state``.

With ``scenario.waypoints`` a WaypointSequencer feeds the controller the
waypoints and then the goal (and there is no ``goal_pose`` input).

With ``scenario.navigation.enabled`` (a world needed) the map is navigated: the
GlobalPlanner plans on ``navigation_map`` from the start's 3D scan to
``scenario.goal_pose`` and feeds the controller its reference poses; the
PotentialField (laser and ``sonar.ranges`` / ``sonar.times`` in) and the
SafetyArbiter stand between the controller and the wheels:

- ``planner_status`` (out): (status code, replans, reference index, path length);
  ``plan`` (out): the ``PlannerState``.
- ``field_status`` (out), ``safety_status`` (out), ``obstacles`` (out).
"""

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from mssr_drake.scenario import EkfParams, Scenario
from mssr_drake.systems.ekf import Ekf
from mssr_drake.systems.lyapunov import LyapunovPoseController
from mssr_drake.systems.planner import GlobalPlanner
from mssr_drake.systems.potential_field import PotentialField
from mssr_drake.systems.safety import SafetyArbiter
from mssr_drake.systems.projection import HeightBandProjector, OccupancyGrid
from mssr_drake.systems.scanner import frame_period
from mssr_drake.systems.sensors import LaserLandmarkDetector
from mssr_drake.systems.waypoints import WaypointSequencer
from mssr_drake.world import load_robot_geometry, load_world, resolve_world_path

CONTROLLER = "lyapunov_controller"
PROJECTOR = "height_band_projector"


def initial_grid(scenario: Scenario) -> OccupancyGrid:
    """The empty grid of ``scenario.map``: at its origin, or centred on the start."""
    m = scenario.map
    x0 = m.origin_x if m.origin_x is not None else scenario.initial_pose.x - m.width / 2
    y0 = m.origin_y if m.origin_y is not None else scenario.initial_pose.y - m.height / 2
    return OccupancyGrid.empty((x0, y0), m.resolution, m.width, m.height, m.hit_threshold,
                               band=(m.height_band_min, m.height_band_max),
                               layer_height=m.layer_height, max_unseen_gap=m.max_unseen_gap)


def MakeNavigation(scenario: Scenario, *, extra_ekfs: dict[str, EkfParams] | None = None) -> Diagram:
    """Builds the navigation Diagram for ``scenario``; see the module docstring for its ports."""
    builder = DiagramBuilder()
    controller = builder.AddNamedSystem(
        CONTROLLER, LyapunovPoseController(controller=scenario.controller, robot=scenario.robot))
    geometry = load_robot_geometry()
    ekfs = {}
    scan = None
    if scenario.ekf.enabled or extra_ekfs:
        if scenario.world is None:
            raise ValueError("MakeNavigation: the EKF needs a world (its landmarks)")
        world = load_world(resolve_world_path(scenario.world))
        variants = dict(extra_ekfs or {})
        if scenario.ekf.enabled:
            variants = {"": scenario.ekf, **variants}
        exported = {}
        detector = builder.AddNamedSystem("laser_landmarks", LaserLandmarkDetector(
            params=scenario.sensors.laser_landmarks, period=frame_period(scenario.scanner),
            geometry=geometry, reference=geometry.laser_offset_xy()))
        scan = builder.ExportInput(detector.GetInputPort("scan"), "scanner.scan")
        for name, params in variants.items():
            ekf = builder.AddNamedSystem(f"ekf{'_' + name if name else ''}", Ekf(
                params=params, robot=scenario.robot,
                period=1.0 / scenario.sensors.encoders.rate_hz,
                x0=np.add(scenario.initial_pose.to_vector(), params.initial_estimate_offset),
                reflectors=world.reflector_positions(),
                camera_landmarks=[m["p_W"] for m in world.landmarks],
                laser_offset=geometry.laser_offset_xy(), camera_offset=geometry.camera_offset[:2]))
            ekfs[name] = ekf
            for port, name_in in (("wheel_speed_measured", "encoders.wheel_speed"),
                                  ("heading", "compass.heading"), ("bearings", "camera.bearings")):
                if name_in in exported:       # every filter reads the same station port
                    builder.ConnectInput(exported[name_in], ekf.GetInputPort(port))
                else:
                    exported[name_in] = builder.ExportInput(ekf.GetInputPort(port), name_in)
            builder.Connect(detector.GetOutputPort("landmarks"), ekf.GetInputPort("landmarks"))
            prefix = "ekf." + (name + "." if name else "")
            builder.ExportOutput(ekf.GetOutputPort("state"), prefix + "state")
            builder.ExportOutput(ekf.GetOutputPort("covariance"), prefix + "covariance")
            builder.ExportOutput(ekf.GetOutputPort("pose_estimate"),
                                 "pose_estimate" if not name else prefix + "pose_estimate")
    if scenario.ekf.enabled:
        pose_source = ekfs[""].GetOutputPort("pose_estimate")
        builder.Connect(pose_source, controller.get_pose_input_port())
        pose_input = None
    else:
        pose_source = None
        pose_input = builder.ExportInput(controller.get_pose_input_port(), "base.pose_measured")

    def connect_pose(port):
        if pose_source is not None:
            builder.Connect(pose_source, port)
        else:
            builder.ConnectInput(pose_input, port)

    navigating = scenario.navigation.enabled
    if navigating and scenario.world is None:
        raise ValueError("MakeNavigation: navigation needs a world (its map and sensors)")
    if navigating and scenario.waypoints:
        raise ValueError("MakeNavigation: navigation plans its own waypoints; "
                         "leave scenario.waypoints empty")
    if scenario.waypoints and not navigating:   # (navigating: the planner feeds it, below)
        route = [w.to_vector() for w in scenario.waypoints] + [scenario.goal_pose.to_vector()]
        sequencer = builder.AddNamedSystem("waypoints", WaypointSequencer(
            waypoints=route, tolerance=scenario.waypoint_tolerance,
            period=scenario.controller.update_period))
        connect_pose(sequencer.GetInputPort("pose"))
        builder.Connect(sequencer.GetOutputPort("goal_pose"), controller.get_goal_pose_input_port())
        builder.ExportOutput(sequencer.GetOutputPort("waypoint_index"), "waypoint_index")
    elif not navigating:
        builder.ExportInput(controller.get_goal_pose_input_port(), "goal_pose")
    if not navigating:
        builder.ExportOutput(controller.get_wheel_speed_command_output_port(),
                             "base.wheel_speed_command")
        builder.ExportOutput(controller.get_twist_command_output_port(), "twist_command")
    builder.ExportOutput(controller.get_status_output_port(), "controller_status")
    if scenario.world is not None:
        period = frame_period(scenario.scanner)
        offset = scenario.scanner.sweep_start_time if scenario.scanner.mode != "fixed" else 0.0
        projector = builder.AddNamedSystem(PROJECTOR, HeightBandProjector(
            geometry=geometry, params=scenario.map, grid=initial_grid(scenario),
            period=period, offset=offset, max_range=scenario.scanner.max_range))
        if scan is None:
            scan = builder.ExportInput(projector.GetInputPort("scan"), "scanner.scan")
        else:
            builder.ConnectInput(scan, projector.GetInputPort("scan"))
        connect_pose(projector.GetInputPort("pose"))
        builder.ExportOutput(projector.GetOutputPort("occupancy_grid"), "navigation_map")
        builder.ExportOutput(projector.GetOutputPort("point_cloud"), "point_cloud")
        if navigating:
            _add_map_navigation(builder, scenario, geometry, controller, projector, scan,
                                connect_pose, ekfs.get(""))
    diagram = builder.Build()
    diagram.set_name("navigation")
    return diagram


def plan_time(scenario: Scenario) -> float:
    """When the planner plans: once the start's 3D sweep is in the map (a sweeping scanner,
    once or continuously, and ``navigation.plan_after_sweep``), else after the first few
    fixed frames."""
    p = scenario.scanner
    period = frame_period(p)
    if p.mode in ("sweep", "continuous") and scenario.navigation.plan_after_sweep:
        return p.sweep_start_time + (p.sweep_frames - 1) * period + 1.5 * period
    return 3.5 * period


def _add_map_navigation(builder, scenario, geometry, controller, projector, scan, connect_pose,
                        ekf):
    nav = scenario.navigation
    period = scenario.controller.update_period
    planner = builder.AddNamedSystem("planner", GlobalPlanner(
        goal_pose=scenario.goal_pose.to_vector(), period=5 * period,
        plan_time=plan_time(scenario),
        robot_radius=geometry.footprint_radius + nav.inflation_margin, margin=nav.planner_margin,
        waypoint_tolerance=nav.waypoint_tolerance, replan_period=nav.replan_period,
        unknown_is_free=nav.unknown_is_free, block_distance=geometry.footprint_radius,
        face_goal=nav.face_goal_before_scan, recent_memory=nav.recent_memory))
    field = builder.AddNamedSystem("potential_field", PotentialField(
        params=nav, robot=scenario.robot, geometry=geometry, period=nav.field_period))
    safety = builder.AddNamedSystem("safety", SafetyArbiter(
        params=nav, robot=scenario.robot, geometry=geometry, period=period))
    builder.Connect(projector.GetOutputPort("occupancy_grid"),
                    planner.GetInputPort("navigation_map"))
    for system in (planner, field, safety):
        connect_pose(system.GetInputPort("pose"))
    builder.Connect(field.GetOutputPort("laser_obstacles"), planner.GetInputPort("obstacles"))
    builder.Connect(field.GetOutputPort("status"), planner.GetInputPort("field_status"))
    builder.Connect(controller.get_status_output_port(), planner.GetInputPort("controller_status"))
    builder.Connect(planner.GetOutputPort("reference_pose"), controller.get_goal_pose_input_port())
    builder.Connect(planner.GetOutputPort("reference_pose"), field.GetInputPort("reference_pose"))
    builder.Connect(planner.GetOutputPort("plan"), field.GetInputPort("plan"))
    builder.ConnectInput(scan, field.GetInputPort("scan"))
    builder.ExportInput(field.GetInputPort("sonar_ranges"), "sonar.ranges")
    builder.ExportInput(field.GetInputPort("sonar_times"), "sonar.times")
    builder.Connect(controller.get_twist_command_output_port(),
                    safety.GetInputPort("controller_twist"))
    builder.Connect(field.GetOutputPort("twist"), safety.GetInputPort("field_twist"))
    builder.Connect(field.GetOutputPort("status"), safety.GetInputPort("field_status"))
    builder.Connect(field.GetOutputPort("obstacles"), safety.GetInputPort("obstacles"))
    if ekf is not None:
        builder.Connect(ekf.GetOutputPort("estimate_time"), safety.GetInputPort("estimate_time"))
    builder.ExportOutput(safety.GetOutputPort("wheel_speed_command"), "base.wheel_speed_command")
    builder.ExportOutput(safety.GetOutputPort("twist_command"), "twist_command")
    builder.ExportOutput(safety.GetOutputPort("safety_status"), "safety_status")
    builder.ExportOutput(field.GetOutputPort("status"), "field_status")
    builder.ExportOutput(field.GetOutputPort("obstacles"), "obstacles")
    builder.ExportOutput(planner.GetOutputPort("planner_status"), "planner_status")
    builder.ExportOutput(planner.GetOutputPort("plan"), "plan")


def ConnectToStation(builder: DiagramBuilder, station: Diagram, navigation: Diagram) -> list[str]:
    """Connects every navigation port to the station port of the same name.

    Returns the connected names. A navigation input that no station output
    feeds is left for the caller (e.g. ``goal_pose``).
    """
    connected = []
    for i in range(navigation.num_input_ports()):
        name = navigation.get_input_port(i).get_name()
        if station.HasOutputPort(name):
            builder.Connect(station.GetOutputPort(name), navigation.get_input_port(i))
            connected.append(name)
    for i in range(navigation.num_output_ports()):
        name = navigation.get_output_port(i).get_name()
        if station.HasInputPort(name):
            builder.Connect(navigation.get_output_port(i), station.GetInputPort(name))
            connected.append(name)
    return connected
