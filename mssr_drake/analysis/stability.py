"""Stability analysis of the Lyapunov pose controller (§5, eq. 19–22).

    a. symbolic: along eq. 19 under eq. 20, V̇ + k_v ρ² cos²α + k_α α² ≡ 0;
    b. the law as printed (with /ρ): a state where V̇ > 0;
    c. uniform saturation keeps V̇ ≤ 0 (symbolic identity and a dense sample);
    d. convergence of the sampled-data closed loop from a grid of initial
       conditions over α, φ ∈ (−π, π], ρ ∈ [0.1, 10] m, with V never rising;
    e. Drake's ``Linearize`` of the closed loop in (ρ, α, φ) at the goal;
    f. the ultimate bound of the pose error under bounded measurement noise.

Each study is a function returning plain numbers; ``run_stability_analysis``
runs them all, writes ``summary.json`` and the plots.
"""

import copy
import math
import operator
from pathlib import Path

import numpy as np
from pydrake.symbolic import Expression, ExpressionKind, Variable, cos, pow
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.primitives import Linearize
from pydrake.systems.scalar_conversion import TemplateSystem

from mssr_drake.analysis.batch import poses_from_navigation_variables, simulate_batch
from mssr_drake.analysis.metrics import (
    REACHED_HEADING_DEG,
    REACHED_POSITION_M,
    largest_increase,
    lyapunov_tolerance,
)
from mssr_drake.progress import ProgressBar, progress_shown
from mssr_drake.scenario import LyapunovControllerParams, Scenario
from mssr_drake.systems.navigation.lyapunov_math import (
    lyapunov_command,
    lyapunov_derivative,
    navigation_dynamics,
    saturate_uniformly,
    wheel_speed_command,
)

# ---------------------------------------------------------------------------
# a–c: V̇ along eq. 19, symbolically and sampled


def _divisions_as_powers(e: Expression) -> Expression:
    """Rewrites every a / b as a · b⁻¹, so that Expand() cancels b · b⁻¹."""
    kind = e.get_kind()
    if kind in (ExpressionKind.Var, ExpressionKind.Constant):
        return e
    function, args = e.Unapply()
    args = [_divisions_as_powers(a) if isinstance(a, Expression) else a for a in args]
    if function is operator.truediv:
        return args[0] * pow(args[1], -1)
    return function(*args)


def _symbols():
    names = ("rho", "alpha", "phi", "k_v", "k_alpha", "h")
    return {n: Variable(n) for n in names}


def symbolic_lyapunov_residual(law: str = "corrected") -> Expression:
    """V̇ + k_v ρ² cos²α + k_α α², expanded, with V̇ along eq. 19 under ``law``.

    The controller's own :func:`lyapunov_command` and the eq. 19 model's
    :func:`lyapunov_derivative` are evaluated on symbols, gains included, so
    the identity is proved for every value of k_v, k_α and h.
    """
    s = _symbols()
    rho, alpha, phi = (Expression(s[n]) for n in ("rho", "alpha", "phi"))
    k_v, k_alpha, h = (Expression(s[n]) for n in ("k_v", "k_alpha", "h"))
    # numpy's object loops report spurious FP flags from pydrake's symbolic
    # constructors (there is no floating-point arithmetic here).
    with np.errstate(invalid="ignore"):
        v, omega = lyapunov_command(rho, alpha, phi, k_v=k_v, k_alpha=k_alpha, h=h, law=law)
        vdot = lyapunov_derivative(rho, alpha, phi, v, omega, h=h)
    residual = vdot + k_v * rho * rho * cos(alpha) * cos(alpha) + k_alpha * alpha * alpha
    return _divisions_as_powers(residual).Expand()


def symbolic_saturation_residual() -> Expression:
    """V̇(s v, s ω) − s V̇(v, ω) along eq. 19 for free v, ω and s, expanded.

    It is 0: V̇ is linear in (v, ω), so a common factor s > 0 keeps its sign.
    """
    rho, alpha, phi, v, omega, s, h = (Expression(Variable(n)) for n in
                                        ("rho", "alpha", "phi", "v", "omega", "s", "h"))
    with np.errstate(invalid="ignore"):  # as in symbolic_lyapunov_residual
        scaled = lyapunov_derivative(rho, alpha, phi, s * v, s * omega, h=h)
        unscaled = lyapunov_derivative(rho, alpha, phi, v, omega, h=h)
    return _divisions_as_powers(scaled - s * unscaled).Expand()


