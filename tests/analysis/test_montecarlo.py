import csv
import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from mssr_drake.analysis import montecarlo
from mssr_drake.analysis.montecarlo import (
    local_executor,
    mean_and_ci,
    nees_consistency,
    run_study,
    sample_seeds,
)
from mssr_drake.cli import main
from mssr_drake.experiments.studies import STUDIES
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


def test_montecarlo_command(tmp_path, capsys):
    code = main(["montecarlo", "ekf", "--runs", "2", "--workers", "2", "--seed", "5", "--quiet",
                 "--out", str(tmp_path), "--set", SHORT[0]])
    assert code == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["succeeded"] == 2 and summary["failures"] == []
    fused = summary["configs"]["odometry+compass+lrf+camera"]
    assert set(fused["rmse_position_m"]) == {"n", "mean", "std", "ci95"}
    assert "consistency" in summary
    rows = list(csv.DictReader((tmp_path / "samples.csv").open()))
    assert len(rows) == 2 * 4 and {r["seed"] for r in rows} == {str(s) for s in sample_seeds(5, 2)}
    for png in summary["figures"]:
        assert (tmp_path / png).read_bytes().startswith(b"\x89PNG")
    nees = list(csv.DictReader((tmp_path / "nees.csv").open()))
    t = np.array([float(r["t"]) for r in nees])
    assert len(nees) == summary["consistency"]["time_steps"] and np.all(np.diff(t) > 0)
    out = capsys.readouterr().out.splitlines()      # the short summary, not the JSON
    assert out[0].startswith("montecarlo ekf: 2 of 2 samples ran (0 failed)")
    assert out[-1].startswith(f"results in {tmp_path}")


def test_dask_address_that_does_not_answer(tmp_path, capsys):
    pytest.importorskip("distributed")
    code = main(["montecarlo", "ekf", "--runs", "1", "--dask", "tcp://127.0.0.1:9", "--quiet",
                 "--out", str(tmp_path)])
    assert code == 2 and "cannot connect" in capsys.readouterr().err


def test_one_sample_reruns_alone_from_its_seed(tmp_path, local_two):
    seed = local_two[1]["seed"]
    assert main(["montecarlo", "ekf", "--rerun", str(seed), "--out", str(tmp_path),
                 "--set", SHORT[0]]) == 0
    rows = [r for r in csv.DictReader((tmp_path / "samples.csv").open())]
    for row in rows:
        expected = local_two[1]["metrics"][row["configuration"]]
        assert float(row["rmse_position_m"]) == expected["rmse_position_m"]


def test_random_pairs_lie_in_free_space_with_a_path_between():
    """navigation --world: each pair at least PAIR_DISTANCE apart, the robot clear of every
    obstacle at both (room to turn in place), a path between on the true geometry, the
    same pair for the same seed."""
    from mssr_drake.experiments.navigation import fit_map_to_world
    from mssr_drake.experiments.studies import PAIR_DISTANCE, random_pair
    from mssr_drake.systems.navigation.builder import initial_grid
    from mssr_drake.world import (
        ClearanceChecker,
        load_robot_geometry,
        load_world,
        resolve_world_path,
    )

    scenario = load_scenario(scenario_name="montecarlo_navigation", scenario_text=["world: lab"])
    fit_map_to_world(scenario)
    world, geometry = load_world(resolve_world_path("lab")), load_robot_geometry()
    checker = ClearanceChecker(resolve_world_path("lab"))
    grid = initial_grid(scenario)
    radius = geometry.footprint_radius + scenario.navigation.inflation_margin
    pairs = [random_pair(world, grid, np.random.default_rng(seed), robot_radius=radius,
                         robot_height=geometry.height) for seed in range(4)]
    again = random_pair(world, grid, np.random.default_rng(0), robot_radius=radius,
                        robot_height=geometry.height)
    np.testing.assert_array_equal(again[0], pairs[0][0])
    for start, goal, shortest in pairs:
        assert np.hypot(*(goal[:2] - start[:2])) >= PAIR_DISTANCE
        assert shortest >= np.hypot(*(goal[:2] - start[:2])) - 0.1
        for pose in (start, goal):
            for heading in np.radians(np.arange(0, 360, 30)):
                assert checker.clearance([pose[0], pose[1], heading])[0] > 0


def test_montecarlo_navigation_in_a_world(tmp_path, capsys):
    out = tmp_path / "mc"
    assert main(["montecarlo", "navigation", "--world", "lab", "--runs", "1", "--workers", "1",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["succeeded"] == 1
    (record,) = [json.loads(line) for line in (out / "samples.jsonl").read_text().splitlines()
                 if line.strip() and "metrics" in line]
    m = record["metrics"]["navigation"]
    assert m["path_exists"] and m["straight_m"] >= 5.0 and "start_x" in m
    assert "study_pairs: true" in (out / "scenario.yaml").read_text()
    assert main(["montecarlo", "ekf", "--world", "lab", "--out", str(tmp_path / "e")]) == 2
    assert main(["montecarlo", "navigation", "--resume", str(out), "--world", "lab"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "--world is for the navigation and localization studies" in err[-2] \
        and "--world" in err[-1]
