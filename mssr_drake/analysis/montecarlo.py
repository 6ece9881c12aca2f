"""The Monte Carlo engine: one Drake simulation per sample, in worker processes.

A study is a pure, module-level function ``sample(scenario, seed) -> {configuration:
{metric: value}}`` (the studies are :mod:`mssr_drake.experiments.studies`) and the
reductions here (mean and confidence interval, the NEES consistency test). Every sample's
seed is drawn from the study's seed by numpy's
``SeedSequence``, so a study's results are a function of (scenario, runs,
seed) only — whatever the number of workers or the backend — and any sample
can be rerun alone from the seed in its row of ``samples.csv``.

The runner takes any ``concurrent.futures.Executor``: a local process pool
(the default; no server needed), or a Dask distributed client's executor
(``--dask tcp://host:port``). A sample that raises is recorded with its error
and seed, and the study goes on. Drake's own ``MonteCarloSimulation`` has no
parallelism in Python, and threads are slower than one process (docs/architecture.md, conventions).
"""

import csv
import io
import json
import math
import multiprocessing
import os
import time
import traceback
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from pathlib import Path
from statistics import NormalDist

import numpy as np

from mssr_drake.errors import MssrError
from mssr_drake.inputs import InputError, read_text, shortened
from mssr_drake.progress import ProgressBar, progress_shown, raise_if_stop_requested
from mssr_drake.results import save_figure, write_bytes_atomic, write_json, write_text_atomic
from mssr_drake.scenario import scenario_from_text, scenario_to_text

#: The most samples a study may have (--runs, and a resumed study's header): 10⁶ samples of
#: the shortest study take a day on 100 cores; 10¹² would not fit the seeds in memory.
MAX_RUNS = 1_000_000
#: The study's seed (a SeedSequence's entropy) lies in [0, MAX_SEED]; a sample's seed (its
#: stream's first 32-bit word, as samples.csv gives it) in [0, 2³² − 1].
MAX_SEED = 2**63 - 1
MAX_SAMPLE_SEED = 2**32 - 1


def sample_seeds(seed: int, runs: int) -> list[int]:
    """The seeds of a study's samples (independent streams from one SeedSequence)."""
    return [int(s.generate_state(1, np.uint32)[0])
            for s in np.random.SeedSequence(seed).spawn(runs)]


def run_sample(sample, scenario_text: str, index: int, seed: int) -> dict:
    """One sample in a worker: ``sample(scenario, seed)``'s metrics per configuration, or its
    error. (``sample`` travels to the worker by name: a module-level function.)"""
    start = time.perf_counter()
    try:
        metrics = sample(scenario_from_text(scenario_text), seed)
        return {"index": index, "seed": seed, "metrics": metrics, "error": None,
                "wall_s": time.perf_counter() - start}
    except Exception as e:  # recorded, and the study goes on
        return {"index": index, "seed": seed, "metrics": None,
                "error": f"{type(e).__name__}: {e}",
                "traceback": traceback.format_exc(limit=5), "wall_s": time.perf_counter() - start}


#: What a worker needs imported before its first sample (pydrake, the diagram, the studies,
#: the compiled kernels: :mod:`mssr_drake.experiments.worker_start`): the fork server imports it
#: once, and every worker forked from it starts with it.
WORKER_PRELOAD = ("mssr_drake.experiments.worker_start",)


def _start_method() -> str:
    """Workers are forked from a fork server (a clean single-threaded process that imported
    WORKER_PRELOAD once) where the platform has one (Linux, macOS), else spawned (each a
    fresh interpreter that imports pydrake itself: 1–3 s each, a tenth of a short study)."""
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


def start_worker_server(*, preload_main: bool = True) -> None:
    """Starts the fork server now, its imports (WORKER_PRELOAD) in the background, so that
    they are done while the study's own set-up runs (the command calls this first); a later
    :func:`local_executor` forks its workers from it at once. ``preload_main``: the fork
    server imports ``__main__`` too, as a spawned worker would (a script's own sample
    function); the ``mssr`` command's studies are all in WORKER_PRELOAD. Idempotent; nothing
    on a platform without fork servers."""
    if _start_method() != "forkserver":
        return
    from multiprocessing import forkserver

    main = ["__main__"] if preload_main else []
    multiprocessing.set_forkserver_preload(main + list(WORKER_PRELOAD))
    forkserver.ensure_running()


