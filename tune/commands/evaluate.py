"""``python -m tune evaluate``: one closed-loop run, its metrics and optionally its trajectory.

The run is capped at ``MAX_STEPS`` integration steps (duration / dt), checked before it starts: a
trajectory keeps about ``BYTES_PER_STEP`` bytes per step. A run whose metrics or trajectory hold
a non-finite number (a state beyond what the model can represent) is reported on one line and
prints and writes nothing, so every number out is finite and the JSON stays valid JSON.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import wmr_gym
from wmr_gym.controllers import CONTROLLERS
from wmr_gym.simulation import horizon_steps

from ..errors import InputError
from ..files.gains import resolve_gains_arg
from ..files.probe import probe_file
from .args import positive_float, torque_limit_arg
from .printing import print_result

MAX_STEPS = 2_000_000  # integration steps of one run: 20 s at dt = 10 us
BYTES_PER_STEP = 130  # memory a kept trajectory needs per step (15 float64 columns and work)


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
        help=f"integration and control period [s] (default 0.001; at most {MAX_STEPS} steps)",
    )
    p.add_argument("--save-trajectory", metavar="FILE.csv", help="write the trajectory as CSV")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def check_steps(scenario: str, dt: float) -> None:
    """InputError if the run of ``scenario`` at ``dt`` takes more than ``MAX_STEPS`` steps, or its
    duration is not a whole number of steps."""
    duration = wmr_gym.get_scenario(scenario).duration
    steps = duration / dt
    if not steps <= MAX_STEPS:
        need = f"{steps * BYTES_PER_STEP / 1e9:.3g} GB" if math.isfinite(steps) else "unbounded"
        raise InputError(
            f"--dt {dt:g} s gives {steps:.3g} steps over {scenario}'s {duration:g} s (memory "
            f"{need}); at most {MAX_STEPS} steps, so --dt >= {duration / MAX_STEPS:g} s"
        )
    try:
        horizon_steps(duration, dt)
    except ValueError as exc:
        raise InputError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    gains = resolve_gains_arg(args.gains, args.controller)
    check_steps(args.scenario, args.dt)
    if args.save_trajectory is not None:
        probe_file("--save-trajectory", args.save_trajectory)
    try:
        traj = wmr_gym.simulate(
            args.scenario, args.controller, gains, torque_limit=args.torque_limit, dt=args.dt
        )
    except ValueError as exc:
        raise InputError(str(exc)) from None
    metrics = traj.metrics
    bad = [name for name, value in metrics.items() if not math.isfinite(float(value))]
    if bad or not np.isfinite(traj.data).all():
        raise InputError(
            f"{args.controller} on {args.scenario} diverged beyond what the model represents "
            f"(non-finite {', '.join(bad) or 'trajectory values'}); nothing written"
        )
    if args.save_trajectory is not None:
        traj.to_csv(args.save_trajectory)
    limit = "none" if args.torque_limit is None else f"{args.torque_limit:g} N m"
    print_result(
        {"controller": args.controller, "scenario": args.scenario, "gains": gains.to_dict()},
        metrics,
        args.json,
        [
            f"{args.controller} on {args.scenario} (dt = {args.dt:g} s, torque limit = {limit})",
            "gains: " + ", ".join(f"{k} = {v:.6g}" for k, v in gains.to_dict().items()),
        ],
    )
    return 0
