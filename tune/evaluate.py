"""``python -m tune evaluate``: one closed-loop run, its metrics and optionally its trajectory."""

from __future__ import annotations

import argparse
import json

import wmr_gym
from wmr_gym.controllers import CONTROLLERS

from .args import positive_float, torque_limit_arg
from .errors import CliError
from .gains_io import resolve_gains_arg


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="simulate one controller on one scenario")
    p.add_argument("--controller", required=True, choices=sorted(CONTROLLERS))
    p.add_argument("--gains", default="paper", help="paper, design (PID only) or FILE.json")
    p.add_argument("--scenario", default="paper-origin", choices=list(wmr_gym.SCENARIOS))
    p.add_argument(
        "--torque-limit",
        type=torque_limit_arg,
        default=None,
        metavar="NM",
        help="per-wheel torque limit [N m] or 'none' (default: none)",
    )
    p.add_argument(
        "--dt",
        type=positive_float("--dt"),
        default=1e-3,
        metavar="S",
        help="integration and control period [s] (default 0.001)",
    )
    p.add_argument("--save-trajectory", metavar="FILE.csv", help="write the trajectory as CSV")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    gains = resolve_gains_arg(args.gains, args.controller)
    try:
        traj = wmr_gym.simulate(
            args.scenario, args.controller, gains, torque_limit=args.torque_limit, dt=args.dt
        )
    except ValueError as exc:
        raise CliError(str(exc)) from None
    metrics = traj.metrics
    if args.save_trajectory:
        try:
            traj.to_csv(args.save_trajectory)
        except OSError as exc:
            raise CliError(f"cannot write {args.save_trajectory!r}: {exc.strerror}") from None
    if args.json:
        doc = {
            "controller": args.controller,
            "scenario": args.scenario,
            "gains": gains.to_dict(),
            "metrics": metrics,
        }
        print(json.dumps(doc))
    else:
        print(
            f"{args.controller} on {args.scenario} (dt = {args.dt:g} s, torque limit = "
            f"{'none' if args.torque_limit is None else f'{args.torque_limit:g} N m'})"
        )
        print("gains: " + ", ".join(f"{k} = {v:.6g}" for k, v in gains.to_dict().items()))
        for name, value in metrics.items():
            print(f"  {name:24s} {value}")
    return 0
