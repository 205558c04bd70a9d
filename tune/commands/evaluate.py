"""``python -m tune evaluate``: one closed-loop run, its metrics and optionally its trajectory.

The run is capped at ``MAX_STEPS`` samples (duration / control period), checked before it starts:
a trajectory keeps about ``BYTES_PER_STEP`` bytes per sample. A run whose metrics or trajectory hold
a non-finite number (a state beyond what the model can represent) is reported on one line and
prints and writes nothing, so every number out is finite and the JSON stays valid JSON.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING

from wmr_gym.catalog import CONTROLLER_NAMES
from wmr_gym.validation import horizon_steps

from ..errors import InputError
from ..files.probe import probe_file, refuse_same_file
from . import task
from .printing import print_result

if TYPE_CHECKING:
    from wmr_gym import Scenario

MAX_STEPS = 2_000_000  # integration steps of one run: 20 s at dt = 10 us
BYTES_PER_STEP = 130  # memory a kept trajectory needs per step (15 float64 columns and work)


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="simulate one controller on one scenario")
    p.add_argument("--controller", required=True, choices=sorted(CONTROLLER_NAMES))
    p.add_argument(
        "--gains",
        default="paper",
        help="paper, design (PID only), a gains FILE.json, a search's summary.json or a sweep "
        "cell's record",
    )
    task.add_scenario_option(p)
    task.add_path_options(p)
    task.add_robot_option(p)
    task.add_limit_option(p)
    task.add_timing_options(p)
    p.add_argument(
        "--save-trajectory",
        metavar="FILE.csv",
        help="write the trajectory as CSV (the kernel's columns, then the reference's)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def check_steps(scenario: Scenario, period: float, option: str = "--dt") -> None:
    """InputError if the run of ``scenario`` at the control ``period`` [s] (the value of
    ``option``) takes more than ``MAX_STEPS`` samples, or its duration is not a whole number of
    them."""
    duration = scenario.duration
    steps = duration / period
    if not steps <= MAX_STEPS:
        need = f"{steps * BYTES_PER_STEP / 1e9:.3g} GB" if math.isfinite(steps) else "unbounded"
        raise InputError(
            f"{option} {period:g} s gives {steps:.3g} steps over {scenario.name}'s {duration:g} s "
            f"(memory {need}); at most {MAX_STEPS} steps, so {option} >= "
            f"{duration / MAX_STEPS:g} s"
        )
    try:
        horizon_steps(duration, period)
    except ValueError as exc:
        raise InputError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    robot = task.robot_of(args)
    limit = task.torque_limit_of(args, robot)
    period = task.period_of(args)
    import numpy as np

    import wmr_gym
    from wmr_gym.cost import cost_from_metrics

    from ..files.gains import resolve_gains_arg
    from ..files.path_csv import feedforward_warning

    gains = resolve_gains_arg(args.gains, args.controller)
    scenario = task.one_scenario(args, robot, period)
    check_steps(scenario, period, "--dt" if args.control_period is None else "--control-period")
    if args.save_trajectory is not None:
        inputs = {"--gains": None if args.gains in ("paper", "design") else args.gains}
        inputs.update({"--robot": args.robot, "--path": args.path})
        refuse_same_file("--save-trajectory", args.save_trajectory, inputs)
        probe_file("--save-trajectory", args.save_trajectory)
    warning = feedforward_warning(scenario, limit)
    if warning:
        print(warning, file=sys.stderr)
    try:
        traj = wmr_gym.simulate(
            scenario,
            args.controller,
            gains,
            torque_limit=limit,
            dt=args.dt,
            control_period=args.control_period,
        )
    except ValueError as exc:
        raise InputError(str(exc)) from None
    metrics = traj.metrics
    bad = [name for name, value in metrics.items() if not math.isfinite(float(value))]
    if bad or not np.isfinite(traj.data).all():
        raise InputError(
            f"{args.controller} on {scenario.name} diverged beyond what the model represents "
            f"(non-finite {', '.join(bad) or 'trajectory values'}); nothing written"
        )
    cost = float(cost_from_metrics(metrics))
    if args.save_trajectory is not None:
        traj.to_csv(args.save_trajectory)
    limit_text = "none" if limit is None else f"{limit:g} N m"
    timing = f"dt = {args.dt:g} s"
    if args.control_period is not None:
        timing += f", control period = {period:g} s"
    print_result(
        {
            "controller": args.controller,
            "scenario": scenario.name,
            "gains": gains.to_dict(),
            "torque_limit": limit,
            "dt": args.dt,
            "control_period": period,
            "robot": None if robot is None else robot.source,
            "cost": cost,
        },
        metrics,
        args.json,
        [
            f"{args.controller} on {scenario.name} ({timing}, torque limit = {limit_text})",
            "gains: " + ", ".join(f"{k} = {v:.6g}" for k, v in gains.to_dict().items()),
            f"cost: {cost:.6g} (the tuning cost of this run, wmr_gym.cost)",
        ],
    )
    return 0
