"""The gain search loop: ask the optimiser for one generation, score it with one batched rollout
(:class:`tune.search.objective.Objective`), tell the optimiser, append a history row and write the
checkpoint (:mod:`tune.search.checkpoint`), until the budget is spent.

Budget accounting: one evaluation is one candidate (over all scenarios); a run has
``budget // popsize`` generations, fewer only if the optimiser's ``stop()`` says it is done first.
SIGINT (and SIGTERM, which the command line maps onto it) finishes the current generation, writes
the checkpoint and the best-so-far outputs (:mod:`tune.search.outputs`) and ends the search with status
``"interrupted"``; one that arrives after the last generation lets the outputs be written and
then raises KeyboardInterrupt; a second one raises KeyboardInterrupt at once, leaving every file
complete (they are written atomically) and the last generation's checkpoint; resuming continues from
the checkpoint to the same budget and ends with exactly the result of an uninterrupted run with
the same seed (the history's wall-time column aside).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from wmr_gym.controllers import gains_class

from ..files.lock import folder_lock
from ..interrupts import StopOnSigint
from .checkpoint import load_checkpoint, save_checkpoint
from .executors import Executor
from .objective import Objective
from .outputs import summary_document, write_outputs
from .settings import SearchConfig
from .state import SearchResult, SearchState, new_state


def step(state: SearchState, objective: Objective) -> None:
    """One generation: ask, evaluate in one batched rollout, tell, record."""
    opt = state.optimizer
    x = opt.ask()
    ev = objective.evaluate(x)
    best_before = opt.result.best_cost
    opt.tell(x, ev.cost, ev.objectives)
    state.generation += 1
    i = int(np.argmin(ev.cost))
    if opt.result.best_cost < best_before:  # the new best is this generation's best, row i
        state.best = ev.row(i)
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


def run_search(
    config: SearchConfig,
    out: str | os.PathLike | None,
    *,
    resume: bool = False,
    progress: bool = True,
    should_stop: Callable[[SearchState], bool] | None = None,
    state: SearchState | None = None,
    executor: Executor | None = None,
    lock: bool = True,
) -> SearchResult:
    """Run (or resume) a search; write its checkpoint every generation and its outputs at the end.

    Args:
        config: the settings.
        out: output folder (created if missing, and locked while the search runs:
            :func:`tune.files.lock.folder_lock`), or None to write nothing.
        resume: continue from ``out``'s checkpoint (or from ``state`` if given).
        progress: show a tqdm progress bar on stderr.
        should_stop: called after every generation's checkpoint; True stops the search as SIGINT
            does (status ``"interrupted"``).
        state: a state already loaded with :func:`tune.search.checkpoint.load_checkpoint` (otherwise a
            resumed search loads it once it holds the folder's lock).
        executor: where each generation's batched rollout runs (:mod:`tune.search.executors`; default
            this process); the result is the same on every executor.
        lock: lock ``out`` for the search (False: the caller holds its lock already, taken
            before it looked at the folder).
    """
    if out is None:
        return _run(config, None, resume, progress, should_stop, state, executor)
    Path(out).mkdir(parents=True, exist_ok=True)
    if not lock:
        return _run(config, out, resume, progress, should_stop, state, executor)
    with folder_lock(out):
        return _run(config, out, resume, progress, should_stop, state, executor)


def _run(
    config: SearchConfig,
    out: str | os.PathLike | None,
    resume: bool,
    progress: bool,
    should_stop: Callable[[SearchState], bool] | None,
    state: SearchState | None,
    executor: Executor | None,
) -> SearchResult:
    objective = config.objective(executor)
    if state is None:
        state = load_checkpoint(out, config) if resume else new_state(config, objective)
    paper = gains_class(config.controller).paper()
    with StopOnSigint() as sigint:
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
        best = objective.record(state.best.gains[0])
        run_evals = state.evaluations - evaluations_before
        timing = {
            "warmup_s": warmup_s,
            "search_s": search_s,
            "evaluations_this_run": run_evals,
            "evaluations_per_s": run_evals / search_s if search_s > 0 else None,
        }
        at_bounds = objective.at_bounds(state.best.gains[0])
        summary = summary_document(config, state, status, best, paper, hand, at_bounds)
        result = SearchResult(config, state, status, best, hand, summary, timing)
        if out is not None:
            write_outputs(Path(out), result, objective)
        if sigint.requested and status == "complete":
            # SIGINT while the last generation or the outputs were being written: the outputs
            # are complete, and the command stops here (exit status 130) as asked.
            raise KeyboardInterrupt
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
    """Run generations up to the budget (or until the optimiser stops), checkpointing each;
    ``"interrupted"`` if ``stop()`` turned true first, else ``"complete"``."""
    from tqdm import tqdm

    def done() -> bool:
        return state.generation >= config.generations or state.optimizer.stop()

    t0, elapsed0 = time.perf_counter(), state.elapsed_s
    with tqdm(
        total=config.generations,
        initial=state.generation,
        unit="gen",
        desc=f"{config.controller} {config.optimizer}",
        disable=not progress,
        file=sys.stderr,
    ) as bar:
        while not done():
            step(state, objective)
            state.elapsed_s = elapsed0 + time.perf_counter() - t0
            state.history[-1]["wall_time_s"] = state.elapsed_s
            if out is not None:
                save_checkpoint(out, config, state)
            bar.set_postfix(best=f"{state.best_cost:.4g}", refresh=False)
            bar.update(1)
            if stop() and not done():
                return "interrupted"
    return "complete"
