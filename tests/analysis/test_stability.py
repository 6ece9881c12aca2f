"""The issue's a–f, asserted with numbers."""

import numpy as np
import pytest
from pydrake.symbolic import Expression

from mssr_drake.analysis.stability import (
    convergence_study,
    linearization_at_goal,
    noise_robustness,
    printed_law_counterexample,
    saturation_check,
    symbolic_lyapunov_residual,
    symbolic_saturation_residual,
)
from mssr_drake.systems.navigation.lyapunov_math import lyapunov_command, lyapunov_derivative


def test_a_symbolic_proof_vdot_is_minus_kv_rho2_cos2_minus_kalpha_alpha2():
    residual = symbolic_lyapunov_residual("corrected")
    assert residual.EqualTo(Expression(0.0)), str(residual)


def test_a_numeric_check_of_the_same_identity():
    rng = np.random.default_rng(0)
    rho, alpha, phi = (rng.uniform(0.01, 10, 1000), rng.uniform(-3, 3, 1000),
                       rng.uniform(-3, 3, 1000))
    v, omega = lyapunov_command(rho, alpha, phi, k_v=0.7, k_alpha=1.3, h=2.5)
    vdot = lyapunov_derivative(rho, alpha, phi, v, omega, h=2.5)
    np.testing.assert_allclose(vdot, -0.7 * rho**2 * np.cos(alpha) ** 2 - 1.3 * alpha**2,
                               rtol=1e-10, atol=1e-10)


def test_b_printed_law_makes_v_rise(scenario):
    result = printed_law_counterexample(scenario.controller)
    # docs/paper.md, errata: ρ = 0.1, α = 0.3, φ = −2, h = k_v = k_α = 1.
    assert result["vdot_at_example"] == pytest.approx(4.2204, abs=1e-3)
    assert result["vdot_at_worst_state"] > 0
    assert result["fraction_of_grid_with_vdot_positive"] > 0.05
    assert result["symbolic_residual_is_zero"] is False
    assert not symbolic_lyapunov_residual("as_printed").EqualTo(Expression(0.0))


def test_c_uniform_saturation_keeps_vdot_nonpositive(scenario):
    assert symbolic_saturation_residual().EqualTo(Expression(0.0))
    result = saturation_check(scenario)
    assert result["symbolic_scaling_identity_holds"]
    assert result["grid_states"] > 100_000
    assert result["fraction_saturated"] > 0.5  # the limits are really exercised
    assert result["max_vdot"] < 0
    assert result["vdot_nonpositive"]
    assert 0 < result["min_scale_factor"] < 1 and result["max_scale_factor"] == pytest.approx(1)


@pytest.fixture(scope="module")
def convergence():
    from mssr_drake.scenario import load_scenario

    return convergence_study(load_scenario(), count=1000, duration=80.0)


def test_d_every_initial_condition_converges(convergence):
    s = convergence["summary"]
    assert s["initial_conditions"] >= 1000
    assert s["rho_range_m"] == pytest.approx([0.1, 10.0])
    alpha, phi = convergence["alpha"], convergence["phi"]
    assert alpha.max() == pytest.approx(np.pi) and alpha.min() <= -np.pi + 2 * np.pi / 10 + 1e-9
    assert phi.max() == pytest.approx(np.pi) and phi.min() <= -np.pi + 2 * np.pi / 10 + 1e-9
    assert s["fraction_converged"] == 1.0
    assert s["worst_final_position_error_m"] < 0.01
    assert s["worst_final_heading_error_deg"] < 1.0


def test_d_lyapunov_function_never_increases(convergence):
    s = convergence["summary"]
    assert s["lyapunov_nonincreasing"]
    assert s["trajectories_with_lyapunov_increase"] == 0
    assert s["max_lyapunov_increase"] <= 1e-9


def test_d_printed_law_fails_where_the_corrected_one_does_not(scenario):
    s = convergence_study(scenario, count=250, duration=60.0, law="as_printed")["summary"]
    assert s["lyapunov_nonincreasing"] is False
    assert s["fraction_converged"] < 1.0


def test_e_linearization_at_the_goal(scenario):
    result = linearization_at_goal(scenario.controller)
    k_v, k_alpha, h = 0.5, 2.0, 4.0
    np.testing.assert_allclose(result["A"], [[-k_v, 0, 0], [0, -k_alpha, -k_v * h], [0, k_v, 0]],
                               atol=1e-9)
    eig = np.array([complex(*e) for e in result["eigenvalues"]])
    np.testing.assert_allclose(sorted(eig.real), [-1, -1, -0.5], atol=1e-6)
    assert result["locally_exponentially_stable"]


def test_e_linearization_with_other_gains():
    from mssr_drake.scenario import LyapunovControllerParams

    result = linearization_at_goal(LyapunovControllerParams(k_v=1.0, k_alpha=1.0, h=3.0))
    eig = np.array([complex(*e) for e in result["eigenvalues"]])
    expected = np.concatenate([[-1.0], np.roots([1, 1, 3])])
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(expected), atol=1e-9)


def test_f_ultimate_bound_grows_with_the_noise(scenario):
    result = noise_robustness(scenario, bounds=[0.0, 0.05, 0.1], runs=8, duration=60.0)
    plain = result["scenario_tolerance"]["ultimate_position_bound_m"]
    matched = result["tolerance_matched_to_noise"]
    assert plain[0] < 0.01                      # no noise: the goal tolerance
    assert plain[0] < plain[1] < plain[2] < 0.1 + 0.01
    # With the goal tolerance matched to the noise the robot stops, and the
    # heading stays within a few ε̄.
    assert matched["ultimate_heading_bound_deg"][2] < np.degrees(4 * 0.1)


def test_e_sampled_data_linearization_through_the_running_systems(scenario):
    from mssr_drake.analysis.stability import sampled_data_linearization

    result = sampled_data_linearization(scenario)
    assert result["schur_stable"]
    mu = np.array([complex(*m) for m in result["eigenvalues"]])
    T = scenario.controller.update_period
    # ρ under a held v = k_v ρ cos α shrinks by exactly 1 − k_v T per period;
    # the double root at −1 splits under sampling.
    assert np.max(np.abs(mu)) == pytest.approx(1 - 0.5 * T, abs=1e-9)
    continuous = np.array([complex(*e) for e in result["equivalent_continuous_eigenvalues"]])
    np.testing.assert_allclose(np.sort(continuous.real), [-1, -1, -0.5], atol=0.15)
