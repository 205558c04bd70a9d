"""Scenario sets: seeded distributions of tracking tasks for robust tuning and domain
randomisation, each with a training split and a disjoint held-out split.

A variant draws, from its own generator (``numpy.random.SeedSequence`` keyed by the set's seed,
the split and the variant's index, so variant i is the same whatever n is asked for, and the same
task in every set: only the imperfections differ):

- a reference from a family: the training split draws lines (any heading, 0.5-1.5 m/s) and
  sinusoids; the held-out split draws those two families and also circles and figure-eights,
  which no training variant contains, all with fresh parameters;
- a start off the reference: 0-2 m from its point at t = 0 in any direction, heading off by up to
  60 degrees, at rest;
- the set's robot as designed (``plant``, default :meth:`~wmr_gym.params.RobotParams.paper`,
  for instance one of a robot file, :func:`wmr_gym.robot_file.load_robot`): the variant's
  ``Scenario.plant``, so the controllers' model, and the nominal values a mismatch perturbs;
- the set's imperfections (:class:`~wmr_gym.realism.Realism`):

  ========== ===================================================================================
  set        imperfections
  ========== ===================================================================================
  nominal    none (the ideal model on varied references and starts)
  mismatch-20 every plant parameter (m, I, r, L, a) off by a uniform fraction in [-20 %, 20 %]
             of the set's plant
  realistic  that mismatch, and sensor noise (x, y 2-8 mm; theta 0.005-0.02 rad; v 0.01-0.04 m/s;
             omega 0.02-0.08 rad/s), viscous friction b in [0, 1e-4] N m s/rad, Coulomb
             friction c in [0, 5e-3] N m (smoothed over 1 rad/s), a band-limited disturbance
             torque (sigma in [0, 0.01] N m per wheel, 1 Hz), an actuator delay of 0-3 samples
             and a wheel speed limit of 150 rad/s
  ========== ===================================================================================

Every variant lasts 10 s, so a whole set runs in one batched kernel call. The draws do not depend
on the plant: variant i of a set around another robot is the same task with the same fractions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .catalog import MAX_VARIANTS, SETS
from .params import RobotParams
from .realism import Realism
from .references import CircleReference, FigureEightReference, LineReference, SinusoidReference
from .scenarios import Scenario
from .validation import integer, one_of, seed_value

SPLITS = ("train", "held_out")
TRAIN_FAMILIES = ("line", "sinusoid")
HELD_OUT_FAMILIES = ("line", "sinusoid", "circle", "figure-eight")
DURATION = 10.0  # s: every start reaches the tracking band well within it under tuned gains
MAX_INDEX = 2**63 - 1  # variant indices: any non-negative int64
MAX_REALISTIC_DELAY = 3  # samples


def _reference(family: str, rng: np.random.Generator):
    if family == "line":
        return LineReference(heading=rng.uniform(-math.pi, math.pi), speed=rng.uniform(0.5, 1.5))
    if family == "sinusoid":
        return SinusoidReference(
            forward_speed=rng.uniform(0.5, 1.5),
            amplitude=rng.uniform(0.3, 1.5),
            period=rng.uniform(6.0, 15.0),
        )
    if family == "circle":
        sign = 1.0 if rng.random() < 0.5 else -1.0
        return CircleReference(radius=rng.uniform(1.0, 4.0), speed=sign * rng.uniform(0.5, 1.5))
    return FigureEightReference(
        amplitude_x=rng.uniform(2.0, 4.0),
        amplitude_y=rng.uniform(1.0, 2.0),
        period=rng.uniform(15.0, 30.0),
    )


def _realism(name: str, rng: np.random.Generator) -> Realism:
    seed = int(rng.integers(0, 2**63 - 1))
    if name == "nominal":
        return Realism(seed=seed)
    mismatch = tuple(float(f) for f in rng.uniform(-0.2, 0.2, size=5))
    if name == "mismatch-20":
        return Realism(mismatch=mismatch, seed=seed)
    scale = rng.uniform(0.5, 2.0)
    sigma = float(rng.uniform(0.0, 0.01))
    return Realism(
        mismatch=mismatch,
        sensor_noise=tuple(scale * s for s in (0.004, 0.004, 0.01, 0.02, 0.04)),
        viscous=float(rng.uniform(0.0, 1e-4)),
        coulomb=float(rng.uniform(0.0, 5e-3)),
        smoothing=1.0,
        disturbance="noise",
        disturbance_torque=(sigma, sigma),
        cutoff=1.0,
        delay=int(rng.integers(0, MAX_REALISTIC_DELAY + 1)),
        speed_limit=150.0,
        seed=seed,
    )


@dataclass(frozen=True)
class ScenarioSet:
    """One split of a named set: ``variant(i)`` is its i-th seeded tracking task.

    Attributes:
        name: one of ``SETS``.
        split: ``"train"`` or ``"held_out"``.
        seed: the set's seed (an integer >= 0).
        plant: the robot as designed of every variant (default the paper's); a mismatch scales
            its parameters.
    """

    name: str
    split: str = "train"
    seed: int = 0
    plant: RobotParams = field(default_factory=RobotParams.paper)

    def __post_init__(self) -> None:
        one_of("scenario set", self.name, SETS)
        one_of("split", self.split, SPLITS)
        seed_value("seed", self.seed)
        if not isinstance(self.plant, RobotParams):
            raise ValueError(f"plant must be a RobotParams, got {self.plant!r}")

    @property
    def max_delay(self) -> int:
        """The longest actuator delay of any variant [samples]."""
        return MAX_REALISTIC_DELAY if self.name == "realistic" else 0

    @property
    def families(self) -> tuple[str, ...]:
        """The reference families this split draws from."""
        return TRAIN_FAMILIES if self.split == "train" else HELD_OUT_FAMILIES

    def variant(self, index: int) -> Scenario:
        """The ``index``-th variant (0 <= index < 2**63)."""
        integer("variant index", index, 0, MAX_INDEX)
        # The task (reference and start) depends on the split and index only, so that variant i
        # of every set is the same task, with or without the set's imperfections.
        key = (SPLITS.index(self.split), int(index))
        rng = np.random.default_rng(np.random.SeedSequence(int(self.seed), spawn_key=key))
        family = self.families[int(rng.integers(len(self.families)))]
        reference = _reference(family, rng)
        x_r, y_r, theta_r = reference(0.0)[:3]
        distance, direction = rng.uniform(0.0, 2.0), rng.uniform(-math.pi, math.pi)
        heading = theta_r + rng.uniform(-math.pi / 3, math.pi / 3)
        posture = (
            float(x_r + distance * math.cos(direction)),
            float(y_r + distance * math.sin(direction)),
            float(math.atan2(math.sin(heading), math.cos(heading))),
        )
        return Scenario(
            f"{self.name}-{self.split}-{index}",
            reference,
            posture,
            duration=DURATION,
            plant=self.plant,
            realism=_realism(self.name, rng),
            description=f"{family} reference, {self.name} variant {index} ({self.split} split)",
        )

    def draw(self, n: int) -> list[Scenario]:
        """Variants 0..n-1."""
        integer("n", n, 1, MAX_VARIANTS)
        return [self.variant(i) for i in range(n)]


def scenario_set(
    name: str, n: int, seed: int = 0, *, split: str = "train", plant: RobotParams | None = None
) -> list[Scenario]:
    """``n`` seeded variants of the named set's ``split`` around ``plant`` (None: the paper's
    robot); see the module docstring."""
    plant = RobotParams.paper() if plant is None else plant
    return ScenarioSet(name, split, seed, plant).draw(n)
