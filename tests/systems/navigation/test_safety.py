"""The safety arbiter and its math: free distance ahead and along an arc, the turn
guard, the twist limits, backing out when pinned."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.scenario import NavigationParams, RobotParams
from mssr_drake.systems.navigation.safety_math import free_distance_ahead, limit_twist


def test_free_distance_ahead_and_limits():
    pts = np.array([[1.0, 0.1], [0.8, 0.6], [-1.0, 0.0]])
    assert free_distance_ahead([0, 0, 0], pts, half_width=0.3, front=0.3) == pytest.approx(0.7)
    assert free_distance_ahead([0, 0, math.pi], pts, half_width=0.3, front=0.3) == \
        pytest.approx(0.7)
    beside = np.array([[0.05, 0.1]])     # within the body's length: not ahead of its front
    assert free_distance_ahead([0, 0, 0], beside, half_width=0.3, front=0.3) == math.inf
    p = NavigationParams(max_linear_acceleration=0.5, max_angular_acceleration=2.0)
    v, w = limit_twist(5.0, -5.0, (0.0, 0.0), 0.02, p, RobotParams())
    assert v == pytest.approx(0.01) and w == pytest.approx(-0.04)
    # stopping for something in the way: down at the braking deceleration (1.5 m/s²), not
    # faster than asked, nor past zero; speeding up, or no brake asked: the slew
    for previous, asked, braked in ((0.5, 0.0, 0.47), (0.5, 0.49, 0.49), (-0.1, 0.0, -0.07),
                                    (0.01, -0.2, 0.0)):
        v, _ = limit_twist(asked, 0.0, (previous, 0.0), 0.02, p, RobotParams(), braking=True)
        assert v == pytest.approx(braked)
    assert limit_twist(0.0, 0.0, (0.5, 0.0), 0.02, p, RobotParams())[0] == pytest.approx(0.49)
    assert limit_twist(0.5, 0.0, (0.0, 0.0), 0.02, p, RobotParams(),
                       braking=True)[0] == pytest.approx(0.01)


def test_the_turn_guard_keeps_the_corners_off_what_a_turn_sweeps():
    """A post 5 cm ahead of the front face, left of the axis (within the corners' circle):
    turning right (clockwise) sweeps the front-left corner across it within the time to
    stop, turning left does not; beside a wall 2 cm
    off the side, either turn swings a corner into it; driving straight along it sweeps
    nothing; a point the body is already nearer than the margin to, and leaves, is no bar."""
    from mssr_drake.systems.navigation.safety_math import body_distances, turn_sweeps_into

    body = dict(front=0.28, rear=-0.25, half_width=0.22)
    assert body_distances(np.array([[0.0, 0.0], [0.38, 0.0], [0.0, -0.3]]), **body) == \
        pytest.approx([-0.22, 0.10, 0.08])
    post = np.array([[0.345 * math.cos(0.3), 0.345 * math.sin(0.3)]])        # 5 cm ahead
    guard = dict(horizon=0.4, margin=0.01, **body)
    assert turn_sweeps_into([0, 0, 0], post, 0.0, -1.5, **guard)              # clockwise
    assert not turn_sweeps_into([0, 0, 0], post, 0.0, 1.5, **guard)
    wall = np.column_stack([np.linspace(-1, 1, 201), np.full(201, 0.24)])
    assert turn_sweeps_into([0, 0, 0], wall, 0.0, 1.5, **guard)
    assert turn_sweeps_into([0, 0, 0], wall, 0.0, -1.5, **guard)
    assert not turn_sweeps_into([0, 0, 0], wall, 0.3, 0.0, **guard)
    # the same, the robot elsewhere and turned: the guard works in the world frame
    pose = [2.0, -1.0, 0.7]
    c, s = math.cos(0.7), math.sin(0.7)
    post_W = np.array([[2.0 + c * post[0, 0] - s * post[0, 1],
                        -1.0 + s * post[0, 0] + c * post[0, 1]]])
    assert turn_sweeps_into(pose, post_W, 0.0, -1.5, **guard)
    assert not turn_sweeps_into(pose, post_W, 0.0, 1.5, **guard)
    touching = np.array([[0.2, 0.225]])      # 5 mm off the left side, near its front corner
    assert not turn_sweeps_into([0, 0, 0], touching, 0.0, -1.5, **guard)   # turning away
    assert turn_sweeps_into([0, 0, 0], touching, 0.0, 1.5, **guard)        # into it


def _pinned(field_status):
    """An arbiter (and its context) asked to drive on and turn (0.3 m/s, 0.8 rad/s) between
    a wall 5 cm ahead of the front (the stop zone) and one 5 mm off the left side (within the
    turn guard's margin: the turn barred both ways, however slow), the field's status
    ``field_status``."""
    from mssr_drake.systems.navigation.safety import SafetyArbiter
    from mssr_drake.world import load_robot_geometry

    geometry = load_robot_geometry()
    arbiter = SafetyArbiter(params=NavigationParams(), robot=RobotParams(), geometry=geometry,
                            period=0.02)
    context = arbiter.CreateDefaultContext()
    arbiter.GetInputPort("controller_twist").FixValue(context, [0.3, 0.8])
    arbiter.GetInputPort("field_twist").FixValue(context, [0.0, 0.0])
    arbiter.GetInputPort("field_status").FixValue(context, list(field_status))
    arbiter.GetInputPort("pose").FixValue(context, [0.0, 0.0, 0.0])
    ys = np.linspace(-0.6, 0.6, 121)
    walls = np.vstack([np.column_stack([np.full(121, geometry.front + 0.05), ys]),
                       np.column_stack([ys, np.full(121, geometry.half_width + 0.005)])])
    arbiter.GetInputPort("obstacles").FixValue(context, walls)
    return arbiter, context


def _tracking(state=None) -> list:
    """A map localizer's status vector, ``state`` (default tracking)."""
    from mssr_drake.messages import TRACKING, LocalizationStatus

    return list(LocalizationStatus(*[0.0] * len(LocalizationStatus._fields))._replace(
        state=float(TRACKING if state is None else state)))


def _body(geometry) -> dict:
    """The body's plan-view rectangle, as the safety math takes it."""
    return dict(front=geometry.front, rear=geometry.rear, half_width=geometry.half_width)


def test_a_pinned_robot_backs_out_the_way_it_came():
    """A wall 5 cm ahead of the front (the stop zone) and one 5 mm off the left side (the turn
    barred both ways): after PIN_TIME the arbiter backs the robot out BACKUP_DISTANCE, slowly,
    and then lets the command through again."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import FieldStatus
    from mssr_drake.systems.navigation.safety import (
        BACKUP_DISTANCE,
        BACKUP_SPEED,
        PIN_TIME,
    )

    arbiter, context = _pinned(FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan))
    simulator = Simulator(arbiter, context)
    twist = arbiter.GetOutputPort("twist_command")
    simulator.AdvanceTo(PIN_TIME - 0.1)
    assert twist.Eval(context).tolist() == [0.0, 0.0]            # held: no way on, no turn
    simulator.AdvanceTo(PIN_TIME + 0.5)
    assert twist.Eval(context)[0] == pytest.approx(-BACKUP_SPEED) and twist.Eval(context)[1] == 0
    simulator.AdvanceTo(PIN_TIME + BACKUP_DISTANCE / BACKUP_SPEED + 0.2)
    assert twist.Eval(context)[0] >= 0.0                          # backed out: done


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.floats(-1.2, 1.2), st.floats(-0.6, 0.6)), min_size=1, max_size=12),
       st.floats(-math.pi, math.pi), st.floats(0.005, 0.05))
def test_the_free_distance_behind_is_where_a_straight_back_out_first_comes_too_near(
        points, heading, margin):
    """Backed straight out by s, the body first comes within ``margin`` of a point in the
    strip it sweeps (or of one beside it, nearer than the body now is to anything), and
    nearer it than it is, at the free distance behind: checked against the body's distance
    to each point, stepped back a tenth of a millimetre at a time."""
    from mssr_drake.systems.navigation.safety_math import (
        body_distances,
        free_distance_behind,
        in_body_frame,
    )

    body = dict(front=0.278, rear=-0.25, half_width=0.22)
    pose = [0.3, -0.2, heading]
    points_B = np.array(points)
    c, s_ = math.cos(heading), math.sin(heading)
    points_W = np.column_stack([0.3 + c * points_B[:, 0] - s_ * points_B[:, 1],
                                -0.2 + s_ * points_B[:, 0] + c * points_B[:, 1]])
    # (a point inside the body is none of a back-out's: the pose or the sensing is off)
    points_W = points_W[body_distances(in_body_frame(pose, points_W), **body) >= 0.0]
    points_B = in_body_frame(pose, points_W)          # (as the function sees them)
    free = free_distance_behind(pose, points_W, **body, margin=margin)
    now = body_distances(points_B, **body)
    steps = np.arange(1, 20001) * 1e-4                            # up to 2 m back
    later = body_distances(points_B[None, :, :] + np.stack(
        [steps, np.zeros_like(steps)], axis=-1)[:, None, :], **body)
    # within the margin of a point in the strip the rear sweeps, or beside it, nearer than
    # the body is now to anything
    strip = np.abs(points_B[:, 1]) <= body["half_width"]
    keep = np.where(strip, margin, min(margin, now.min() - 1e-6) if len(now) else margin)
    barred = np.any((later < keep[None]) & (later < now[None] - 1e-9), axis=1)
    first = steps[np.argmax(barred)] if barred.any() else math.inf
    if math.isinf(first):
        assert free > 1.99
    else:
        assert free == pytest.approx(first, abs=2e-4)


@pytest.mark.parametrize("gap", [0.08, 0.004])
@pytest.mark.parametrize("on_map", [False, True])
def test_a_back_out_stops_short_of_a_wall_behind(gap, on_map):
    """Pinned (a wall ahead in the stop zone, one off the left side barring the turn) with a
    wall ``gap`` [m] behind the rear — sensed, or only on the building's map: the back-out
    goes as far as the wall lets it and keeps TURN_MARGIN off it (backing BACKUP_DISTANCE
    along the way it came, a building run's robot that had turned in a corner hit the wall
    behind it); with no room behind it stands, pinned."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import FieldStatus, OccupancyGrid
    from mssr_drake.systems.navigation.safety import (
        BACKUP_DISTANCE,
        BACKUP_SPEED,
        PIN_TIME,
        TURN_MARGIN,
    )
    from mssr_drake.systems.navigation.safety_math import body_distances, in_body_frame
    from mssr_drake.world import load_robot_geometry

    arbiter, context = _pinned(FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan))
    geometry = load_robot_geometry()
    body = _body(geometry)
    ys = np.linspace(-0.6, 0.6, 241)
    if on_map:
        grid = OccupancyGrid.empty((-2.0, -2.0), 0.01, 4.0, 4.0, 1)
        x = geometry.rear - gap - 0.005            # the wall's cells: their face `gap` off
        grid.add_hits(np.column_stack([np.full(len(ys), x), ys]))
        face = np.column_stack([np.full(len(ys), x + 0.005), ys])
        arbiter.GetInputPort("navigation_map").FixValue(context, grid)
        arbiter.GetInputPort("localization_status").FixValue(context, _tracking())
    else:
        face = np.column_stack([np.full(len(ys), geometry.rear - gap), ys])
        walls = arbiter.GetInputPort("obstacles").Eval(context)
        arbiter.GetInputPort("obstacles").FixValue(context, np.vstack([walls, face]))
    simulator = Simulator(arbiter, context)
    twist = arbiter.GetOutputPort("twist_command")
    pose, backed, gaps = np.zeros(3), 0.0, []
    end = PIN_TIME + BACKUP_DISTANCE / BACKUP_SPEED + 1.0
    while context.get_time() < end - 1e-9:
        arbiter.GetInputPort("pose").FixValue(context, pose)
        simulator.AdvanceTo(context.get_time() + 0.02)
        v = float(twist.Eval(context)[0])
        pose = pose + [0.02 * v, 0.0, 0.0]
        backed = max(backed, -pose[0])
        gaps.append(float(body_distances(in_body_frame(pose, face), **body).min()))
    assert min(gaps) >= min(TURN_MARGIN, gap) - 1e-9
    if gap > 0.05:
        # (a cell is kept half its diagonal more off, from its centre half a cell in)
        kept = TURN_MARGIN + (0.01 * (math.sqrt(0.5) - 0.5) if on_map else 0.0)
        assert backed == pytest.approx(gap - kept, abs=BACKUP_SPEED * 0.02 + 1e-9)
    else:
        assert backed == 0.0


def test_the_free_distance_follows_the_arc_the_robot_turns_on():
    from mssr_drake.systems.navigation.safety_math import free_distance_along_arc

    wall = np.column_stack([np.linspace(0.0, 3.0, 301), np.full(301, 1.0)])   # y = 1, left
    body = dict(half_width=0.22, front=0.278)
    assert free_distance_ahead([0, 0, 0], wall, **body) == math.inf   # not straight ahead
    left = free_distance_along_arc([0, 0, 0], wall, curvature=1.0, **body)
    # a 1 m turn to the left meets the wall (level with the turn's centre) after a quarter
    # turn, less the body's front
    assert left == pytest.approx(math.pi / 2 - 0.278)
    assert free_distance_along_arc([0, 0, 0], wall, curvature=-1.0, **body) == math.inf
    ahead = np.array([[2.0, 0.0]])
    assert free_distance_along_arc([0, 0, 0], ahead, curvature=1e-4, **body) == \
        pytest.approx(2.0 - 0.278)


def test_the_robot_stands_for_what_comes_at_it_and_goes_on_after():
    """Something moving would reach the robot in 1.5 s (less than give_way_time beyond the
    1 s the robot takes to stop from 0.5 m/s): the arbiter brings it to a stand and holds it,
    the wheels too, and GIVE_WAY_HOLD after the approach ends lets the command through."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import FieldStatus, SafetyStatus
    from mssr_drake.systems.navigation.safety import GIVE_WAY_HOLD, SafetyArbiter
    from mssr_drake.world import load_robot_geometry

    params = NavigationParams()
    arbiter = SafetyArbiter(params=params, robot=RobotParams(), geometry=load_robot_geometry(),
                            period=0.02)
    context = arbiter.CreateDefaultContext()
    arbiter.GetInputPort("controller_twist").FixValue(context, [0.5, 0.0])
    arbiter.GetInputPort("field_twist").FixValue(context, [0.0, 0.0])
    status = arbiter.GetInputPort("field_status")
    status.FixValue(context, list(FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan)))
    arbiter.GetInputPort("pose").FixValue(context, [0.0, 0.0, 0.0])
    arbiter.GetInputPort("obstacles").FixValue(context, np.zeros((0, 2)))
    simulator = Simulator(arbiter, context)
    twist = arbiter.GetOutputPort("twist_command")
    simulator.AdvanceTo(1.5)
    assert twist.Eval(context)[0] == pytest.approx(0.5)
    status.FixValue(context, list(FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan, 1.5)))
    simulator.AdvanceTo(1.6)
    assert 0 < twist.Eval(context)[0] < 0.5                   # braking, at the deceleration
    # (at braking_deceleration: stood within 0.5 / 1.5 s and a period or two, where the
    # acceleration limit's slew would take 1 s)
    simulator.AdvanceTo(1.5 + 0.5 / params.braking_deceleration + 0.05)
    assert twist.Eval(context).tolist() == [0.0, 0.0]
    simulator.AdvanceTo(2.7)
    assert twist.Eval(context).tolist() == [0.0, 0.0]
    assert arbiter.GetOutputPort("wheel_speed_command").Eval(context).tolist() == [0.0, 0.0]
    assert SafetyStatus(*arbiter.GetOutputPort("safety_status").Eval(context)).give_way == 1.0
    status.FixValue(context, list(FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan, 5.0)))
    simulator.AdvanceTo(2.7 + GIVE_WAY_HOLD - 0.1)
    assert twist.Eval(context).tolist() == [0.0, 0.0]         # held a little after
    simulator.AdvanceTo(2.7 + GIVE_WAY_HOLD + 0.2)
    assert twist.Eval(context)[0] > 0.0                       # then on its way again


def test_the_robot_backs_no_faster_than_the_back_out():
    """Nothing senses behind the robot: a controller's reverse is cut to BACKUP_SPEED."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import FieldStatus
    from mssr_drake.systems.navigation.safety import BACKUP_SPEED, SafetyArbiter
    from mssr_drake.world import load_robot_geometry

    arbiter = SafetyArbiter(params=NavigationParams(), robot=RobotParams(),
                            geometry=load_robot_geometry(), period=0.02)
    context = arbiter.CreateDefaultContext()
    arbiter.GetInputPort("controller_twist").FixValue(context, [-0.4, 0.0])
    arbiter.GetInputPort("field_twist").FixValue(context, [0.0, 0.0])
    arbiter.GetInputPort("field_status").FixValue(
        context, list(FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan)))
    arbiter.GetInputPort("pose").FixValue(context, [0.0, 0.0, 0.0])
    arbiter.GetInputPort("obstacles").FixValue(context, np.zeros((0, 2)))
    Simulator(arbiter, context).AdvanceTo(2.0)
    assert arbiter.GetOutputPort("twist_command").Eval(context)[0] == pytest.approx(
        -BACKUP_SPEED)


