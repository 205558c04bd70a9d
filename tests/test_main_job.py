"""The main job's table (``python -m tune``, budgets cut down) against a fresh evaluation of the
gains it wrote: every gains row, every metric cell and every mean cost, recomputed here with
``wmr_gym.simulate`` and the cost functions from ``results/latest/<search>/best_gains.json``."""

from __future__ import annotations

import contextlib
import io
import json
import re

import numpy as np
import pytest

import wmr_gym
from tune import bound, main_job
from wmr_gym.controllers import gains_class

SCENARIOS = ("paper-origin", "paper-offset")
TORQUE_LIMIT = 0.3  # N m per wheel, the README's setting of the main job
# column header -> (metric, absolute tolerance of the printed rounding or None for 4 digits)
COLUMNS = {
    "settle track [s]": ("settling_time_tracking", 5e-4),
    "settle vel [s]": ("settling_time_velocity", 5e-4),
    "peak tau [N m]": ("peak_torque", 5e-4),
    "ITAE pos [m s^2]": ("itae_position", None),
    "ITAE head [rad s^2]": ("itae_heading", None),
    "energy [N^2 m^2 s]": ("energy", None),
    "cost": ("cost", None),
}
RATIOS = {
    "track / bound": ("settling_time_tracking", "minimum_time_band"),
    "cost / bound": ("cost", "minimum_cost"),
}
FOLDERS = {"tuned": "{}", "tuned on paper-origin": "{}-paper-origin"}


def cells(line: str) -> list[str]:
    return re.split(r"\s{2,}", line.strip())


def tables(block: str):
    """(gains header, gains rows, metrics header, metrics rows, mean-cost line, bound lines) of
    one section."""
    gains_part, metrics_part = block.strip().split("\n\n")
    gains_lines = gains_part.splitlines()
    lines = metrics_part.splitlines()
    mean = next(i for i, line in enumerate(lines) if line.startswith("mean cost"))
    return (
        cells(gains_lines[0]),
        [cells(line) for line in gains_lines[2:]],
        cells(lines[0]),
        [cells(line) for line in lines[2:mean]],
        lines[mean],
        lines[mean + 1 :],
    )


def assert_printed(text: str, value: float, abs_tol: float | None) -> None:
    """``text`` is ``value`` rounded as printed: to ``abs_tol`` or to 4 significant digits."""
    if abs_tol is None:
        assert float(text) == pytest.approx(value, rel=5.01e-4, abs=1e-300), (text, value)
    else:
        assert float(text) == pytest.approx(value, abs=abs_tol * 1.01), (text, value)


@pytest.fixture(scope="module")
def main_job_output(tmp_path_factory):
    """(output folder, printed text) of one main job with 20 and 10 evaluations per search."""
    out = tmp_path_factory.mktemp("main-job")
    printed = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(printed):
        mp.setattr(main_job, "MAIN_BUDGET", 20)
        mp.setattr(main_job, "ORIGIN_BUDGET", 10)
        status = main_job.run_main_job(out=out, progress=False)
    assert status == 0
    return out, printed.getvalue()


@pytest.mark.parametrize("controller", ["backstepping", "pid"])
def test_main_job_table_matches_a_fresh_evaluation_of_the_gains_it_wrote(
    main_job_output, controller
):
    out, _ = main_job_output
    text = (out / "table.md").read_text()
    sections = dict(re.findall(r"## (\w+)\n\n```\n(.*?)```", text, re.S))
    assert set(sections) == {"backstepping", "pid"}
    gains_header, gains_rows, metrics_header, metric_rows, mean_line, bound_lines = tables(
        sections[controller]
    )
    cached = {sc: bound.cached(sc, TORQUE_LIMIT) for sc in SCENARIOS}

    cls = gains_class(controller)
    gains = {"hand-tuned": cls.paper()}
    for label, folder in FOLDERS.items():
        doc = json.loads((out / folder.format(controller) / "best_gains.json").read_text())
        assert doc["controller"] == controller
        gains[label] = cls.from_dict(doc["gains"])

    # the gains table: one row per gain set, each value as written to best_gains.json
    assert gains_header == ["gains", *cls.names()]
    assert [row[0] for row in gains_rows] == list(gains)
    for label, *values in gains_rows:
        for text_value, value in zip(values, gains[label].to_array(), strict=True):
            assert_printed(text_value, value, None)

    # the metrics table: every gain set on both scenarios, recomputed with simulate
    assert metrics_header == ["gains", "scenario", *COLUMNS, *RATIOS]
    assert [(row[0], row[1].split()[0]) for row in metric_rows] == [
        (label, sc) for label in gains for sc in SCENARIOS
    ]
    fresh = {}
    for label, scenario_cell, *values in metric_rows:
        scenario = scenario_cell.split()[0]
        metrics = wmr_gym.simulate(
            scenario, controller, gains[label], torque_limit=TORQUE_LIMIT, dt=1e-3
        ).metrics
        metrics["cost"] = float(wmr_gym.cost_from_metrics(metrics))
        fresh[label, scenario] = metrics
        assert scenario_cell.endswith("(diverged)") == metrics["diverged"]
        for text_value, (name, abs_tol) in zip(values, COLUMNS.values(), strict=False):
            assert_printed(text_value, metrics[name], abs_tol)
        # each ratio to the cached bound (python -m tune bound), or "-" without one
        for text_value, (name, kind) in zip(values[len(COLUMNS) :], RATIOS.values(), strict=True):
            doc = cached[scenario]
            if doc is None:
                assert text_value == "-"
            else:
                assert float(text_value) == pytest.approx(metrics[name] / doc[kind], rel=5e-3)
        assert metrics["peak_torque"] <= TORQUE_LIMIT

    # the mean cost over both scenarios of each gain set
    prefix = "mean cost over paper-origin and paper-offset: "
    assert mean_line.startswith(prefix)
    printed = dict(item.rsplit(" ", 1) for item in mean_line[len(prefix) :].split(", "))
    assert list(printed) == list(gains)
    for label, text_value in printed.items():
        per_scenario = {
            name: np.array([fresh[label, sc][name] for sc in SCENARIOS])
            for name in ("itae_position", "itae_heading", "energy", "diverged")
        }
        assert_printed(text_value, float(wmr_gym.mean_cost(per_scenario)), None)

    # one line per scenario: its bounds, or how to compute them
    assert [line.split(":")[0].split()[0] for line in bound_lines] == list(SCENARIOS)
    for sc, line in zip(SCENARIOS, bound_lines, strict=True):
        if cached[sc] is None:
            assert 'pip install "wmr-gym[bounds]"' in line and f"--scenario {sc}" in line
        else:
            assert f"{cached[sc]['minimum_cost']:.4g}" in line


def test_main_job_prints_the_table_it_writes(main_job_output):
    out, printed = main_job_output
    written = (out / "table.md").read_text()
    blocks = re.findall(r"## (\w+)\n\n```\n(.*?)```", written, re.S)
    assert [controller for controller, _ in blocks] == ["backstepping", "pid"]
    for controller, block in blocks:
        assert f"== {controller} ==\n{block.strip()}\n" in printed
    assert printed.rstrip().endswith(f"written to {out}/")
