"""Localization on a known map, measured: a run's figures against the truth, and the
``localization`` Monte Carlo study (docs/localization.md).

:func:`localization_metrics` reduces one navigation run's logs to what ``summary.json``'s
``localization`` holds: the estimate's position and heading errors against the truth at the
estimate's own times (RMS, p95, the largest) while the localizer tracks, the time it took to
localize, the time in each of its states, its relocalizations and losses, and how the EKF took
its matches.
"""

import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem

from mssr_drake.experiments.localization import truth_at_estimate_times
from mssr_drake.messages import LOCALIZATION_NAMES, TRACKING, LocalizationStatus, PoseMeasurement
from mssr_drake.numeric import wrap_angle
from mssr_drake.systems.navigation.localization_math import UNCONSTRAINED

#: After a relocalization the estimate is the localizer's from the EKF's next update on; the
#: logs of the instant between are not judged [s].
SETTLE_S = 0.1


def _percentile(values, q) -> float | None:
    return float(np.percentile(values, q)) if len(values) else None


def _rms(values) -> float | None:
    return float(np.sqrt(np.mean(np.square(values)))) if len(values) else None


def localization_metrics(run: dict) -> dict:
    """The ``localization`` block of a navigation run's summary (see the module docstring).
    Errors are judged where the localizer tracks (with no localizer: all along)."""
    s = run["scenario"]
    t, truth = run["t"], run["truth"]
    estimate = run["series"].get("pose_estimate")
    if estimate is None:
        return {}
    period = 1.0 / s.sensors.encoders.rate_hz
    keep, tv, true_at = truth_at_estimate_times(t, truth, period)
    est = estimate[keep]
    position = np.hypot(est[:, 0] - true_at[:, 0], est[:, 1] - true_at[:, 1])
    heading = np.degrees(np.abs(wrap_angle(est[:, 2] - true_at[:, 2])))
    out = {"map": s.localization.map, "mode": s.localization.mode if s.localization.map else None}
    status = run["series"].get("localization_status")
    judged = np.ones(len(tv), bool)
    if status is not None:
        st = LocalizationStatus(*status.T)
        state = np.asarray(st.state, int)
        dt = np.diff(t, append=t[-1])
        out["time_in_state_s"] = {name: float(dt[state == code].sum())
                                  for code, name in LOCALIZATION_NAMES.items()}
        # judged: tracking, and not in the instant after a relocalization
        relocs = np.asarray(st.relocalizations)
        changed = np.flatnonzero(np.diff(relocs) > 0) + 1
        settling = np.zeros(len(t), bool)
        for k in changed:
            settling |= (t >= t[k]) & (t < t[k] + SETTLE_S)
        judged = ((state == TRACKING) & ~settling)[keep]
        # told where it starts, it has its pose from the start; else from its first relocalization
        if s.localization.mode == "tracking":
            out["time_to_localize_s"] = 0.0 if state[0] == TRACKING else None
        else:
            out["time_to_localize_s"] = float(t[changed[0]]) if len(changed) else None
        out["relocalizations"] = int(relocs[-1])
        out["losses"] = int(np.count_nonzero((state[1:] == 3) & (state[:-1] != 3)))
        score = np.asarray(st.score, float)
        out["match_score_mean"] = (float(np.nanmean(score)) if np.isfinite(score).any()
                                   else None)
        out["match_score_min"] = (float(np.nanmin(score[state == TRACKING]))
                                  if np.isfinite(score[state == TRACKING]).any() else None)
        out["final_state"] = LOCALIZATION_NAMES[int(state[-1])]
    p, h = position[judged], heading[judged]
    out.update({
        "position_error_rms_m": _rms(p), "position_error_p95_m": _percentile(p, 95),
        "position_error_max_m": float(p.max()) if len(p) else None,
        "heading_error_rms_deg": _rms(h), "heading_error_p95_deg": _percentile(h, 95),
        "heading_error_max_deg": float(h.max()) if len(h) else None,
        "final_position_error_m": float(position[-1]) if len(position) else None,
        "judged_time_s": float(len(p) * (t[1] - t[0])) if len(t) > 1 else 0.0,
    })
    ekf = run.get("ekf_state")
    if ekf is not None:
        out["map_matches"] = ekf.counts["map_match"]._asdict()
    return out


