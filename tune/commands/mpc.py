"""``python -m tune mpc``: one episode of nonlinear MPC (:class:`wmr_gym.mpc.NMPC`, needs CasADi)
on a scenario through the torque-mode env, its metrics, its cost, the ratio of that cost to the
cached optimal open-loop bound, and its solve times."""

from __future__ import annotations

import argparse
import json
import math
import time

from wmr_gym.catalog import MPC_HORIZON, MPC_PERIOD

from ..errors import InputError
from . import task
from .args import positive_float


def add_parser(sub) -> None:
    p = sub.add_parser("mpc", help="nonlinear MPC on one scenario (needs CasADi)")
    task.add_scenario_option(p)
    task.add_path_options(p)
    task.add_robot_option(p)
    task.add_finite_limit_option(p, "a hard constraint")
    p.add_argument(
        "--period",
        type=positive_float("--period"),
        default=MPC_PERIOD,
        metavar="S",
        help=f"control period [s]: one solve per period, its torques held (default {MPC_PERIOD:g})",
    )
    p.add_argument(
        "--horizon",
        type=positive_float("--horizon"),
        default=MPC_HORIZON,
        metavar="S",
        help=f"prediction horizon [s], a whole number of periods (default {MPC_HORIZON:g})",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def episode(scenario, limit: float, period: float, horizon: float) -> dict:
    """One NMPC episode of ``scenario`` in the torque-mode env: its metrics, its solves'
    summary and its wall time [s] (module level, so that a child process runs it)."""
    from wmr_gym.mpc import NMPC
    from wmr_gym.policies import run_policy

    controller = NMPC(scenario, torque_limit=limit, period=period, horizon=horizon)
    begun = time.perf_counter()
    run = run_policy(controller, scenario, "torque", **controller.env_kwargs())
    return {
        "metrics": {k: (bool(v) if k == "diverged" else float(v)) for k, v in run.metrics.items()},
        "solves": controller.stats().summary(),
        "wall_s": time.perf_counter() - begun,
    }


def run(args: argparse.Namespace) -> int:
    from wmr_gym.validation import horizon_intervals, whole_steps

    try:  # the env holds each solve's torques for whole samples of its 1 ms step
        whole_steps("--period", args.period, 1e-3)
        n = horizon_intervals(args.horizon, args.period, ("--horizon", "--period"))
    except ValueError as exc:
        raise InputError(str(exc)) from None
    robot = task.robot_of(args)
    limit = task.finite_limit_of(args, robot, "MPC")
    scenario = task.one_scenario(args, robot, args.period)
    try:
        whole_steps("duration", scenario.duration, args.period)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    try:
        import casadi  # noqa: F401
    except ImportError:
        raise InputError('python -m tune mpc needs CasADi: pip install "wmr-gym[bounds]"') from None
    import wmr_gym
    from wmr_gym.background import call as call_in_child

    from ..blas import native_blas_children
    from ..files import bound_cache

    # in a child process, as the bounds' solves: Ctrl-C then stops even a long IPOPT call at
    # once and quietly, and its OpenBLAS gets the CPU's own kernels (tune.blas)
    with native_blas_children():
        run = call_in_child(episode, scenario, limit, args.period, args.horizon)
    metrics, wall = run["metrics"], run["wall_s"]
    bad = [k for k, v in {**metrics, **run["solves"]}.items() if not math.isfinite(v)]
    if bad:  # every number out is finite (the contract): one line instead
        raise InputError(f"the NMPC run on {scenario.name} gave non-finite {', '.join(bad)}")
    cost = float(wmr_gym.cost_from_metrics(metrics))
    # the bound of this very task: a built-in scenario by its name, else by its record (a
    # robot's or a path's bound is cached apart, as python -m tune bound stores it)
    target = scenario.name if bound_cache.task_tag(scenario) == "" else scenario
    doc = bound_cache.cached(target, limit)
    bound = None if doc is None else float(doc["minimum_cost"])
    doc = {
        "scenario": scenario.name,
        "torque_limit": limit,
        "period": args.period,
        "horizon": args.horizon,
        "cost": cost,
        "bound": bound,
        "cost_ratio": None if bound is None else cost / bound,
        "solves": run["solves"],
        "wall_s": wall,
        "metrics": metrics,
    }
    if args.json:
        print(json.dumps(doc, allow_nan=False))
        return 0
    s = doc["solves"]
    print(
        f"NMPC on {scenario.name} at {limit:g} N m per wheel: period {args.period:g} s, "
        f"horizon {args.horizon:g} s ({n} intervals)"
    )
    ratio = (
        f" ({doc['cost_ratio']:.3g}x the optimal open-loop bound {bound:.4g})"
        if bound is not None
        else " (no cached bound for this task here: python -m tune bound, with the same task"
        " options, computes it)"
    )
    print(f"  cost {cost:.6g}{ratio}")
    print(
        f"  solves: {s['solves']}, median {s['median_ms']:.3g} ms, p99 {s['p99_ms']:.3g} ms, "
        f"max {s['max_ms']:.3g} ms, {s['mean_iterations']:.1f} iterations on average, "
        f"{s['failures']} not converged; {wall:.1f} s in all"
    )
    for name, value in metrics.items():
        print(f"  {name:24s} {value}")
    return 0
