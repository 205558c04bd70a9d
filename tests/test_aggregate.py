"""Aggregating several scenarios' costs without one scenario drowning the others
(``--aggregate {mean,normalized,worst}``): the aggregate against its definition computed here
from the per-run costs, the references (the cached bound, else the start gains' cost, else a
given one) against the cache file and a rollout of their own, the refusals (exit 2, one line,
the scenario named, nothing written), the record in summary.json and the checkpoint, resume bit
for bit, the sweep key, and the front study's non-dominated set."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

import tune
import wmr_gym
from tune.commands import main
from tune.errors import SettingError
from tune.search.settings import SearchConfig
from tune.search.sweep_spec import expand
from tune.studies import aggregate as study
from wmr_gym import CostWeights
from wmr_gym.cost import aggregate_cost, check_references, cost_from_metrics, mean_cost

ROOT = Path(__file__).resolve().parents[1]
BOUNDS = ROOT / "results" / "bounds"


@pytest.fixture(autouse=True)
def at_root(monkeypatch):
    """The bound cache is read relative to the working folder, as on the command line."""
    monkeypatch.chdir(ROOT)


def one_line_error(capsys, fragment: str) -> str:
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and captured.err.startswith("error: "), captured.err
    assert fragment in captured.err, captured.err
    return captured.err


def bound_cost(name: str) -> float:
    return json.loads((BOUNDS / f"{name}-0.3Nm.json").read_text())["minimum_cost"]


def metrics(itae: np.ndarray, diverged: np.ndarray | None = None) -> dict:
    """Metrics whose per-run cost is ``itae`` (position weight 1, the others 0)."""
    itae = np.asarray(itae, dtype=float)
    return {
        "itae_position": itae,
        "itae_heading": np.zeros_like(itae),
        "energy": np.zeros_like(itae),
        "diverged": np.zeros(itae.shape, bool) if diverged is None else np.asarray(diverged),
    }


WEIGHTS = CostWeights(position=1.0, heading=0.0, energy=0.0)


# --- the aggregate itself -------------------------------------------------------------------------


def test_aggregates_follow_their_definitions():
    costs = np.array([[2e-4, 3.0], [8e-4, 2.8], [4e-4, 5.4]])
    refs = [4e-4, 2.7]
    m = metrics(costs)
    np.testing.assert_array_equal(aggregate_cost(m, WEIGHTS, "mean"), mean_cost(m, WEIGHTS))
    ratios = costs / np.array(refs)
    np.testing.assert_allclose(aggregate_cost(m, WEIGHTS, "normalized", refs), ratios.mean(1))
    np.testing.assert_allclose(aggregate_cost(m, WEIGHTS, "worst", refs), ratios.max(1))
    # the mean ranks by paper-offset alone; the ratios see paper-origin too
    assert np.argmin(aggregate_cost(m, WEIGHTS, "mean")) == 1
    assert np.argmin(aggregate_cost(m, WEIGHTS, "worst", refs)) == 0


@pytest.mark.parametrize("aggregate", ["normalized", "worst"])
def test_a_diverged_candidate_costs_more_than_any_capped_one(aggregate):
    w = CostWeights(position=1.0, heading=0.0, energy=0.0, diverged_penalty=10.0)
    refs = [1e-3, 1.0]
    capped = metrics([[1e9, 1e9]])  # both runs at the cap: the largest ratios a run can have
    diverged = metrics([[1e-6, 1e-6]], diverged=[[True, False]])
    worst_capped = aggregate_cost(capped, w, aggregate, refs)[0]
    ceiling = w.cap / min(refs)  # no capped run's ratio exceeds it
    assert worst_capped == pytest.approx(ceiling if aggregate == "worst" else (ceiling + w.cap) / 2)
    assert aggregate_cost(diverged, w, aggregate, refs)[0] > ceiling
    everywhere = metrics([[1e-6, 1e-6]], diverged=[[True, True]])
    assert (
        aggregate_cost(everywhere, w, aggregate, refs)[0]
        > aggregate_cost(diverged, w, aggregate, refs)[0]
    )


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, True, "1"])
def test_a_reference_must_be_a_finite_positive_number(bad):
    with pytest.raises(ValueError, match="'paper-offset'"):
        check_references([1.0, bad], ["paper-origin", "paper-offset"])


def test_references_one_per_scenario_and_the_aggregate_is_named():
    with pytest.raises(ValueError, match="1 reference costs for 2 scenarios"):
        check_references([1.0], ["a", "b"])
    with pytest.raises(ValueError, match="'median'"):
        aggregate_cost(metrics([[1.0]]), WEIGHTS, "median", [1.0])
    with pytest.raises(ValueError, match="needs the scenarios' reference costs"):
        aggregate_cost(metrics([[1.0]]), WEIGHTS, "worst")


# --- the references ---------------------------------------------------------------------------------


def test_references_are_the_cached_bounds_at_the_search_limit():
    config = SearchConfig(controller="backstepping", aggregate="worst")
    assert config.reference_records == {
        name: {"source": "bound", "value": bound_cost(name)}
        for name in ("paper-origin", "paper-offset")
    }
    doc = config.settings()
    assert doc["aggregate"] == "worst" and doc["references"] == config.reference_records


def start_cost(controller: str, scenario: str, torque_limit, weights=None) -> float:
    """The start (paper) gains' cost from a rollout of this test's own."""
    gains = wmr_gym.controllers.gains_class(controller).paper()
    m = wmr_gym.rollout(scenario, controller, gains.to_array(), torque_limit=torque_limit)
    assert not np.any(m["diverged"])
    return float(np.ravel(cost_from_metrics(m, weights))[0])


def test_without_a_bound_the_reference_is_the_start_gains_cost():
    # no bound is cached at 0.5 N m; the bound's weights differ from these
    config = SearchConfig(controller="backstepping", aggregate="normalized", torque_limit=0.5)
    for name in ("paper-origin", "paper-offset"):
        record = config.reference_records[name]
        assert record["source"] == "start"
        assert record["value"] == pytest.approx(start_cost("backstepping", name, 0.5), rel=1e-12)
    weights = CostWeights(energy=0.5)
    config = SearchConfig(controller="backstepping", aggregate="worst", weights=weights)
    record = config.reference_records["paper-origin"]
    assert record["source"] == "start"
    expected = start_cost("backstepping", "paper-origin", 0.3, weights)
    assert record["value"] == pytest.approx(expected, rel=1e-12)


def test_given_references_are_used_and_checked():
    config = SearchConfig(controller="pid", aggregate="worst", references={"paper-origin": 1e-3})
    assert config.reference_records["paper-origin"] == {"source": "given", "value": 1e-3}
    assert config.reference_records["paper-offset"]["source"] == "bound"
    with pytest.raises(SettingError, match="'paper-origin'"):
        SearchConfig(controller="pid", aggregate="worst", references={"paper-origin": 0.0})
    with pytest.raises(SettingError, match="'circle', which is not a scenario of the search"):
        SearchConfig(controller="pid", aggregate="worst", references={"circle": 1.0})
    with pytest.raises(SettingError, match="references go with aggregate normalized or worst"):
        SearchConfig(controller="pid", references={"paper-origin": 1.0})
    with pytest.raises(SettingError, match="scenario set"):
        SearchConfig(controller="pid", scenario_set="realistic", variants=2, aggregate="worst")


def test_the_mean_records_nothing_new():
    """Searches by the mean keep the settings record of before, so earlier checkpoints resume."""
    doc = SearchConfig(controller="backstepping").settings()
    assert "aggregate" not in doc and "references" not in doc


# --- the command line --------------------------------------------------------------------------


def test_a_start_that_diverges_is_no_reference(tmp_path, capsys):
    """The paper's PID without a torque limit diverges on paper-offset, and no bound exists
    without a limit: exit 2 naming the scenario, nothing written."""
    out = tmp_path / "out"
    argv = ["tune", "--controller", "pid", "--aggregate", "worst", "--torque-limit", "none",
            "--budget", "20", "--out", str(out)]  # fmt: skip
    assert main(argv) == 2
    one_line_error(capsys, "scenario 'paper-offset' (start) is not finite")
    assert not out.exists()


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["tune", "--controller", "pid", "--aggregate", "minimax"], "invalid choice: 'minimax'"),
        (["--aggregate", "sum"], "invalid choice: 'sum'"),
        (["benchmark", "--aggregate", "max", "--quick"], "invalid choice: 'max'"),
        (
            ["--aggregate", "worst", "evaluate", "--controller", "pid"],
            "--aggregate before 'evaluate' is the main job's",
        ),
    ],
)
def test_an_unknown_aggregate_is_one_line(argv, fragment, capsys, tmp_path):
    assert main(argv) == 2
    one_line_error(capsys, fragment)


def test_tune_by_the_worst_ratio_records_and_prints_the_ratios(tmp_path, capsys):
    out = tmp_path / "worst"
    argv = ["tune", "--controller", "backstepping", "--aggregate", "worst", "--budget", "30",
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "cost / ref" in printed and "(bound)" in printed
    summary = json.loads((out / "summary.json").read_text())
    refs = summary["settings"]["references"]
    for key in ("best", "hand_tuned"):
        scenarios = summary[key]["metrics"]["scenarios"]
        ratios = [scenarios[n]["cost"] / refs[n]["value"] for n in scenarios]
        assert [scenarios[n]["ratio"] for n in scenarios] == pytest.approx(ratios, rel=1e-12)
        assert summary[key]["metrics"]["cost"] == pytest.approx(max(ratios), rel=1e-12)


def test_a_ratio_search_resumes_bit_for_bit(tmp_path):
    settings = dict(controller="pid", budget=40, aggregate="normalized", torque_limit=0.5)
    whole = tune.run(out=tmp_path / "whole", **settings)
    stops = iter([False, True])
    cut = tune.run(out=tmp_path / "cut", should_stop=lambda state: next(stops, False), **settings)
    assert cut.status == "interrupted"
    resumed = tune.run(out=tmp_path / "cut", resume=True, **settings)
    assert resumed.best_gains == whole.best_gains
    assert resumed.summary["best"]["metrics"] == whole.summary["best"]["metrics"]


def test_the_sweep_takes_an_aggregate_key(tmp_path):
    cells = expand({"controller": "pid", "aggregate": ["mean", "worst"], "budget": 20})
    assert [c.config.aggregate for c in cells] == ["mean", "worst"]
    assert "aggregate" not in expand({"controller": "pid", "budget": 20})[0].params
    with pytest.raises(
        ValueError, match=r"cell \(.*aggregate median.*\): aggregate must be one of"
    ):
        expand({"controller": "pid", "aggregate": "median", "budget": 20})


# --- the front study ------------------------------------------------------------------------------


def test_the_front_is_the_non_dominated_points():
    f = study.Front("pid")
    for label, ratios in [
        ("a", (1.0, 9.0)),
        ("b", (2.0, 2.0)),
        ("c", (3.0, 3.0)),
        ("d", (9.0, 1.1)),
    ]:
        f.points.append(study.Point(label, "minimax", {}, ratios))
    assert [p.label for p in f.front()] == ["a", "b", "d"]


def test_the_study_runs_and_writes_its_report(tmp_path, capsys):
    out = tmp_path / "results"
    assert main(["aggregate", "--budget", "20", "--out", str(out), "--no-progress"]) == 0
    doc = json.loads((out / "aggregate.json").read_text())
    for controller in ("backstepping", "pid"):
        points = doc[controller]
        paper = next(p for p in points if p["label"] == "paper's gains")
        # the paper's gains, scored here, against the same ratio computed from a rollout
        for name in ("paper-origin", "paper-offset"):
            expected = start_cost(controller, name, 0.3) / bound_cost(name)
            assert paper["ratios"][name] == pytest.approx(expected, rel=1e-12)
        assert all(min(p["ratios"].values()) >= 1.0 for p in points)  # the bound is a lower limit
    report = (out / "aggregate.md").read_text()
    assert "python -m tune aggregate --budget 20" in report
    assert (out / "figures" / "aggregate.png").stat().st_size > 0


def test_the_readme_table_is_the_committed_study():
    """The README's aggregate table quotes results/aggregate.json, to the digits shown."""
    doc = json.loads((ROOT / "results" / "aggregate.json").read_text())
    readme = (ROOT / "README.md").read_text()
    for aggregate in ("mean", "normalized", "worst"):
        cells = []
        for name in ("paper-origin", "paper-offset"):
            values = []
            for controller in ("backstepping", "pid"):
                point = next(p for p in doc[controller] if p["label"] == f"--aggregate {aggregate}")
                values.append(f"{point['ratios'][name]:.3g}x")
            cells.append(" / ".join(values))
        row = next(
            line for line in readme.splitlines() if line.startswith(f"| `--aggregate {aggregate}`")
        )
        assert row.split("|")[2:4] == [f" {c} " for c in cells], row
