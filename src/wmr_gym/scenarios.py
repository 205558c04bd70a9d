"""Named scenarios: a reference, an initial state, a horizon and the plant's parameters."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .kernel import MAX_DISTANCE
from .params import RobotParams
from .realism import Realism
from .references import (
    CircleReference,
    FigureEightReference,
    LineReference,
    Reference,
    SinusoidReference,
    reference_kind,
)
from .validation import finite_vector, positive


def check_posture(name: str, value: object) -> np.ndarray:
    """A start posture (x [m], y [m], theta [rad]): three finite numbers, the position within the
    kernel's bounds (|x|, |y| <= MAX_DISTANCE), so that every observation stays finite."""
    posture = finite_vector(name, value, 3, "numbers (x, y, theta)")
    if np.any(np.abs(posture[:2]) > MAX_DISTANCE):
        raise ValueError(
            f"{name} must lie within {MAX_DISTANCE:g} m of the origin on x and y, got {value!r}"
        )
    return posture


@dataclass(frozen=True)
class Scenario:
    """A tracking task.

    Attributes:
        name: identifier used by the CLI and in results.
        reference: the analytic reference trajectory.
        initial_posture: (x [m], y [m], theta [rad]) of the tracked point at t = 0.
        duration: horizon [s].
        initial_velocity: (v [m/s], omega [rad/s]) at t = 0.
        plant: the robot's parameters as designed: the controllers' model unless a caller
            passes separate nominal parameters, and the simulated robot unless ``realism``
            mismatches it.
        description: one line for listings.
        realism: friction, disturbance, sensor noise, actuator delay, wheel speed limit and
            model mismatch (:class:`~wmr_gym.realism.Realism`); all off by default.
    """

    name: str
    reference: Reference
    initial_posture: tuple[float, float, float]
    duration: float = 20.0
    initial_velocity: tuple[float, float] = (0.0, 0.0)
    plant: RobotParams = field(default_factory=RobotParams.paper)
    description: str = ""
    realism: Realism = field(default_factory=Realism)

    def __post_init__(self) -> None:
        positive("duration", self.duration, "s")
        reference_kind(self.reference)
        check_posture("initial_posture", self.initial_posture)
        finite_vector("initial_velocity", self.initial_velocity, 2, "numbers (v, omega)")
        if not isinstance(self.plant, RobotParams):
            raise ValueError(f"plant must be a RobotParams, got {self.plant!r}")
        if not isinstance(self.realism, Realism):
            raise ValueError(f"realism must be a Realism, got {self.realism!r}")

    def initial_state(self) -> np.ndarray:
        """(x, y, theta, v, omega) at t = 0."""
        return np.array([*self.initial_posture, *self.initial_velocity], dtype=float)

    def with_options(self, **changes) -> Scenario:
        """A copy with some fields replaced, e.g. ``duration=10.0``."""
        return replace(self, **changes)


_PAPER_LINE = LineReference(heading=math.pi / 4, speed=1.4)

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "paper-origin",
            _PAPER_LINE,
            (0.0, 0.0, 0.0),
            description="paper sec. 5: 45 deg line at 1.4 m/s, robot at the origin facing +x",
        ),
        Scenario(
            "paper-offset",
            _PAPER_LINE,
            (15.0, 10.0, math.radians(30.0)),
            description="paper sec. 6.1: same line, robot at (15 m, 10 m, 30 deg)",
        ),
        Scenario(
            "circle",
            CircleReference(radius=2.0, speed=1.0),
            (-0.5, -2.5, -0.3),
            description="2 m circle at 1 m/s counter-clockwise, robot 0.7 m off and turned away",
        ),
        Scenario(
            "figure-eight",
            FigureEightReference(),
            (-0.5, 0.5, 0.0),
            description="3 m x 1.5 m Lissajous figure-eight, 20 s period",
        ),
        Scenario(
            "sinusoid",
            SinusoidReference(),
            (0.0, -0.5, 0.0),
            description="1 m amplitude, 10 s period sinusoid advancing at 1 m/s",
        ),
    )
}


def get_scenario(scenario: str | Scenario, *, duration: float | None = None) -> Scenario:
    """Resolve a name or pass a Scenario through, optionally with another horizon [s]."""
    if isinstance(scenario, Scenario):
        resolved = scenario
    elif isinstance(scenario, str) and scenario in SCENARIOS:
        resolved = SCENARIOS[scenario]
    else:
        raise ValueError(f"unknown scenario {scenario!r}; allowed: {', '.join(SCENARIOS)}")
    return resolved if duration is None else resolved.with_options(duration=duration)
