"""Localization on a known map, measured: a run's figures against the truth
(docs/localization.md; the ``localization`` Monte Carlo study is in
:mod:`~mssr_drake.experiments.studies`).

:func:`localization_metrics` reduces one navigation run's logs to what ``summary.json``'s
``localization`` holds: the estimate's position and heading errors against the truth at the
estimate's own times (RMS, p95, the largest) while the localizer tracks, the time it took to
localize, the time in each of its states, its relocalizations and losses, and how the EKF took
its matches.
"""

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem

from mssr_drake.experiments.localization import truth_at_estimate_times
from mssr_drake.messages import LOCALIZATION_NAMES, TRACKING, LocalizationStatus, PoseMeasurement
from mssr_drake.numeric import wrap_angle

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