def localization_line(loc: dict) -> str:
    """One line for a person: how well the estimate tracked the truth."""
    if not loc or loc.get("position_error_rms_m") is None:
        return ""
    text = (f"localization: position error RMS {100 * loc['position_error_rms_m']:.1f} cm, "
            f"p95 {100 * loc['position_error_p95_m']:.1f} cm, largest "
            f"{100 * loc['position_error_max_m']:.1f} cm; heading RMS "
            f"{loc['heading_error_rms_deg']:.2f}°")
    if loc.get("time_to_localize_s") is not None and loc.get("mode") == "global":
        text += f"; localized at {loc['time_to_localize_s']:.1f} s"
    if loc.get("losses"):
        text += f"; lost {loc['losses']} time(s), relocalized {loc['relocalizations']}"
    return text



class MatchLogger(LeafSystem):
    """Keeps every map match the localizer makes (``records``: the
    :class:`~mssr_drake.messages.PoseMeasurement` of each new ``seq``), to judge them against
    the truth afterwards (an analysis's logger, as Drake's ``VectorLogSink`` is one for
    vectors: it reads its input at its period and changes nothing in the loop)."""

    def __init__(self, *, period: float):
        LeafSystem.__init__(self)
        self.records: list[PoseMeasurement] = []
        self._input = self.DeclareAbstractInputPort("map_match", Value(PoseMeasurement()))
        self.DeclarePeriodicPublishEvent(period / 2, 0.0, self._publish)

    def _publish(self, context):
        m = self._input.Eval(context)
        if m.seq >= 0 and (not self.records or m.seq > self.records[-1].seq):
            self.records.append(m)


# ---------------------------------------------------------------------------
# The localization study

#: Each sample's systematic odometry errors: each wheel's radius and the wheel base off by a
#: uniform draw within ±ODOMETRY_ERROR_BOUND (UMBmark's class: an uncalibrated robot's tyres
#: and wheel base, Borenstein & Feng 1996, measure 1–3 %), and the EKF told that range as its
#: prior (σ = bound/√3), as a user who knows their robot's class would set it.
ODOMETRY_ERROR_BOUND = 0.02
#: A kidnap: at a time drawn in KIDNAP_TIME [s] (the robot on its way), carried to a free pose
#: KIDNAP_DISTANCE [m] away, any heading, without being told.
KIDNAP_TIME = (18.0, 30.0)
KIDNAP_DISTANCE = (5.0, 20.0)
#: The floors' thresholds: localized within 0.2 m and 5°; a pose held while tracking farther
#: than 0.5 m from the truth is a confident wrong one.
LOCALIZED_M, LOCALIZED_DEG, WRONG_M = 0.2, 5.0, 0.5
#: The two-sided 95 % interval of χ² with 1, 2 and 3 degrees of freedom.
CHI2_95 = {1: (0.000982, 5.0239), 2: (0.0506, 7.3778), 3: (0.2158, 9.3484)}
#: The errors kept per sample (at this period [s]), to pool the study's percentiles.
KEEP_PERIOD = 1.0


