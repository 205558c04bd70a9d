"""The gain search loop: ask the optimiser for one generation, score it with one batched rollout
(:class:`tune.search.objective.Objective`), tell the optimiser, append a history row and write the
checkpoint (:mod:`tune.search.checkpoint`), until the budget is spent.

Independent searches run in lockstep (:func:`run_searches`): one generation of each, all scored
by one batched rollout (:func:`wmr_gym.simulation.rollout_requests`), so that a main job's or a
study's small generations keep the kernel's threads busy. Each member of a batch is integrated
on its own and each optimiser draws from its own generator, so every search's candidates, costs
and outputs are those of running it alone, to the bit (``tests/test_lockstep.py``).

Budget accounting: one evaluation is one candidate (over all scenarios); a run has
``budget // popsize`` generations, fewer only if the optimiser's ``stop()`` says it is done first.
SIGINT (and SIGTERM, which the command line maps onto it) finishes the current generation, writes
the checkpoint and the best-so-far outputs (:mod:`tune.search.outputs`) and ends the search with status
``"interrupted"``; one that arrives after the last generation lets the outputs be written and
then raises KeyboardInterrupt; a second one raises KeyboardInterrupt at once, leaving every file
complete (written atomically; the checkpoint's record by one write call) and the last generation's
checkpoint; resuming continues from
the checkpoint to the same budget and ends with exactly the result of an uninterrupted run with
the same seed (the history's wall-time column aside).
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from wmr_gym.controllers import gains_class

from ..files.lock import folder_lock
from ..interrupts import StopOnSigint
from .checkpoint import load_checkpoint, save_checkpoint
from .executors import Executor, LocalExecutor
from .objective import Evaluation, Objective
from .outputs import summary_document, write_outputs
from .settings import SearchConfig
from .state import SearchResult, SearchState, new_state


def step(state: SearchState, objective: Objective) -> None:
    """One generation: ask, evaluate in one batched rollout, tell, record."""
    x = state.optimizer.ask()
    request = objective.request(objective.gains(x))
    record(state, x, objective.score(request, objective.executor.rollout_requests([request])[0]))


def record(state: SearchState, x: np.ndarray, ev: Evaluation) -> None:
    """Tell the optimiser one generation's scores ``ev`` of its candidates ``x`` and record it."""
    opt = state.optimizer
    best_before = opt.result.best_cost
    opt.tell(x, ev.cost, ev.objectives)
    state.generation += 1
    i = int(np.argmin(ev.cost))
    if opt.result.best_cost < best_before:  # the new best is this generation's best, row i
        state.best = ev.row(i)
    if state.archive is not None:
        state.archive.append(x=x, gains=ev.gains, objectives=ev.objectives, cost=ev.cost)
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
    return run_searches(
        [config],
        [out],
        resume=resume,
        progress=progress,
        should_stop=should_stop,
        states=[state],
        executor=executor,
        lock=lock,
    )[0]


def run_searches(
    configs: Sequence[SearchConfig],
    outs: Sequence[str | os.PathLike | None],
    *,
    resume: bool = False,
    progress: bool = True,
    should_stop: Callable[[SearchState], bool] | None = None,
    states: Sequence[SearchState | None] | None = None,
    executor: Executor | None = None,
    lock: bool = True,
) -> list[SearchResult]:
    """Run independent searches in lockstep, each as :func:`run_search` would run it alone (the
    same candidates, costs and outputs), one generation of all of them per batched rollout.

    ``outs[i]`` is search i's folder (or None) and ``states[i]`` its loaded state (or None); the
    other arguments are :func:`run_search`'s, for every search (``should_stop`` stops all of
    them when it is true of one). A search that reaches its budget stops while the others go
    on; an interrupt stops every unfinished one, each with its checkpoint and best-so-far
    outputs (status ``"interrupted"``)."""
    if len(outs) != len(configs) or (states is not None and len(states) != len(configs)):
        raise ValueError(f"{len(configs)} searches need as many folders and states")
    states = list(states) if states is not None else [None] * len(configs)
    with contextlib.ExitStack() as stack:
        for out in outs:
            if out is not None:
                Path(out).mkdir(parents=True, exist_ok=True)
                if lock:
                    stack.enter_context(folder_lock(out))
        searches = [
            _Search(c, o, resume, s, executor)
            for c, o, s in zip(configs, outs, states, strict=True)
        ]
        return _run(searches, executor or LocalExecutor(), progress, should_stop)


