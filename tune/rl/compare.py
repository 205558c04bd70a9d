"""Learned baselines beside fixed gains (``python -m tune rl compare``): every controller scored by
:func:`wmr_gym.policies.run_policy` at the same torque limit, on the named scenarios
(``paper-origin``, ``circle``, ``figure-eight``: shapes or a length no training episode had) and on
held-out variants of the training set (the held-out statistics of
:func:`tune.search.held_out.variant_statistics`). The document (:func:`score_rows` and the
settings) is written as ``metrics.json`` (every number, per variant too) and ``comparison.md``
(the tables)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from wmr_gym.policies import FixedGains, run_policies

from ..files.writers import write_json, write_text
from ..report.tables import markdown_table
from ..search.held_out import variant_statistics
from . import config
from .schedule import ErrorSchedule

NAMED_SCENARIOS = ("paper-origin", "circle", "figure-eight")
VARIANT_METRICS = ("final_position_error", "itae_position", "diverged")
TABLE_METRICS = (
    ("final_position_error", "final e_p [m]", "{:.4g}"),
    ("itae_position", "ITAE pos [m s^2]", "{:.4g}"),
    ("settling_time_tracking", "settle [s]", "{:.3g}"),
    ("peak_torque", "peak tau [N m]", "{:.3g}"),
    ("energy", "energy", "{:.3g}"),
    ("diverged", "diverged", "{}"),
)
HELD_OUT_METRICS = ("final_position_error", "itae_position")  # their held-out statistics
HELD_OUT_STATISTICS = ("median", "p95", "worst")


def score(predictor, controller: str, eval_kwargs: dict, variants: list) -> dict[str, Any]:
    """The predictor's metrics on each named scenario and, per variant and summarised (median,
    95th percentile and worst over the variants), on the held-out ones."""
    every = run_policies(predictor, [*NAMED_SCENARIOS, *variants], controller, **eval_kwargs)
    named = {s: run.metrics for s, run in zip(NAMED_SCENARIOS, every, strict=False)}
    runs = [run.metrics for run in every[len(NAMED_SCENARIOS) :]]
    per_variant = {m: [r[m] for r in runs] for m in VARIANT_METRICS}
    metrics = {m: np.array(values) for m, values in per_variant.items()}
    summary = variant_statistics(metrics, names=HELD_OUT_METRICS, statistics=HELD_OUT_STATISTICS)
    return {"scenarios": named, "held_out": {**summary, "per_variant": per_variant}}


def score_rows(
    policies: Mapping[str, tuple[Any, dict, str]],
    schedule: tuple[ErrorSchedule, str] | None,
    fixed: Mapping[str, FixedGains],
    variants: list,
) -> dict[str, Any]:
    """``{row name: row}``: each policy (``(predictor, policy.json, path)``), the schedule
    (``(schedule, path)``) and each fixed gain set, scored by :func:`score` in the env each was
    trained for (the fixed gains and the schedule at the fair configuration's torque limit)."""
    limit = {"torque_limit": config.PAPER_TORQUE_LIMIT}
    rows: dict[str, Any] = {}
    for name, (policy, doc, path) in policies.items():
        rows[name] = {
            "source": f"{doc['algo']} {path}",
            "train_seconds": doc["wall_time_s"],
            **score(policy, doc["controller"], doc["eval_kwargs"], variants),
        }
    if schedule is not None:
        rows["error schedule"] = {
            "source": f"CMA-ES schedule {schedule[1]}",
            **score(schedule[0], config.GAINS_CONTROLLER, limit, variants),
        }
    for name, predictor in fixed.items():
        rows[f"{name} gains"] = {
            "source": f"{config.GAINS_CONTROLLER} {name} gains {predictor.gains.to_dict()}",
            **score(predictor, config.GAINS_CONTROLLER, limit, variants),
        }
    return rows


def markdown_tables(doc: dict) -> str:
    """One table per named scenario and one of the held-out summary."""
    parts = []
    rows = doc["rows"]
    for scenario in doc["settings"]["named_scenarios"]:
        body = [
            [name] + [fmt.format(row["scenarios"][scenario][m]) for m, _, fmt in TABLE_METRICS]
            for name, row in rows.items()
        ]
        parts.append(
            f"**{scenario}** (20 s)\n\n"
            + markdown_table(["controller"] + [h for _, h, _ in TABLE_METRICS], body)
        )
    settings = doc["settings"]
    header = [
        "controller",
        "diverged",
        "median final e_p [m]",
        "p95 final e_p [m]",
        "median ITAE pos",
        "p95 ITAE pos",
        "worst ITAE pos",
    ]
    body = []
    for name, row in rows.items():
        h = row["held_out"]
        body.append(
            [
                name,
                f"{h['diverged']}/{h['variants']}",
                f"{h['median']['final_position_error']:.4g}",
                f"{h['p95']['final_position_error']:.4g}",
                f"{h['median']['itae_position']:.4g}",
                f"{h['p95']['itae_position']:.4g}",
                f"{h['worst']['itae_position']:.4g}",
            ]
        )
    parts.append(
        f"**held-out split of `{settings['scenario_set']}`** ({settings['held_out']} variants of "
        f"10 s, set seed {settings['set_seed']}: lines, sinusoids, circles, figure-eights)\n\n"
        + markdown_table(header, body)
    )
    return "\n\n".join(parts)


def markdown(doc: dict) -> str:
    """``comparison.md``: the tables of :func:`markdown_tables` under a heading."""
    s = doc["settings"]
    return (
        "# Learned baselines against fixed gains\n\n"
        f"Generated by `python -m tune rl compare` (torque limit {s['torque_limit']} N m per "
        "wheel for every controller; every row scored by `wmr_gym.policies.run_policy`).\n\n"
        + markdown_tables(doc)
        + "\n"
    )


def write_comparison(out: Path, doc: dict) -> None:
    """``metrics.json`` (every number of ``doc``) and ``comparison.md`` in ``out``."""
    write_json(out / "metrics.json", doc)
    write_text(out / "comparison.md", markdown(doc))
