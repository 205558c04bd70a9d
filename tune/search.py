"""``python -m tune tune``: search the gains of one controller with CMA-ES, a GA, NSGA-II or random
search, checkpointing every generation.

The search loop asks the optimiser for one generation, scores it with one batched rollout
(:class:`tune.objective.Objective`), tells the optimiser, appends a history row and writes
``checkpoint.pkl`` (optimiser with its RNG, history, best so far) atomically. Budget accounting:
one evaluation is one candidate (over all scenarios); a run has ``budget // popsize`` generations.
SIGINT finishes the current generation, writes the checkpoint and the best-so-far outputs and
exits with status 130; ``--resume`` continues from the checkpoint to the same budget and ends with
exactly the result of an uninterrupted run with the same seed (the history's wall-time column
aside).

Outputs in ``--out``: ``best_gains.json`` (a gains file for ``evaluate --gains``),
``history.csv``, ``summary.json``, ``convergence.png`` and, for nsga2, ``pareto.csv`` and
``pareto.png``. Every input is validated before the output folder is created, so bad input writes
nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

import wmr_gym
from wmr_gym import CostWeights
from wmr_gym.atomic import write_atomic_bytes
from wmr_gym.controllers import CONTROLLERS, gains_class

from . import report
from .args import torque_limit_arg
from .errors import CliError
from .gains_io import gains_document, resolve_gains_arg
from .objective import Objective
from .optimizers import (
    OPTIMIZERS,
    SIGMA0,
    Optimizer,
    default_popsize,
    make_optimizer,
    min_popsize,
)

PAPER_SCENARIOS = ("paper-origin", "paper-offset")
PAPER_TORQUE_LIMIT = 0.3  # N m: the PID torque peak the paper reports (sec. 6.2)
DEFAULT_BUDGET = 1500
CHECKPOINT = "checkpoint.pkl"
CHECKPOINT_VERSION = 1
INTERRUPTED_STATUS = 130  # 128 + SIGINT, the shell's convention
NSGA2_OBJECTIVES = ("tracking_cost", "energy_cost")


@dataclass(frozen=True)
class SearchConfig:
    """Everything that determines a search's result.

    Attributes:
        controller: ``"backstepping"`` or ``"pid"``.
        optimizer: one of ``OPTIMIZERS``.
        scenarios: scenario names; the cost is their mean.
        torque_limit: per-wheel torque limit [N m], None for none.
        budget: evaluations (candidates) allowed; ``budget // popsize`` generations run.
        popsize: candidates per generation.
        seed: seeds the optimiser's Generator.
        start: the start gains ``{name: value}``; frozen gains keep these values.
        freeze: names of the frozen gains.
        start_source: ``"paper"`` or the start file's path (for the record).
        dt: integration and control period [s].
        weights: the cost weights (default: the shared ``CostWeights()``).
    """

    controller: str
    optimizer: str
    scenarios: tuple[str, ...]
    torque_limit: float | None
    budget: int
    popsize: int
    seed: int
    start: dict
    freeze: tuple[str, ...] = ()
    start_source: str = "paper"
    dt: float = 1e-3
    weights: CostWeights = field(default_factory=CostWeights)

    @property
    def generations(self) -> int:
        return self.budget // self.popsize

    def objective(self) -> Objective:
        return Objective(
            self.controller,
            self.scenarios,
            torque_limit=self.torque_limit,
            start=gains_class(self.controller).from_dict(self.start),
            freeze=self.freeze,
            weights=self.weights,
            dt=self.dt,
        )

    def settings(self) -> dict:
        """JSON-ready record of the settings (``summary.json``'s ``settings``)."""
        doc = {
            "controller": self.controller,
            "optimizer": self.optimizer,
            "scenarios": list(self.scenarios),
            "torque_limit": self.torque_limit,
            "budget": self.budget,
            "popsize": self.popsize,
            "generations": self.generations,
            "seed": self.seed,
            "freeze": list(self.freeze),
            "start": self.start_source,
            "start_gains": dict(self.start),
            "dt": self.dt,
            "cost_weights": asdict(self.weights),
            "search_space": "normalised log-gain coordinates in [-1, 1] over the Gains BOUNDS",
            "bounds": {n: list(b) for n, b in gains_class(self.controller).BOUNDS.items()},
        }
        if self.optimizer == "cmaes":
            doc["sigma0"] = SIGMA0
        if self.optimizer == "nsga2":
            doc["objectives"] = list(NSGA2_OBJECTIVES)
        return doc


@dataclass
class SearchState:
    """What a checkpoint holds: the optimiser (with its RNG), the history and the best so far."""

    optimizer: Optimizer
    generation: int = 0
    evaluations: int = 0
    history: list = field(default_factory=list)
    best_x: np.ndarray | None = None
    best_cost: float = math.inf
    elapsed_s: float = 0.0
    archive: dict | None = None  # nsga2: every candidate's x, gains, objectives and cost


@dataclass
class SearchResult:
    """A finished or interrupted search and the documents written for it."""

    config: SearchConfig
    state: SearchState
    status: str
    summary: dict
    timing: dict

    @property
    def best_gains(self) -> dict:
        return self.summary["best"]["gains"]


def new_state(config: SearchConfig, objective: Objective) -> SearchState:
    """A fresh search state with its optimiser."""
    opt = make_optimizer(config.optimizer, objective.x0, config.popsize, config.seed)
    state = SearchState(optimizer=opt)
    if config.optimizer == "nsga2":
        k, n = objective.n_free, len(objective.cls.names())
        state.archive = {
            "x": np.empty((0, k)),
            "gains": np.empty((0, n)),
            "objectives": np.empty((0, 2)),
            "cost": np.empty(0),
        }
    return state


def step(state: SearchState, objective: Objective) -> None:
    """One generation: ask, evaluate in one batched rollout, tell, record."""
    x = state.optimizer.ask()
    ev = objective.evaluate(x)
    state.optimizer.tell(x, ev.cost, ev.objectives)
    state.generation += 1
    state.evaluations += len(x)
    i = int(np.argmin(ev.cost))
    if ev.cost[i] < state.best_cost:
        state.best_cost = float(ev.cost[i])
        state.best_x = x[i].copy()
    if state.archive is not None:
        a = state.archive
        a["x"] = np.vstack([a["x"], x])
        a["gains"] = np.vstack([a["gains"], ev.gains])
        a["objectives"] = np.vstack([a["objectives"], ev.objectives])
        a["cost"] = np.concatenate([a["cost"], ev.cost])
    state.history.append(
        {
            "generation": state.generation,
            "evaluations": state.evaluations,
            "best_cost": state.best_cost,
            "generation_best_cost": float(ev.cost[i]),
            "median_cost": float(np.median(ev.cost)),
        }
    )


def checkpoint_path(out: str | os.PathLike) -> Path:
    return Path(out) / CHECKPOINT


def save_checkpoint(out: str | os.PathLike, config: SearchConfig, state: SearchState) -> None:
    """Pickle the state with the settings it belongs to, atomically."""
    payload = {"version": CHECKPOINT_VERSION, "settings": config.settings(), "state": state}
    write_atomic_bytes(checkpoint_path(out), pickle.dumps(payload))


def load_checkpoint(out: str | os.PathLike, config: SearchConfig) -> SearchState:
    """The state in ``out``'s checkpoint; CliError if it is missing, unreadable or was written for
    other settings."""
    path = checkpoint_path(out)
    try:
        payload = pickle.loads(path.read_bytes())
    except FileNotFoundError:
        raise CliError(f"--resume: no checkpoint {os.fspath(path)!r}") from None
    except Exception as exc:
        raise CliError(f"--resume: cannot read checkpoint {os.fspath(path)!r}: {exc}") from None
    if not isinstance(payload, dict) or payload.get("version") != CHECKPOINT_VERSION:
        raise CliError(f"--resume: {os.fspath(path)!r} is not a checkpoint of this version")
    saved, now = payload["settings"], config.settings()
    differ = [k for k in sorted(set(saved) | set(now)) if saved.get(k) != now.get(k)]
    if differ:
        raise CliError(
            f"--resume: the checkpoint in {os.fspath(out)!r} was written with other settings "
            f"({', '.join(f'{k}: {saved.get(k)!r} there, {now.get(k)!r} now' for k in differ)}); "
            "resume with the same options"
        )
    return payload["state"]


class _StopOnSigint:
    """While active, the first SIGINT sets ``requested`` (the loop stops after the generation in
    progress); a second one raises KeyboardInterrupt as usual."""

    def __init__(self) -> None:
        self.requested = False
        self._installed = False
        self._previous = None

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> _StopOnSigint:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
            self._installed = True
        return self

    def __exit__(self, *exc) -> None:
        if self._installed:
            previous = signal.SIG_DFL if self._previous is None else self._previous
            signal.signal(signal.SIGINT, previous)


def run_search(
    config: SearchConfig,
    out: str | os.PathLike | None,
    *,
    resume: bool = False,
    progress: bool = True,
    should_stop: Callable[[SearchState], bool] | None = None,
    state: SearchState | None = None,
) -> SearchResult:
    """Run (or resume) a search; write its checkpoint every generation and its outputs at the end.

    Args:
        config: the settings.
        out: output folder (created if missing), or None to write nothing.
        resume: continue from ``out``'s checkpoint (or from ``state`` if given).
        progress: show a tqdm progress bar on stderr.
        should_stop: called after every generation's checkpoint; True stops the search as SIGINT
            does (status ``"interrupted"``).
        state: a state already loaded with :func:`load_checkpoint`.
    """
    objective = config.objective()
    if state is None:
        state = load_checkpoint(out, config) if resume else new_state(config, objective)
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
    paper = gains_class(config.controller).paper()
    with _StopOnSigint() as sigint:
        t0 = time.perf_counter()
        hand = objective.evaluate_gains(paper.to_array()[None, :])  # also compiles the kernel
        warmup_s = time.perf_counter() - t0
        evaluations_before = state.evaluations
        t_search = time.perf_counter()
        status = _generations(
            config,
            objective,
            state,
            out,
            progress=progress,
            stop=lambda: sigint.requested or (should_stop is not None and should_stop(state)),
        )
        search_s = time.perf_counter() - t_search
        best_row = objective.gains(state.best_x[None, :])
        best = objective.evaluate_gains(best_row)
        summary = {
            "settings": config.settings(),
            "status": status,
            "generations": state.generation,
            "evaluations": state.evaluations,
            "wall_time_s": state.elapsed_s,
            "best": {
                "gains": objective.record(best_row[0]).to_dict(),
                "metrics": _metrics_doc(best, 0, config.scenarios),
            },
            "hand_tuned": {
                "gains": paper.to_dict(),
                "metrics": _metrics_doc(hand, 0, config.scenarios),
            },
        }
        run_evals = state.evaluations - evaluations_before
        timing = {
            "warmup_s": warmup_s,
            "search_s": search_s,
            "evaluations_this_run": run_evals,
            "evaluations_per_s": run_evals / search_s if search_s > 0 else math.nan,
        }
        result = SearchResult(config, state, status, summary, timing)
        if out is not None:
            write_outputs(Path(out), result, objective, hand)
    return result


def _generations(
    config: SearchConfig,
    objective: Objective,
    state: SearchState,
    out: str | os.PathLike | None,
    *,
    progress: bool,
    stop: Callable[[], bool],
) -> str:
    """Run generations up to the budget, checkpointing each; ``"interrupted"`` if ``stop()``
    turned true first, else ``"complete"``."""
    from tqdm import tqdm

    t0, elapsed0 = time.perf_counter(), state.elapsed_s
    with tqdm(
        total=config.generations,
        initial=state.generation,
        unit="gen",
        desc=f"{config.controller} {config.optimizer}",
        disable=not progress,
        file=sys.stderr,
    ) as bar:
        while state.generation < config.generations:
            step(state, objective)
            state.elapsed_s = elapsed0 + time.perf_counter() - t0
            state.history[-1]["wall_time_s"] = state.elapsed_s
            if out is not None:
                save_checkpoint(out, config, state)
            bar.set_postfix(best=f"{state.best_cost:.4g}", refresh=False)
            bar.update(1)
            if stop() and state.generation < config.generations:
                return "interrupted"
    return "complete"


def _metrics_doc(ev, row: int, scenarios: Sequence[str]) -> dict:
    return {"cost": float(ev.cost[row]), "scenarios": ev.scenario_metrics(row, scenarios)}


def write_outputs(out: Path, result: SearchResult, objective: Objective, hand) -> None:
    """best_gains.json, history.csv, summary.json, convergence.png (and the nsga2 front)."""
    config, state = result.config, result.state
    best = objective.record(objective.gains(state.best_x[None, :])[0])
    report.write_json(out / "best_gains.json", gains_document(best))
    report.write_csv(
        out / "history.csv",
        report.HISTORY_COLUMNS,
        [[h[c] for c in report.HISTORY_COLUMNS] for h in state.history],
    )
    report.write_json(out / "summary.json", result.summary)
    title = (
        f"{config.controller}, {config.optimizer}, {', '.join(config.scenarios)}, "
        f"torque limit {_limit_text(config.torque_limit)}, seed {config.seed}"
    )
    report.plot_convergence(
        out / "convergence.png",
        state.history,
        hand_tuned_cost=float(hand.cost[0]),
        title=title,
    )
    if state.archive is not None:
        a = state.archive
        front = report.non_dominated(a["objectives"])
        names = objective.cls.names()
        report.write_csv(
            out / "pareto.csv",
            [*names, *NSGA2_OBJECTIVES, "cost"],
            [
                [*map(float, a["gains"][i]), *map(float, a["objectives"][i]), float(a["cost"][i])]
                for i in front
            ],
        )
        report.plot_pareto(
            out / "pareto.png",
            a["objectives"],
            a["objectives"][front],
            hand_tuned=hand.objectives[0],
            title=title,
        )


def _limit_text(limit: float | None) -> str:
    return "none" if limit is None else f"{limit:g} N m"


# --- command line -------------------------------------------------------------------------------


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
        "--torque-limit",
        type=torque_limit_arg,
        default=PAPER_TORQUE_LIMIT,
        metavar="NM",
        help=f"per-wheel torque limit [N m] or 'none' (default {PAPER_TORQUE_LIMIT})",
    )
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
    p.add_argument("--json", action="store_true", help="print one JSON object (summary and timing)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def config_from_args(args: argparse.Namespace) -> SearchConfig:
    """Validate the arguments into a SearchConfig; CliError naming the first problem."""
    controller = args.controller
    names = gains_class(controller).names()
    scenarios = tuple(args.scenario or PAPER_SCENARIOS)
    repeated = sorted({s for s in scenarios if scenarios.count(s) > 1})
    if repeated:
        raise CliError(f"--scenario {', '.join(repeated)} given more than once")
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
    )


