"""A gain schedule of the position error, fitted by CMA-ES: the headroom of gain scheduling, found
without RL, against which the learned gains policy is read (``python -m tune rl schedule``).

The schedule acts in the gains-mode env, where a fixed-gain controller is a constant action
(:class:`wmr_gym.policies.FixedGains`). Between a gain set ``far`` for large position errors and
``near`` for small ones it blends by the error e_p = sqrt(e1^2 + e2^2) [m] of the observation::

    s = tanh(e_p / band),   action = centre + s * far + (1 - s) * near

in the normalised log-gain coordinates of the controller's gains (``Gains.normalize``), clipped to
the gains' box [-1, 1]. ``far = near = 0`` is the controller with the centre's gains.

The fit searches the 11 numbers (far, near, band) with the tuner's CMA-ES
(:class:`tune.search.optimizers.CMAES`, in the box [-1, 1]^11): far and near scaled by the gains
policies' half-width :data:`tune.rl.config.GAINS_SCALE`, and log10(band) mapped linearly onto
:data:`BAND_RANGE`. The cost of a candidate is the tuner's: the mean over the training variants
of minus the gains-mode episode return, which is the cost ``J`` of ``wmr_gym.CostWeights``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from wmr_gym.controllers import Gains, gains_class
from wmr_gym.envs.observation_names import OBS
from wmr_gym.policies import run_policies

from ..errors import InputError
from ..files.records import read_json
from ..search.optimizers import CMAES, default_popsize
from . import config

BAND_RANGE = (5e-4, 2.0)  # m: the blend's error scale, searched in log10 between these
SCHEDULE_FILE = "schedule.json"
SCHEDULE_FORMAT = 1
FAR_ERROR = 1.0  # m: an error where the far gains hold (tanh(e / band) = 1 for every band found)


@dataclass(frozen=True)
class ErrorSchedule:
    """The schedule of the module docstring: ``centre``, ``far`` and ``near`` are arrays of the
    controller's normalised gain coordinates, ``band`` [m] the error scale of the blend."""

    controller: str
    centre: np.ndarray
    far: np.ndarray
    near: np.ndarray
    band: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.band) and self.band > 0):
            raise ValueError(f"band must be a positive number of metres, got {self.band!r}")
        for name in ("centre", "far", "near"):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != np.shape(self.centre) or not np.all(np.isfinite(value)):
                raise ValueError(f"{name} must be finite, of the centre's shape, got {value}")

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float64)
        rows = np.atleast_2d(obs)
        action = self.action_at(np.hypot(rows[:, OBS.e1], rows[:, OBS.e2]))
        return (action[0] if obs.ndim == 1 else action), state

    def action_at(self, position_error: np.ndarray) -> np.ndarray:
        """The (B, k) gains-mode actions at the (B,) position errors [m]."""
        s = np.tanh(np.asarray(position_error, dtype=np.float64) / self.band)[:, None]
        return np.clip(self.centre + s * self.far + (1 - s) * self.near, -1.0, 1.0)

    def gains_at(self, position_error: float) -> dict[str, float]:
        """The gains in force at a position error [m], by name."""
        action = self.action_at(np.array([position_error]))[0]
        gains_type = gains_class(self.controller)
        values = gains_type.denormalize(action)
        return dict(zip(gains_type.names(), values.tolist(), strict=True))

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": "error-schedule",
            "controller": self.controller,
            "centre": self.centre.tolist(),
            "far": self.far.tolist(),
            "near": self.near.tolist(),
            "band": self.band,
        }

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> ErrorSchedule:
        if not isinstance(doc, dict) or doc.get("kind") != "error-schedule":
            raise ValueError("not an error schedule (its 'kind' must be 'error-schedule')")
        try:
            schedule = cls(
                str(doc["controller"]),
                np.asarray(doc["centre"], dtype=np.float64),
                np.asarray(doc["far"], dtype=np.float64),
                np.asarray(doc["near"], dtype=np.float64),
                float(doc["band"]),
            )
            n_gains = len(gains_class(schedule.controller).names())
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"bad error schedule: {exc}") from None
        if schedule.centre.shape != (n_gains,):
            raise ValueError(
                f"bad error schedule: {schedule.controller} has {n_gains} gains, the centre "
                f"{schedule.centre.size}"
            )
        return schedule


def check_fits(schedule: ErrorSchedule, controller: str, centre: np.ndarray, scale: float) -> None:
    """ValueError unless ``schedule`` schedules ``controller`` around ``centre`` (normalised
    coordinates) within the half-width ``scale``: every action of it is then one that a gains
    policy of that centre and half-width (:class:`tune.rl.policy.GainsMap`) can give."""
    if schedule.controller != controller:
        raise ValueError(
            f"the schedule is of {schedule.controller!r}, the policy schedules {controller!r}"
        )
    if not np.allclose(schedule.centre, centre, rtol=0.0, atol=1e-9):
        raise ValueError(
            "the schedule's centre is not the policy's (fit the schedule around the same gains)"
        )
    reach = max(np.max(np.abs(schedule.far)), np.max(np.abs(schedule.near)))
    if reach > scale * (1 + 1e-9):
        raise ValueError(
            f"the schedule reaches {reach:.3g} from its centre, beyond the policy's half-width "
            f"{scale}"
        )