def localization_study(scenario, seed):
    """One navigation run between a random pair of the known map's world, with systematic
    odometry errors within ±ODOMETRY_ERROR_BOUND, tracking from the start told, or (mode
    ``global``) not told where it starts, and (``localization.study_kidnap``) kidnapped on
    the way; the localizer's figures against the truth."""
    from mssr_drake.experiments.navigation import run_navigation
    from mssr_drake.experiments.studies import _seeded, random_pair
    from mssr_drake.experiments.random_worlds import true_obstacle_grid
    from mssr_drake.scenario import Pose2d
    from mssr_drake.systems.navigation.builder import initial_grid
    from mssr_drake.systems.navigation.planner_math import dilate
    from mssr_drake.systems.station.builder import scanner_systematic_bias
    from mssr_drake.world import load_robot_geometry, load_world, resolve_world_path

    s, rng = _seeded(scenario, seed)
    e = s.sensors.encoders
    bound = ODOMETRY_ERROR_BOUND
    e.right_wheel_radius_error, e.left_wheel_radius_error, e.wheel_base_error = (
        float(v) for v in rng.uniform(-bound, bound, 3))
    s.ekf.wheel_radius_error_std = s.ekf.wheel_base_error_std = bound / math.sqrt(3)
    geometry = load_robot_geometry()
    world = load_world(resolve_world_path(s.world))
    grid = initial_grid(s)
    radius = geometry.footprint_radius + s.navigation.inflation_margin
    start, goal, shortest = random_pair(world, grid, rng, robot_radius=radius,
                                        robot_height=geometry.height)
    s.initial_pose = Pose2d(float(start[0]), float(start[1]), math.degrees(start[2]))
    s.goal_pose = Pose2d(float(goal[0]), float(goal[1]), math.degrees(goal[2]))
    kidnap = None
    if s.localization.study_kidnap:
        occupied = true_obstacle_grid(world, grid, geometry.height)
        room = ~dilate(occupied, (radius + 0.15) / grid.resolution + 0.5)
        xs, ys = grid.cell_centres()
        cells = np.argwhere(room)
        centres = np.column_stack([xs[cells[:, 1]], ys[cells[:, 0]]])
        t_k = float(rng.uniform(*KIDNAP_TIME))
        draw = rng.random(2)

        def carried(pose):
            d = np.hypot(*(centres - np.asarray(pose)[:2]).T)
            pick = np.flatnonzero((d >= KIDNAP_DISTANCE[0]) & (d <= KIDNAP_DISTANCE[1]))
            if not len(pick):
                return np.asarray(pose)
            c = centres[pick[int(draw[0] * len(pick))]]
            return np.array([c[0], c[1], -math.pi + 2 * math.pi * draw[1]])

        kidnap = (t_k, carried)
    run = run_navigation(s, kidnap=kidnap, log_matches=True)
    m = run["metrics"]
    out = sample_figures(run, bias=scanner_systematic_bias(s))
    out.update({
        "global": s.localization.mode == "global", "kidnap": s.localization.study_kidnap,
        "reached_goal": bool(m["reached_goal"]), "collisions": m["collisions"],
        "final_position_error_m": m["final_position_error_m"], "time_s": m["time_s"],
        "path_length_m": m["path_length_m"], "shortest_path_m": shortest,
        "start_x": s.initial_pose.x, "start_y": s.initial_pose.y,
        "goal_x": s.goal_pose.x, "goal_y": s.goal_pose.y,
        "right_wheel_radius_error": e.right_wheel_radius_error,
        "left_wheel_radius_error": e.left_wheel_radius_error,
        "wheel_base_error": e.wheel_base_error})
    return {"localization": out}


def _errors(run):
    """(times, position errors [m], heading errors [deg], localizer states) of the estimate
    against the truth at the estimate's times."""
    s = run["scenario"]
    t, truth = run["t"], run["truth"]
    period = 1.0 / s.sensors.encoders.rate_hz
    keep, tv, true_at = truth_at_estimate_times(t, truth, period)
    est = run["series"]["pose_estimate"][keep]
    position = np.hypot(est[:, 0] - true_at[:, 0], est[:, 1] - true_at[:, 1])
    heading = np.degrees(np.abs(wrap_angle(est[:, 2] - true_at[:, 2])))
    status = LocalizationStatus(*run["series"]["localization_status"][keep].T)
    return tv, position, heading, np.asarray(status.state, int), np.asarray(
        status.relocalizations, int)