@pytest.mark.parametrize("side", [+1, -1])
def test_the_turn_guard_keeps_the_body_off_a_wall_of_the_map_no_sensor_sees(side):
    """A wall beside the body that the sensors do not see now (the laser looks ahead, the
    sonar's cones miss it) but the navigation map holds: a turn that would swing a corner
    into it within its time to stop is slowed until it would not — driven, the robot turns
    as far as it may, slower and slower, and its corners stay TURN_MARGIN off the wall's
    face; with the map
    unconnected it would turn at full rate (the wall graze of a building study's run); a
    wall well clear of the corners' circle slows nothing. (Barred outright, a robot 1 cm from
    clear of a wall for a fast turn's sweep stood there in a localization study, backing out
    and driving back in, and failed.)"""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import (
        GLOBAL,
        TRACKING,
        FieldStatus,
        OccupancyGrid,
    )
    from mssr_drake.systems.navigation.safety import TURN_MARGIN, SafetyArbiter
    from mssr_drake.systems.navigation.safety_math import body_distances, in_body_frame
    from mssr_drake.world import load_robot_geometry

    geometry = load_robot_geometry()
    body = _body(geometry)
    grid = OccupancyGrid.empty((-2.0, -2.0), 0.05, 4.0, 4.0, 1)
    # the wall 6-8 cm off the body's side (its cells'), along its whole length and behind it
    xs = np.arange(-1.5, 1.5, 0.01)
    y = side * (geometry.half_width + 0.06 + 0.025)
    grid.add_hits(np.column_stack([xs, np.full(len(xs), y)]))
    row, _, _ = grid.cell_of(np.array([[0.0, y]]))
    face_y = grid.cell_centres()[1][row[0]] - side * grid.resolution / 2    # its cells' face
    face = np.column_stack([xs, np.full(len(xs), face_y)])

    def turn(omega, with_map, grid=grid, localized=TRACKING, seconds=0.5):
        """The arbiter's turn rate after ``seconds`` asked to turn at ``omega``, the robot
        driven as it says (the least gap of its body to the wall's face on the way)."""
        arbiter = SafetyArbiter(params=NavigationParams(), robot=RobotParams(),
                                geometry=geometry, period=0.02)
        context = arbiter.CreateDefaultContext()
        arbiter.GetInputPort("controller_twist").FixValue(context, [0.0, omega])
        arbiter.GetInputPort("field_twist").FixValue(context, [0.0, 0.0])
        arbiter.GetInputPort("field_status").FixValue(
            context, list(FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan)))
        arbiter.GetInputPort("obstacles").FixValue(context, np.zeros((0, 2)))
        if with_map:
            arbiter.GetInputPort("navigation_map").FixValue(context, grid)
            arbiter.GetInputPort("localization_status").FixValue(context,
                                                                 _tracking(localized))
        simulator = Simulator(arbiter, context)
        twist = arbiter.GetOutputPort("twist_command")
        pose, gap = np.zeros(3), math.inf
        while context.get_time() < seconds - 1e-9:
            arbiter.GetInputPort("pose").FixValue(context, pose)
            simulator.AdvanceTo(context.get_time() + 0.02)
            v, w = twist.Eval(context).tolist()
            pose = pose + 0.02 * np.array([v * math.cos(pose[2]), v * math.sin(pose[2]), w])
            gap = min(gap, float(body_distances(in_body_frame(pose, face), **body).min()))
        return float(twist.Eval(context)[1]), gap, float(pose[2])

    toward = -side * 1.5          # turning away from the wall swings the rear corner at it
    # (its front corner swings into it the other way; within PIN_TIME of its stop: pinned
    # after it, it edges ahead where the laser looks, not simulated here)
    for asked in (toward, -toward):
        omega, gap, heading = turn(asked, with_map=True, seconds=1.5)
        assert omega == 0.0 and gap >= TURN_MARGIN
        assert heading * asked > 0.0 and abs(heading) > math.radians(10.0)   # as far as clear
    # slowed before the wall is near (the acceleration limit alone would have it at 1.2)
    assert abs(turn(toward, with_map=True, seconds=0.4)[0]) < \
        0.5 * abs(turn(toward, with_map=False, seconds=0.4)[0])
    assert turn(toward, with_map=False, seconds=1.0)[1] < 0.0   # (unguarded: into it)
    far = OccupancyGrid.empty((-2.0, -2.0), 0.05, 4.0, 4.0, 1)
    far.add_hits(np.column_stack([xs, np.full(len(xs), side * 0.9)]))
    assert turn(toward, with_map=True, grid=far)[0] == pytest.approx(toward)
    # not localized on the building's map (searching): the map round a pose not yet known
    # is not read
    assert turn(toward, with_map=True, localized=GLOBAL)[0] == pytest.approx(toward)


