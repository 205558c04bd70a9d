"""``python -m tune rl compare``: trained policies beside fixed gains, every one scored by
:func:`wmr_gym.policies.run_policy` at the same torque limit, on the named scenarios
(``paper-origin``, ``circle``, ``figure-eight``: shapes or a length no training episode had) and on
held-out variants of the training set. Writes ``metrics.json`` (every number, per variant too) and
``comparison.md`` (the tables) into ``--out``."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

import wmr_gym
from wmr_gym.atomic import write_atomic_text
from wmr_gym.policies import FixedGains, run_policies

from .. import report
from ..errors import CliError
from ..gains_io import resolve_gains_arg
from ..paths import probe_folder
from . import config, require_rl_extra
from .schedule_command import load_schedule
from .train_command import _deferred_interrupt, _int_in

NAMED_SCENARIOS = ("paper-origin", "circle", "figure-eight")
DEFAULT_HELD_OUT = 32
VARIANT_METRICS = ("final_position_error", "itae_position", "diverged")
TABLE_METRICS = (
    ("final_position_error", "final e_p [m]", "{:.4g}"),
    ("itae_position", "ITAE pos [m s^2]", "{:.4g}"),
    ("settling_time_tracking", "settle [s]", "{:.3g}"),
    ("peak_torque", "peak tau [N m]", "{:.3g}"),
    ("energy", "energy", "{:.3g}"),
    ("diverged", "diverged", "{}"),
)


def add_parser(sub) -> None:
    p = sub.add_parser("compare", help="policies against fixed gains on held-out references")
    p.add_argument("--torque", metavar="MODEL.zip", help="a torque-mode policy")
    p.add_argument("--gains", metavar="MODEL.zip", help="a gains-mode policy")
    p.add_argument(
        "--gains-warm",
        metavar="MODEL.zip",
        help="a gains-mode policy warm-started from an error schedule (rl train --warm-start)",
    )
    p.add_argument(
        "--tuned-gains",
        required=True,
        metavar="FILE.json",
        help=f"{config.GAINS_CONTROLLER} gains tuned on the training split",
    )
    p.add_argument(
        "--schedule",
        metavar="schedule.json",
        help="a gain schedule of the position error (python -m tune rl schedule)",
    )
    p.add_argument(
        "--held-out",
        type=_int_in("--held-out", 1, 10_000),
        default=DEFAULT_HELD_OUT,
        metavar="N",
        help=f"held-out variants of the training set (default {DEFAULT_HELD_OUT})",
    )
    p.add_argument("--set-seed", type=_int_in("--set-seed", 0, 2**32 - 1), default=0)
    p.add_argument("--out", required=True, metavar="DIR")
    p.set_defaults(func=run)


def score(predictor, controller: str, eval_kwargs: dict, variants: list) -> dict[str, Any]:
    """The predictor's metrics on each named scenario and, per variant and summarised (median
    and 95th percentile over the variants), on the held-out ones."""
    every = run_policies(predictor, [*NAMED_SCENARIOS, *variants], controller, **eval_kwargs)
    named = {s: run.metrics for s, run in zip(NAMED_SCENARIOS, every, strict=False)}
    runs = [run.metrics for run in every[len(NAMED_SCENARIOS) :]]
    per_variant = {m: [r[m] for r in runs] for m in VARIANT_METRICS}
    values = {
        m: np.array([r[m] for r in runs], dtype=float)
        for m in ("final_position_error", "itae_position")
    }
    return {
        "scenarios": named,
        "held_out": {
            "variants": len(variants),
            "diverged": int(sum(per_variant["diverged"])),
            "median": {m: float(np.median(v)) for m, v in values.items()},
            "p95": {m: float(np.percentile(v, 95)) for m, v in values.items()},
            "worst": {m: float(np.max(v)) for m, v in values.items()},
            "per_variant": per_variant,
        },
    }


def run(args: argparse.Namespace) -> int:
    models = {
        name: path
        for name, path in (
            ("torque policy", args.torque),
            ("gains policy", args.gains),
            ("warm-started gains policy", args.gains_warm),
        )
        if path
    }
    if not models and args.schedule is None:
        raise CliError(
            "give --torque MODEL.zip, --gains MODEL.zip, --gains-warm MODEL.zip, --schedule FILE "
            "or several"
        )
    tuned = resolve_gains_arg(args.tuned_gains, config.GAINS_CONTROLLER)
    paper = wmr_gym.BacksteppingGains.paper()
    fixed = {}
    for name, gains in (("tuned", tuned), ("paper", paper)):
        try:
            fixed[name] = FixedGains(gains)
        except ValueError as exc:
            raise CliError(f"{name} gains: {exc}") from None
    schedule = None if args.schedule is None else load_schedule(args.schedule)
    policies = {}
    if models:
        require_rl_extra()
        from .evaluate_command import load_policy

        policies = {name: load_policy(path) for name, path in models.items()}
    out = probe_folder("--out", args.out)
    variants = wmr_gym.ScenarioSet(config.TRAIN_SET, "held_out", args.set_seed).draw(args.held_out)
    limit = {"torque_limit": config.PAPER_TORQUE_LIMIT}
    rows: dict[str, Any] = {}
    start = time.perf_counter()
    for name, (policy, doc) in policies.items():
        rows[name] = {
            "source": f"{doc['algo']} {models[name]}",
            "train_seconds": doc["wall_time_s"],
            **score(policy, doc["controller"], doc["eval_kwargs"], variants),
        }
    if schedule is not None:
        rows["error schedule"] = {
            "source": f"CMA-ES schedule {args.schedule}",
            **score(schedule, config.GAINS_CONTROLLER, limit, variants),
        }
    for name, predictor in fixed.items():
        rows[f"{name} gains"] = {
            "source": f"{config.GAINS_CONTROLLER} {name} gains {predictor.gains.to_dict()}",
            **score(predictor, config.GAINS_CONTROLLER, limit, variants),
        }
    doc = {
        "settings": {
            "torque_limit": config.PAPER_TORQUE_LIMIT,
            "scenario_set": config.TRAIN_SET,
            "held_out": args.held_out,
            "set_seed": args.set_seed,
            "named_scenarios": list(NAMED_SCENARIOS),
            "torque": args.torque,
            "gains": args.gains,
            "gains_warm": args.gains_warm,
            "tuned_gains": args.tuned_gains,
            "schedule": args.schedule,
        },
        "rows": rows,
    }
    with _deferred_interrupt():
        report.write_json(out / "metrics.json", doc)
        write_markdown(out / "comparison.md", doc)
    print(f"scored {len(rows)} controllers in {time.perf_counter() - start:.0f} s")
    print(markdown_tables(doc))
    print(f"wrote metrics.json and comparison.md to {out}")
    return 0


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
            + report.markdown_table(["controller"] + [h for _, h, _ in TABLE_METRICS], body)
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
        + report.markdown_table(header, body)
    )
    return "\n\n".join(parts)


def write_markdown(path: Path, doc: dict) -> None:
    s = doc["settings"]
    text = (
        "# Learned baselines against fixed gains\n\n"
        f"Generated by `python -m tune rl compare` (torque limit {s['torque_limit']} N m per "
        "wheel for every controller; every row scored by `wmr_gym.policies.run_policy`).\n\n"
        + markdown_tables(doc)
        + "\n"
    )
    write_atomic_text(path, lambda f: f.write(text))
