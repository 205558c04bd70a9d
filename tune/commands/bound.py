"""``python -m tune bound``: the optimal open-loop bounds of a scenario (needs CasADi), their
replay residuals, and optionally the torque sequences and a figure; each run stores its document
in the bound cache ``results/bounds/`` (:mod:`tune.studies.bounds`), which the main job and the
benchmark read."""

from __future__ import annotations

import argparse
import json

from wmr_gym.catalog import SCENARIO_NAMES

from ..errors import InputError
from ..files import bound_cache as cache_files
from ..files.bound_cache import CACHE, KINDS
from ..files.probe import probe_file, probe_folder
from . import task
from .args import positive_float


def add_parser(sub) -> None:
    p = sub.add_parser("bound", help="optimal open-loop bounds (needs CasADi)")
    p.add_argument(
        "--scenario",
        default=None,
        choices=SCENARIO_NAMES,
        help="a built-in scenario (or --path)",
    )
    task.add_path_options(p)
    task.add_finite_limit_option(p, "the limit of the bounds")
    task.add_robot_option(p)
    p.add_argument(
        "--window",
        type=positive_float("--window"),
        metavar="S",
        help="the cost window [s] (default: chosen by doubling, see README); a bound over a"
        " given window is cached apart from the default one, which the main job reads",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", metavar="DIR", help="write the torque sequences and a figure here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import wmr_gym

    from ..studies import bounds as bound_cache

    robot = task.robot_of(args)
    if robot is not None and robot.has_realism:
        raise InputError(
            f"--robot {args.robot!r} has a [realism] table; the bounds are for the ideal model"
        )
    limit = task.finite_limit_of(args, robot, "a bound")
    scenario = task.path_scenario(args, robot, 1e-3)  # the bounds' own 1 ms steps
    if (scenario is None) == (args.scenario is None):
        raise InputError("give one of --scenario and --path")
    if scenario is None:
        scenario = wmr_gym.get_scenario(task.named_scenarios([args.scenario], robot)[0])
    if args.window is not None:
        from wmr_gym.bounds import horizon_steps_within

        try:
            horizon_steps_within(args.window, 1e-3, scenario.duration)
        except ValueError as exc:
            raise InputError(f"--window: {exc}") from None
    # a built-in scenario by its name, so that its cache file is the committed one
    target = args.scenario if cache_files.task_tag(scenario) == "" else scenario
    out = _probe_outputs(args, target, limit)
    bound_cache.require_casadi()
    solved = bound_cache.solve(target, limit, args.window)
    bound_cache.store(solved, args.window, out)
    if args.json:
        print(json.dumps(solved.doc, allow_nan=False))
    else:
        print(_text(solved.doc, solved.results))
    return 0


def _probe_outputs(args: argparse.Namespace, target, limit: float):
    """Every file the run writes checked before the solve (a folder or a FIFO where one goes is
    refused now, not after minutes of IPOPT); the ``--out`` folder, or None."""
    out = None if args.out is None else probe_folder("--out", args.out)
    if out is not None:
        for name in (*(f"{kind}.csv" for kind in KINDS), "bound.png"):
            probe_file("--out", out / name)
    probe_folder("the bound cache", CACHE)
    cache = cache_files.cache_path(target, limit, window=args.window)
    for path in (cache, cache_files.torques_path(cache)):
        probe_file("the bound cache", path)
    return out


def _text(doc: dict, results: dict) -> str:
    limit = cache_files.number_tag(doc["torque_limit"])  # 0.3000004 is not shown as 0.3
    lines = [f"bounds on {doc['scenario']} at {limit} N m per wheel"]
    if "task" in doc:
        plant = doc["task"]["plant"]
        lines[0] += " on the robot " + ", ".join(f"{k} = {v:g}" for k, v in plant.items())
    units = {"minimum_time_band": "s", "minimum_time_exact": "s", "minimum_cost": "cost units"}
    for kind in KINDS:
        b = results[kind]
        c = b.convergence
        extra = f", window {b.window:g} s" if b.window is not None else ""
        lines.append(
            f"  {kind:20s} {b.value:.6g} {units[kind]} (N = {b.intervals}, h = {b.step:.3g} s"
            f"{extra}; 2N: {c['value']:.6g}, change {c['relative_change']:.2g}; "
            f"{b.seconds:.1f} s)"
        )
        lines.append(
            f"  {'':20s} replay residual: end state {b.residual.end_state:.2g}, value "
            f"{b.residual.value:.2g}"
        )
        if c.get("window_rule") == "horizon":
            tried = ", ".join(f"{w:g} s: {v:.4g}" for w, v in c["windows_tried"][:-1])
            lines.append(
                f"  {'':20s} the errors do not settle ({tried}): the window is the"
                f" scenario's whole {b.window:g} s"
            )
        if "window_change" in c:
            lines.append(
                f"  {'':20s} window doubled to {c['window_doubled']:g} s: "
                f"{c['value_doubled']:.6g} (change {c['window_change']:.2g})"
            )
    return "\n".join(lines)