def _worker_ignores_sigint():
    """Ctrl-C reaches the whole process group: the study's parent handles it (it stops the
    workers itself), so a worker does not die mid-sample on its own. A parent killed alone
    (SIGKILL, SIGHUP: it cannot stop them) is noticed at once — the end of the pipe the
    worker was started through, which the parent holds (multiprocessing's parent
    sentinel), closes — and the worker exits (it ran on for minutes, and kept the resource
    tracker with it; forked from the fork server, it would keep that too)."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = multiprocessing.parent_process()

    def watch_parent():
        parent.join()                   # (returns when the parent is gone)
        os._exit(1)

    if parent is not None:
        threading.Thread(target=watch_parent, name="mssr-parent-watch", daemon=True).start()


def local_executor(workers: int) -> Executor:
    """A process pool of ``workers`` processes: forked from the fork server
    (:func:`start_worker_server`, started here if it is not yet), or spawned where there is
    none. Either kind exits when the study's process is gone (:func:`_worker_ignores_sigint`),
    and the fork server when its workers and the study's process are."""
    method = _start_method()
    if method == "forkserver":
        start_worker_server()
    return ProcessPoolExecutor(max_workers=workers,
                               mp_context=multiprocessing.get_context(method),
                               initializer=_worker_ignores_sigint)


class StudyInterrupted(KeyboardInterrupt):
    """A study stopped by Ctrl-C or SIGTERM: ``records`` are the samples that finished (in
    index order), ``cause`` the interrupt itself (a KeyboardInterrupt, or the command's
    SIGTERM subclass of it)."""

    def __init__(self, records: list[dict], cause: BaseException):
        super().__init__(f"interrupted after {len(records)} samples")
        self.records, self.cause = records, cause


def stop_executor(executor: Executor, *, timeout: float = 2.0) -> None:
    """Stops ``executor`` now: the queued samples cancelled, a process pool's workers
    terminated (and reaped within ``timeout``), a Dask executor's futures cancelled."""
    processes = list((getattr(executor, "_processes", None) or {}).values())
    try:
        executor.shutdown(wait=False, cancel_futures=True)
    except TypeError:                          # Dask's ClientExecutor: wait=False cancels
        executor.shutdown(wait=False)
    for process in processes:
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + timeout
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()


def run_study(sample, scenario, *, runs: int, seed: int, executor: Executor,
              progress: bool | None = None, label: str | None = None, done=(),
              on_record=None) -> list[dict]:
    """Runs ``runs`` samples of ``sample`` (a module-level function ``(scenario, seed) ->
    dict``) on ``executor``; returns their records in index order. ``label`` names the
    study on the progress bar, drawn when ``progress`` is True (None: as
    :func:`mssr_drake.progress.show_progress` says).

    ``done`` are records of this study that finished before (a resumed study): their
    samples are not run again. ``on_record(record)`` is called as each sample finishes (to
    keep it on disk). Ctrl-C or SIGTERM (a KeyboardInterrupt) stops the study within
    moments: the queued samples are cancelled, the workers stopped, and
    :class:`StudyInterrupted` carries the records that finished."""
    seeds = sample_seeds(seed, runs)
    text = scenario_to_text(scenario)
    label = label or getattr(sample, "__name__", "study")
    if progress is None:
        progress = progress_shown()
    records = sorted(done, key=lambda r: r["index"])
    finished = {r["index"] for r in records}
    bar = ProgressBar(runs, label=f"montecarlo {label}", unit="samples") if progress else None
    failed = sum(r["error"] is not None for r in records)
    futures = {}
    try:
        for i, s in enumerate(seeds):
            if i not in finished:
                futures[executor.submit(run_sample, sample, text, i, s)] = (i, s)
        if bar:
            bar.update(len(records))
        for future in as_completed(futures):
            try:
                record = future.result()
            except Exception as e:  # the worker itself died (a crash, out of memory, a lost node)
                index, sample_seed = futures[future]
                record = {"index": index, "seed": sample_seed, "metrics": None, "wall_s": None,
                          "error": f"the worker running it failed: {type(e).__name__}: {e}"}
            records.append(record)
            failed += record["error"] is not None
            if on_record is not None:
                on_record(record)
            raise_if_stop_requested()     # a Ctrl-C that a callback swallowed
            if bar:
                bar.update(len(records), note=f"{failed} failed" if failed else "")
    except KeyboardInterrupt as cause:
        for future in futures:
            future.cancel()
        stop_executor(executor)
        if bar:
            bar.close(f"interrupted after {len(records)} samples")
        raise StudyInterrupted(sorted(records, key=lambda r: r["index"]), cause) from None
    finally:                      # (an interrupted study ends its bar's line too)
        if bar:
            bar.close()
    return sorted(records, key=lambda r: r["index"])