def sample_figures(run, *, bias: float) -> dict:
    """One run's localization figures for the study (see :func:`localization_study`)."""
    s = run["scenario"]
    tv, position, heading, state, relocs = _errors(run)
    tracking = state == TRACKING
    settling = np.zeros(len(tv), bool)
    for k in np.flatnonzero(np.diff(relocs) > 0) + 1:
        settling |= (tv >= tv[k]) & (tv < tv[k] + SETTLE_S)
    kidnapped = run.get("kidnapped_at")
    out = {}
    # Between a kidnap and the localizer's noticing it the estimate is wrong and says
    # tracking: that is the detection's time (judged apart), not a confident wrong pose.
    blind = np.zeros(len(tv), bool)
    if kidnapped is not None:
        after = tv >= kidnapped
        noticed = np.flatnonzero(after & ~tracking)
        t_noticed = tv[noticed[0]] if len(noticed) else np.inf
        blind = after & (tv < t_noticed)
        relocalized = np.flatnonzero((tv >= t_noticed) & tracking & ~settling
                                     & (position < LOCALIZED_M) & (heading < LOCALIZED_DEG))
        out.update({"kidnapped_at_s": kidnapped,
                    "kidnap_detected_s": float(t_noticed - kidnapped) if len(noticed) else math.nan,
                    "kidnap_relocalized_s": (float(tv[relocalized[0]] - kidnapped)
                                             if len(relocalized) else math.nan)})
        out["kidnap_detected_in_2s"] = bool(out["kidnap_detected_s"] <= 2.0)
        out["kidnap_relocalized_in_15s"] = bool(out["kidnap_relocalized_s"] <= 15.0)
    judged = tracking & ~settling & ~blind
    p, h = position[judged], heading[judged]
    first_frame = s.scanner.sweep_start_time if s.scanner.mode != "fixed" else 0.0
    localized = np.flatnonzero(tracking & ~settling & (position < LOCALIZED_M)
                               & (heading < LOCALIZED_DEG) & (tv >= first_frame))
    t_loc = float(tv[localized[0]]) if len(localized) else math.nan
    driven = math.nan
    if len(localized):
        k = int(np.searchsorted(run["t"], t_loc, side="right"))
        driven = float(np.sum(np.hypot(*np.diff(run["truth"][:k, :2], axis=0).T)))
    keep = np.unique(np.round(tv[judged] / KEEP_PERIOD).astype(np.int64), return_index=True)[1]
    out.update({
        "position_rms_m": _rms(p), "position_p95_m": _percentile(p, 95),
        "position_max_m": float(p.max()) if len(p) else math.nan,
        "heading_rms_deg": _rms(h), "heading_max_deg": float(h.max()) if len(h) else math.nan,
        "confident_wrong": bool(np.any(p > WRONG_M)),
        "time_to_localize_s": (t_loc - first_frame) if len(localized) else math.nan,
        "driven_to_localize_m": driven,
        "localized_in_time": bool(len(localized) and (t_loc - first_frame <= 10.0
                                                      or driven <= 5.0)),
        "final_state": LOCALIZATION_NAMES[int(state[-1])],
        "losses": int(np.count_nonzero((state[1:] == 3) & (state[:-1] != 3))),
        "relocalizations": int(relocs[-1]),
        "position_errors_m": p[keep].tolist(), "heading_errors_deg": h[keep].tolist()})
    out.update(match_consistency(run, bias=bias))
    cov = run["series"].get("ekf.covariance")
    if cov is not None:
        # the EKF's pose NEES where it tracks (χ²(3) if its covariance is right)
        period = 1.0 / s.sensors.encoders.rate_hz
        keep, _, true_at = truth_at_estimate_times(run["t"], run["truth"], period)
        e = run["series"]["pose_estimate"][keep] - true_at
        e[:, 2] = wrap_angle(e[:, 2])
        P = cov[keep].reshape(-1, 3, 3)[judged]
        nees = np.einsum("ni,ni->n", e[judged], np.linalg.solve(P, e[judged][..., None])[..., 0])
        out["ekf_nees_mean"] = float(np.mean(nees)) if len(nees) else math.nan
        out["ekf_nees_inside95"] = (float(np.mean((nees >= 0.2158) & (nees <= 9.3484)))
                                    if len(nees) else math.nan)
    return out