def default_out(config: SearchConfig) -> Path:
    return Path("results") / "tune" / f"{config.controller}-{config.optimizer}"


def check_out_dir(out: Path) -> None:
    """CliError if ``out`` exists and is not a folder, or cannot be created."""
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {os.fspath(out)!r} exists and is not a folder")
    parent = next((p for p in [out, *out.parents] if p.exists()), Path("."))
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CliError(f"--out {os.fspath(out)!r}: {os.fspath(parent)!r} is not writable")


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    out = Path(args.out) if args.out else default_out(config)
    check_out_dir(out)
    state = load_checkpoint(out, config) if args.resume else None
    result = run_search(config, out, resume=args.resume, progress=not args.no_progress, state=state)
    if args.json:
        print(json.dumps({**result.summary, "out": os.fspath(out), "timing": result.timing}))
    else:
        print_result(result, out)
    return INTERRUPTED_STATUS if result.status == "interrupted" else 0


def print_result(result: SearchResult, out: Path) -> None:
    s = result.summary
    config = result.config
    head = (
        f"{config.controller} tuned with {config.optimizer} on {', '.join(config.scenarios)} "
        f"(torque limit {_limit_text(config.torque_limit)}, seed {config.seed}): "
        f"{s['evaluations']} evaluations in {s['wall_time_s']:.1f} s"
    )
    if result.status == "interrupted":
        head += f", interrupted after generation {s['generations']} of {config.generations}"
    print(head)
    print(
        report.gains_table(
            [("hand-tuned", s["hand_tuned"]["gains"]), ("tuned", s["best"]["gains"])]
        )
    )
    print()
    rows = []
    for label, key in (("hand-tuned", "hand_tuned"), ("tuned", "best")):
        for name, m in s[key]["metrics"]["scenarios"].items():
            rows.append((label, name, m))
    print(report.metrics_table(rows))
    print(
        f"\ncost (mean over scenarios): hand-tuned {s['hand_tuned']['metrics']['cost']:.4g}, "
        f"tuned {s['best']['metrics']['cost']:.4g}"
    )
    print(f"written to {os.fspath(out)}/")
    if result.status == "interrupted":
        print("resume with the same options and --resume", file=sys.stderr)
