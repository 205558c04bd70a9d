"""``python -m tune rl compare``: trained policies beside fixed gains, every one scored by
:func:`wmr_gym.policies.run_policy` at the same torque limit, on the named scenarios
(``paper-origin``, ``circle``, ``figure-eight``: shapes or a length no training episode had) and on
held-out variants of the training set. Writes ``metrics.json`` (every number, per variant too) and
``comparison.md`` (the tables) into ``--out``."""

from __future__ import annotations

import argparse
import time

from ...defaults import COMPARE_VARIANTS
from ...errors import InputError
from ...files.probe import probe_folder
from ...interrupts import deferred
from ...rl import config, require_rl_extra
from ..args import int_in, seed_arg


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
        type=int_in("--held-out", 1, 10_000),
        default=COMPARE_VARIANTS,
        metavar="N",
        help=f"held-out variants of the training set (default {COMPARE_VARIANTS})",
    )
    p.add_argument("--set-seed", type=seed_arg("--set-seed"), default=0)
    p.add_argument("--out", required=True, metavar="DIR")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import wmr_gym
    from wmr_gym.policies import FixedGains

    from ...files.gains import resolve_gains_arg
    from ...rl.compare import NAMED_SCENARIOS, markdown_tables, score_rows, write_comparison
    from ...rl.schedule import load_schedule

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
        raise InputError(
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
            raise InputError(f"{name} gains: {exc}") from None
    schedule = None if args.schedule is None else load_schedule(args.schedule)
    policies = {}
    if models:
        require_rl_extra()
        from ...rl.policy import load_policy

        policies = {name: load_policy(path) for name, path in models.items()}
    out = probe_folder("--out", args.out)
    variants = wmr_gym.ScenarioSet(config.TRAIN_SET, "held_out", args.set_seed).draw(args.held_out)
    start = time.perf_counter()
    rows = score_rows(
        {name: (*policies[name], models[name]) for name in policies},
        None if schedule is None else (schedule, args.schedule),
        fixed,
        variants,
    )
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
    with deferred():
        write_comparison(out, doc)
    print(f"scored {len(rows)} controllers in {time.perf_counter() - start:.0f} s")
    print(markdown_tables(doc))
    print(f"wrote metrics.json and comparison.md to {out}")
    return 0