def test_a_back_out_waits_after_the_robot_gave_way():
    """Pinned (a wall ahead, one beside) just after giving way to someone coming: the robot
    does not back out until BACK_OUT_AFTER_GIVE_WAY has passed — what came at it may have
    walked round it, behind, where nothing senses (a walker from behind met a back-out)."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import FieldStatus
    from mssr_drake.systems.navigation.safety import (
        BACK_OUT_AFTER_GIVE_WAY,
        BACKUP_SPEED,
        GIVE_WAY_HOLD,
        PIN_TIME,
    )

    coming = FieldStatus(0.0, math.inf, 0.0, 0.0, math.nan, approach_time=0.3)
    arbiter, context = _pinned(coming)
    status = arbiter.GetInputPort("field_status")
    simulator = Simulator(arbiter, context)
    twist = arbiter.GetOutputPort("twist_command")

    def advance(until, approach):        # (each frame fresh: the watchdog stays quiet)
        while context.get_time() < until - 1e-9:
            status.FixValue(context, list(coming._replace(laser_time=context.get_time(),
                                                          approach_time=approach)))
            simulator.AdvanceTo(min(until, context.get_time() + 0.1))

    advance(0.5, 0.3)                                            # giving way
    assert arbiter.GetOutputPort("safety_status").Eval(context)[4] == 1.0
    gone = 0.5
    advance(gone + GIVE_WAY_HOLD + PIN_TIME + 0.2, math.inf)     # pinned past PIN_TIME
    assert twist.Eval(context).tolist() == [0.0, 0.0]
    advance(gone + GIVE_WAY_HOLD + BACK_OUT_AFTER_GIVE_WAY + 0.5, math.inf)
    assert twist.Eval(context)[0] == pytest.approx(-BACKUP_SPEED)


def _advance_with(simulator, context, status, until, field):
    """Advances to ``until`` with ``field`` (a FieldStatus) fresh at every step."""
    while context.get_time() < until - 1e-9:
        status.FixValue(context, list(field._replace(laser_time=context.get_time())))
        simulator.AdvanceTo(min(until, context.get_time() + 0.1))


def test_a_back_out_paused_by_giving_way_is_given_up_once_not_pinned():
    """Backing out (pinned by a wall ahead and one beside), the robot gives way to someone
    coming; the walls gone meanwhile (it is no longer pinned), it does not resume the back-out
    once it may go on — it drives on as asked (a resumed back-out backed into a walker from
    behind, seed 23012616 of the blind walkers' study)."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import FieldStatus
    from mssr_drake.systems.navigation.safety import (
        BACK_OUT_AFTER_GIVE_WAY,
        BACKUP_SPEED,
        GIVE_WAY_HOLD,
        PIN_TIME,
    )

    quiet = FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan)
    arbiter, context = _pinned(quiet)
    status = arbiter.GetInputPort("field_status")
    simulator = Simulator(arbiter, context)
    twist = arbiter.GetOutputPort("twist_command")
    _advance_with(simulator, context, status, PIN_TIME + 0.5, quiet)
    assert twist.Eval(context)[0] == pytest.approx(-BACKUP_SPEED)       # backing out
    came = context.get_time()
    _advance_with(simulator, context, status, came + 0.3, quiet._replace(approach_time=0.3))
    assert twist.Eval(context).tolist() == [0.0, 0.0]                  # giving way
    arbiter.GetInputPort("obstacles").FixValue(context, np.zeros((0, 2)))
    _advance_with(simulator, context, status,
                  came + 0.3 + GIVE_WAY_HOLD + BACK_OUT_AFTER_GIVE_WAY + 1.0, quiet)
    assert twist.Eval(context)[0] > 0.0


