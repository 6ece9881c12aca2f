import math

import numpy as np
import pytest

from mssr_drake.analysis.batch import poses_from_navigation_variables, simulate_batch
from mssr_drake.diagram import MakeStation, build_closed_loop
from mssr_drake.experiments.pose_control import simulate_pose_control
from mssr_drake.scenario import load_scenario
from mssr_drake.systems.navigation.builder import MakeNavigation
from mssr_drake.systems.navigation.lyapunov_math import navigation_variables


def _ports(system, kind):
    n = system.num_input_ports() if kind == "in" else system.num_output_ports()
    get = system.get_input_port if kind == "in" else system.get_output_port
    return {get(i).get_name() for i in range(n)}


def test_station_exports_the_design_port_names(scenario):
    station = MakeStation(scenario)
    assert _ports(station, "in") == {"base.wheel_speed_command"}
    assert {"base.wheel_speed_measured", "base.pose_measured"} <= _ports(station, "out")


def test_navigation_is_connected_only_through_station_ports(scenario):
    station, navigation = MakeStation(scenario), MakeNavigation(scenario)
    assert _ports(navigation, "in") - {"goal_pose"} <= _ports(station, "out")
    assert "base.wheel_speed_command" in _ports(navigation, "out")


def test_noisy_station_keeps_its_port_names(scenario):
    noisy = load_scenario(scenario_name="fig12_90_noisy")
    assert _ports(MakeStation(noisy), "out") == _ports(MakeStation(scenario), "out")


def test_batch_loop_reproduces_the_drake_diagram():
    s = load_scenario(scenario_name="fig12_60")
    s.stop_at_goal = False
    s.simulation_duration = 8.0
    log = simulate_pose_control(s)
    batch = simulate_batch(s, np.array([s.initial_pose.to_vector()]),
                           np.array([s.goal_pose.to_vector()]), duration=8.0,
                           record=slice(None))
    np.testing.assert_allclose(log.t, batch.t)
    np.testing.assert_allclose(log.pose(), batch.pose[0], atol=1e-12)
    # The log samples the held command just before each update: row k holds
    # the command computed at row k − 1 (row 0: the initialisation update).
    np.testing.assert_allclose(log["v"][1:], batch.v[0][:-1], atol=1e-12)
    np.testing.assert_allclose(log["omega"][1:], batch.omega[0][:-1], atol=1e-12)


def test_noise_is_bounded_seeded_and_deterministic():
    s = load_scenario(scenario_name="fig12_90_noisy")
    s.simulation_duration = 3.0
    a = simulate_pose_control(s)
    b = simulate_pose_control(s)
    error = np.stack([a["x_measured"] - a["x"], a["y_measured"] - a["y"],
                      a["theta_measured"] - a["theta"]], axis=-1)
    assert np.all(np.abs(error[:, :2]) <= 0.05) and np.all(np.abs(error[:, 2]) <= 0.05)
    assert np.std(error[:, 0]) > 0.01  # really noisy
    np.testing.assert_array_equal(a.pose(), b.pose())
    s.random_seed = 1
    c = simulate_pose_control(s)
    assert not np.array_equal(a["x_measured"], c["x_measured"])


def test_poses_from_navigation_variables_round_trip():
    rng = np.random.default_rng(1)
    goal = np.array([2.0, -1.0, 0.7])
    rho, alpha, phi = rng.uniform(0.1, 5, 100), rng.uniform(-3, 3, 100), rng.uniform(-3, 3, 100)
    poses = poses_from_navigation_variables(rho, alpha, phi, goal)
    back = navigation_variables(poses, np.broadcast_to(goal, poses.shape))
    np.testing.assert_allclose(back, [rho, alpha, phi], atol=1e-12)


def test_closed_loop_diagram_builds(scenario):
    loop = build_closed_loop(scenario)
    assert loop.diagram.HasOutputPort("controller_status")


