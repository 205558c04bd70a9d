"""The settings of a gain search (:class:`SearchConfig`), their one validation, and the tuner's
defaults and work caps.

A SearchConfig holds everything that determines a search's result and checks every value when it
is built (:class:`~tune.errors.SettingError`, a ValueError naming the setting): the ``tune``
command, the sweep's cells, the main job, robust tuning and the benchmark all build one, so a
setting is checked in one place whichever way it arrives. Its :meth:`~SearchConfig.settings`
record goes into ``summary.json`` and into the checkpoint, where a resumed search checks it
against its own.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass, field

from wmr_gym import SCENARIOS, CostWeights, RobotParams, Scenario, ScenarioSet
from wmr_gym.catalog import PAPER_TORQUE_LIMIT
from wmr_gym.controllers import CONTROLLERS, gains_class
from wmr_gym.cost import AGGREGATE_LABELS, check_aggregate, parse_risk
from wmr_gym.scenario_records import scenario_record
from wmr_gym.scenario_sets import MAX_VARIANTS as MAX_SET_VARIANTS
from wmr_gym.scenario_sets import SETS
from wmr_gym.validation import integer, positive, sampling, seed_value

from ..defaults import DEFAULT_BUDGET, DEFAULT_VARIANTS, PAPER_SCENARIOS
from ..errors import SettingError
from .executors import Executor
from .objective import Objective, free_gains
from .optimizers import OPTIMIZERS, SIGMA0, default_popsize, min_popsize
from .references import reference_costs

NSGA2_OBJECTIVES = ("tracking_cost", "energy_cost")
# Work caps, checked before any work. A generation's batched rollout needs about 1.5 kB per
# candidate and scenario (15 MB per scenario at the popsize cap, plus the optimiser's own
# O(popsize x gains^2) work); a checkpoint holds every candidate told, about 2 kB per generation
# appended (up to a few hundred MB at the budget cap with popsize 1; tune.search.checkpoint).
MAX_BUDGET = 100_000  # evaluations of one search
MAX_POPSIZE = 10_000  # candidates per generation
MAX_GENERATION_RUNS = 1_000_000  # candidates x scenarios of one generation: about 1.5 GB


def _checked(setting: str, check, *args):
    """``check(setting, *args)`` of :mod:`wmr_gym.validation`, its ValueError as a SettingError."""
    try:
        return check(setting, *args)
    except ValueError as exc:
        raise SettingError(setting, str(exc).removeprefix(f"{setting} ")) from None


def _known(setting: str, value, allowed) -> None:
    if not (isinstance(value, str) and value in allowed):
        raise SettingError(setting, f"{value!r} is unknown; allowed: {', '.join(allowed)}")


@dataclass(frozen=True)
class SearchConfig:
    """Everything that determines a search's result; every value is checked when it is built.

    Attributes:
        controller: ``"backstepping"`` or ``"pid"``.
        optimizer: one of ``OPTIMIZERS``.
        scenarios: scenario names or :class:`~wmr_gym.Scenario` objects (a path of one's own,
            a robot of one's own); the cost is their mean. With ``scenario_set`` they are the
            names of its training variants, filled in here.
        torque_limit: per-wheel torque limit [N m], None for none.
        budget: evaluations (candidates) allowed; ``budget // popsize`` generations run.
        popsize: candidates per generation (None: the optimiser's default for the free gains).
        seed: seeds the optimiser's Generator.
        start: the start gains ``{name: value}`` (None: the paper's); frozen gains keep these.
        freeze: names of the frozen gains.
        start_source: ``"paper"`` or the start file's path (for the record).
        dt: integration step [s].
        control_period: the controller's sample period [s], a whole number of ``dt`` (None:
            ``dt``, the paper's 1 ms).
        robot: the robot of the named scenarios and of the scenario set's variants (None:
            each scenario's own, the paper's for the built-in ones).
        bounds: ``{gain: (low, high)}`` replacing those gains' search boxes (None: the Gains
            ``BOUNDS``).
        weights: the cost weights (default: the shared ``CostWeights()``).
        scenario_set: a scenario set's name: the cost aggregates over ``variants`` of its
            training split (seed ``set_seed``) instead of named scenarios.
        variants: how many training variants.
        set_seed: the scenario set's seed.
        risk: ``"mean"`` or ``"cvar:A"`` (:func:`wmr_gym.cost.risk_cost`), over a scenario
            set's variants.
        aggregate: how the named scenarios' costs become one (:func:`wmr_gym.cost.aggregate_cost`):
            ``"mean"`` of the costs, ``"normalized"`` (the mean of cost_i / ref_i) or ``"worst"``
            (the largest cost_i / ref_i).
        references: ``{scenario: ref}`` reference costs given for the two ratio aggregates; the
            other scenarios' are found by :func:`tune.search.references.reference_costs` (the
            cached bound, else the start gains' cost). The ones used, and where each came from,
            are :attr:`reference_records`.
    """

    controller: str
    optimizer: str = "cmaes"
    scenarios: tuple[str, ...] = PAPER_SCENARIOS
    torque_limit: float | None = PAPER_TORQUE_LIMIT
    budget: int = DEFAULT_BUDGET
    popsize: int | None = None
    seed: int = 0
    start: dict | None = None
    freeze: tuple[str, ...] = ()
    start_source: str = "paper"
    dt: float = 1e-3
    control_period: float | None = None
    robot: RobotParams | None = None
    bounds: dict | None = None
    weights: CostWeights = field(default_factory=CostWeights)
    scenario_set: str | None = None
    variants: int = DEFAULT_VARIANTS
    set_seed: int = 0
    risk: str = "mean"
    aggregate: str = "mean"
    references: dict | None = None
    reference_records: dict | None = field(default=None, init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        def fill(name: str, value) -> None:
            object.__setattr__(self, name, value)

        _known("controller", self.controller, tuple(CONTROLLERS))
        _known("optimizer", self.optimizer, OPTIMIZERS)
        cls = gains_class(self.controller)
        try:
            fill("start", cls.from_dict(self.start or cls.paper().to_dict()).to_dict())
        except ValueError as exc:
            raise SettingError("start", f"gains are not {self.controller} gains: {exc}") from None
        fill("freeze", tuple(self.freeze))
        n_free = len(free_gains(self.controller, self.freeze))
        if self.optimizer == "cmaes" and n_free < 2:
            raise SettingError("optimizer", "cmaes needs at least 2 free gains; freeze fewer")
        _checked("risk", lambda name, risk: parse_risk(risk), self.risk)
        if self.scenario_set is None:
            if self.risk != "mean":
                raise SettingError("risk", "goes with scenario_set, the variants it is over")
            fill("scenarios", self._named_scenarios())
        else:
            _known("scenario_set", self.scenario_set, SETS)
            _checked("variants", integer, self.variants, 1, MAX_SET_VARIANTS)
            _checked("set_seed", seed_value, self.set_seed)
            fill("scenarios", tuple(s.name for s in self.tasks()))
        if self.torque_limit is not None:
            _checked("torque_limit", positive, self.torque_limit)
        _checked("dt", positive, self.dt)
        if self.control_period is not None:
            _checked("control_period", lambda name, p: sampling(self.dt, p), self.control_period)
        if self.robot is not None and not isinstance(self.robot, RobotParams):
            raise SettingError("robot", f"must be a RobotParams, got {self.robot!r}")
        if self.bounds is not None:
            fill("bounds", {k: tuple(v) for k, v in dict(self.bounds).items()})
            _checked("bounds", lambda name, b: cls.box(b), self.bounds)
        self._check_aggregate()
        _checked("seed", seed_value, self.seed)
        if self.popsize is None:
            fill("popsize", default_popsize(self.optimizer, n_free))
        _checked("popsize", integer, self.popsize, 1)
        least = min_popsize(self.optimizer)
        if self.popsize < least:
            raise SettingError(
                "popsize", f"must be >= {least} for {self.optimizer}, got {self.popsize}"
            )
        if self.popsize > MAX_POPSIZE:
            raise SettingError("popsize", f"must be <= {MAX_POPSIZE}, got {self.popsize}")
        runs = self.popsize * len(self.scenarios)
        if runs > MAX_GENERATION_RUNS:
            raise SettingError(
                "popsize",
                f"{self.popsize} x {len(self.scenarios)} scenarios is {runs} runs per generation; "
                f"at most {MAX_GENERATION_RUNS}",
            )
        _checked("budget", integer, self.budget, 1)
        if self.budget > MAX_BUDGET:
            raise SettingError("budget", f"must be <= {MAX_BUDGET} evaluations, got {self.budget}")
        if self.budget < self.popsize:
            raise SettingError(
                "budget",
                f"{self.budget} is below one generation ({self.popsize} evaluations); raise the "
                "budget or lower the population size",
            )

    def _check_aggregate(self) -> None:
        """The aggregate, and the reference costs of the ratio aggregates, found here (once the
        other settings are checked: the start gains' cost may be one)."""
        _checked("aggregate", lambda name, a: check_aggregate(a), self.aggregate)
        if self.aggregate == "mean":
            if self.references is not None:
                raise SettingError("references", "go with aggregate normalized or worst, not mean")
            return
        if self.scenario_set is not None:
            raise SettingError(
                "aggregate",
                f"{self.aggregate} goes with named scenarios; over a scenario set's variants the "
                "risk measure aggregates",
            )
        if self.references is not None and not isinstance(self.references, dict):
            raise SettingError(
                "references", f"must be a dict {{scenario: cost}}, got {self.references!r}"
            )
        try:
            records = reference_costs(
                self.tasks(),
                self.controller,
                start=gains_class(self.controller).from_dict(self.start),
                torque_limit=self.torque_limit,
                weights=self.weights,
                dt=self.dt,
                control_period=self.control_period,
                given=self.references,
            )
        except ValueError as exc:
            raise SettingError("aggregate", f"{self.aggregate}: {exc}") from None
        object.__setattr__(self, "reference_records", records)

    def aggregate_label(self) -> str:
        """What the search's cost is, for tables and figures."""
        return AGGREGATE_LABELS[self.aggregate]

    def reference_values(self) -> tuple[float, ...] | None:
        """The reference costs in the scenarios' order (None for the mean)."""
        if self.reference_records is None:
            return None
        return tuple(self.reference_records[n]["value"] for n in self.scenario_names)

    def _named_scenarios(self) -> tuple[str | Scenario, ...]:
        given = tuple(self.scenarios)
        if not given:
            raise SettingError("scenarios", "must name at least one scenario")
        unknown = [
            s
            for s in given
            if not isinstance(s, Scenario) and not (isinstance(s, str) and s in SCENARIOS)
        ]
        if unknown:
            raise SettingError(
                "scenarios",
                f"has an unknown scenario {unknown[0]!r}; allowed: {', '.join(SCENARIOS)} or a "
                "wmr_gym.Scenario",
            )
        names = [s.name if isinstance(s, Scenario) else s for s in given]
        repeated = sorted({s for s in names if names.count(s) > 1})
        if repeated:
            raise SettingError("scenarios", f"{', '.join(repeated)} given more than once")
        return given

    @property
    def generations(self) -> int:
        return self.budget // self.popsize

    @property
    def scenario_names(self) -> tuple[str, ...]:
        """The scenarios' names, in order."""
        return tuple(s.name if isinstance(s, Scenario) else s for s in self.scenarios)

    def tasks(self) -> tuple:
        """What the cost aggregates over: the scenario names (Scenarios where a robot is given
        or the scenario is not built in), or the set's training variants."""
        if self.scenario_set is None:
            if self.robot is None:
                return self.scenarios
            return tuple(
                SCENARIOS[s].with_options(plant=self.robot) if isinstance(s, str) else s
                for s in self.scenarios
            )
        plant = RobotParams.paper() if self.robot is None else self.robot
        return tuple(
            ScenarioSet(self.scenario_set, "train", self.set_seed, plant=plant).draw(self.variants)
        )

    def nominal(self) -> SearchConfig:
        """The same search on the same training tasks without the set's imperfections (the
        ``nominal`` set), by the mean cost: the robust search's comparison."""
        return dataclasses.replace(self, scenario_set="nominal", risk="mean")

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
            control_period=self.control_period,
            bounds=self.bounds,
            risk=self.risk,
            aggregate=self.aggregate,
            references=self.reference_values(),
            executor=executor,
        )

    def settings(self) -> dict:
        """JSON-ready record of the settings (``summary.json``'s ``settings``)."""
        doc = {
            "controller": self.controller,
            "optimizer": self.optimizer,
            "scenarios": [scenario_record(s) for s in self.scenarios],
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
            "bounds": self.box_record(),
        }
        # recorded only when set, so that the settings of earlier searches stay as they were
        if self.control_period is not None:
            doc["control_period"] = self.control_period
        if self.robot is not None:
            doc["robot"] = asdict(self.robot)
        if self.scenario_set is not None:
            doc["scenario_set"] = {
                "name": self.scenario_set,
                "split": "train",
                "variants": self.variants,
                "seed": self.set_seed,
                "risk": self.risk,
            }
        if self.aggregate != "mean":
            doc["aggregate"] = self.aggregate
            doc["references"] = self.reference_records
        if self.optimizer == "cmaes":
            doc["sigma0"] = SIGMA0
        if self.optimizer == "nsga2":
            doc["objectives"] = list(NSGA2_OBJECTIVES)
        return doc

    def box_record(self) -> dict[str, list[float]]:
        """``{gain: [low, high]}`` of the search box, the overrides included."""
        cls = gains_class(self.controller)
        return {
            n: [float(lo), float(hi)]
            for n, (lo, hi) in zip(cls.names(), cls.box(self.bounds), strict=True)
        }

    def limit_text(self) -> str:
        """The torque limit for titles and messages: ``"0.3 N m"`` or ``"none"``."""
        return "none" if self.torque_limit is None else f"{self.torque_limit:g} N m"