def test_a_robot_pinned_by_a_person_standing_by_waits_for_them_to_walk_on():
    """Pinned (the stop zone, the turn barred) with a person standing in the stop zone who
    was seen walking there (the field's person_gap): the robot does not back out past
    PIN_TIME — a walker stands a few seconds and walks on, and a back-out is blind — until
    BACK_OUT_AFTER_GIVE_WAY after the person is no longer there."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import FieldStatus
    from mssr_drake.systems.navigation.safety import (
        BACK_OUT_AFTER_GIVE_WAY,
        BACKUP_SPEED,
        PIN_TIME,
    )

    standing = FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan, person_gap=0.04)
    arbiter, context = _pinned(standing)
    status = arbiter.GetInputPort("field_status")
    simulator = Simulator(arbiter, context)
    twist = arbiter.GetOutputPort("twist_command")
    _advance_with(simulator, context, status, PIN_TIME + 2.0, standing)
    assert twist.Eval(context).tolist() == [0.0, 0.0]
    gone = context.get_time()
    _advance_with(simulator, context, status, gone + BACK_OUT_AFTER_GIVE_WAY - 0.2,
                  standing._replace(person_gap=math.inf))
    assert twist.Eval(context).tolist() == [0.0, 0.0]
    _advance_with(simulator, context, status, gone + BACK_OUT_AFTER_GIVE_WAY + 0.5,
                  standing._replace(person_gap=math.inf))
    assert twist.Eval(context)[0] == pytest.approx(-BACKUP_SPEED)


@pytest.mark.parametrize("social_distance", [0.3, 0.0])
def test_the_robot_does_not_drive_on_at_a_person_standing_by(social_distance):
    """A person who walked up stands 0.2 m off the footprint ahead (the field's person_gap):
    the robot comes to a stand and may turn, says it waits (give_way), and the back-out waits
    as after giving way; the person gone (or social_distance 0), it drives on."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import FieldStatus, SafetyStatus
    from mssr_drake.systems.navigation.safety import SafetyArbiter
    from mssr_drake.world import load_robot_geometry

    arbiter = SafetyArbiter(params=NavigationParams(social_distance=social_distance),
                            robot=RobotParams(), geometry=load_robot_geometry(), period=0.02)
    context = arbiter.CreateDefaultContext()
    arbiter.GetInputPort("controller_twist").FixValue(context, [0.3, 0.4])
    arbiter.GetInputPort("field_twist").FixValue(context, [0.0, 0.0])
    status = arbiter.GetInputPort("field_status")
    standing = FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan, person_gap=0.2)
    status.FixValue(context, list(standing))
    arbiter.GetInputPort("pose").FixValue(context, [0.0, 0.0, 0.0])
    arbiter.GetInputPort("obstacles").FixValue(context, np.zeros((0, 2)))
    simulator = Simulator(arbiter, context)
    twist = arbiter.GetOutputPort("twist_command")
    simulator.AdvanceTo(2.0)
    v, omega = twist.Eval(context).tolist()
    waits = SafetyStatus(*arbiter.GetOutputPort("safety_status").Eval(context)).give_way
    if social_distance > 0:
        assert v == 0.0 and omega == pytest.approx(0.4) and waits == 1.0
        assert context.get_discrete_state(2).value()[0] == pytest.approx(2.0, abs=0.021)
    else:
        assert v == pytest.approx(0.3) and waits == 0.0
    status.FixValue(context, list(standing._replace(person_gap=math.inf)))
    simulator.AdvanceTo(4.0)
    assert twist.Eval(context)[0] == pytest.approx(0.3)