def _state_grid(n_rho=60, n_angle=91, rho_range=(0.01, 10.0)):
    rho = np.geomspace(*rho_range, n_rho)
    angles = np.linspace(-np.pi, np.pi, n_angle + 1)[1:]  # (−π, π]
    return np.meshgrid(rho, angles, angles, indexing="ij")


def printed_law_counterexample(gains: LyapunovControllerParams) -> dict:
    """A state where the printed law (with /ρ) makes V rise.

    First the errata's example (docs/paper.md: ρ = 0.1, α = 0.3, φ = −2, h = k_v = k_α = 1),
    then the worst state of a dense grid for the scenario's gains.
    """
    example = dict(rho=0.1, alpha=0.3, phi=-2.0, k_v=1.0, k_alpha=1.0, h=1.0)
    v, omega = lyapunov_command(example["rho"], example["alpha"], example["phi"], k_v=1.0,
                                k_alpha=1.0, h=1.0, law="as_printed")
    vdot_example = float(lyapunov_derivative(example["rho"], example["alpha"], example["phi"],
                                             v, omega, h=1.0))
    rho, alpha, phi = _state_grid()
    g = dict(k_v=gains.k_v, k_alpha=gains.k_alpha, h=gains.h)
    v, omega = lyapunov_command(rho, alpha, phi, law="as_printed", **g)
    vdot = lyapunov_derivative(rho, alpha, phi, v, omega, h=gains.h)
    worst = np.unravel_index(np.argmax(vdot), vdot.shape)
    residual = symbolic_lyapunov_residual("as_printed")
    return {
        "example_state": example,
        "vdot_at_example": vdot_example,
        "worst_state": {"rho": float(rho[worst]), "alpha": float(alpha[worst]),
                        "phi": float(phi[worst]), **g},
        "vdot_at_worst_state": float(vdot[worst]),
        "fraction_of_grid_with_vdot_positive": float(np.mean(vdot > 0)),
        "grid_states": int(vdot.size),
        "symbolic_residual_is_zero": residual.EqualTo(Expression(0.0)),
    }


def saturation_check(scenario: Scenario) -> dict:
    """c: V̇ ≤ 0 with the controller's limits, symbolically and on a dense grid.

    The grid goes through the very limit functions the controller runs
    (``saturate_uniformly`` for v_max, ω_max, then ``wheel_speed_command``
    for the wheel-speed limit) and evaluates V̇ along eq. 19 for the command
    that comes out.
    """
    c, robot = scenario.controller, scenario.robot
    rho, alpha, phi = _state_grid()
    v, omega = lyapunov_command(rho, alpha, phi, k_v=c.k_v, k_alpha=c.k_alpha, h=c.h)
    v_s, omega_s, s = saturate_uniformly(v, omega, max_linear_speed=robot.max_linear_speed,
                                         max_angular_speed=robot.max_angular_speed)
    _, _, v_s, omega_s = wheel_speed_command(v_s, omega_s, robot)
    vdot = lyapunov_derivative(rho, alpha, phi, v_s, omega_s, h=c.h)
    bound = -(c.k_v * rho**2 * np.cos(alpha) ** 2 + c.k_alpha * alpha**2)
    scale = np.where(np.abs(bound) > 0, vdot / np.where(bound == 0, 1, bound), 1.0)
    return {
        "symbolic_scaling_identity_holds": symbolic_saturation_residual().EqualTo(Expression(0.0)),
        "grid_states": int(vdot.size),
        "fraction_saturated": float(np.mean(s < 1)),
        "max_vdot": float(np.max(vdot)),
        "vdot_nonpositive": bool(np.all(vdot <= 1e-12 * np.maximum(1.0, np.abs(bound)))),
        # V̇_sat / V̇_unsat is the common scale factor, in (0, 1].
        "min_scale_factor": float(np.min(scale)),
        "max_scale_factor": float(np.max(scale)),
    }


# ---------------------------------------------------------------------------
# d: convergence from many initial conditions


def initial_condition_grid(count: int, *, rho_range=(0.1, 10.0)):
    """A full factorial grid of about ``count`` (ρ, α, φ): ρ log-spaced, α, φ ∈ (−π, π]."""
    n_angle = max(3, int(round((count / 10) ** 0.5)))
    n_rho = max(2, int(math.ceil(count / n_angle**2)))
    rho = np.geomspace(*rho_range, n_rho)
    angles = np.linspace(-np.pi, np.pi, n_angle + 1)[1:]
    R, A, P = np.meshgrid(rho, angles, angles, indexing="ij")
    return R.ravel(), A.ravel(), P.ravel(), (rho, angles)


