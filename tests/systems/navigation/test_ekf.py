"""The EKF system: corrections, refused measurements, coasting, landmarks at rest."""

import math

import numpy as np
from pydrake.systems.analysis import Simulator


def test_a_correction_moves_the_past_estimate_too():
    """A measurement of the past is predicted from the current estimate moved back by the
    odometry since: a correction just made counts (none is applied twice)."""
    from mssr_drake.systems.navigation.ekf import EkfState

    s = EkfState(x=np.array([1.0, 0.0, 0.0, 0, 0, 0, 0]), P=np.eye(7), time_valid=0.04,
                 odometry=np.array([1.0, 0.0, 0.0]),
                 history=np.array([[0.0, 0.9, 0.0, 0.0], [0.02, 0.95, 0.0, 0.0]]))
    np.testing.assert_allclose(s.state_at(0.01)[0][:3], [0.925, 0, 0])
    s.x[:3] = [1.0, 0.2, 0.1]                   # a correction now
    back, _ = s.state_at(0.01)
    c, sn = math.cos(0.1), math.sin(0.1)
    np.testing.assert_allclose(back[:3], [1.0 - 0.075 * c, 0.2 - 0.075 * sn, 0.1])
    s.wheel_speeds, s.wheels = (1.0, 1.0), (0.1, 0.4)   # after the estimate's time: carried on
    ahead, _ = s.state_at(0.06)
    np.testing.assert_allclose(ahead[:3], [1.0 + 0.002 * c, 0.2 + 0.002 * sn, 0.1])


def test_ekf_rejects_non_finite_and_outlier_measurements():
    from mssr_drake.messages import Measurement
    from mssr_drake.scenario import EkfParams, RobotParams
    from mssr_drake.systems.navigation.ekf import CorrectionCounts, Ekf

    ekf = Ekf(params=EkfParams(enabled=True), robot=RobotParams(), period=0.02, x0=[0, 0, 0])
    context = ekf.CreateDefaultContext()
    ekf.GetInputPort("wheel_speed_measured").FixValue(context, [0.0, 0.0])
    ekf.GetInputPort("heading").FixValue(context, Measurement(
        seq=0, time=0.0, values=np.array([[np.nan], [0.01], [2.0]]), ids=np.array([-1, -1, -1])))
    Simulator(ekf, context).AdvanceTo(0.05)
    state = ekf.GetOutputPort("state").Eval(context)
    assert state.counts["compass"] == CorrectionCounts(accepted=1, rejected=1, invalid=1,
                                                       skipped=0)     # gated out; not finite
    P = state.P
    assert np.array_equal(P, P.T) and np.linalg.eigvalsh(P).min() > 0


def test_ekf_coasts_on_missing_odometry_and_counts_skipped_readings():
    from mssr_drake.messages import Measurement
    from mssr_drake.scenario import EkfParams, RobotParams
    from mssr_drake.systems.navigation.ekf import Ekf

    ekf = Ekf(params=EkfParams(enabled=True), robot=RobotParams(), period=0.02, x0=[0, 0, 0])
    context = ekf.CreateDefaultContext()
    ekf.GetInputPort("wheel_speed_measured").FixValue(context, [np.nan, 1.0])
    ekf.GetInputPort("heading").FixValue(context, Measurement(
        seq=5, time=0.0, values=np.array([[0.0]]), ids=np.array([-1])))
    P0 = ekf.GetOutputPort("state").Eval(context).P.copy()
    Simulator(ekf, context).AdvanceTo(0.05)
    state = ekf.GetOutputPort("state").Eval(context)
    assert state.odometry_invalid == 2
    assert state.P[0, 0] > P0[0, 0] and state.P[2, 2] > P0[2, 2]   # it may have moved, turned
    np.testing.assert_allclose(state.x, np.zeros(7), atol=1e-12)


def test_landmarks_at_rest_are_used_once():
    """The same view again, without motion, is skipped and counted (its errors repeat)."""
    from mssr_drake.messages import Measurement
    from mssr_drake.scenario import EkfParams, RobotParams
    from mssr_drake.systems.navigation.ekf import Ekf

    ekf = Ekf(params=EkfParams(enabled=True), robot=RobotParams(), period=0.02, x0=[0, 0, 0],
              reflectors=[(3.0, 0.0)], laser_offset=(0.23, 0.0))
    context = ekf.CreateDefaultContext()
    ekf.GetInputPort("wheel_speed_measured").FixValue(context, [0.0, 0.0])
    simulator = Simulator(ekf, context)
    for seq in range(4):
        ekf.GetInputPort("landmarks").FixValue(context, Measurement(
            seq=seq, time=context.get_time(), values=np.array([[2.77, 0.0]]), ids=np.array([-1])))
        simulator.AdvanceTo(context.get_time() + 0.02)
    counts = ekf.GetOutputPort("state").Eval(context).counts["laser_landmarks"]
    assert counts.accepted == 1 and counts.skipped == 3


def test_the_ekf_refuses_a_wheel_speed_no_wheel_has():
    """A 3451 rad/s wheel speed for one period (a corrupted count that got through): the
    estimate moves less than 1 cm from the one without it; the sample is counted."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from mssr_drake.scenario import EkfParams, RobotParams
    from mssr_drake.systems.navigation.ekf import Ekf

    def run(spike):
        period = 0.02
        times = np.arange(0, 1.0 + period, period)
        speeds = np.full((2, times.size), 5.0)
        if spike:
            speeds[0, 25] = 3451.0
        builder = DiagramBuilder()
        source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
            times, speeds)))
        ekf = builder.AddSystem(Ekf(params=EkfParams(), robot=RobotParams(), period=period,
                                    x0=[0.0, 0.0, 0.0]))
        builder.Connect(source.get_output_port(), ekf.GetInputPort("wheel_speed_measured"))
        diagram = builder.Build()
        simulator = Simulator(diagram)
        simulator.AdvanceTo(0.99)
        context = ekf.GetMyContextFromRoot(simulator.get_context())
        return ekf.GetOutputPort("pose_estimate").Eval(context), \
            ekf.GetOutputPort("state").Eval(context).odometry_invalid

    clean, _ = run(False)
    hit, refused = run(True)
    assert refused == 1
    assert math.hypot(*(hit[:2] - clean[:2])) < 0.01 and abs(hit[2] - clean[2]) < 0.01