def test_a_turn_in_place_barred_beside_a_wall_edges_ahead():
    """Asked to turn in place (v 0) with a wall 5 mm off the left side and nothing ahead: the
    turn is barred either way, the stop zone is off — the robot is pinned all the same (it
    stood 86 s in a door, the turn barred), and after PIN_TIME it edges ahead, where the
    laser looks (backing out met a walker from behind), BACKUP_DISTANCE, then tries again."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import FieldStatus
    from mssr_drake.systems.navigation.safety import BACKUP_DISTANCE, BACKUP_SPEED, PIN_TIME
    from mssr_drake.world import load_robot_geometry

    arbiter, context = _pinned(FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan))
    geometry = load_robot_geometry()
    xs = np.linspace(geometry.rear, geometry.front - 0.01, 60)      # the side wall, alongside
    arbiter.GetInputPort("obstacles").FixValue(
        context, np.column_stack([xs, np.full(60, geometry.half_width + 0.005)]))
    arbiter.GetInputPort("controller_twist").FixValue(context, [0.0, 0.8])
    simulator = Simulator(arbiter, context)
    twist = arbiter.GetOutputPort("twist_command")
    simulator.AdvanceTo(PIN_TIME - 0.1)
    assert twist.Eval(context).tolist() == [0.0, 0.0]
    simulator.AdvanceTo(PIN_TIME + 0.5)
    assert twist.Eval(context)[0] == pytest.approx(BACKUP_SPEED)
    simulator.AdvanceTo(PIN_TIME + BACKUP_DISTANCE / BACKUP_SPEED + 0.5)
    assert twist.Eval(context)[0] < BACKUP_SPEED            # out: standing, pinned again


@pytest.mark.parametrize("asked", [0.1, 0.02, -0.1])
def test_a_slow_turn_does_not_creep_into_a_wall_within_the_margin(asked):
    """A wall 5 mm off the left side (within TURN_MARGIN), a slow turn asked for, the robot
    driven as the arbiter says for 3 s: no corner comes nearer the wall than it was (each
    slowed look-ahead moves a corner hundredths of a millimetre: a tolerance of 0.1 mm let
    it creep 2 cm into the wall)."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import FieldStatus
    from mssr_drake.systems.navigation.safety import SafetyArbiter
    from mssr_drake.systems.navigation.safety_math import body_distances, in_body_frame
    from mssr_drake.world import load_robot_geometry

    geometry = load_robot_geometry()
    body = dict(front=geometry.front, rear=geometry.rear, half_width=geometry.half_width)
    arbiter = SafetyArbiter(params=NavigationParams(), robot=RobotParams(), geometry=geometry,
                            period=0.02)
    context = arbiter.CreateDefaultContext()
    arbiter.GetInputPort("controller_twist").FixValue(context, [0.0, asked])
    arbiter.GetInputPort("field_twist").FixValue(context, [0.0, 0.0])
    arbiter.GetInputPort("field_status").FixValue(
        context, list(FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan)))
    wall = np.column_stack([np.linspace(-1.0, 1.0, 401),
                            np.full(401, geometry.half_width + 0.005)])
    arbiter.GetInputPort("obstacles").FixValue(context, wall)
    simulator = Simulator(arbiter, context)
    twist = arbiter.GetOutputPort("twist_command")
    pose = np.zeros(3)
    start = float(body_distances(in_body_frame(pose, wall), **body).min())
    while context.get_time() < 3.0:
        arbiter.GetInputPort("pose").FixValue(context, pose)
        simulator.AdvanceTo(context.get_time() + 0.02)
        v, w = twist.Eval(context).tolist()
        pose = pose + 0.02 * np.array([v * math.cos(pose[2]), v * math.sin(pose[2]), w])
        assert float(body_distances(in_body_frame(pose, wall), **body).min()) >= start - 1e-4