def convergence_study(scenario: Scenario, *, count: int = 1200, duration: float = 80.0,
                      law: str | None = None, record: int = 24) -> dict:
    """d: the sampled-data closed loop from ~``count`` initial conditions around one goal."""
    if law is not None:
        scenario = _with_law(scenario, law)
    goal = np.asarray(scenario.goal_pose.to_vector())
    rho, alpha, phi, axes = initial_condition_grid(count)
    poses0 = poses_from_navigation_variables(rho, alpha, phi, goal)
    picks = np.linspace(0, rho.size - 1, record).astype(int)
    result = simulate_batch(scenario, poses0, goal, duration=duration, record=picks)
    final_position = result.position_error[:, -1]
    final_heading = np.degrees(result.heading_error[:, -1])
    converged = (final_position < REACHED_POSITION_M) & (final_heading < REACHED_HEADING_DEG)
    increases = np.array([largest_increase(v) for v in result.V])
    tolerances = np.array([lyapunov_tolerance(v0) for v0 in result.V[:, 0]])
    # The worst run: the largest final error relative to the "reached" bounds.
    worst = int(np.argmax(np.maximum(final_position / REACHED_POSITION_M,
                                     final_heading / REACHED_HEADING_DEG)))
    return {
        "summary": {
            "law": scenario.controller.law,
            "initial_conditions": int(rho.size),
            "rho_range_m": [float(axes[0][0]), float(axes[0][-1])],
            "angle_samples": int(axes[1].size),
            "duration_s": duration,
            "fraction_converged": float(np.mean(converged)),
            "worst_final_position_error_m": float(np.max(final_position)),
            "worst_final_heading_error_deg": float(np.max(final_heading)),
            "worst_initial_condition": {"rho": float(rho[worst]), "alpha": float(alpha[worst]),
                                        "phi": float(phi[worst])},
            "max_time_to_goal_s": float(np.nanmax(result.time_to_goal()))
            if np.any(np.isfinite(result.time_to_goal())) else None,
            "max_lyapunov_increase": float(np.max(increases)),
            "trajectories_with_lyapunov_increase": int(np.sum(increases > tolerances)),
            "lyapunov_nonincreasing": bool(np.all(increases <= tolerances)),
        },
        "rho": rho, "alpha": alpha, "phi": phi, "axes": axes,
        "converged": converged, "time_to_goal": result.time_to_goal(),
        "t": result.t, "V_recorded": result.V[picks], "picks": picks,
    }


def _with_law(scenario: Scenario, law: str) -> Scenario:
    scenario = copy.deepcopy(scenario)
    scenario.controller.law = law
    return scenario


# ---------------------------------------------------------------------------
# e: linearisation at the goal


@TemplateSystem.define("NavigationClosedLoop_")
def NavigationClosedLoop_(T):

    class Impl(LeafSystem_[T]):
        """The closed loop in navigation variables: eq. 19 driven by eq. 20.

        .. pydrake_system::

            name: NavigationClosedLoop
            output_ports:
            - navigation_variables

        Continuous state (ρ, α, φ). The derivatives call the controller's own
        ``lyapunov_command`` and the model's ``navigation_dynamics``, so
        ``Linearize`` differentiates the law that runs. The limits are
        inactive near the goal and are left out.
        """

        def _construct(self, gains: LyapunovControllerParams = None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.gains = gains if gains is not None else LyapunovControllerParams()
            state = self.DeclareContinuousState(3)
            self.DeclareStateOutputPort("navigation_variables", state)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.gains, converter=converter)

        def DoCalcTimeDerivatives(self, context, derivatives):
            rho, alpha, phi = context.get_continuous_state_vector().CopyToVector()
            g = self.gains
            v, omega = lyapunov_command(rho, alpha, phi, k_v=g.k_v, k_alpha=g.k_alpha, h=g.h,
                                        law=g.law)
            derivatives.get_mutable_vector().SetFromVector(
                np.array(navigation_dynamics(rho, alpha, phi, v, omega)))

    return Impl


NavigationClosedLoop = NavigationClosedLoop_[None]