class RecordLog:
    """``samples.jsonl``: the study's parameters, then each finished sample's record as one
    JSON line, appended (and flushed) as it finishes, so that a study stopped in any way
    can be resumed from its folder. Floats round-trip exactly (NaN included)."""

    NAME = "samples.jsonl"

    def __init__(self, folder: Path, *, study: str, runs: int, seed: int):
        self.path = Path(folder) / self.NAME
        self.header = {"study": study, "runs": runs, "seed": seed}
        fresh = not self.path.exists()
        self._file = open(self.path, "a", encoding="utf-8")
        if fresh:
            self._write(self.header)

    def _write(self, value) -> None:
        self._file.write(json.dumps(value) + "\n")
        self._file.flush()

    def append(self, record: dict) -> None:
        self._write(record)

    def close(self) -> None:
        self._file.close()

    @staticmethod
    def read(folder: Path) -> tuple[dict, list[dict]]:
        """(the header, the records) of a study folder, each checked: the header's study,
        runs (1 … MAX_RUNS) and seed (0 … MAX_SEED), each record's index (one of the runs',
        once), its seed (the one the study's seed gives that index), its metrics or error.
        A torn last line (a kill mid-write) is left out: that sample runs again. Anything
        else damaged refuses the folder (:class:`StudyFolderError`, the line and why),
        rather than resuming on half of it."""
        path = Path(folder) / RecordLog.NAME
        if not path.exists():
            raise StudyFolderError(f"{folder}: no {RecordLog.NAME} (not a study's folder)")
        try:
            text = read_text(path, what="the study's record log", max_bytes=1 << 31)
        except InputError as e:
            raise StudyFolderError(str(e)) from None
        lines = text.split("\n")
        torn_allowed = not text.endswith("\n")      # (the last line, if it has no newline)
        if lines and lines[-1] == "":
            lines.pop()
        try:
            header = json.loads(lines[0]) if lines else None
        except ValueError:
            header = None
        header_problem = _header_problem(header)
        if header_problem:
            raise StudyFolderError(f"{path}:1: not a study's record log: {header_problem}")
        seeds = sample_seeds(header["seed"], header["runs"])
        records = {}
        for number, line in enumerate(lines[1:], start=2):
            try:
                record = json.loads(line)
            except ValueError:
                if number == len(lines) and torn_allowed:
                    continue                  # cut short by a kill: that sample runs again
                raise StudyFolderError(f"{path}:{number}: not a JSON record (the log is "
                                       "damaged)") from None
            problem = _record_problem(record, header["runs"], seeds)
            if problem:
                raise StudyFolderError(f"{path}:{number}: {problem}")
            index = record["index"]
            if index in records and records[index] != record:
                raise StudyFolderError(f"{path}:{number}: sample {index} recorded twice, "
                                       "differently")
            records[index] = record
        return header, [records[i] for i in sorted(records)]


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _shown(value) -> str:
    """A value of a record log for a message, as the log writes it (a line at most)."""
    return shortened(json.dumps(value, default=str), 40)


