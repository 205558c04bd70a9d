"""``python -m tune tune``: search the gains of one controller with CMA-ES, a GA, NSGA-II or random
search, checkpointing every generation.

The search itself is :func:`tune.search.loop.run_search`; this module turns the command line into
a :class:`tune.search.settings.SearchConfig`, which checks every setting. Every input is validated
before the output folder is created, so bad input writes nothing; the folder is then probed by
writing (:mod:`tune.files.probe`) and locked for the run (:mod:`tune.files.lock`). SIGINT or
SIGTERM ends the run with exit status 130 after writing the checkpoint and the best-so-far
outputs; ``--resume`` continues from the checkpoint in ``--out``, and a fresh run into a folder
holding one needs ``--overwrite``.

Outputs in ``--out``: see :mod:`tune.search.outputs`, plus ``checkpoint.bin``
(:mod:`tune.search.checkpoint`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from wmr_gym.catalog import AGGREGATES, CONTROLLER_NAMES, SCENARIO_NAMES, SETS
from wmr_gym.catalog import MAX_VARIANTS as MAX_SET_VARIANTS

from ..defaults import (
    DEFAULT_BUDGET,
    DEFAULT_HELD_OUT,
    DEFAULT_VARIANTS,
    OPTIMIZERS,
    PAPER_SCENARIOS,
)
from ..errors import InputError, SettingError
from ..files.lock import folder_lock
from ..files.probe import probe_folder
from ..interrupts import INTERRUPTED_STATUS
from . import task
from .args import add_executor_option, int_in, option_of, seed_arg

if TYPE_CHECKING:
    from ..search.settings import SearchConfig
    from ..search.state import SearchResult, SearchState

# The options that go with --scenario-set, and their defaults there.
SET_OPTIONS = {
    "--variants": ("variants", DEFAULT_VARIANTS),
    "--set-seed": ("set_seed", 0),
    "--risk": ("risk", "mean"),
    "--held-out": ("held_out", DEFAULT_HELD_OUT),
    "--nominal-gains": ("nominal_gains", None),
}


def add_parser(sub) -> None:
    p = sub.add_parser(
        "tune",
        help="search a controller's gains (CMA-ES, GA, NSGA-II or random search)",
        description=(
            "Search the gains of one controller in normalised log-gain coordinates. The cost is "
            "the mean over --scenario of the shared tuning cost (wmr_gym.cost). nsga2 searches "
            "two objectives, the tracking part (ITAE) and the energy part of that cost."
        ),
    )
    p.add_argument("--controller", required=True, choices=CONTROLLER_NAMES)
    p.add_argument("--optimizer", default="cmaes", choices=OPTIMIZERS)
    p.add_argument(
        "--scenario",
        action="append",
        choices=SCENARIO_NAMES,
        metavar="NAME",
        help=f"scenario (repeatable; default: {' and '.join(PAPER_SCENARIOS)}); "
        f"one of {', '.join(SCENARIO_NAMES)}",
    )
    p.add_argument(
        "--scenario-set",
        choices=SETS,
        default=None,
        help="robust tuning: aggregate the cost over --variants training variants of this set "
        "instead of --scenario, then score on its held-out split",
    )
    p.add_argument(
        "--variants",
        type=int_in("--variants", 1, MAX_SET_VARIANTS),
        default=None,
        help=f"training variants (default {DEFAULT_VARIANTS})",
    )
    p.add_argument(
        "--set-seed",
        type=seed_arg("--set-seed"),
        default=None,
        help="the scenario set's seed (default 0)",
    )
    p.add_argument(
        "--aggregate",
        default="mean",
        choices=AGGREGATES,
        help="over the named scenarios: the mean cost, the mean of cost / reference "
        "(normalized) or the largest cost / reference (worst); the reference is the cached "
        "minimum-cost bound, else the start gains' cost",
    )
    p.add_argument(
        "--risk",
        default=None,
        metavar="{mean,cvar:A}",
        help="aggregate over variants by their mean or the CVaR of the worst fraction A",
    )
    p.add_argument(
        "--held-out",
        type=int_in("--held-out", 1, MAX_SET_VARIANTS),
        default=None,
        help=f"held-out variants to score on (default {DEFAULT_HELD_OUT})",
    )
    p.add_argument(
        "--nominal-gains",
        default=None,
        metavar="FILE.json",
        help="the nominally tuned gains to compare on the held-out split (default: tune them "
        "on the same training tasks without the set's imperfections, into OUT/nominal)",
    )
    task.add_path_options(p)
    task.add_robot_option(p)
    task.add_limit_option(p)
    task.add_timing_options(p)
    p.add_argument(
        "--bounds",
        default=None,
        metavar="NAME=LO:HI,...",
        help="search boxes replacing the default ones of some gains, e.g. k2=0.1:3000",
    )
    p.add_argument(
        "--budget",
        type=int_in("--budget", 1),
        default=DEFAULT_BUDGET,
        metavar="EVALUATIONS",
        help=f"candidates to evaluate (default {DEFAULT_BUDGET})",
    )
    p.add_argument(
        "--popsize",
        type=int_in("--popsize", 1),
        default=None,
        help="candidates per generation (default 10 for cmaes, 20 for the others)",
    )
    p.add_argument(
        "--seed", type=seed_arg("--seed"), default=0, help="seed of the optimiser (default 0)"
    )
    p.add_argument(
        "--freeze",
        default="",
        metavar="NAME,...",
        help="gains kept at their start values, e.g. k1,k2,k3",
    )
    p.add_argument("--start", default="paper", help="start gains: paper or FILE.json")
    p.add_argument(
        "--out", default=None, help="output folder (default results/tune/CONTROLLER-OPTIMIZER)"
    )
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="start afresh in an --out that holds a checkpoint, discarding it",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object (summary and timing)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_executor_option(p)
    p.set_defaults(func=run)


def config_from_args(args: argparse.Namespace) -> SearchConfig:
    """The search the arguments describe, checked (:class:`SearchConfig` checks every setting);
    InputError naming the first problem by its option."""
    from ..files.gains import resolve_gains_arg
    from ..files.path_csv import feedforward_warning
    from ..search.settings import SearchConfig

    given = [option for option, (name, _) in SET_OPTIONS.items() if getattr(args, name) is not None]
    robust = {}
    if args.scenario_set is None:
        if given:
            verb = "goes" if len(given) == 1 else "go"
            raise InputError(f"{', '.join(given)} {verb} with --scenario-set, which is not given")
    else:
        if args.scenario:
            raise InputError("--scenario and --scenario-set exclude each other; give one")
        for name, default in SET_OPTIONS.values():
            if getattr(args, name) is None:
                setattr(args, name, default)
        robust = {
            "scenario_set": args.scenario_set,
            "variants": args.variants,
            "set_seed": args.set_seed,
            "risk": args.risk,
        }
    if args.start == "design":
        raise InputError("--start must be paper or FILE.json")
    start = resolve_gains_arg(args.start, args.controller)
    freeze = tuple(dict.fromkeys(n.strip() for n in args.freeze.split(",") if n.strip()))
    robot = task.robot_of(args)
    limit = task.torque_limit_of(args, robot)
    period = task.period_of(args)
    path = task.path_scenario(args, robot, period)
    if args.scenario_set is not None:
        if path is not None:
            raise InputError("--path and --scenario-set exclude each other; give one")
        if robot is not None and robot.has_realism:
            raise InputError(
                f"--robot {args.robot!r} has a [realism] table; a --scenario-set draws its own "
                "imperfections, so give a robot file without one"
            )
        scenarios: tuple = PAPER_SCENARIOS
    else:
        names = list(args.scenario or ([] if path is not None else PAPER_SCENARIOS))
        scenarios = (*task.named_scenarios(names, robot), *([path] if path else []))
    try:
        config = SearchConfig(
            controller=args.controller,
            optimizer=args.optimizer,
            scenarios=scenarios,
            torque_limit=limit,
            budget=args.budget,
            popsize=args.popsize,
            seed=args.seed,
            start=start.to_dict(),
            freeze=freeze,
            start_source=args.start if args.start == "paper" else os.path.abspath(args.start),
            dt=args.dt,
            control_period=args.control_period,
            robot=None if robot is None else robot.params,
            bounds=parse_bounds(args.bounds),
            aggregate=args.aggregate,
            **robust,
        )
    except SettingError as exc:
        raise InputError(option_of(exc)) from None
    if path is not None:
        warning = feedforward_warning(path, limit)
        if warning:
            print(warning, file=sys.stderr)
    return config


def parse_bounds(text: str | None) -> dict | None:
    """``--bounds NAME=LO:HI,...`` as ``{name: (low, high)}`` (the values are checked by
    SearchConfig)."""
    if text is None:
        return None
    bounds = {}
    for item in (part.strip() for part in text.split(",")):
        name, _, box = item.partition("=")
        low, _, high = box.partition(":")
        try:
            pair = (float(low), float(high))
        except ValueError:
            raise InputError(
                f"--bounds must be NAME=LO:HI,... (e.g. k2=0.1:3000), got {item!r}"
            ) from None
        if name.strip() in bounds:
            raise InputError(f"--bounds gives {name.strip()} more than once")
        bounds[name.strip()] = pair
    return bounds


def default_out(config: SearchConfig) -> Path:
    return Path("results") / "tune" / f"{config.controller}-{config.optimizer}"


def run(args: argparse.Namespace) -> int:
    from ..files.gains import resolve_gains_arg
    from ..search.checkpoint import CHECKPOINT_NAMES, load_checkpoint
    from ..search.executors import check_executor_available, open_executor
    from ..search.held_out import robust_held_out
    from ..search.loop import run_search

    config = config_from_args(args)
    out = Path(args.out) if args.out is not None else default_out(config)
    if args.out == "":
        raise InputError("--out must not be empty")
    if args.resume and args.overwrite:
        raise InputError("--resume and --overwrite exclude each other")
    folders = [out]
    nominal_gains = None
    if config.scenario_set is not None:
        if args.nominal_gains is not None:
            nominal_gains = resolve_gains_arg(args.nominal_gains, config.controller).to_dict()
        else:
            folders.append(out / "nominal")
    check_executor_available(args.executor)
    probe_folder("--out", out)
    progress = not args.no_progress
    # the lock first, then what the folder holds, then the cluster: a second run into --out is
    # refused before it has seen the folder as free (the search runs under this lock)
    with folder_lock(out):
        for folder in folders:
            if not (args.resume or args.overwrite) and any(
                (folder / name).exists() for name in CHECKPOINT_NAMES
            ):
                raise InputError(
                    f"--out {os.fspath(folder)!r} holds the checkpoint of an earlier search; "
                    "continue it with --resume or discard it with --overwrite"
                )
        state = load_checkpoint(out, config) if args.resume else None  # refused before writing
        if state is not None and state.checkpoint.dropped:
            print(torn_checkpoint_warning(state), file=sys.stderr)
        with open_executor(args.executor) as executor:
            result = run_search(
                config,
                out,
                resume=args.resume,
                progress=progress,
                state=state,
                executor=executor,
                lock=False,
            )
            if config.scenario_set is not None and result.status == "complete":
                scores = robust_held_out(
                    result,
                    out,
                    args.held_out,
                    nominal_gains=nominal_gains,
                    resume=args.resume,
                    progress=progress,
                    executor=executor,
                )
                if scores is None:
                    return INTERRUPTED_STATUS
                if not args.json:
                    print(format_held_out(scores, config.scenario_set))
    sys.stdout.flush()  # the search's own lines first, the warnings after them
    if result.status == "complete":  # an interrupted search's best so far is no verdict
        for edge in result.summary["at_bounds"]:
            print(at_bounds_warning(edge, config), file=sys.stderr)
    if args.json:
        doc = {**result.summary, "out": os.fspath(out), "timing": result.timing}
        print(json.dumps(doc, allow_nan=False))
    else:
        print_result(result, out)
    return INTERRUPTED_STATUS if result.status == "interrupted" else 0


def torn_checkpoint_warning(state: SearchState) -> str:
    """The warning line of a checkpoint whose last record a crash cut short: the run resumes
    from the generation before it, and its next write cuts the torn bytes off."""
    writer = state.checkpoint
    return (
        f"warning: the checkpoint {os.fspath(writer.path)!r} ends in a record cut short "
        f"({writer.dropped} bytes, left by a crash or a full disk as it was written); resuming "
        f"from generation {state.generation}"
    )


def at_bounds_warning(edge: dict, config: SearchConfig) -> str:
    """The warning line of a tuned gain at its box's edge (``summary.json``'s ``at_bounds``)."""
    low, high = config.box_record()[edge["gain"]]
    return (
        f"warning: tuned {edge['gain']} = {edge['value']:.6g} is at the {edge['edge']} edge of its "
        f"box [{low:g}, {high:g}]; a wider box may do better (--bounds "
        f"{edge['gain']}=LO:HI)"
    )


def print_result(result: SearchResult, out: Path) -> None:
    """The gains and metrics tables of the hand-tuned and the tuned gains, on stdout."""
    from ..report.tables import gains_table, metrics_table

    s = result.summary
    config = result.config
    head = (
        f"{config.controller} tuned with {config.optimizer} on {', '.join(config.scenario_names)} "
        f"(torque limit {config.limit_text()}, seed {config.seed}): "
        f"{s['evaluations']} evaluations in {s['wall_time_s']:.1f} s"
    )
    if result.status == "interrupted":
        head += f", interrupted after generation {s['generations']} of {config.generations}"
    print(head)
    print(gains_table([("hand-tuned", s["hand_tuned"]["gains"]), ("tuned", s["best"]["gains"])]))
    print()
    rows = []
    for label, key in (("hand-tuned", "hand_tuned"), ("tuned", "best")):
        for name, m in s[key]["metrics"]["scenarios"].items():
            rows.append((label, name, m))
    ratio = () if config.reference_records is None else (("ratio", "cost / ref", "{:.3g}"),)
    print(metrics_table(rows, ratio))
    if config.reference_records is not None:
        print("\nreferences: " + reference_text(config.reference_records))
    print(
        f"\ncost ({config.aggregate_label()}): hand-tuned {s['hand_tuned']['metrics']['cost']:.4g}, "
        f"tuned {s['best']['metrics']['cost']:.4g}"
    )
    print(f"written to {os.fspath(out)}/")
    if result.status == "interrupted":
        print("resume with the same options and --resume", file=sys.stderr)


def reference_text(records: Mapping[str, dict]) -> str:
    """``paper-origin 0.0004087 (bound), ...``: each scenario's reference cost and its source."""
    return ", ".join(f"{n} {r['value']:.4g} ({r['source']})" for n, r in records.items())


def format_held_out(scores: Mapping[str, dict], set_name: str) -> str:
    """A few lines of text: each gain set's divergences, median and p95 of ITAE and cost."""
    lines = [f"held-out {set_name} variants ({next(iter(scores.values()))['variants']}):"]
    for label, entry in scores.items():
        itae_m = entry["median"].get("itae_position", float("nan"))
        itae_p = entry["p95"].get("itae_position", float("nan"))
        lines.append(
            f"  {label:8s} diverged {entry['diverged']:3d}   ITAE median {itae_m:.4g}  "
            f"p95 {itae_p:.4g}   cost median {entry['median']['cost']:.4g}  "
            f"p95 {entry['p95']['cost']:.4g}"
        )
    return "\n".join(lines)