#: ρ at which the closed loop is linearised: eq. 19 divides by ρ, and the
#: limit ρ → 0 is approached at a distance far below the goal tolerance.
LINEARIZATION_RHO = 1e-9


def linearization_at_goal(gains: LyapunovControllerParams) -> dict:
    """e: A = ∂(ρ̇, α̇, φ̇)/∂(ρ, α, φ) at the goal, by Drake's Linearize."""
    system = NavigationClosedLoop(gains=gains)
    context = system.CreateDefaultContext()
    context.SetContinuousState([LINEARIZATION_RHO, 0.0, 0.0])
    linear = Linearize(system, context, equilibrium_check_tolerance=1e-6)
    A = linear.A()
    eigenvalues = np.linalg.eigvals(A)
    # The analytic linearisation: ρ̇ = −k_v ρ; α̇ = −k_α α − k_v h φ; φ̇ = k_v α.
    k_v, k_alpha, h = gains.k_v, gains.k_alpha, gains.h
    A_analytic = np.array([[-k_v, 0, 0], [0, -k_alpha, -k_v * h], [0, k_v, 0]])
    analytic = np.concatenate([[-k_v], np.roots([1.0, k_alpha, h * k_v**2])])
    order = np.lexsort((eigenvalues.imag, eigenvalues.real))
    order_a = np.lexsort((analytic.imag, analytic.real))
    return {
        "state": ["rho", "alpha", "phi"],
        "at": [LINEARIZATION_RHO, 0.0, 0.0],
        "A": A.tolist(),
        "A_analytic": A_analytic.tolist(),
        "max_abs_difference_from_analytic": float(np.max(np.abs(A - A_analytic))),
        "eigenvalues": [[float(e.real), float(e.imag)] for e in eigenvalues[order]],
        "analytic_eigenvalues": [[float(e.real), float(e.imag)] for e in analytic[order_a]],
        "characteristic_polynomial": f"(s + k_v)(s² + k_α s + h k_v²) = (s + {k_v:g})"
                                     f"(s² + {k_alpha:g} s + {h * k_v**2:g})",
        "max_real_part": float(np.max(eigenvalues.real)),
        "locally_exponentially_stable": bool(np.max(eigenvalues.real) < 0),
    }


def sampled_data_linearization(scenario: Scenario, *, rho: float = 1e-6) -> dict:
    """e, on the very systems that run: AutoDiff through one controller period.

    The map (ρ, α, φ)ₖ → (ρ, α, φ)ₖ₊₁ is: the pose with those navigation
    variables, the ``LyapunovPoseController``'s discrete update (converted to
    AutoDiffXd), then the ``DifferentialDrivePlant`` (AutoDiffXd) integrated
    over the period by the simulator's fixed-step RK3, then eq. 17 again. Its
    Jacobian at the goal is the sampled-data closed loop's linearisation; its
    eigenvalues μ should be ≈ exp(λ T) of the continuous-time ones. The goal
    tolerance is switched off for this (inside it the controller would stop).
    """
    from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff

    from mssr_drake.systems.navigation.lyapunov import LyapunovPoseController
    from mssr_drake.systems.navigation.lyapunov_math import navigation_variables
    from mssr_drake.systems.station.plant import DifferentialDrivePlant

    params = copy.deepcopy(scenario.controller)
    params.law = "corrected"
    params.position_tolerance = 1e-15
    params.heading_tolerance_deg = 1e-15
    controller = LyapunovPoseController(controller=params, robot=scenario.robot).ToAutoDiffXd()
    plant = DifferentialDrivePlant(robot=scenario.robot).ToAutoDiffXd()
    goal = np.asarray(scenario.goal_pose.to_vector())
    goal_ad = np.array([AutoDiffXd(g) for g in goal])
    z = InitializeAutoDiff(np.array([rho, 0.0, 0.0])).reshape(-1)
    bearing = z[2] + goal[2]
    pose = np.array([goal[0] - z[0] * np.cos(bearing), goal[1] - z[0] * np.sin(bearing),
                     bearing - z[1]])
    c_context = controller.CreateDefaultContext()
    controller.get_input_port(0).FixValue(c_context, pose)
    controller.get_input_port(1).FixValue(c_context, goal_ad)
    wheels = controller.EvalUniquePeriodicDiscreteUpdate(c_context).get_vector(0).CopyToVector()
    p_context = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(p_context, wheels)
    period = params.update_period
    substeps = max(1, int(np.ceil(period / scenario.simulator_config.max_step_size - 1e-9)))
    h = period / substeps

    def f(x):
        p_context.SetContinuousState(x)
        return plant.EvalTimeDerivatives(p_context).CopyToVector()

    from mssr_drake.analysis.batch import rk3_step

    for _ in range(substeps):
        pose = rk3_step(f, pose, h)
    z_next = np.array(navigation_variables(pose, goal_ad))
    J = ExtractGradient(z_next)
    mu = np.linalg.eigvals(J)
    order = np.lexsort((mu.imag, mu.real))
    mu = mu[order]
    return {
        "period_s": period,
        "at": [rho, 0.0, 0.0],
        "jacobian": J.tolist(),
        "eigenvalues": [[float(m.real), float(m.imag)] for m in mu],
        "equivalent_continuous_eigenvalues": [
            [float(e.real), float(e.imag)] for e in np.log(mu.astype(complex)) / period],
        "max_abs_eigenvalue": float(np.max(np.abs(mu))),
        "schur_stable": bool(np.max(np.abs(mu)) < 1),
    }


