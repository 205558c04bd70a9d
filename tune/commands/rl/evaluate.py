"""``python -m tune rl evaluate MODEL.zip --scenario NAME``: one deterministic episode of a trained
policy, scored by :func:`wmr_gym.policies.run_policy` (the path fixed gains are scored by too),
printed as ``evaluate`` prints its metrics. The model's ``policy.json`` beside it gives the env
settings it was trained for (torque limit, mode, controller) and its normalisation."""

from __future__ import annotations

import argparse
import math
import os

import wmr_gym

from ...errors import InputError
from ...files.probe import probe_file
from ...files.writers import write_csv
from ...rl import require_rl_extra
from ...rl.policy import load_policy
from ..printing import print_result


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="score a trained policy on one scenario")
    p.add_argument("model", metavar="MODEL.zip", help="a model.zip written by 'rl train'")
    p.add_argument("--scenario", default="paper-origin", choices=list(wmr_gym.SCENARIOS))
    p.add_argument("--save-trajectory", metavar="FILE.csv", help="write one row per decision")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    require_rl_extra()
    if args.save_trajectory is not None:
        probe_file("--save-trajectory", args.save_trajectory)
    policy, doc = load_policy(args.model)
    from wmr_gym.policies import run_policy

    result = run_policy(
        policy,
        args.scenario,
        doc["controller"],
        record=args.save_trajectory is not None,
        **doc["eval_kwargs"],
    )
    metrics = result.metrics
    bad = [name for name, value in metrics.items() if not math.isfinite(float(value))]
    if bad:
        raise InputError(
            f"the policy's metrics on {args.scenario} are not finite: {', '.join(bad)}"
        )
    if args.save_trajectory is not None:
        write_csv(args.save_trajectory, result.columns, result.trajectory.tolist())
    settings = ", ".join(f"{k} = {v}" for k, v in doc["eval_kwargs"].items())
    print_result(
        {
            "model": os.fspath(args.model),
            "algo": doc["algo"],
            "env": doc["env"],
            "controller": doc["controller"],
            "scenario": args.scenario,
        },
        metrics,
        args.json,
        [
            f"{doc['algo']} policy ({doc['env']} mode, {doc['controller']}) on {args.scenario} ({settings})"
        ],
    )
    return 0
