import json
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mssr_drake.cli import main
from mssr_drake.scenario import CompassParams, EncoderParams
from mssr_drake.systems.navigation.landmarks_math import cluster_reflector_returns
from mssr_drake.systems.station.sensors import Compass, WheelEncoders
from mssr_drake.systems.station.sensors_math import encoder_ticks, magnetic_deflection


def test_encoder_quantisation_and_speed():
    p = EncoderParams(rate_hz=50.0, ticks_per_revolution=2048, wheel_speed_noise_delta=0.0)
    encoders = WheelEncoders(params=p)
    context = encoders.CreateDefaultContext()
    encoders.GetInputPort("wheel_speed").FixValue(context, [10.0, -5.0])
    Simulator(encoders, context).AdvanceTo(1.0)
    measured = encoders.GetOutputPort("wheel_speed_measured").Eval(context)
    tick = 2 * math.pi / 2048
    # One period's whole ticks: within one tick per period of the truth.
    np.testing.assert_allclose(measured, [10.0, -5.0], atol=tick * 50 + 1e-12)
    assert encoder_ticks(2 * math.pi, 2048) == 2048


def test_encoders_count_the_period_just_ended_whatever_the_event_order():
    # A command that changes every 20 ms, as the controller's (period 0.02, offset 0);
    # the encoders count at 0.02 + (k − 1)·0.02, which for about a quarter of the k
    # is not the same double as k·0.02. Each count must be the period just ended.
    from pydrake.systems.framework import DiagramBuilder, LeafSystem

    class Command(LeafSystem):
        def __init__(self):
            LeafSystem.__init__(self)
            state = self.DeclareDiscreteState(2)
            self.DeclareStateOutputPort("command", state)
            self.DeclarePeriodicDiscreteUpdateEvent(0.02, 0.0, self._step)

        def _step(self, context, discrete_state):
            k = round(context.get_time() / 0.02)
            discrete_state.get_mutable_vector(0).SetFromVector([2.0 + 0.01 * k, -1.0 - 0.02 * k])

    builder = DiagramBuilder()
    command = builder.AddSystem(Command())
    encoders = builder.AddSystem(WheelEncoders(params=EncoderParams(
        rate_hz=50.0, ticks_per_revolution=10_000_000, wheel_speed_noise_delta=0.0)))
    builder.Connect(command.get_output_port(), encoders.GetInputPort("wheel_speed"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = encoders.GetMyContextFromRoot(simulator.get_mutable_context())
    tick = 2 * math.pi / 10_000_000
    for k in range(1, 400):          # 8 s: over a hundred of the differing instants
        simulator.AdvanceTo(k * 0.02 + 0.01)
        measured = encoders.GetOutputPort("wheel_speed_measured").Eval(context)
        # over ((k − 1)·0.02, k·0.02] the command set at (k − 1)·0.02 held
        np.testing.assert_allclose(measured, [2.0 + 0.01 * (k - 1), -1.0 - 0.02 * (k - 1)],
                                   atol=2 * tick / 0.02)


def test_magnetic_zone_deflects_the_compass():
    zones = [{"p_W": np.array([1.0, 0.0, 0.0]), "radius": 2.0, "deflection_deg": 20.0}]
    assert magnetic_deflection([1.0, 0.0], zones) == pytest.approx(math.radians(20))
    assert magnetic_deflection([2.0, 0.0], zones) == pytest.approx(math.radians(10))
    assert magnetic_deflection([5.0, 0.0], zones) == 0.0
    compass = Compass(params=CompassParams(bias_deg=2.0), zones=zones)
    context = compass.CreateDefaultContext()
    compass.GetInputPort("pose").FixValue(context, [2.0, 0.0, 0.5])
    Simulator(compass, context).AdvanceTo(0.25)
    reading = compass.GetOutputPort("heading").Eval(context)
    assert reading.seq == 2
    assert reading.values[0, 0] == pytest.approx(0.5 + math.radians(12))


def _post_frame(centre, radius=0.04, far=9.0, angles=np.radians(np.arange(0, 181.0))):
    """A level LMS frame of a post at ``centre`` (x ahead, y left of the LRF): each beam
    meets the circle or the wall ``far`` behind; reflector bits on the post's returns."""
    directions = np.stack([np.sin(angles), -np.cos(angles)], axis=1)
    along = directions @ centre
    off2 = centre @ centre - along ** 2
    hit = (off2 < radius ** 2) & (along > 0)
    ranges = np.where(hit, along - np.sqrt(np.maximum(radius ** 2 - off2, 0.0)), far)
    return angles, ranges, hit.astype(np.uint8) * 7


def test_reflector_clusters():
    angles, ranges, reflector = _post_frame(np.array([3.0, 0.0]))
    _, ranges_left, reflector_left = _post_frame(
        2.0 * np.array([math.cos(math.radians(60.3)), math.sin(math.radians(60.3))]))
    ranges = np.where(reflector_left > 0, ranges_left, ranges)
    reflector = np.maximum(reflector, reflector_left)
    values, times, _ = cluster_reflector_returns(ranges, angles, reflector, np.zeros(181),
                                                 gap=0.15, landmark_radius=0.04,
                                                 beam_times=np.arange(181.0))
    assert values.shape == (2, 2)
    # within the post's ambiguity (where the beam grid meets it), well under the raw mean
    # return's 3.2 cm
    np.testing.assert_allclose(values[:, 0], [3.0, 2.0], atol=0.01)
    np.testing.assert_allclose(values[:, 1], [0.0, math.radians(60.3)], atol=math.radians(0.3))
    np.testing.assert_allclose(times, [90.0, 150.5])


def test_reflector_centres_are_unbiased_where_two_beams_meet_a_post():
    """At 3–4 m one or two beams of 1° meet a 4 cm post: the centre a·π/4 behind the mean
    return was 2–2.4 mm short there on average; the beam pattern's centre is not, and the
    standard deviations it gives are its errors'."""
    rng = np.random.default_rng(3)
    for r in (2.0, 3.5, 6.0):
        errors, stds = [], []
        for psi in rng.uniform(-0.8, 0.8, 600):
            angles, ranges, reflector = _post_frame(r * np.array([math.cos(psi), math.sin(psi)]))
            values, _, std = cluster_reflector_returns(ranges, angles, reflector, np.zeros(181),
                                                       gap=0.15, landmark_radius=0.04)
            if not len(values):
                continue                      # (at 6 m the post may fall between beams)
            errors.append((values[0, 0] - r, math.remainder(values[0, 1] - psi, 2 * math.pi)))
            stds.append(std[0])
        errors, stds = np.array(errors), np.array(stds)
        # (within a fifth: the range's σ, under 1.5 mm where it is low by that much, beside
        # the LMS's 5 mm noise)
        normalised = np.sqrt(np.mean((errors / stds) ** 2, axis=0))
        assert 0.9 < normalised[0] < 1.25 and 0.9 < normalised[1] < 1.1, (r, normalised)
        standard_error = errors[:, 0].std() / math.sqrt(len(errors))   # 0.2–0.4 mm
        assert abs(errors[:, 0].mean()) < 3 * standard_error, r
        assert abs(errors[:, 1].mean()) < math.radians(0.03), r
        assert errors[:, 0].std() < 0.0095, r                # at most 0.223 a (one beam)


def test_a_post_partly_hidden_or_at_the_frames_edge_is_no_landmark():
    angles, ranges, reflector = _post_frame(np.array([0.3, 2.5]))    # beams 82–84 (about)
    hit = np.flatnonzero(reflector)
    values, _, _ = cluster_reflector_returns(ranges, angles, reflector, np.zeros(181), gap=0.15,
                                          landmark_radius=0.04)
    assert len(values) == 1
    ranges[hit[-1] + 1] = 1.5            # something nearer right beside it
    values, _, _ = cluster_reflector_returns(ranges, angles, reflector, np.zeros(181), gap=0.15,
                                          landmark_radius=0.04)
    assert len(values) == 0
    edge = np.zeros(181, np.uint8)
    edge[:2] = 7                         # a run that begins the frame
    values, _, _ = cluster_reflector_returns(np.full(181, 3.0), angles, edge, np.zeros(181),
                                          gap=0.15, landmark_radius=0.04)
    assert len(values) == 0


@pytest.fixture(scope="module")
def fig11(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig11")
    assert main(["experiment", "fig11", "--out", str(out)]) == 0
    return out


def test_fig11_full_fusion_beats_odometry_by_far(fig11):
    summary = json.loads((fig11 / "summary.json").read_text())
    configs = summary["configs"]
    assert set(configs) == {"odometry", "odometry+compass", "odometry+compass+lrf",
                            "odometry+compass+lrf+camera"}
    for c in configs.values():
        assert {"rmse_position_m", "rmse_heading_deg", "final_position_error_m"} <= set(c)
    odometry, full = configs["odometry"], configs["odometry+compass+lrf+camera"]
    assert odometry["rmse_position_m"] > 0.2          # the wheels' systematic errors
    assert full["rmse_position_m"] < 0.02
    assert summary["fusion_improvement_factor"] > 10
    assert full["corrections"]["laser_landmarks"]["accepted"] > 100
    assert full["corrections"]["camera"]["accepted"] > 50
    assert summary["reached_goal"]
    header = (fig11 / "log.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["t", "x", "y", "theta"] and "odometry_x" in header


def test_fig11_fusion_learns_the_systematic_errors(fig11):
    """The augmented state's wheel and laser errors end near the simulated ones, with a
    standard deviation well under their prior's."""
    from mssr_drake.scenario import EkfParams

    errors = json.loads((fig11 / "summary.json").read_text())["systematic_errors"]
    prior = EkfParams()
    priors = {"right_wheel_radius_error": prior.wheel_radius_error_std,
              "left_wheel_radius_error": prior.wheel_radius_error_std,
              "wheel_base_error": prior.wheel_base_error_std,
              "laser_range_bias_m": prior.laser_range_bias_std}
    for name, e in errors.items():
        assert abs(e["estimated"] - e["true"]) < 3 * e["std"], name
        assert e["std"] < priors[name] / 2, name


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


def test_reflector_clusters_of_a_tilted_scanner():
    """With the mount pitched, each return is placed along its own 3D ray."""
    from mssr_drake.world import load_robot_geometry

    g = load_robot_geometry()
    pitch = math.radians(25)
    angles = np.radians(np.arange(0, 181.0))
    # A post 3 m straight ahead of the laser's level point: the 90° beam meets it after
    # 3 / cos(pitch) (its surface), a little off because the optical centre tilts too.
    o, d = g.laser_rays_in_base(pitch, math.pi / 2)
    ref = g.laser_offset_xy()
    r_beam = (ref[0] + 3.0 - 0.04 - o[0]) / d[0]
    ranges = np.full(181, np.nan)
    reflector = np.zeros(181)
    ranges[90], reflector[90] = r_beam, 7
    values, _, _ = cluster_reflector_returns(ranges, angles, reflector, np.full(181, pitch),
                                          gap=0.15, landmark_radius=0.04, geometry=g,
                                          reference=ref)
    # One beam, and its neighbours (1.1° away in azimuth, the fan tilted) saw nothing: the
    # post's centre is within 0.34° of this one, so about a behind the return (3.0 m; the
    # a·π/4 of a beam anywhere across the post would say 2.991 m).
    assert values[0, 0] == pytest.approx(3.0, abs=2e-3)
    assert values[0, 1] == pytest.approx(0.0, abs=1e-12)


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
