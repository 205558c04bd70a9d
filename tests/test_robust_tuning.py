"""Robust tuning: the risk-aggregated objective over scenario-set variants, the held-out scores
in summary.json, and the robustness report's smoke run."""

from __future__ import annotations

import json

import numpy as np
import pytest

import wmr_gym
from tune.commands import main
from tune.search.held_out import held_out_scores
from tune.search.objective import Objective
from tune.search.settings import SearchConfig
from wmr_gym import ScenarioSet
from wmr_gym.cost import risk_cost


def test_the_objective_over_variants_is_the_risk_cost_of_one_batched_rollout():
    variants = ScenarioSet("realistic", "train", 0).draw(6)
    objective = Objective("pid", variants, torque_limit=0.3, risk="cvar:0.5")
    x = np.random.default_rng(0).uniform(-0.5, 0.5, size=(3, objective.n_free))
    ev = objective.evaluate(x)
    metrics = wmr_gym.rollout_many(variants, "pid", objective.gains(x), torque_limit=0.3)
    np.testing.assert_array_equal(ev.cost, risk_cost(metrics, risk="cvar:0.5"))
    assert np.all(ev.cost >= np.mean(ev.scenario_cost, axis=1))  # the tail is worse than the mean


def test_held_out_scores_count_divergences_and_take_percentiles_of_the_rest():
    config = SearchConfig(
        controller="backstepping", optimizer="cmaes", scenarios=(), torque_limit=None,
        budget=10, popsize=10, seed=0, start={}, scenario_set="mismatch-20",
    )  # fmt: skip
    unstable = {"k1": 300.0, "k2": 300.0, "k3": 300.0, "k4": 1000.0, "k5": 1000.0}
    paper = wmr_gym.BacksteppingGains.paper().to_dict()
    scores = held_out_scores(config, {"paper": paper, "unstable": unstable}, n=12)
    variants = ScenarioSet("mismatch-20", "held_out", 0).draw(12)
    assert set(scores) == {"paper", "unstable"} and scores["paper"]["variants"] == 12
    rows = np.array([list(paper.values()), list(unstable.values())])
    direct = wmr_gym.rollout_many(variants, "backstepping", rows)
    for i, label in enumerate(("paper", "unstable")):
        kept = ~direct["diverged"][i]
        itae = direct["itae_position"][i][kept]
        assert scores[label]["diverged"] == int((~kept).sum())
        if itae.size:
            assert scores[label]["median"]["itae_position"] == pytest.approx(np.median(itae))
            assert scores[label]["p95"]["itae_position"] == pytest.approx(np.percentile(itae, 95))
    cost = wmr_gym.cost_from_metrics(direct)
    assert scores["unstable"]["p95"]["cost"] == pytest.approx(np.percentile(cost[1], 95))


def test_tune_with_a_scenario_set_writes_held_out_scores(tmp_path):
    gains = tmp_path / "nominal.json"
    gains.write_text(json.dumps({"controller": "pid", "gains": wmr_gym.PIDGains.paper().to_dict()}))
    out = tmp_path / "robust"
    code = main(
        ["tune", "--controller", "pid", "--scenario-set", "realistic", "--variants", "3",
         "--budget", "20", "--risk", "cvar:0.34", "--held-out", "5", "--nominal-gains",
         str(gains), "--out", str(out), "--no-progress"]
    )  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["scenario_set"] == {
        "name": "realistic", "split": "train", "variants": 3, "seed": 0, "risk": "cvar:0.34",
    }  # fmt: skip
    held = summary["held_out"]
    assert set(held) == {"robust", "nominal", "paper"}
    for entry in held.values():
        assert set(entry) == {"gains", "variants", "diverged", "median", "p95"}
        assert entry["variants"] == 5 and entry["median"]["cost"] <= entry["p95"]["cost"]
    assert held["nominal"]["gains"] == held["paper"]["gains"]  # the file given was the paper's


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--risk", "cvar:2"], r"--risk must be 'mean' or 'cvar:A' with 0 < A <= 1, got 'cvar:2'"),
        (["--variants", "0"], r"--variants must be an integer in \[1, 100000\], got 0"),
        (["--scenario", "circle"], r"--scenario and --scenario-set exclude each other"),
    ],
)  # fmt: skip
def test_bad_robust_tuning_arguments_exit_2_with_one_line(tmp_path, capsys, extra, message):
    args = [
        "tune",
        "--controller",
        "pid",
        "--scenario-set",
        "nominal",
        "--out",
        str(tmp_path / "x"),
    ]
    assert main([*args, *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and __import__("re").search(message, err)
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--risk", "cvar:0.5"], "--risk goes with --scenario-set, which is not given"),
        (["--held-out", "3", "--variants", "4"], "--variants, --held-out go with --scenario-set"),
        (["--set-seed", "0"], "--set-seed goes with --scenario-set"),
        (["--nominal-gains", "x.json"], "--nominal-gains goes with --scenario-set"),
    ],
)
def test_scenario_set_options_without_a_scenario_set_are_refused(tmp_path, capsys, extra, message):
    out = tmp_path / "x"
    assert main(["tune", "--controller", "pid", *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not out.exists()


def test_the_robustness_report_quick_run_writes_its_tables_and_figures(tmp_path):
    assert main(["robustness", "--quick", "--out", str(tmp_path), "--no-progress"]) == 0
    text = (tmp_path / "robustness.md").read_text()
    for controller in ("backstepping", "pid"):
        assert f"## {controller}" in text
    assert text.count("| robust | realistic |") == 2
    assert (tmp_path / "figures" / "robustness_mismatch.png").stat().st_size > 1000
    doc = json.loads((tmp_path / "robustness.json").read_text())
    assert set(doc["pid"]["held_out"]) == {"nominal", "mismatch-20", "realistic"}


def test_the_findings_say_which_gains_are_lower_as_the_numbers_do():
    """Each controller's finding in the committed robustness.md names the p95 ITAE figures of
    robustness.json and draws the conclusion they give (the text once said "the order flips"
    whatever the figures were)."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "results"
    text = (root / "robustness.md").read_text()
    doc = json.loads((root / "robustness.json").read_text())
    for controller in ("backstepping", "pid"):
        (line,) = [x for x in text.splitlines() if x.startswith(f"- {controller}: on the ideal")]
        held = doc[controller]["held_out"]
        real_r = held["realistic"]["robust"]["p95"]["itae_position"]
        real_n = held["realistic"]["nominal"]["p95"]["itae_position"]
        ideal_r = held["nominal"]["robust"]["p95"]["itae_position"]
        ideal_n = held["nominal"]["nominal"]["p95"]["itae_position"]
        assert f"robust {real_r:.4g} against nominal {real_n:.4g}" in line
        want = "lower" if real_r < real_n else "higher"
        ratio = max(real_r, real_n) / min(real_r, real_n)
        assert f"nominal {real_n:.4g} ({ratio:.2f}x {want})" in line
        flips = real_r < real_n and ideal_n < ideal_r
        assert ("the order flips" in line) == flips, line
