import csv
import json
import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from mssr_drake.analysis import montecarlo
from mssr_drake.analysis.montecarlo import (
    distribution_panels,
    distributions_figure,
    local_executor,
    mean_and_ci,
    nees_consistency,
    plot_distributions,
    run_study,
    sample_seeds,
)
from mssr_drake.cli import main
from mssr_drake.experiments.studies import STUDIES
from mssr_drake.plotting import plt
from mssr_drake.scenario import load_scenario

EKF = STUDIES["ekf"].sample

SHORT = ["simulation_duration: 3.0"]


def test_seeds_are_a_function_of_the_study_seed():
    assert sample_seeds(7, 5) == sample_seeds(7, 5)
    assert sample_seeds(7, 5)[:3] == sample_seeds(7, 3)     # adding runs keeps the first ones
    assert len(set(sample_seeds(7, 100))) == 100
    assert sample_seeds(7, 3) != sample_seeds(8, 3)


def test_mean_and_confidence_interval():
    r = mean_and_ci([1.0, 2.0, 3.0, 4.0])
    assert r["n"] == 4 and r["mean"] == 2.5
    assert r["std"] == pytest.approx(np.std([1, 2, 3, 4], ddof=1))
    half = 1.959964 * r["std"] / 2
    assert r["ci95"] == pytest.approx([2.5 - half, 2.5 + half], abs=1e-5)
    assert mean_and_ci([None, float("nan")])["n"] == 0


def _flaky(scenario, seed):
    if seed % 2:
        raise RuntimeError(f"odd seed {seed}")
    return {"only": {"value": float(seed % 1000)}}


def test_a_failing_sample_is_recorded_and_the_study_goes_on(monkeypatch):
    # In-process (threads), so that the scenario need not be read back.
    monkeypatch.setattr(montecarlo, "scenario_from_text", lambda text: None)
    with ThreadPoolExecutor(2) as executor:
        records = run_study(_flaky, load_scenario(), runs=12, seed=3, executor=executor,
                            progress=False)
    seeds = sample_seeds(3, 12)
    assert [r["seed"] for r in records] == seeds
    for r in records:
        if r["seed"] % 2:
            assert r["metrics"] is None and f"odd seed {r['seed']}" in r["error"]
        else:
            assert r["error"] is None and r["metrics"]["only"]["value"] == r["seed"] % 1000
    assert any(r["error"] for r in records) and any(not r["error"] for r in records)


def _metrics(records):
    return [(r["seed"], r["metrics"]) for r in records]


@pytest.fixture(scope="module")
def ekf_scenario():
    return load_scenario(scenario_name="montecarlo_ekf", scenario_text=SHORT)


@pytest.fixture(scope="module")
def local_two(ekf_scenario):
    with local_executor(2) as executor:
        return run_study(EKF, ekf_scenario, runs=3, seed=11, executor=executor, progress=False)


def test_same_results_whatever_the_number_of_workers(ekf_scenario, local_two):
    assert all(r["error"] is None for r in local_two)
    with local_executor(1) as executor:
        one = run_study(EKF, ekf_scenario, runs=3, seed=11, executor=executor, progress=False)
    assert _metrics(one) == _metrics(local_two)
    assert len({json.dumps(m, sort_keys=True) for _, m in _metrics(one)}) == 3  # samples differ


def test_same_results_on_a_dask_cluster(ekf_scenario, local_two):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            on_dask = run_study(EKF, ekf_scenario, runs=3, seed=11,
                                executor=client.get_executor(), progress=False)
    assert _metrics(on_dask) == _metrics(local_two)


def test_nees_consistency_band():
    records = [{"error": None, "metrics": {"c": {"nees_series": [3.0] * 10}}} for _ in range(20)]
    r = nees_consistency(records, "c")
    assert r["samples"] == 20 and r["band95"][0] < 3.0 < r["band95"][1] and r["consistent"]
    low = [{"error": None, "metrics": {"c": {"nees_series": [1.0] * 10}}} for _ in range(20)]
    assert not nees_consistency(low, "c")["consistent"]
    # χ²₀.₉₇₅(60)/20 = 4.17 and χ²₀.₀₂₅(60)/20 = 2.02 (tables)
    assert r["band95"] == pytest.approx([2.02, 4.17], abs=0.01)


def test_fused_filter_is_consistent():
    """The fused EKF's average NEES over seeded samples of the study's route (20 s of it)
    stays near its 3 degrees of freedom: neither the inflated pessimism nor the
    overconfidence of an unmodelled systematic error."""
    scenario = load_scenario(scenario_name="montecarlo_ekf",
                             scenario_text=["simulation_duration: 20.0"])
    with local_executor(2) as executor:
        records = run_study(EKF, scenario, runs=6, seed=11, executor=executor, progress=False)
    r = nees_consistency(records, "odometry+compass+lrf+camera")
    assert r["samples"] == 6
    assert 2.4 < r["average_nees"] < 3.6, r["average_nees"]
    assert r["fraction_of_steps_inside_band"] >= 0.85 and r["consistent"]


def test_one_sample_reruns_alone_from_its_seed(tmp_path, local_two):
    seed = local_two[1]["seed"]
    assert main(["montecarlo", "ekf", "--rerun", str(seed), "--out", str(tmp_path),
                 "--set", SHORT[0]]) == 0
    rows = [r for r in csv.DictReader((tmp_path / "samples.csv").open())]
    for row in rows:
        expected = local_two[1]["metrics"][row["configuration"]]
        assert float(row["rmse_position_m"]) == expected["rmse_position_m"]


def _records(rows):
    return [{"index": i, "seed": 10 + i, "error": None, "metrics": m} for i, m in enumerate(rows)]


def test_flags_are_rates_numbers_are_boxes_and_settings_are_left_out(tmp_path):
    records = _records([{"A": {"reached_goal": True, "collisions": 0, "noise_level": 0.1,
                               "path_ratio": math.nan, "series": [1.0, 2.0]},
                         "B": {"reached_goal": False, "collisions": 2, "noise_level": 0.2,
                               "path_ratio": math.nan}}] * 3)
    records.append({"index": 3, "seed": 13, "error": "ValueError: boom", "metrics": None})
    panels = {m: (kind, values) for m, kind, values in
              distribution_panels(records, settings=("noise_level",))}
    # A flag that is always true in one configuration and always false in the other is
    # the result that matters: a rate, not a setting.
    assert panels["reached_goal"] == ("rate", {"A": [True] * 3, "B": [False] * 3})
    assert panels["collisions"] == ("box", {"A": [0] * 3, "B": [2] * 3})
    assert "noise_level" not in panels          # declared a setting
    assert "path_ratio" not in panels           # no finite value anywhere
    assert "series" not in panels               # a list, not a number
    assert plot_distributions(records, tmp_path / "d.png", title="t").read_bytes()[:4] == \
        b"\x89PNG"
    # every panel, bars and boxes alike, labelled by the configurations (boxplot resets the
    # ticks it is given before it: the box panels said 1, 2)
    fig = distributions_figure(records, title="t", settings=("noise_level",))
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(shown) == 2
    for ax in shown:
        assert [t.get_text() for t in ax.get_xticklabels()] == ["A", "B"], ax.get_title()
    plt.close(fig)
    failed = [{"index": 0, "seed": 1, "error": "x", "metrics": None}]
    assert distribution_panels(failed) == []
    assert plot_distributions(failed, tmp_path / "f.png", title="t").is_file()