def _header_problem(header) -> str | None:
    """Why ``header`` is not a record log's first line (None if it is one)."""
    if not isinstance(header, dict) or set(header) != {"study", "runs", "seed"}:
        return "its first line is not {study, runs, seed}"
    if not isinstance(header["study"], str):
        return f"study {_shown(header['study'])} is not a name"
    if not _is_int(header["runs"]) or not 1 <= header["runs"] <= MAX_RUNS:
        return f"runs {_shown(header['runs'])} is not a whole number in 1 … {MAX_RUNS}"
    if not _is_int(header["seed"]) or not 0 <= header["seed"] <= MAX_SEED:
        return f"seed {_shown(header['seed'])} is not a whole number in 0 … {MAX_SEED}"
    return None


def _record_problem(record, runs: int, seeds: list[int]) -> str | None:
    """Why ``record`` is not one of the study's samples (None if it is)."""
    if not isinstance(record, dict) or not {"index", "seed", "metrics", "error"} <= set(record):
        return "not a sample's record (index, seed, metrics, error)"
    index = record["index"]
    if not _is_int(index) or not 0 <= index < runs:
        return f"index {_shown(index)} is not one of the study's {runs} samples"
    if record["seed"] != seeds[index] or not _is_int(record["seed"]):
        return (f"sample {index}'s seed {_shown(record['seed'])} is not the study's "
                f"({seeds[index]})")
    error, metrics = record["error"], record["metrics"]
    if error is not None and not isinstance(error, str):
        return f"sample {index}'s error is not a message"
    if (error is None) == (metrics is None):
        return f"sample {index} must have metrics or an error (one of them)"
    if metrics is not None and not (isinstance(metrics, dict) and all(
            isinstance(k, str) and isinstance(v, dict) for k, v in metrics.items())):
        return f"sample {index}'s metrics are not {{configuration: {{metric: value}}}}"
    return None


class StudyFolderError(MssrError, ValueError):
    """A folder that cannot be resumed: no record log, or another study's."""


def mean_and_ci(values, confidence: float = 0.95) -> dict:
    """Mean, standard deviation and the normal-approximation confidence interval of the mean."""
    values = np.asarray([v for v in values if v is not None and np.isfinite(v)], float)
    n = values.size
    if n == 0:
        return {"n": 0, "mean": None, "std": None, "ci95": [None, None]}
    mean = float(values.mean())
    std = float(values.std(ddof=1)) if n > 1 else 0.0
    z = NormalDist().inv_cdf(0.5 + confidence / 2)
    half = z * std / math.sqrt(n) if n > 1 else 0.0
    return {"n": int(n), "mean": mean, "std": std, "ci95": [mean - half, mean + half]}


def summarize(records: list[dict]) -> dict:
    """Per configuration and metric: mean, std and 95% CI over the samples that ran."""
    ok = [r for r in records if r["error"] is None]
    configs = {}
    for r in ok:
        for config, metrics in r["metrics"].items():
            for metric, value in metrics.items():
                if isinstance(value, (int, float)):   # a flag (bool) counts as 0 or 1
                    configs.setdefault(config, {}).setdefault(metric, []).append(float(value))
    return {config: {metric: mean_and_ci(values) for metric, values in metrics.items()}
            for config, metrics in configs.items()}


def write_samples_csv(path: Path, records: list[dict]) -> Path:
    """samples.csv: one row per (sample, configuration), with the sample's seed."""
    metric_names = sorted({m for r in records if r["metrics"] for c in r["metrics"].values()
                           for m, v in c.items() if isinstance(v, (int, float))})
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["index", "seed", "configuration", *metric_names, "error"])
    for r in records:
        if r["error"] is not None:
            writer.writerow([r["index"], r["seed"], "", *[""] * len(metric_names), r["error"]])
            continue
        for config, metrics in r["metrics"].items():
            writer.writerow([r["index"], r["seed"], config,
                             *[repr(float(metrics[m])) if m in metrics and
                               isinstance(metrics[m], (int, float)) else "" for m in metric_names],
                             ""])
    return write_bytes_atomic(path, buffer.getvalue().encode())


#: Metric-name endings and the units they stand for (the axis labels of the figures).
_UNITS = (("_mps", "m/s"), ("_radps", "rad/s"), ("_deg", "deg"), ("_m", "m"), ("_s", "s"))


