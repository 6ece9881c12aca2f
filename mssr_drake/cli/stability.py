"""``mssr stability``: the pose controller's stability analysis (a-f)."""

from mssr_drake.cli.common import (
    _add_out,
    _add_scenario_options,
    _bounded_int,
    _nonnegative_int,
    _prepare_out,
    _report,
)


def add_parser(commands) -> None:
    stability = commands.add_parser("stability", help="the pose controller's stability analysis")
    _add_out(stability)
    _add_scenario_options(stability)
    stability.add_argument("--initial-conditions", type=_bounded_int(100_000), default=1200,
                           help="how many initial conditions the convergence study covers "
                                "(default: 1200, at most 100000)")
    stability.add_argument("--seed", type=_nonnegative_int, default=0,
                           help="the seed of the sampled studies (default: 0)")
    stability.set_defaults(run=_cmd_stability)


def _cmd_stability(args) -> int:
    from mssr_drake.analysis.stability import run_stability_analysis
    from mssr_drake.scenario import load_scenario

    scenario = load_scenario(filename=args.scenario_file, scenario_name=args.scenario_name,
                             scenario_text=args.overrides)
    _prepare_out(args.out, args.overwrite)
    summary = run_stability_analysis(scenario, args.out, initial_conditions=args.initial_conditions,
                                     seed=args.seed)
    _report(args, summary, _stability_lines(summary))
    return 0 if summary["verdict"]["stable"] else 1


def _stability_lines(s: dict) -> list[str]:
    d, lin, sd = s["d_convergence"], s["e_linearization"], s["e_sampled_data_linearization"]
    yes = {True: "yes", False: "NO"}
    return [
        f"stability of the pose controller (k_v {s['gains']['k_v']:g}, k_alpha "
        f"{s['gains']['k_alpha']:g}, h {s['gains']['h']:g}): "
        + ("STABLE" if s["verdict"]["stable"] else "NOT shown stable"),
        f"  a  Vdot = -k_v rho^2 cos^2(alpha) - k_alpha alpha^2 (symbolic): "
        f"{yes[s['a_symbolic_proof']['holds']]}",
        f"  b  the law as printed (eq. 20 with its /rho): Vdot > 0 on "
        f"{100 * s['b_printed_law']['fraction_of_grid_with_vdot_positive']:.1f}% of the grid",
        f"  c  Vdot <= 0 under the speed limits' saturation: "
        f"{yes[s['c_saturation']['vdot_nonpositive']]}",
        f"  d  {100 * d['fraction_converged']:.1f}% of {d['initial_conditions']} initial "
        f"conditions converge, V non-increasing: {yes[d['lyapunov_nonincreasing']]}",
        f"  e  locally exponentially stable: {yes[lin['locally_exponentially_stable']]}; "
        f"sampled-data Schur stable: {yes[sd['schur_stable']]}"]
