"""The committed baselines under results/rl/: each model, loaded and rolled out again through the
one evaluation path, reproduces the metrics that ``python -m tune rl compare`` listed for it in
results/rl/metrics.json (the numbers results/rl/README.md quotes)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

import wmr_gym  # noqa: E402
from tune.rl.policy import policy_from_files  # noqa: E402
from wmr_gym.policies import run_policy  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results" / "rl"
DOC = json.loads((RESULTS / "metrics.json").read_text())
CHECKED_VARIANTS = 3  # of the held-out variants, per model (all named scenarios are checked)


@pytest.mark.parametrize(
    ("name", "key", "mode"),
    [
        ("torque policy", "torque", "torque"),
        ("gains policy", "gains", "gains"),
        ("warm-started gains policy", "gains_warm", "gains"),
    ],
)
def test_committed_model_reproduces_its_listed_metrics(name, key, mode):
    settings = DOC["settings"]
    row = DOC["rows"][name]
    policy, doc = policy_from_files(ROOT / settings[key])
    assert doc["env"] == mode and doc["eval_kwargs"]["torque_limit"] == settings["torque_limit"]
    for scenario, listed in row["scenarios"].items():
        metrics = run_policy(policy, scenario, doc["controller"], **doc["eval_kwargs"]).metrics
        assert metrics.keys() == listed.keys()
        for name, value in listed.items():
            assert metrics[name] == pytest.approx(value, rel=1e-6, abs=1e-9), (scenario, name)
    held_out = wmr_gym.ScenarioSet(settings["scenario_set"], "held_out", settings["set_seed"])
    per_variant = row["held_out"]["per_variant"]
    for i in range(CHECKED_VARIANTS):
        metrics = run_policy(
            policy, held_out.variant(i), doc["controller"], **doc["eval_kwargs"]
        ).metrics
        for name, values in per_variant.items():
            assert metrics[name] == pytest.approx(values[i], rel=1e-6, abs=1e-9), (i, name)


def test_listed_fixed_gains_rows_are_the_tuned_and_paper_gains_through_the_same_path():
    from wmr_gym.policies import FixedGains

    settings = DOC["settings"]
    tuned = json.loads((ROOT / settings["tuned_gains"]).read_text())["gains"]
    for name, gains in (("tuned gains", tuned), ("paper gains", None)):
        g = (
            wmr_gym.BacksteppingGains.paper()
            if gains is None
            else wmr_gym.BacksteppingGains(**gains)
        )
        listed = DOC["rows"][name]["scenarios"]["paper-origin"]
        expected = wmr_gym.simulate(
            "paper-origin", "backstepping", g, torque_limit=settings["torque_limit"]
        ).metrics
        for metric, value in expected.items():
            assert listed[metric] == pytest.approx(value, rel=1e-9, abs=1e-12), (name, metric)
        assert FixedGains(g).gains == g


def test_tuned_gains_held_out_scores_equal_the_tuners_own():
    """The number the gains policy must beat, as the tuner scored it (``rollout_many`` on the
    same held-out variants) and as ``rl compare`` scored it (``run_policy``)."""
    settings = DOC["settings"]
    summary = json.loads((ROOT / settings["tuned_gains"]).with_name("summary.json").read_text())
    tuner = summary["held_out"]["robust"]
    listed = DOC["rows"]["tuned gains"]["held_out"]
    assert summary["settings"]["scenario_set"]["seed"] == settings["set_seed"]
    assert tuner["variants"] == listed["variants"] == settings["held_out"]
    for stat in ("median", "p95"):
        for metric in ("itae_position", "final_position_error"):
            assert listed[stat][metric] == pytest.approx(tuner[stat][metric], rel=1e-9), (
                stat,
                metric,
            )