def _numpy_free_distances(pose, points_W, half_width, front, curvature):
    """The free distances ahead and along the arc as the numpy code had them (before they
    were compiled), for the test below."""
    from mssr_drake.systems.navigation.safety_math import in_body_frame

    x, y = in_body_frame(pose, points_W).T
    strip = x[(x > front) & (np.abs(y) <= half_width)]
    ahead = strip.min() - front if len(strip) else math.inf
    if abs(curvature) < 1e-3:
        return ahead, ahead
    radius = 1.0 / curvature
    turned = np.arctan2(x * np.sign(radius), np.sign(radius) * (radius - y))
    r = np.hypot(x, radius - y)
    arc = turned * abs(radius)
    keep = (np.abs(r - abs(radius)) <= half_width) & (turned > 0) & (turned <= math.pi) \
        & (arc > front)
    return ahead, (arc[keep].min() - front if keep.any() else math.inf)


def _numpy_turn_sweeps_into(pose, points_W, v, omega, horizon, front, rear, half_width, margin,
                            steps=6):
    """The turn guard's sweep as the numpy code had it."""
    from mssr_drake.systems.navigation.safety_math import NEARER, body_distances, in_body_frame

    reach = math.hypot(max(front, -rear), half_width) + abs(v) * horizon + margin
    points_B = in_body_frame(pose, points_W)
    points_B = points_B[np.einsum("ij,ij->i", points_B, points_B) <= reach * reach]
    if not len(points_B):
        return False
    body = dict(front=front, rear=rear, half_width=half_width)
    now = body_distances(points_B, **body)
    turned = omega * np.linspace(horizon / steps, horizon, steps)[:, None]
    dx, dy = ((v * np.sin(turned) / omega, v * (1 - np.cos(turned)) / omega) if abs(v) > 1e-9
              else (np.zeros_like(turned), np.zeros_like(turned)))
    ct, st = np.cos(turned), np.sin(turned)
    px, py = points_B[None, :, 0] - dx, points_B[None, :, 1] - dy
    later = body_distances(np.stack([ct * px + st * py, -st * px + ct * py], axis=-1), **body)
    return bool(np.any((later < margin) & (later < now[None] - NEARER)))