def match_consistency(run, *, bias: float) -> dict:
    """The localizer's matches against the truth: each one's NEES (z − x − S·b)ᵀ R⁻¹ (…)
    with the true pose x at the frame's time and the scanner's true range bias b (χ² with 3
    degrees of freedom if its covariance is right), while it tracked."""
    matches = run.get("matches") or []
    t, truth = run["t"], run["truth"]
    values = []
    kidnapped = run.get("kidnapped_at")
    heading = np.unwrap(truth[:, 2])
    for m in matches:
        if kidnapped is not None and m.time >= kidnapped - 0.5:
            continue                         # (what came after is judged by the kidnap)
        x = np.array([np.interp(m.time, t, truth[:, 0]), np.interp(m.time, t, truth[:, 1]),
                      np.interp(m.time, t, heading)])
        e = np.asarray(m.pose) - x - np.asarray(m.range_bias_sensitivity) * bias
        e[2] = wrap_angle(e[2])
        # over the directions the match measures (those it leaves unconstrained say nothing)
        lam, V = np.linalg.eigh(m.covariance)
        measured = lam < 0.1 * UNCONSTRAINED
        z = (V.T @ e)[measured] / np.sqrt(lam[measured])
        if len(z):
            values.append((float(z @ z), int(len(z))))
    if not values:
        return {"matches": 0, "match_nees_per_dof": math.nan, "match_nees_inside95": math.nan}
    nees = np.array([v for v, _ in values])
    dof = np.array([k for _, k in values])
    inside = [CHI2_95[k][0] <= v <= CHI2_95[k][1] for v, k in values]
    return {"matches": int(len(values)), "match_nees_per_dof": float(nees.sum() / dof.sum()),
            "match_nees_inside95": float(np.mean(inside)),
            "match_unconstrained_share": float(np.mean(dof < 3))}


def localization_report(out, records: list[dict], summary: dict) -> list:
    """The study's pooled figures (``localization`` in the summary) and errors.png."""
    from mssr_drake.plotting import plt
    from mssr_drake.results import save_figure

    ok = [r["metrics"]["localization"] for r in records
          if r["error"] is None and "localization" in r["metrics"]]
    if not ok:
        return []
    p = np.concatenate([np.asarray(r["position_errors_m"], float) for r in ok])
    h = np.concatenate([np.asarray(r["heading_errors_deg"], float) for r in ok])
    n = len(ok)

    def share(key):
        values = [r[key] for r in ok if key in r]
        return float(np.mean(values)) if values else None

    pooled = {
        "samples": n,
        "position_rms_m": _rms(p), "position_p95_m": _percentile(p, 95),
        "position_max_m": float(max(r["position_max_m"] for r in ok
                                    if np.isfinite(r["position_max_m"])))
        if any(np.isfinite(r["position_max_m"]) for r in ok) else None,
        "heading_rms_deg": _rms(h),
        "worst_sample_position_rms_m": float(np.nanmax([r["position_rms_m"] for r in ok])),
        "confident_wrong": int(sum(r["confident_wrong"] for r in ok)),
        "reached_goal": share("reached_goal"),
        "localized_in_time": share("localized_in_time") if ok[0]["global"] else None,
        "kidnap_detected_in_2s": share("kidnap_detected_in_2s"),
        "kidnap_relocalized_in_15s": share("kidnap_relocalized_in_15s"),
        "match_nees_per_dof": float(np.nansum([r["match_nees_per_dof"] * r["matches"]
                                                for r in ok])
                                    / max(sum(r["matches"] for r in ok), 1)),
        "ekf_nees_mean": float(np.nanmean([r.get("ekf_nees_mean", math.nan) for r in ok])),
        "match_nees_inside95": float(np.nansum([r["match_nees_inside95"] * r["matches"]
                                                for r in ok])
                                     / max(sum(r["matches"] for r in ok), 1)),
        "final_states": {name: sum(r["final_state"] == name for r in ok)
                         for name in LOCALIZATION_NAMES.values()},
    }
    summary["localization"] = pooled
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    axes[0].hist(100 * p, bins=50, color="tab:blue")
    axes[0].set_xlabel("position error while tracking [cm]")
    axes[0].set_ylabel("samples (1 per second of each run)")
    axes[0].set_title(f"RMS {100 * pooled['position_rms_m']:.2f} cm, p95 "
                      f"{100 * pooled['position_p95_m']:.2f} cm over {n} runs")
    axes[1].hist(h, bins=50, color="tab:orange")
    axes[1].set_xlabel("heading error while tracking [deg]")
    axes[1].set_title(f"RMS {pooled['heading_rms_deg']:.2f}°")
    fig.suptitle("mssr montecarlo localization: the estimate against the truth")
    return [save_figure(fig, out / "errors.png")]