# ---------------------------------------------------------------------------
# f: bounded measurement noise


def noise_robustness(scenario: Scenario, *, bounds=None, runs: int = 48, duration: float = 60.0,
                     settle_fraction: float = 0.5, seed: int = 0) -> dict:
    """f: the ultimate bound of the true pose error as the noise bound ε̄ grows.

    For each ε̄ (position bound ε̄ m and heading bound ε̄ rad, eq. 21), ``runs``
    closed loops from initial conditions at 1–3 m are fed the pose with
    uniform noise in [−ε̄, ε̄]; the ultimate bound is the largest true error
    over the last ``1 − settle_fraction`` of the run, over all runs.

    Two controllers are compared: the scenario's goal tolerance as it is, and
    the tolerance matched to the noise (2ε̄ m and 2ε̄ rad, at least the
    scenario's), so that the controller can tell that it has arrived.
    """
    bounds = np.linspace(0.0, 0.2, 11) if bounds is None else np.asarray(bounds, float)
    rng = np.random.default_rng(seed)
    goal = np.asarray(scenario.goal_pose.to_vector())
    rho = rng.uniform(1.0, 3.0, runs)
    alpha = rng.uniform(-np.pi, np.pi, runs)
    phi = rng.uniform(-np.pi, np.pi, runs)
    poses0 = poses_from_navigation_variables(rho, alpha, phi, goal)
    result = {
        "noise_bounds": bounds.tolist(),
        "noise_units": "position bound [m] and heading bound [rad], equal",
        "runs_per_bound": runs,
        "duration_s": duration,
        "settled_after_s": settle_fraction * duration,
    }
    for variant in ("scenario_tolerance", "tolerance_matched_to_noise"):
        series = {"ultimate_position_bound_m": [], "ultimate_heading_bound_deg": [],
                  "p95_position_error_m": [], "p95_heading_error_deg": []}
        for k, bound in enumerate(bounds):
            noisy = copy.deepcopy(scenario)
            noisy.pose_sensor.noise_bound_position = float(bound)
            noisy.pose_sensor.noise_bound_heading = float(bound)
            if variant == "tolerance_matched_to_noise":
                c = noisy.controller
                c.position_tolerance = max(c.position_tolerance, 2 * float(bound))
                c.heading_tolerance_deg = max(c.heading_tolerance_deg, math.degrees(2 * bound))
            noise_rng = np.random.default_rng([seed, k]) if bound > 0 else None
            batch = simulate_batch(noisy, poses0, goal, duration=duration, noise_rng=noise_rng)
            tail = batch.t >= settle_fraction * duration
            position = batch.position_error[:, tail]
            heading = np.degrees(batch.heading_error[:, tail])
            series["ultimate_position_bound_m"].append(float(np.max(position)))
            series["ultimate_heading_bound_deg"].append(float(np.max(heading)))
            series["p95_position_error_m"].append(float(np.percentile(position, 95)))
            series["p95_heading_error_deg"].append(float(np.percentile(heading, 95)))
        result[variant] = series
    return result


# ---------------------------------------------------------------------------
# The whole analysis as a result folder