def metric_label(metric: str) -> str:
    """``final_position_error_m`` -> ``final position error [m]``."""
    for suffix, unit in _UNITS:
        if metric.endswith(suffix):
            return f"{metric[:-len(suffix)].replace('_', ' ')} [{unit}]"
    return f"{metric.replace('_', ' ')} [-]"


def distribution_panels(records: list[dict], settings=()) -> list[tuple[str, str, dict]]:
    """What :func:`plot_distributions` draws: per metric (sorted), ``"rate"`` for a flag
    (true/false in every sample) or ``"box"`` for a number, and the finite values of each
    configuration that has any. ``settings`` (metrics that set a configuration, like a
    noise level) and metrics with no finite value anywhere are left out."""
    ok = [r for r in records if r["error"] is None]
    configs = list(dict.fromkeys(c for r in ok for c in r["metrics"]))
    metrics = sorted({m for r in ok for c in r["metrics"].values() for m in c} - set(settings))
    panels = []
    for metric in metrics:
        values = {}
        for config in configs:
            vs = [v for v in (r["metrics"].get(config, {}).get(metric) for r in ok)
                  if isinstance(v, (bool, int, float)) and math.isfinite(float(v))]
            if vs:
                values[config] = vs
        if values:
            flag = all(isinstance(v, bool) for vs in values.values() for v in vs)
            panels.append((metric, "rate" if flag else "box", values))
    return panels


def plot_distributions(records: list[dict], path: Path, *, title: str,
                       settings=()) -> Path:
    """distributions.png: :func:`distributions_figure`, saved to ``path``."""
    return save_figure(distributions_figure(records, title=title, settings=settings), path)


def distributions_figure(records: list[dict], *, title: str, settings=()):
    """A grid of one panel per metric (:func:`distribution_panels`): a flag's rate per
    configuration as bars with its 95% interval, a number's distribution as a box per
    configuration with the samples over it, each labelled by its configuration."""
    from mssr_drake.plotting import plt

    panels = distribution_panels(records, settings)
    if not panels:
        fig, ax = plt.subplots()
        ax.text(0.5, 0.5, "no sample succeeded" if all(r["error"] for r in records)
                else "no metric to draw", ha="center")
        ax.set_axis_off()
        fig.suptitle(title)
        return fig
    columns = min(3, len(panels))
    rows = math.ceil(len(panels) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(5.2 * columns, 3.6 * rows), squeeze=False)
    every = list(dict.fromkeys(c for _, _, values in panels for c in values))
    colors = {config: f"C{k % 10}" for k, config in enumerate(every)}
    for ax, (metric, kind, values) in zip(axes.flat, panels):
        names = list(values)
        if kind == "rate":     # bars with their interval, not a histogram of 0s and 1s
            stats = [mean_and_ci([float(v) for v in values[c]]) for c in names]
            means = [st["mean"] for st in stats]
            errors = [[st["mean"] - max(st["ci95"][0], 0.0) for st in stats],
                      [min(st["ci95"][1], 1.0) - st["mean"] for st in stats]]
            ax.bar(range(len(names)), means, yerr=errors, capsize=4,
                   color=[colors[c] for c in names])
            ax.set_ylim(0, 1.05)
            ax.set_ylabel("rate over the samples [-]")
            ax.set_title(f"{metric.replace('_', ' ')} (mean, 95% CI)", fontsize=9)
        else:                  # a box per configuration, the samples over it
            data = [np.asarray(values[c], float) for c in names]
            ax.boxplot(data, positions=range(len(names)), widths=0.5, showfliers=False)
            jitter = np.random.default_rng(0)        # (only where the dots are drawn)
            for k, (config, vs) in enumerate(zip(names, data)):
                ax.plot(k + jitter.uniform(-0.15, 0.15, len(vs)), vs, ".", ms=4, alpha=0.6,
                        color=colors[config])
            ax.set_ylabel(metric_label(metric))
            fewest, most = min(map(len, data)), max(map(len, data))
            count = f"{fewest}" if fewest == most else f"{fewest}-{most}"
            ax.set_title(f"{metric.replace('_', ' ')} ({count} samples)", fontsize=9)
        # (after the boxes: boxplot sets its own ticks, 1 … n, over any given before)
        ax.set_xticks(range(len(names)), names, rotation=20, ha="right", fontsize=7)
        ax.set_xlabel("configuration", fontsize=8)
        ax.grid(True, alpha=0.3)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    text = fig.suptitle(title)
    # (the panels below the title: tight_layout alone lets a tall grid's top row under it)
    below = text.get_window_extent(fig.canvas.get_renderer()).y0 / fig.bbox.height
    fig.tight_layout(rect=(0, 0, 1, below - 0.08 / fig.get_figheight()))
    return fig


