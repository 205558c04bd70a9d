"""The settings of a gain search (:class:`SearchConfig`) and the tuner's defaults.

A SearchConfig holds everything that determines a search's result; its :meth:`~SearchConfig.settings`
record goes into ``summary.json`` and into the checkpoint, where a resumed search checks it
against its own.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from wmr_gym import CostWeights, ScenarioSet
from wmr_gym.controllers import gains_class

from .executors import Executor
from .objective import Objective
from .optimizers import SIGMA0

PAPER_SCENARIOS = ("paper-origin", "paper-offset")
PAPER_TORQUE_LIMIT = 0.3  # N m: the PID torque peak the paper reports (sec. 6.2)
DEFAULT_BUDGET = 1500
NSGA2_OBJECTIVES = ("tracking_cost", "energy_cost")
# Work caps, checked before any work. A generation's batched rollout needs about 1.5 kB per
# candidate and scenario (15 MB per scenario at the popsize cap, plus the optimiser's own
# O(popsize x gains^2) work); a checkpoint holds every candidate told, about 100 B each (10 MB at
# the budget cap), and is rewritten after every generation.
MAX_BUDGET = 100_000  # evaluations of one search
MAX_POPSIZE = 10_000  # candidates per generation
MAX_GENERATION_RUNS = 1_000_000  # candidates x scenarios of one generation: about 1.5 GB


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
        scenario_set: a scenario set's name: the cost aggregates over ``variants`` of its
            training split (seed ``set_seed``) instead of ``scenarios``, which then holds their
            names.
        variants: how many training variants.
        set_seed: the scenario set's seed.
        risk: ``"mean"`` or ``"cvar:A"`` (:func:`wmr_gym.cost.risk_cost`).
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
    scenario_set: str | None = None
    variants: int = 0
    set_seed: int = 0
    risk: str = "mean"

    @property
    def generations(self) -> int:
        return self.budget // self.popsize

    def tasks(self) -> tuple:
        """What the cost aggregates over: the scenario names, or the set's training variants."""
        if self.scenario_set is None:
            return self.scenarios
        return tuple(ScenarioSet(self.scenario_set, "train", self.set_seed).draw(self.variants))

    def objective(self, executor: Executor | None = None) -> Objective:
        """The search's objective; its batched rollouts run on ``executor`` (default: here)."""
        return Objective(
            self.controller,
            self.tasks(),
            torque_limit=self.torque_limit,
            start=gains_class(self.controller).from_dict(self.start),
            freeze=self.freeze,
            weights=self.weights,
            dt=self.dt,
            risk=self.risk,
            executor=executor,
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
        if self.scenario_set is not None:
            doc["scenario_set"] = {
                "name": self.scenario_set,
                "split": "train",
                "variants": self.variants,
                "seed": self.set_seed,
                "risk": self.risk,
            }
        if self.optimizer == "cmaes":
            doc["sigma0"] = SIGMA0
        if self.optimizer == "nsga2":
            doc["objectives"] = list(NSGA2_OBJECTIVES)
        return doc

    def limit_text(self) -> str:
        """The torque limit for titles and messages: ``"0.3 N m"`` or ``"none"``."""
        return "none" if self.torque_limit is None else f"{self.torque_limit:g} N m"
