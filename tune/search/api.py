"""``tune.run``: one gain search from Python, with the command line's outputs and resume."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from wmr_gym import Scenario

from ..errors import InputError
from .checkpoint import CHECKPOINT_NAMES
from .executors import Executor
from .loop import run_search
from .settings import DEFAULT_BUDGET, PAPER_SCENARIOS, SearchConfig
from .state import SearchResult, SearchState


def run(
    scenarios: Sequence[str | Scenario] = PAPER_SCENARIOS,
    *,
    controller: str,
    optimizer: str = "cmaes",
    budget: int = DEFAULT_BUDGET,
    out: str | os.PathLike | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = False,
    executor: Executor | None = None,
    should_stop: Callable[[SearchState], bool] | None = None,
    **settings: Any,
) -> SearchResult:
    """Tune one controller's gains on ``scenarios``, as ``python -m tune tune`` does.

    Args:
        scenarios: built-in scenario names or :class:`wmr_gym.Scenario` objects (a path of one's
            own, :class:`wmr_gym.PathReference`, on a robot of one's own); a Scenario that is not a
            built-in one is recorded in ``summary.json`` and in the checkpoint as data.
        controller: ``"backstepping"`` or ``"pid"``.
        optimizer: ``"cmaes"``, ``"ga"``, ``"nsga2"`` or ``"random"``.
        budget: evaluations (candidates) allowed.
        out: the output folder (``best_gains.json``, ``summary.json``, ``history.csv``,
            ``convergence.png``, ``checkpoint.bin``), or None to write nothing.
        resume: continue the search whose checkpoint is in ``out``; the settings must be the
            same, and the result is the one an uninterrupted search gives, bit for bit.
        overwrite: start afresh in an ``out`` that holds a checkpoint (of any version).
        progress: show a progress bar on stderr.
        executor: where the rollouts run (:mod:`tune.search.executors`; default this process).
        should_stop: called after every generation's checkpoint; True stops the search (status
            ``"interrupted"``, outputs written), to be continued with ``resume=True``.
        settings: any other :class:`~tune.search.settings.SearchConfig` field: ``torque_limit``
            [N m] (default 0.3, the paper's), ``seed``, ``popsize``, ``dt`` and
            ``control_period`` [s], ``bounds`` ``{gain: (low, high)}``, ``freeze``, ``start``,
            ``weights``, ``scenario_set``, ``robot``, ``aggregate`` (``"mean"``,
            ``"normalized"`` or ``"worst"``) and ``references`` ``{scenario: cost}``...

    Returns:
        The :class:`~tune.search.state.SearchResult`: ``best`` (the tuned Gains), ``summary``
        (what ``summary.json`` holds) and ``status`` (``"complete"`` or ``"interrupted"``).

    Raises:
        ValueError: a bad setting (:class:`~tune.errors.SettingError` names it), or an ``out``
            holding a checkpoint without ``resume`` or ``overwrite``.
    """
    if isinstance(scenarios, (str, Scenario)):
        scenarios = [scenarios]
    config = SearchConfig(
        controller=controller,
        optimizer=optimizer,
        scenarios=tuple(scenarios),
        budget=budget,
        **settings,
    )
    if out is not None:
        if resume and overwrite:
            raise InputError("resume and overwrite exclude each other")
        if not (resume or overwrite) and any((Path(out) / n).exists() for n in CHECKPOINT_NAMES):
            raise InputError(
                f"{os.fspath(out)!r} holds the checkpoint of an earlier search; continue it with "
                "resume=True or discard it with overwrite=True"
            )
    return run_search(
        config, out, resume=resume, progress=progress, should_stop=should_stop, executor=executor
    )