def chi2_quantile(p: float, dof: float) -> float:
    """The χ² quantile by Wilson–Hilferty (accurate for the large dof of NEES tests)."""
    z = NormalDist().inv_cdf(p)
    return dof * (1 - 2 / (9 * dof) + z * math.sqrt(2 / (9 * dof))) ** 3


def nees_consistency(records: list[dict], config: str, *, dim: int = 3) -> dict | None:
    """The average NEES over the samples at each time step, against its two-sided 95% band.

    With M samples, M·ε̄ₖ ~ χ²(dim·M) if the filter is consistent; the band is
    [χ²₀.₀₂₅(dim M)/M, χ²₀.₉₇₅(dim M)/M], and a consistent filter's ε̄ₖ lies in it
    at about 95% of the steps (the verdict asks 90%: the steps are correlated).
    """
    series = [r["metrics"][config]["nees_series"] for r in records
              if r["error"] is None and "nees_series" in r["metrics"].get(config, {})]
    if not series:
        return None
    n = min(len(x) for x in series)
    M = len(series)
    anees = np.mean([x[:n] for x in series], axis=0)
    lo, hi = chi2_quantile(0.025, dim * M) / M, chi2_quantile(0.975, dim * M) / M
    mean = float(np.mean(anees))
    inside = float(np.mean((anees >= lo) & (anees <= hi)))
    return {"samples": M, "time_steps": int(n), "average_nees": mean, "band95": [lo, hi],
            "fraction_of_steps_inside_band": inside,
            "fraction_below_band": float(np.mean(anees < lo)),
            "fraction_above_band": float(np.mean(anees > hi)),
            # consistent: the per-step average NEES inside its band about 95% of the time
            "consistent": bool(inside >= 0.9),
            "anees_series": anees.tolist()}


def write_study(out: Path, study_name: str, records: list[dict], *, runs: int, seed: int,
                backend: str, workers, wall_s: float, report=None, settings=(),
                interrupted: bool = False, diagram_svg: str | None = None) -> dict:
    """samples.csv, summary.json and distributions.png of a finished study; ``report(out,
    records, summary)``, if given, adds the study's own figures (their paths) and keys;
    ``settings`` are metrics that set a configuration (left out of the figure);
    ``diagram_svg``: a sample's diagram drawn, written as diagram.svg. An
    ``interrupted`` study's files hold the samples that finished (``"interrupted": true``;
    ``succeeded`` counts those that ran without an error)."""
    out.mkdir(parents=True, exist_ok=True)
    write_samples_csv(out / "samples.csv", records)
    failures = [{"index": r["index"], "seed": r["seed"], "error": r["error"]}
                for r in records if r["error"] is not None]
    summary = {"study": study_name, "runs": runs, "seed": seed, "backend": backend,
               "workers": workers, "wall_time_s": wall_s,
               "samples_per_second": len(records) / wall_s if wall_s > 0 else None,
               "interrupted": interrupted, "samples_done": len(records),
               "succeeded": len(records) - len(failures), "failures": failures,
               "configs": summarize(records)}
    figures = [plot_distributions(records, out / "distributions.png",
                                  title=f"mssr montecarlo {study_name}: {runs} samples",
                                  settings=settings)]
    if report is not None:
        figures += report(out, records, summary)
    summary["figures"] = [p.name for p in figures]
    if diagram_svg is not None:
        write_text_atomic(out / "diagram.svg", diagram_svg)
        summary["diagram"] = "diagram.svg"
    write_json(out / "summary.json", summary)
    return summary