def schedule_of(x: np.ndarray, centre: Gains) -> ErrorSchedule:
    """The schedule of a point ``x`` of the search box [-1, 1]^(2k + 1) around ``centre``."""
    x = np.asarray(x, dtype=np.float64)
    k = len(centre.to_array())
    lo, hi = (math.log10(b) for b in BAND_RANGE)
    band = 10 ** (lo + (hi - lo) * (x[2 * k] + 1) / 2)
    scale = config.GAINS_SCALE
    normalised = type(centre).normalize(centre.to_array())
    return ErrorSchedule(centre.controller, normalised, scale * x[:k], scale * x[k : 2 * k], band)


def schedule_costs(schedules: list[ErrorSchedule], variants: list) -> np.ndarray:
    """Each schedule's mean cost J over ``variants`` (minus the gains-mode episode return: the
    tuner's cost, divergence penalty included), at the fair configuration's torque limit."""
    limit = {"torque_limit": config.PAPER_TORQUE_LIMIT}
    return np.array(
        [
            -np.mean([r.episode_return for r in run_policies(s, variants, s.controller, **limit)])
            for s in schedules
        ]
    )


@dataclass
class FitResult:
    schedule: ErrorSchedule
    cost: float
    centre_cost: float
    evaluations: int
    history: list[tuple[int, float]]  # (evaluations so far, best cost so far) per generation


def fit_schedule(
    centre: Gains, variants: list, evaluations: int, seed: int, progress=None
) -> FitResult:
    """CMA-ES over the schedules around ``centre`` (started at the box's centre: no schedule, the
    band at its geometric middle) on the mean cost over ``variants``, for at least
    ``evaluations`` candidates (whole generations); ``progress(done, best)`` is called after each
    generation. The result is the best candidate, or no schedule if none beat it."""
    k = len(centre.to_array())
    x0 = np.zeros(2 * k + 1)
    popsize = default_popsize("cmaes", len(x0))
    es = CMAES(x0, popsize, seed)
    centre_cost = float(schedule_costs([schedule_of(x0, centre)], variants)[0])
    history: list[tuple[int, float]] = []
    while es.result.evaluations < evaluations:
        xs = es.ask()
        es.tell(xs, schedule_costs([schedule_of(x, centre) for x in xs], variants))
        history.append((es.result.evaluations, es.result.best_cost))
        if progress is not None:
            progress(es.result.evaluations, es.result.best_cost)
    best = es.result
    if best.best_cost < centre_cost:
        return FitResult(
            schedule_of(best.best_x, centre), best.best_cost, centre_cost, best.evaluations, history
        )
    return FitResult(schedule_of(x0, centre), centre_cost, centre_cost, best.evaluations, history)


def schedule_document(
    result: FitResult, centre: Gains, *, set_seed: int, variants: int, seed: int, wall: float
) -> dict[str, Any]:
    """``schedule.json``: the schedule, its gains far from (:data:`FAR_ERROR`) and on the
    reference, its training cost beside the centre's, and the search's settings and history
    (``wall``: its wall time [s])."""
    return {
        "format": SCHEDULE_FORMAT,
        "schedule": result.schedule.to_dict(),
        "gains_far": result.schedule.gains_at(FAR_ERROR),
        "gains_near": result.schedule.gains_at(0.0),
        "centre_gains": centre.to_dict(),
        "train": {
            "scenario_set": config.TRAIN_SET,
            "split": "train",
            "set_seed": set_seed,
            "variants": variants,
            "torque_limit": config.PAPER_TORQUE_LIMIT,
            "mean_cost": result.cost,
            "centre_mean_cost": result.centre_cost,
        },
        "search": {
            "optimizer": "cmaes",
            "seed": seed,
            "evaluations": result.evaluations,
            "wall_time_s": wall,
            "history": [list(row) for row in result.history],
        },
    }


MAX_SCHEDULE_BYTES = 10_000_000  # a schedule file is a few kB, its history included


def load_schedule(path: str) -> ErrorSchedule:
    """The schedule of a ``schedule.json``; InputError naming the file and what is wrong."""
    return read_schedule_file(path)[0]


def read_schedule_file(path: str) -> tuple[ErrorSchedule, dict]:
    """The schedule of a ``schedule.json`` and the whole document (its search record too),
    read once; InputError naming the file and what is wrong."""
    doc = read_json(path, "schedule file", MAX_SCHEDULE_BYTES)  # strict: no NaN, no 1e309
    if not isinstance(doc, dict) or doc.get("format") != SCHEDULE_FORMAT:
        raise InputError(f"{path!r} is not a schedule file of format {SCHEDULE_FORMAT}")
    try:
        schedule = ErrorSchedule.from_dict(doc.get("schedule"))
    except ValueError as exc:
        raise InputError(f"schedule file {path!r}: {exc}") from None
    if schedule.controller != config.GAINS_CONTROLLER:
        raise InputError(
            f"schedule file {path!r}: controller {schedule.controller!r}, expected "
            f"{config.GAINS_CONTROLLER!r}"
        )
    return schedule, doc