def run_stability_analysis(scenario: Scenario, out: str | Path, *,
                           initial_conditions: int = 1200, seed: int = 0) -> dict:
    """Runs a–f and writes ``summary.json`` and the PNG plots into ``out`` (a progress bar
    of the parts on stderr, when progress is shown)."""
    bar = ProgressBar(len(_STAGES), label="stability", unit="parts") if progress_shown() else None

    def stage(name: str | None) -> None:
        """The part that runs now (None: all done)."""
        if bar is not None:
            done = len(_STAGES) if name is None else _STAGES.index(name)
            bar.update(done, note="" if name is None else name + " ...")

    try:
        summary = _stability_analysis(scenario, Path(out), initial_conditions, seed, stage)
    finally:                         # (an error or Ctrl-C ends the bar's line too)
        if bar is not None:
            bar.close()
    return summary


def _stability_analysis(scenario: Scenario, out: Path, initial_conditions: int, seed: int,
                        stage) -> dict:
    from mssr_drake.analysis import stability_plots
    from mssr_drake.diagram import MakeClosedLoop
    from mssr_drake.diagram_svg import diagram_svg
    from mssr_drake.results import write_json, write_text_atomic

    stage("a symbolic proof")
    proof = symbolic_lyapunov_residual("corrected")
    gains = scenario.controller
    vdot_text = "-k_v*rho^2*cos(alpha)^2 - k_alpha*alpha^2"
    summary = {
        "gains": {"k_v": gains.k_v, "k_alpha": gains.k_alpha, "h": gains.h,
                  "update_period_s": gains.update_period},
        "limits": {"max_linear_speed": scenario.robot.max_linear_speed,
                   "max_angular_speed": scenario.robot.max_angular_speed,
                   "max_wheel_speed": scenario.robot.max_wheel_speed},
        "a_symbolic_proof": {
            "statement": f"along eq. 19 under eq. 20, Vdot = {vdot_text}",
            "residual": str(proof),
            "holds": proof.EqualTo(Expression(0.0)),
        },
    }
    stage("b printed law")
    summary["b_printed_law"] = printed_law_counterexample(gains)
    stage("c saturation")
    summary["c_saturation"] = saturation_check(scenario)
    stage("d convergence")
    corrected = convergence_study(_with_law(scenario, "corrected"), count=initial_conditions)
    stage("d convergence, printed law")
    printed = convergence_study(_with_law(scenario, "as_printed"), count=initial_conditions)
    summary["d_convergence"] = corrected["summary"]
    summary["d_convergence_printed_law"] = printed["summary"]
    stage("e linearization")
    summary["e_linearization"] = linearization_at_goal(_with_law(scenario, "corrected").controller)
    summary["e_sampled_data_linearization"] = sampled_data_linearization(scenario)
    stage("f noise robustness")
    noise = noise_robustness(_with_law(scenario, "corrected"), seed=seed)
    summary["f_noise_robustness"] = noise
    summary["verdict"] = {
        "stable": bool(summary["a_symbolic_proof"]["holds"]
                       and summary["c_saturation"]["vdot_nonpositive"]
                       and corrected["summary"]["fraction_converged"] == 1.0
                       and corrected["summary"]["lyapunov_nonincreasing"]
                       and summary["e_linearization"]["locally_exponentially_stable"]
                       and summary["e_sampled_data_linearization"]["schur_stable"]),
        "printed_law_vdot_positive_somewhere": summary["b_printed_law"]["vdot_at_example"] > 0,
    }
    stage("figures")
    figures = [
        stability_plots.plot_lyapunov_trajectories(corrected, printed,
                                                   out / "lyapunov_trajectories.png"),
        stability_plots.plot_convergence_map(corrected, out / "convergence_map.png"),
        stability_plots.plot_ultimate_bound(noise, out / "ultimate_bound.png"),
        stability_plots.plot_printed_law_vdot(gains, out / "printed_law_vdot.png"),
    ]
    summary["figures"] = [p.name for p in figures]
    write_text_atomic(out / "diagram.svg", diagram_svg(
        MakeClosedLoop(scenario).diagram, title="mssr stability: the closed loop it analyses"))
    summary["diagram"] = "diagram.svg"
    write_json(out / "summary.json", summary)
    stage(None)
    return summary


#: The parts of :func:`run_stability_analysis`, in order, as its progress bar names them.
_STAGES = ["a symbolic proof", "b printed law", "c saturation", "d convergence",
           "d convergence, printed law", "e linearization", "f noise robustness", "figures"]