def test_the_compiled_free_distances_and_turn_guard_are_the_numpy_ones():
    """The arbiter's free distances (ahead, along the arc) and its turn guard, compiled,
    against the numpy code they replaced, over 3000 seeded scenes of points round the body:
    the same decisions, the same distances to 1e-12 m."""
    from mssr_drake.systems.navigation.safety_math import free_distances, turn_sweeps_into

    rng = np.random.default_rng(7)
    body = dict(front=0.278, rear=-0.25, half_width=0.22)
    barred = 0
    for _ in range(3000):
        pose = [rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi)]
        points = np.asarray(pose[:2]) + rng.uniform(-1.2, 1.2, (int(rng.integers(0, 60)), 2))
        curvature = float(rng.choice([0.0, rng.uniform(-5, 5), rng.uniform(-1e-3, 1e-3)]))
        got = free_distances(pose, points, half_width=0.25, front=0.278, curvature=curvature)
        want = _numpy_free_distances(pose, points, 0.25, 0.278, curvature)
        for g, w in zip(got, want):
            assert (g == w == math.inf) or g == pytest.approx(w, abs=1e-12)
        v, omega = float(rng.choice([0.0, rng.uniform(-0.5, 0.5)])), rng.uniform(-1.5, 1.5)
        horizon, margin = rng.uniform(0.05, 1.0), rng.uniform(0.0, 0.05)
        sweeps = turn_sweeps_into(pose, points, v, omega, horizon, **body, margin=margin)
        assert sweeps == _numpy_turn_sweeps_into(pose, points, v, omega, horizon, **body,
                                                 margin=margin)
        barred += sweeps
    assert 300 < barred < 2700            # (both answers well represented)