@pytest.mark.parametrize("theta_deg", [85.0, 0.0, -170.0, 180.0])
def test_start_at_the_goal_position_turns_in_place(theta_deg):
    s = load_scenario(scenario_text=f"initial_pose: {{x: 2, y: 2, theta_deg: {theta_deg}}}")
    log = simulate_pose_control(s)
    assert log.time_to_goal is not None and log.time_to_goal < 5.0
    pose = log.pose()
    np.testing.assert_allclose(pose[:, :2], 2.0, atol=1e-9)   # it never moved away
    heading_error = np.angle(np.exp(1j * (pose[-1, 2] - np.pi / 2)))
    assert abs(np.degrees(heading_error)) < 0.5


@pytest.mark.parametrize("log_period", [0.02, 0.03, 1.3])
def test_results_do_not_depend_on_the_log_period(log_period):
    s = load_scenario(scenario_text=f"log_period: {log_period}")
    log = simulate_pose_control(s)
    assert log.end_time == pytest.approx(14.9)
    assert log.t[-1] == pytest.approx(log.end_time)          # the final state is logged
    assert log.time_to_goal == pytest.approx(14.88)           # the update that decided
    np.testing.assert_allclose(log.pose()[-1], [2.0, 1.99504, np.pi / 2], atol=2e-4)


def test_the_route_clock_follows_the_plans():
    from mssr_drake.diagram import RouteClock

    scenario = load_scenario(scenario_name="navigate")   # continuous scanner, sweep from 3 s
    clock = RouteClock(scenario)
    sweep_end = scenario.scanner.sweep_start_time + scenario.scanner.sweep_duration
    assert clock.deadline == sweep_end + 20.0
    assert not clock.update(10.0, 0, math.nan)     # no plan yet
    assert not clock.update(13.0, 0, 10.0)         # a 10 m plan at 13 s: 3 · 10 / 0.5 + 20
    assert clock.deadline == pytest.approx(13.0 + 60.0 + 20.0)
    clock.update(20.0, 1, 2.0)                     # a short replan: the limit stays
    assert clock.deadline == pytest.approx(93.0)
    clock.update(60.0, 2, 12.0)                    # a long detour: more time
    assert clock.deadline == pytest.approx(60.0 + 72.0 + 20.0)
    assert clock.update(152.5, 2, 12.0) and clock.expired


#: In a fresh process: the arch corridor's closed loop made and run, every Numba kernel
#: compiled or loaded while it runs printed (none should be: the simulator loads them).
_KERNELS_IN_THE_LOOP = """
import numba.core.dispatcher as dispatcher
from mssr_drake.diagram import build_closed_loop, make_simulator
from mssr_drake.scenario import load_scenario

scenario = load_scenario(scenario_name="fig13_arch")
simulator = make_simulator(scenario, build_closed_loop(scenario))
# (compile: a kernel's first call of new types comes to it, as does the first call of
# one compiled for a signature given, numeric.one_signature's)
load = dispatcher.Dispatcher.compile
def noted(self, *args, **kwargs):
    print("loaded in the loop:", self.py_func.__module__, self.py_func.__qualname__)
    return load(self, *args, **kwargs)
dispatcher.Dispatcher.compile = noted
simulator.AdvanceTo(scenario.simulation_duration)
print("ran to", simulator.get_context().get_time())
"""


def test_the_simulator_loads_the_compiled_kernels_before_the_loop():
    """No compiled kernel is loaded (or compiled) inside the closed loop's AdvanceTo: the
    simulator loads them first (``compiled.warm_up``, with the very array types the diagram
    passes — a frozen state is another signature). In the arch corridor's 3 s run their
    loading had taken 0.7–0.9 s, the EKF's first kernel loading Numba itself; on the robot a
    kernel's first call costs periods."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", _KERNELS_IN_THE_LOOP], capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "ran to" in done.stdout
    assert "loaded in the loop" not in done.stdout, done.stdout
