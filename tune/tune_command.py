"""``python -m tune tune``: search the gains of one controller with CMA-ES, a GA, NSGA-II or random
search, checkpointing every generation.

The search itself is :mod:`tune.search`; this module turns the command line into a
:class:`tune.settings.SearchConfig`. Every input is validated before the output folder is created,
so bad input writes nothing; the folder is then probed by writing (:mod:`tune.paths`) and locked
for the run (:mod:`tune.lock`). SIGINT or SIGTERM ends the run with exit status 130 after writing
the checkpoint and the best-so-far outputs; ``--resume`` continues from the checkpoint in
``--out``, and a fresh run into a folder holding one needs ``--overwrite``.

Outputs in ``--out``: see :mod:`tune.outputs`, plus ``checkpoint.npz`` (:mod:`tune.checkpoint`).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import wmr_gym
from wmr_gym import ScenarioSet
from wmr_gym.controllers import CONTROLLERS, gains_class
from wmr_gym.cost import parse_risk
from wmr_gym.scenario_sets import MAX_VARIANTS as MAX_SET_VARIANTS
from wmr_gym.scenario_sets import SETS

from .args import add_torque_limit_option
from .checkpoint import CHECKPOINT, LEGACY_CHECKPOINT, load_checkpoint
from .cli import INTERRUPTED_STATUS
from .errors import CliError
from .executors import add_executor_option, check_executor_available, open_executor
from .gains_io import resolve_gains_arg
from .optimizers import OPTIMIZERS, default_popsize, min_popsize
from .outputs import print_result
from .paths import probe_folder
from .report import write_json
from .robust import DEFAULT_HELD_OUT, format_held_out, held_out_scores, nominal_config
from .search import run_search
from .settings import (
    DEFAULT_BUDGET,
    MAX_BUDGET,
    MAX_GENERATION_RUNS,
    MAX_POPSIZE,
    PAPER_SCENARIOS,
    PAPER_TORQUE_LIMIT,
    SearchConfig,
)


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
    p.add_argument("--controller", required=True, choices=sorted(CONTROLLERS))
    p.add_argument("--optimizer", default="cmaes", choices=OPTIMIZERS)
    p.add_argument(
        "--scenario",
        action="append",
        choices=list(wmr_gym.SCENARIOS),
        metavar="NAME",
        help=f"scenario (repeatable; default: {' and '.join(PAPER_SCENARIOS)}); "
        f"one of {', '.join(wmr_gym.SCENARIOS)}",
    )
    p.add_argument(
        "--scenario-set",
        choices=SETS,
        default=None,
        help="robust tuning: aggregate the cost over --variants training variants of this set "
        "instead of --scenario, then score on its held-out split",
    )
    p.add_argument("--variants", type=int, default=None, help="training variants (default 32)")
    p.add_argument("--set-seed", type=int, default=None, help="the scenario set's seed (default 0)")
    p.add_argument(
        "--risk",
        default=None,
        metavar="{mean,cvar:A}",
        help="aggregate over variants by their mean or the CVaR of the worst fraction A",
    )
    p.add_argument(
        "--held-out",
        type=int,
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
    add_torque_limit_option(p, PAPER_TORQUE_LIMIT)
    p.add_argument(
        "--budget",
        type=int,
        default=DEFAULT_BUDGET,
        metavar="EVALUATIONS",
        help=f"candidates to evaluate (default {DEFAULT_BUDGET})",
    )
    p.add_argument(
        "--popsize",
        type=int,
        default=None,
        help="candidates per generation (default 10 for cmaes, 20 for the others)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the optimiser (default 0)")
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
    """Validate the arguments into a SearchConfig; CliError naming the first problem."""
    controller = args.controller
    names = gains_class(controller).names()
    scenarios = tuple(args.scenario or PAPER_SCENARIOS)
    repeated = sorted({s for s in scenarios if scenarios.count(s) > 1})
    if repeated:
        raise CliError(f"--scenario {', '.join(repeated)} given more than once")
    robust = {}
    set_options = {
        "--variants": args.variants,
        "--set-seed": args.set_seed,
        "--risk": args.risk,
        "--held-out": args.held_out,
        "--nominal-gains": args.nominal_gains,
    }
    if args.scenario_set is None:
        given = [name for name, value in set_options.items() if value is not None]
        if given:
            verb = "goes" if len(given) == 1 else "go"
            raise CliError(f"{', '.join(given)} {verb} with --scenario-set, which is not given")
    else:
        args.variants = 32 if args.variants is None else args.variants
        args.set_seed = 0 if args.set_seed is None else args.set_seed
        args.risk = "mean" if args.risk is None else args.risk
        args.held_out = DEFAULT_HELD_OUT if args.held_out is None else args.held_out
        if args.scenario:
            raise CliError("--scenario and --scenario-set exclude each other; give one")
        if not 1 <= args.variants <= MAX_SET_VARIANTS:
            raise CliError(f"--variants must be in [1, {MAX_SET_VARIANTS}], got {args.variants}")
        if not 1 <= args.held_out <= MAX_SET_VARIANTS:
            raise CliError(f"--held-out must be in [1, {MAX_SET_VARIANTS}], got {args.held_out}")
        if args.set_seed < 0:
            raise CliError(f"--set-seed must be >= 0, got {args.set_seed}")
        try:
            parse_risk(args.risk)
        except ValueError as exc:
            raise CliError(f"--risk: {exc}") from None
        robust = {
            "scenario_set": args.scenario_set,
            "variants": args.variants,
            "set_seed": args.set_seed,
            "risk": args.risk,
        }
        tasks = ScenarioSet(args.scenario_set, "train", args.set_seed).draw(args.variants)
        scenarios = tuple(s.name for s in tasks)
    freeze = tuple(dict.fromkeys(n.strip() for n in args.freeze.split(",") if n.strip()))
    unknown = [n for n in freeze if n not in names]
    if unknown:
        raise CliError(
            f"--freeze: unknown {controller} gain(s) {', '.join(unknown)}; allowed: {', '.join(names)}"
        )
    n_free = len(names) - len(freeze)
    if n_free == 0:
        raise CliError(f"--freeze leaves no {controller} gain to tune")
    if args.optimizer == "cmaes" and n_free < 2:
        raise CliError("--optimizer cmaes needs at least 2 free gains; freeze fewer")
    popsize = args.popsize if args.popsize is not None else default_popsize(args.optimizer, n_free)
    if popsize < min_popsize(args.optimizer):
        raise CliError(
            f"--popsize must be >= {min_popsize(args.optimizer)} for {args.optimizer}, got {popsize}"
        )
    if popsize > MAX_POPSIZE:
        raise CliError(f"--popsize must be <= {MAX_POPSIZE}, got {popsize}")
    if popsize * len(scenarios) > MAX_GENERATION_RUNS:
        raise CliError(
            f"--popsize {popsize} x {len(scenarios)} scenarios is {popsize * len(scenarios)} runs "
            f"per generation; at most {MAX_GENERATION_RUNS}"
        )
    if args.budget > MAX_BUDGET:
        raise CliError(f"--budget must be <= {MAX_BUDGET} evaluations, got {args.budget}")
    if args.budget < popsize:
        raise CliError(
            f"--budget {args.budget} is below one generation ({popsize} evaluations); "
            "raise --budget or lower --popsize"
        )
    if args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    if args.start == "design":
        raise CliError("--start must be paper or FILE.json")
    start = resolve_gains_arg(args.start, controller)
    return SearchConfig(
        controller=controller,
        optimizer=args.optimizer,
        scenarios=scenarios,
        torque_limit=args.torque_limit,
        budget=args.budget,
        popsize=popsize,
        seed=args.seed,
        start=start.to_dict(),
        freeze=freeze,
        start_source=args.start if args.start == "paper" else os.path.abspath(args.start),
        **robust,
    )


def default_out(config: SearchConfig) -> Path:
    return Path("results") / "tune" / f"{config.controller}-{config.optimizer}"


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    out = Path(args.out) if args.out is not None else default_out(config)
    if args.out == "":
        raise CliError("--out must not be empty")
    if args.resume and args.overwrite:
        raise CliError("--resume and --overwrite exclude each other")
    folders = [out]
    nominal_gains = None
    if config.scenario_set is not None:
        if args.nominal_gains is not None:
            nominal_gains = resolve_gains_arg(args.nominal_gains, config.controller).to_dict()
        else:
            folders.append(out / "nominal")
    for folder in folders:
        if not (args.resume or args.overwrite) and any(
            (folder / name).exists() for name in (CHECKPOINT, LEGACY_CHECKPOINT)
        ):
            raise CliError(
                f"--out {os.fspath(folder)!r} holds the checkpoint of an earlier search; continue "
                "it with --resume or discard it with --overwrite"
            )
    check_executor_available(args.executor)
    if args.resume:
        load_checkpoint(out, config)  # refused now, before anything is written
    probe_folder("--out", out)
    with open_executor(args.executor) as executor:
        return _run(args, config, out, nominal_gains, executor)


def _run(args, config: SearchConfig, out: Path, nominal_gains: dict | None, executor) -> int:
    progress = not args.no_progress
    result = run_search(config, out, resume=args.resume, progress=progress, executor=executor)
    if config.scenario_set is not None and result.status == "complete":
        if nominal_gains is None:
            nominal_dir = out / "nominal"
            resume = args.resume and (nominal_dir / CHECKPOINT).exists()
            nominal = run_search(
                nominal_config(config),
                nominal_dir,
                resume=resume,
                progress=progress,
                executor=executor,
            )
            if nominal.status != "complete":
                return INTERRUPTED_STATUS
            nominal_gains = nominal.best_gains
        paper = gains_class(config.controller).paper().to_dict()
        scores = held_out_scores(
            config,
            {"robust": result.best_gains, "nominal": nominal_gains, "paper": paper},
            args.held_out,
        )
        result.summary["held_out"] = scores
        write_json(out / "summary.json", result.summary)
        if not args.json:
            print(format_held_out(scores, config.scenario_set))
    if args.json:
        doc = {**result.summary, "out": os.fspath(out), "timing": result.timing}
        print(json.dumps(doc, allow_nan=False))
    else:
        print_result(result, out)
    return INTERRUPTED_STATUS if result.status == "interrupted" else 0
