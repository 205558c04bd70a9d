"""The search's and the studies' names, defaults and limits that the command line lists and checks
while it parses, in a module that imports nothing, so that ``--help`` and every usage error answer
before the search, the studies or their dependencies load. The modules that implement each one
take it from here."""

from __future__ import annotations

from dataclasses import dataclass

OPTIMIZERS = ("cmaes", "ga", "nsga2", "random")  # tune.search.optimizers
PAPER_SCENARIOS = ("paper-origin", "paper-offset")  # the paper's two tasks, sec. 5 and 6.1
DEFAULT_BUDGET = 1500  # evaluations of one search
DEFAULT_VARIANTS = 32  # training variants of a robust search
DEFAULT_HELD_OUT = 100  # variants a robust search's gains are scored on
MAX_CELLS = 1000  # searches in one sweep
MAX_SEEDS = 100  # bench-optimizers: runs per optimiser and controller
MAX_REPEATS = 1000  # perf: timed repeats of each measurement
COMPARE_VARIANTS = 32  # held-out variants an RL comparison scores on, by default
# perf --table's rows (tune.studies.perf.table.ROWS), and those that run only when named
PERF_ROWS = (
    "help",
    "bad_input",
    "main_job",
    "main_job_cold",
    "realistic_step",
    "vector_env",
    "robust_search",
)
PERF_SLOW_ROWS = ("robust_search",)


@dataclass(frozen=True)
class Budgets:
    """Evaluations of the main job's searches: ``main`` on both paper scenarios (each
    evaluation one candidate on both), ``origin`` on paper-origin alone."""

    main: int = 2000
    origin: int = 1500
