"""``python -m tune benchmark``: the quick version's structure, the bound's ordering, and the
committed table's deterministic rows against a fresh evaluation."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

import wmr_gym
from tune.commands import main
from tune.search.pareto import knee_index
from tune.studies.benchmark import plan, rows, scoring, tables
from wmr_gym.controllers import CONTROLLERS

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "results" / "benchmark.csv"


def read_csv(path: Path) -> tuple[list[str], list[dict]]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames), list(reader)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """The quick benchmark, every row's search at tiny budgets (about a minute: -m slow)."""
    out = tmp_path_factory.mktemp("benchmark")
    assert main(["benchmark", "--quick", "--out", str(out), "--no-progress"]) == 0
    return out


@pytest.mark.slow
def test_the_quick_benchmark_writes_its_table_csv_and_figures(quick):
    header, lines = read_csv(quick / "benchmark.csv")
    assert tuple(header) == tables.CSV_COLUMNS
    assert header[:4] == ["row", "controller", "scenario", "torque_limit"]
    assert header[4 : 4 + len(wmr_gym.kernel.METRIC_NAMES)] == list(wmr_gym.kernel.METRIC_NAMES)
    keys = list(dict.fromkeys(line["row"] for line in lines))
    for expected in ("backstepping-paper", "pid-paper", "pid-pole-placement"):
        assert expected in keys
    for controller in CONTROLLERS:
        for optimizer in plan.OPTIMIZERS:
            assert f"{controller}-{optimizer}" in keys
        assert f"{controller}-nsga2-knee" in keys and f"{controller}-robust" in keys
    for key in keys:
        mine = {(line["scenario"], line["torque_limit"]) for line in lines if line["row"] == key}
        want = {(c.scenario, repr(c.torque_limit)) for c in plan.LIMITED if key != "bound"}
        assert want <= mine or key == "bound", key
    # the paper's rows also without a limit (empty torque_limit)
    unlimited = {line["row"] for line in lines if line["torque_limit"] == ""}
    assert {"backstepping-paper", "pid-paper", "pid-pole-placement"} <= unlimited
    for line in lines:
        for name in header[4:]:
            if line[name] != "":
                assert math.isfinite(float(line[name])), (line["row"], name)
    text = (quick / "benchmark.md").read_text()
    assert "## Headline (0.3 N m per wheel)" in text and "--quick" in text
    for c in (*plan.LIMITED, *plan.UNLIMITED):
        assert f"## {c.label}" in text
    figs = quick / "figures" / "benchmark"
    names = {p.name for p in figs.glob("*.png")}
    for scenario in plan.TRAJECTORY_SCENARIOS:
        assert f"{scenario}_path.png" in names
        assert {f"{scenario}_{q}.png" for q in ("errors", "velocity_errors", "torques")} <= names
    assert {"pareto.png", "convergence.png", "mismatch.png"} <= names
    assert all((figs / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in names)


@pytest.mark.slow
def test_no_row_of_the_quick_benchmark_is_below_the_bound(quick):
    _, lines = read_csv(quick / "benchmark.csv")
    ratios = [
        (line["row"], line["scenario"], float(line[name]))
        for line in lines
        for name in ("settling_ratio_to_bound", "cost_ratio_to_bound")
        if line[name] != "" and line["row"] != "bound"
    ]
    below = [r for r in ratios if r[2] < 1.0]
    assert not below, below


def test_the_paper_rows_and_the_bound_give_the_table_csv_and_ratios(tmp_path):
    """The default suite's share of the benchmark: the rows that need no search, scored on
    every column by the benchmark's own path, written as its CSV and table (the quick run
    above does every row, with -m slow)."""
    table_rows = rows.paper_rows()
    scores = {
        row.key: scoring.score_gains_row(row, (*plan.LIMITED, *plan.UNLIMITED), held_out=2)
        for row in table_rows
    }
    bound, _ = rows.bound_row()
    if bound is not None:
        table_rows.append(bound)
        scores[bound.key] = scoring.score_bound_row(bound)
        for mine in scores.values():
            scoring.with_ratios(mine, scores[bound.key])
    tables.write_benchmark_csv(tmp_path / "benchmark.csv", table_rows, scores)
    header, lines = read_csv(tmp_path / "benchmark.csv")
    assert tuple(header) == tables.CSV_COLUMNS
    assert {line["row"] for line in lines} == {row.key for row in table_rows}
    for line in lines:
        for name in header[4:]:
            if line[name] != "":
                assert math.isfinite(float(line[name])), (line["row"], name)
        for name in ("settling_ratio_to_bound", "cost_ratio_to_bound"):
            if line[name] != "" and line["row"] != "bound":
                assert float(line[name]) >= 1.0, (line["row"], line["scenario"], name)
    text = tables.headline(table_rows, scores)
    assert text.count("\n") == len(table_rows) + 1  # header, rule, one line per row
    for row in table_rows:
        assert f"| {row.label} |" in text


def test_the_knee_is_the_front_point_farthest_from_the_chord():
    # a convex front in log space with its elbow at (10, 10)
    front = np.array([[1.0, 1000.0], [3.0, 100.0], [10.0, 10.0], [100.0, 3.0], [1000.0, 1.0]])
    assert knee_index(front) == 2


@pytest.mark.skipif(not COMMITTED.exists(), reason="no committed benchmark yet")
def test_the_committed_deterministic_rows_match_a_fresh_evaluation():
    """Every figure of the paper's and the pole-placement rows in results/benchmark.csv."""
    _, lines = read_csv(COMMITTED)
    paper = {r.key: r for r in rows.paper_rows()}
    checked = 0
    for line in lines:
        row = paper.get(line["row"])
        if row is None or "held-out" in line["scenario"]:
            continue
        limit = None if line["torque_limit"] == "" else float(line["torque_limit"])
        m = wmr_gym.simulate(line["scenario"], row.controller, row.gains[0], torque_limit=limit)
        for name, value in m.metrics.items():
            assert float(line[name]) == pytest.approx(float(value), rel=1e-9, abs=1e-12), name
        assert float(line["cost"]) == pytest.approx(wmr_gym.cost_from_metrics(m.metrics), rel=1e-9)
        checked += 1
    assert checked == len(paper) * (len(plan.SHAPES) * 2)


def test_a_torque_policy_replayed_through_the_kernel_is_the_episode_it_was_scored_on():
    """The trajectory figures show a torque policy's run as its torques replayed through
    replay_torques: the same run, so the same metrics as the env's episode."""
    pytest.importorskip("stable_baselines3")
    from tune.studies.benchmark import scoring

    found, _ = rows.policy_rows()
    torque = [r for r in found if r.source["mode"] == "torque"]
    if not torque:
        pytest.skip("no committed torque policy")
    replayed = scoring.policy_trajectories(torque[0])
    scores = scoring.score_policy_row(torque[0], held_out=1)
    for scenario, traj in replayed.items():
        want = scores[plan.Column(scenario, 0.3)].metrics
        for name, value in traj.metrics.items():
            assert float(value) == pytest.approx(want[name], rel=1e-9, abs=1e-12), name


def test_each_knee_seed_is_the_knee_of_that_seed_searched_alone():
    """The knee rows run their seeds' NSGA-II searches in lockstep; each seed's knee is the one
    of the same search run alone (its own front and knee_index), in seed order."""
    from tune.search.loop import run_search
    from tune.search.pareto import non_dominated
    from tune.search.sweep_spec import expand
    from tune.studies.optimizers import optimizer_sweep

    sizes = plan.Sizes(seeds=2, budget=20, nsga2_budget=20, robust={}, held_out=1, sweep=1)
    found = rows.knee_rows(sizes, executor=None, progress=False)
    assert [r.key for r in found] == [f"{c}-nsga2-knee" for c in CONTROLLERS]
    for row in found:
        assert len(row.gains) == 2 and "median of 2 seeds" in row.label
        for seed in range(2):
            (cell,) = expand(optimizer_sweep([row.controller], ["nsga2"], [seed], 20))
            archive = run_search(cell.config, None, progress=False).state.archive
            front = non_dominated(archive["objectives"])
            pick = front[knee_index(archive["objectives"][front])]
            assert list(row.gains[seed].values()) == archive["gains"][pick].tolist()
        assert row.gains[0] != row.gains[1]  # two seeds, two searches


def test_the_schedule_row_scores_the_committed_schedule_as_rl_compare_does():
    """The error schedule's row (no extra needed) is scored in the gains env at the paper's
    limit: its paper-origin metrics are those `rl compare` committed for it."""
    import json

    row = rows.schedule_row()
    assert row is not None and row.kind == "policy" and row.controller == "backstepping"
    scores = scoring.score_policy_row(row, held_out=1)
    committed = json.loads((ROOT / "results" / "rl" / "metrics.json").read_text())
    want = committed["rows"]["error schedule"]["scenarios"]["paper-origin"]
    got = scores[plan.Column("paper-origin", 0.3)].metrics
    for name in ("itae_position", "final_position_error", "energy"):
        assert got[name] == pytest.approx(want[name], rel=1e-9), name


def test_the_mismatch_figure_is_drawn_on_the_robust_searches_robot_and_limit(tmp_path):
    """The benchmark's report stage: robust rows carry their search's config, from which the
    mismatch sweep takes its robot and limit (this call broke once when the sweep's signature
    changed and only the slow quick-benchmark test ran it)."""
    from tune.studies.benchmark import figures
    from tune.studies.benchmark.run import figures_sweeps

    def runner(cells):
        return [
            {"best_gains": wmr_gym.BacksteppingGains.paper().to_dict()
             if c.params["controller"] == "backstepping" else wmr_gym.PIDGains.paper().to_dict(),
             "history": [], "seconds": 0.0}
            for c in cells
        ]  # fmt: skip

    sizes = plan.Sizes(
        seeds=1, budget=10, nsga2_budget=10, robust={"variants": 2, "budget": 10}, held_out=1,
        sweep=2,
    )  # fmt: skip
    robust, nominal = rows.robust_rows(sizes, runner)
    sweeps = {
        c: figures_sweeps(c, nominal[c], next(r for r in robust if r.controller == c), sizes)
        for c in CONTROLLERS
    }
    path = tmp_path / "mismatch.png"
    figures.plot_mismatch(path, sweeps, robust[0].extra["config"].limit_text())
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
