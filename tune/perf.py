"""``python -m tune perf``: throughput of the compiled kernel, printed (targets in the README)."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import wmr_gym

from .perf_envs import format_envs, measure_envs

MAX_REPEATS = 1000  # timed repeats of each measurement


def _best_time(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def measure_kernel(repeats: int = 5) -> dict:
    """Robot-steps/s of ``rollout`` at batch 1, 16 and 256 on paper-origin, and the wall time of
    one ``simulate`` of paper-origin (trajectory kept); compilation is excluded (warm-up call)."""
    gains = wmr_gym.BacksteppingGains.paper().to_array()
    scenario = wmr_gym.get_scenario("paper-origin")
    steps = round(scenario.duration / 1e-3)
    out: dict = {"rollout_robot_steps_per_s": {}}
    for batch in (1, 16, 256):
        g = np.tile(gains, (batch, 1))
        wmr_gym.rollout(scenario, "backstepping", g)
        t = _best_time(lambda g=g: wmr_gym.rollout(scenario, "backstepping", g), repeats)
        out["rollout_robot_steps_per_s"][str(batch)] = batch * steps / t
    wmr_gym.simulate(scenario, "backstepping", "paper")
    out["simulate_paper_origin_s"] = _best_time(
        lambda: wmr_gym.simulate(scenario, "backstepping", "paper"), repeats
    )
    out["simulate_steps"] = steps
    return out


def add_parser(sub) -> None:
    p = sub.add_parser("perf", help="measure kernel (and env) throughput")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--repeats", type=int, default=5, help="timed repeats, best kept (default 5)")
    p.add_argument(
        "--executors",
        action="store_true",
        help="instead: the Dask and Ray executors' overhead and a 24-cell sweep against local "
        "(needs the dask and ray extras; several minutes per repeat)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if not 1 <= args.repeats <= MAX_REPEATS:
        from .errors import CliError

        raise CliError(f"--repeats must be in 1..{MAX_REPEATS}, got {args.repeats}")
    if args.executors:
        return _run_executors(args)
    result = measure_kernel(args.repeats)
    result["envs"] = measure_envs(args.repeats)
    if args.json:
        print(json.dumps(result, allow_nan=False))
        return 0
    print("rollout throughput (paper-origin, backstepping, dt = 1 ms, 20 s):")
    for batch, rate in result["rollout_robot_steps_per_s"].items():
        print(f"  batch {batch:>4s}: {rate / 1e6:8.2f} M robot-steps/s")
    print(
        f"simulate paper-origin ({result['simulate_steps']} steps, trajectory kept): "
        f"{result['simulate_paper_origin_s'] * 1e3:.2f} ms"
    )
    for line in format_envs(result["envs"]):
        print(line)
    return 0


def _run_executors(args: argparse.Namespace) -> int:
    from .executors import check_executor_available
    from .perf_executors import format_lines, measure

    check_executor_available("dask")
    check_executor_available("ray")
    result = measure(args.repeats)
    if args.json:
        print(json.dumps(result, allow_nan=False))
    else:
        for line in format_lines(result):
            print(line)
    return 0