class _Search:
    """One search of a lockstep run: its settings, folder, objective and state."""

    def __init__(self, config, out, resume: bool, state: SearchState | None, executor) -> None:
        self.config, self.out = config, out
        self.objective = config.objective(executor)
        if state is None:
            state = load_checkpoint(out, config) if resume else new_state(config, self.objective)
        self.state = state
        self.paper = gains_class(config.controller).paper()
        self.status = "complete"
        self.evaluations_before = state.evaluations

    def done(self) -> bool:
        return self.state.generation >= self.config.generations or self.state.optimizer.stop()


def _run(
    searches: list[_Search],
    executor: Executor,
    progress: bool,
    should_stop: Callable[[SearchState], bool] | None,
) -> list[SearchResult]:
    with StopOnSigint() as sigint:
        t0 = time.perf_counter()
        requests = [s.objective.request(s.paper.to_array()[None, :]) for s in searches]
        hands = [  # also compiles the kernel
            s.objective.score(r, m)
            for s, r, m in zip(searches, requests, executor.rollout_requests(requests), strict=True)
        ]
        warmup_s = time.perf_counter() - t0
        t_search = time.perf_counter()
        _generations(
            searches,
            executor,
            progress=progress,
            stop=lambda: (
                sigint.requested
                or (should_stop is not None and any(should_stop(s.state) for s in searches))
            ),
        )
        search_s = time.perf_counter() - t_search
        results = []
        for s, hand in zip(searches, hands, strict=True):
            state, objective = s.state, s.objective
            best = objective.record(state.best.gains[0])
            run_evals = state.evaluations - s.evaluations_before
            timing = {
                "warmup_s": warmup_s,
                "search_s": search_s,
                "evaluations_this_run": run_evals,
                "evaluations_per_s": run_evals / search_s if search_s > 0 else None,
            }
            at_bounds = objective.at_bounds(state.best.gains[0])
            summary = summary_document(s.config, state, s.status, best, s.paper, hand, at_bounds)
            result = SearchResult(s.config, state, s.status, best, hand, summary, timing)
            if s.out is not None:
                write_outputs(Path(s.out), result, objective)
            results.append(result)
        if sigint.requested and all(s.status == "complete" for s in searches):
            # SIGINT while the last generation or the outputs were being written: the outputs
            # are complete, and the command stops here (exit status 130) as asked.
            raise KeyboardInterrupt
    return results


def _generations(
    searches: list[_Search], executor: Executor, *, progress: bool, stop: Callable[[], bool]
) -> None:
    """Run generations up to each search's budget (or until its optimiser stops), one of every
    unfinished search per batched rollout, checkpointing each; every unfinished search is
    marked ``"interrupted"`` if ``stop()`` turned true first."""
    from tqdm import tqdm

    first = searches[0].config
    desc = (
        f"{first.controller} {first.optimizer}"
        if len(searches) == 1
        else f"{len(searches)} searches"
    )
    t0 = time.perf_counter()
    elapsed0 = [s.state.elapsed_s for s in searches]
    with tqdm(
        total=sum(s.config.generations for s in searches),
        initial=sum(s.state.generation for s in searches),
        unit="gen",
        desc=desc,
        disable=not progress,
        file=sys.stderr,
    ) as bar:
        while True:
            active = [(k, s) for k, s in enumerate(searches) if not s.done()]
            if not active:
                return
            xs = [s.state.optimizer.ask() for _, s in active]
            requests = [
                s.objective.request(s.objective.gains(x))
                for (_, s), x in zip(active, xs, strict=True)
            ]
            metrics = executor.rollout_requests(requests)
            for (k, s), x, r, m in zip(active, xs, requests, metrics, strict=True):
                record(s.state, x, s.objective.score(r, m))
                s.state.elapsed_s = elapsed0[k] + time.perf_counter() - t0
                s.state.history[-1]["wall_time_s"] = s.state.elapsed_s
                if s.out is not None:
                    save_checkpoint(s.out, s.config, s.state)
            if len(searches) == 1:
                bar.set_postfix(best=f"{searches[0].state.best_cost:.4g}", refresh=False)
            bar.update(len(active))
            if stop():
                for s in searches:
                    if not s.done():
                        s.status = "interrupted"
                return
