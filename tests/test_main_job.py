"""The main job (``python -m tune``, budgets cut down) against a fresh evaluation of the gains it
wrote: every gain set, every metric and every mean cost of its data, recomputed here with
``wmr_gym.simulate`` and the cost functions from ``OUT/<search>/best_gains.json``; its table is
that data, formatted."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import wmr_gym
from tune.files import bound_cache
from tune.report.tables import TABLE_METRICS
from tune.studies.main_job import RATIO_COLUMNS, Budgets, run_main_job, table_text
from wmr_gym.controllers import gains_class

SCENARIOS = ("paper-origin", "paper-offset")
TORQUE_LIMIT = 0.3  # N m per wheel, the README's setting of the main job
RATIOS = {"track_ratio": ("settling_time_tracking", "minimum_time_band"),
          "cost_ratio": ("cost", "minimum_cost")}  # fmt: skip
FOLDERS = {"tuned": "{}", "tuned on paper-origin": "{}-paper-origin"}
BUDGETS = Budgets(main=20, origin=10)


@pytest.fixture(scope="module")
def main_job(tmp_path_factory):
    """(output folder, result) of one main job with 20 and 10 evaluations per search."""
    out = tmp_path_factory.mktemp("main-job")
    job = run_main_job(out=out, budgets=BUDGETS, progress=False)
    assert job.status == "complete"
    return out, job


@pytest.mark.parametrize("controller", ["backstepping", "pid"])
def test_main_job_scores_match_a_fresh_evaluation_of_the_gains_it_wrote(main_job, controller):
    out, job = main_job
    section = next(s for s in job.sections if s.controller == controller)
    cls = gains_class(controller)
    gains = {"hand-tuned": cls.paper()}
    for label, folder in FOLDERS.items():
        doc = json.loads((out / folder.format(controller) / "best_gains.json").read_text())
        assert doc["controller"] == controller
        gains[label] = cls.from_dict(doc["gains"])
        settings = json.loads((out / folder.format(controller) / "summary.json").read_text())
        assert settings["settings"]["torque_limit"] == TORQUE_LIMIT
        assert settings["settings"]["optimizer"] == "cmaes"
    # one gain set per row: the paper's and each search's best, as written to best_gains.json
    assert [(label, cls.from_dict(g)) for label, g in section.gains] == list(gains.items())

    # every gain set on both scenarios, recomputed with simulate
    assert [(label, sc) for label, sc, _ in section.rows] == [
        (label, sc) for label in gains for sc in SCENARIOS
    ]
    cached = {sc: bound_cache.cached(sc, TORQUE_LIMIT) for sc in SCENARIOS}
    fresh = {}
    for label, scenario, metrics in section.rows:
        want = wmr_gym.simulate(
            scenario, controller, gains[label], torque_limit=TORQUE_LIMIT, dt=1e-3
        ).metrics
        want["cost"] = float(wmr_gym.cost_from_metrics(want))
        fresh[label, scenario] = want
        assert metrics["diverged"] == want["diverged"]
        for name, _, _ in TABLE_METRICS:
            assert metrics[name] == pytest.approx(want[name], rel=1e-12, abs=1e-15), name
        assert metrics["peak_torque"] <= TORQUE_LIMIT
        # each ratio to the cached bound (python -m tune bound), or none without one
        for ratio, (name, kind) in RATIOS.items():
            if cached[scenario] is None:
                assert ratio not in metrics
            else:
                assert metrics[ratio] == pytest.approx(want[name] / cached[scenario][kind])

    # the mean cost over both scenarios of each gain set
    assert [label for label, _ in section.mean_costs] == list(gains)
    for label, cost in section.mean_costs:
        per_scenario = {
            name: np.array([fresh[label, sc][name] for sc in SCENARIOS])
            for name in ("itae_position", "itae_heading", "energy", "diverged")
        }
        assert cost == pytest.approx(float(wmr_gym.mean_cost(per_scenario)), rel=1e-12)


def test_the_table_shows_every_figure_of_the_data(main_job):
    """The printed table and table.md are the data formatted: each gain set's name and each
    metric as its column's format prints it, the mean costs, and each bound's line."""
    out, job = main_job
    printed, written = table_text(job), (out / "table.md").read_text()
    assert written.startswith("# Tuned vs hand-tuned gains")
    assert f"'tuned': {BUDGETS.main} evaluations" in printed
    for section in job.sections:
        block = written.split(f"## {section.controller}\n\n```\n")[1].split("```")[0]
        assert f"== {section.controller} ==\n{block.strip()}\n" in printed + "\n"
        for label, scenario, metrics in section.rows:
            line = next(
                row
                for row in block.splitlines()
                if re.split(r"\s{2,}", row)[:2]
                in ([label, scenario], [label, f"{scenario} (diverged)"])
            )
            for key, _, fmt in (*TABLE_METRICS, *RATIO_COLUMNS):
                if metrics.get(key) is not None:
                    assert fmt.format(metrics[key]) in line, (label, scenario, key)
        costs = ", ".join(f"{label} {cost:.4g}" for label, cost in section.mean_costs)
        assert f"mean cost over paper-origin and paper-offset: {costs}" in block
        for scenario, doc in job.bounds.items():
            if doc is None:
                assert f"--scenario {scenario}" in block
            else:
                assert f"minimum cost {doc['minimum_cost']:.4g}" in block
