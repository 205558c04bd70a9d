"""Excitation: a torque sequence to play on a robot and log for identification
(:mod:`wmr_gym.identification`).

Two multisines, one on the sum u1 = tau_R + tau_L (drives v, eq. 9 row 1) and one on the
difference u2 = tau_R - tau_L (drives omega, row 2), on interleaved frequencies between 0.2 and
4 Hz, so that the wheels move together and apart with uncorrelated sums and differences. Every
frequency is a whole number of cycles of the sequence (a zero mean, so the speeds come back),
each component's amplitude proportional to its frequency (the speeds it causes about equal), and
the phases are drawn from the seed. Each channel is scaled, by simulating the guessed robot, to a
root-mean-square speed of 0.8 m/s and yaw rate of 2.5 rad/s (well above a typical sensor's noise:
the held-out fit is bounded by noise / signal), or to the given peak torque; the torque limit
holds throughout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kernel import COLUMN
from .params import RobotParams
from .realism import Realism
from .realism_kernel import wheel_speeds
from .references import LineReference
from .robot_file import Robot
from .scenarios import Scenario
from .simulation import replay_torques
from .validation import positive, seed_value, whole_steps

LOWEST, HIGHEST = 0.2, 4.0  # Hz
COMPONENTS = 12  # per channel
TARGET_SPEED = 0.6  # m/s, root mean square about the mean
TARGET_YAW_RATE = 1.5  # rad/s, root mean square about the mean
MEAN_SPEED = 0.8  # m/s: on average it drives a circle...
MEAN_YAW_RATE = 1.0  # rad/s: ...of 0.8 m radius
RAMP = 2.0  # s: the circle's speeds build up and die down over this
MIN_DURATION = 5.0  # s: a full cycle of the lowest frequency, and a held-out tail
MAX_DURATION = 3600.0  # s
SCALING_PASSES = 4
# The steady parts of the sequence: the torque sum held on the plateau, the torque difference
# that holds the circle's yaw rate, the speed the first ramp adds and the one the last removes.
SUM, DIFFERENCE, RISE, FALL = range(4)
STRAIGHTENING_PASSES = 6
TAPER = 0.5  # s: the sequence fades in and out (no torque step at either end)


@dataclass(frozen=True)
class Excitation:
    """A torque sequence and what it does to the guessed robot.

    Attributes:
        t: sample times [s], (n,).
        torques: (tau_R, tau_L) [N m], (n, 2), each held for one sample period.
        dt: the sample period [s].
        peak_torque: the largest |tau| of either wheel [N m].
        expected: on the guessed robot: ``rms_speed`` and ``max_speed`` [m/s], ``rms_yaw_rate``
            and ``max_yaw_rate`` [rad/s], ``max_wheel_speed`` [rad/s] and ``max_distance``, the
            farthest it goes from its start [m].
    """

    t: np.ndarray
    torques: np.ndarray
    dt: float
    peak_torque: float
    expected: dict[str, float]


def excitation(
    robot: Robot | RobotParams,
    duration: float = 30.0,
    *,
    seed: int = 0,
    amplitude: float | None = None,
    torque_limit: float = 0.3,
    dt: float = 1e-3,
) -> Excitation:
    """The excitation sequence for a guessed ``robot`` (its friction included when a Robot).

    Args:
        robot: the guess: a :class:`~wmr_gym.robot_file.Robot` or its :class:`RobotParams`.
        duration: length of the sequence [s] (5 to 3600).
        seed: the phases' seed.
        amplitude: the peak torque of either wheel [N m] (<= ``torque_limit``); None: what
            reaches the target speeds on the guess, within the limit.
        torque_limit: per-wheel limit [N m].
        dt: sample period [s] (a log at 1 kHz: 1e-3).
    """
    params = robot.params if isinstance(robot, Robot) else robot
    if not isinstance(params, RobotParams):
        raise ValueError(f"robot must be a Robot or RobotParams, got {robot!r}")
    friction = robot.realism if isinstance(robot, Robot) else Realism()
    guess = Realism(
        viscous=friction.viscous, coulomb=friction.coulomb, smoothing=friction.smoothing
    )
    duration = positive("duration", duration, "s")
    if not MIN_DURATION <= duration <= MAX_DURATION:
        raise ValueError(
            f"duration must be {MIN_DURATION:g} to {MAX_DURATION:g} s, got {duration!r}"
        )
    seed = seed_value("seed", seed)
    limit = positive("torque_limit", torque_limit, "N m")
    if amplitude is not None:
        amplitude = positive("amplitude", amplitude, "N m")
        if amplitude > limit:
            raise ValueError(
                f"amplitude must be at most the torque limit {limit:g} N m, got {amplitude!r}"
            )
    dt = positive("dt", dt, "s")
    if dt > 0.1 / HIGHEST:
        raise ValueError(f"dt must be at most {0.1 / HIGHEST:g} s (10 samples a cycle), got {dt!r}")
    n = whole_steps("duration", duration, dt)
    t = np.arange(n) * dt
    sum_shape, difference_shape = _multisines(t, n * dt, np.random.default_rng(seed))

    ramp = _taper(t, n * dt, RAMP)
    plateau = ramp == 1.0
    inverse_gain = np.array([params.mass_radius, 1.0 / params.omega_gain])  # eq. (9)
    # the circle's speeds: a v that rises and falls with the ramp, and the torque difference
    # that holds omega against eq. (9)'s -m a v omega at v = MEAN_SPEED
    levels = np.zeros(4)  # indexed by SUM, DIFFERENCE, RISE, FALL
    levels[DIFFERENCE] = MEAN_YAW_RATE * params.coriolis * MEAN_SPEED / params.omega_gain
    levels[RISE] = levels[FALL] = MEAN_SPEED
    slope = params.mass_radius * np.gradient(ramp, dt)
    first_half = t < 0.5 * n * dt
    rising, falling = np.where(first_half, slope, 0.0), np.where(first_half, 0.0, -slope)

    scenario = Scenario(
        "excitation",
        LineReference(),
        (0.0, 0.0, 0.0),
        duration=n * dt,
        plant=params,
        realism=guess,
    )

    def simulate(tau: np.ndarray) -> np.ndarray:
        return replay_torques(scenario, tau, dt=dt).data

    def torques(scale: np.ndarray) -> np.ndarray:
        u1 = (
            scale[0] * sum_shape
            + levels[RISE] * rising
            - levels[FALL] * falling
            + levels[SUM] * ramp
        )
        u2 = scale[1] * difference_shape + levels[DIFFERENCE] * ramp
        return np.column_stack([0.5 * (u1 + u2), 0.5 * (u1 - u2)])  # eq. (30, 31)

    def level(rows: np.ndarray) -> np.ndarray:
        # The centripetal term m a omega^2 of eq. (9) pushes v forward whatever the turn's
        # sense, and friction holds it back: v drifts. Each pass corrects the steady torque sum
        # by the drift's slope over the plateau, the steady difference by the yaw rate's
        # distance from the circle's, the speed the first ramp adds by the speed's distance from
        # the circle's and the speed the last ramp removes by the speed left at the end (v > 0
        # on average: reversing, eq. (9)'s -m a v omega makes the yaw unstable).
        v, w = rows[:-1, COLUMN.v][plateau], rows[:-1, COLUMN.omega][plateau]
        slope = np.polyfit(t[plateau], v, 1)[0]
        change = np.zeros(4)
        change[SUM] = -inverse_gain[0] * slope
        change[DIFFERENCE] = (
            inverse_gain[1]
            * (MEAN_YAW_RATE - float(np.mean(w)))
            * params.coriolis
            * max(float(np.mean(v)), 0.1 * MEAN_SPEED)
        )
        change[RISE] = MEAN_SPEED - float(np.mean(v))
        change[FALL] = float(rows[-1, COLUMN.v])
        return levels + change

    def reached(rows: np.ndarray) -> np.ndarray:
        v, w = rows[:-1, COLUMN.v][plateau], rows[:-1, COLUMN.omega][plateau]
        return np.array([np.std(v) / TARGET_SPEED, np.std(w) / TARGET_YAW_RATE])

    # first guess: the frictionless linear response of eq. (12) at the lowest frequency
    w0 = 2.0 * math.pi * LOWEST
    scale = np.array([TARGET_SPEED, TARGET_YAW_RATE]) * inverse_gain * w0
    for i in range(SCALING_PASSES + STRAIGHTENING_PASSES):
        rows = simulate(torques(scale))
        levels = level(rows)
        if i < SCALING_PASSES:  # friction and the v-omega coupling make it nonlinear
            scale = scale / np.maximum(reached(rows), 1e-6)
    tau = torques(scale)
    peak = float(np.max(np.abs(tau)))
    if amplitude is not None or peak > limit:
        wanted = amplitude if amplitude is not None else limit
        for _ in range(STRAIGHTENING_PASSES):
            scale = scale * (wanted / peak)
            levels = level(simulate(torques(scale)))
            peak = float(np.max(np.abs(torques(scale))))
        tau = torques(scale * (wanted / peak))
        # the steady levels do not scale with the sines: the last step is exact
        tau = tau * (wanted / float(np.max(np.abs(tau))))
    rows = simulate(tau)
    half = 0.5 * params.track_width
    v, w = rows[:, COLUMN.v], rows[:, COLUMN.omega]
    wheels = np.abs(np.concatenate(wheel_speeds.py_func(v, w, params.wheel_radius, half)))
    start = rows[0, [COLUMN.x, COLUMN.y]]
    distance = np.hypot(rows[:, COLUMN.x] - start[0], rows[:, COLUMN.y] - start[1])
    expected = {
        "rms_speed": _rms(v),
        "max_speed": float(np.max(np.abs(v))),
        "rms_yaw_rate": _rms(w),
        "max_yaw_rate": float(np.max(np.abs(w))),
        "max_wheel_speed": float(np.max(wheels)),
        "max_distance": float(np.max(distance)),
    }
    if not all(math.isfinite(x) for x in expected.values()):
        raise ValueError(
            "the excitation drives the guessed robot out of bounds; give a smaller --amplitude"
        )
    return Excitation(t, tau, dt, float(np.max(np.abs(tau))), expected)


def _multisines(t: np.ndarray, span: float, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """The sum and difference channels' shapes, each of unit root mean square."""
    frequencies = np.geomspace(LOWEST, HIGHEST, 2 * COMPONENTS)
    cycles = np.maximum(np.round(frequencies * span), 1.0)  # whole cycles: a zero mean
    frequencies = np.unique(cycles) / span
    phases = rng.uniform(0.0, 2.0 * math.pi, size=frequencies.size)
    taper = _taper(t, span, TAPER)
    shapes = []
    for channel in (0, 1):
        f, phase = frequencies[channel::2], phases[channel::2]
        s = np.sin(2.0 * math.pi * np.outer(t, f) + phase) @ f  # amplitude ~ frequency
        shapes.append(s * taper / _rms(s * taper))
    return tuple(shapes)


def _taper(t: np.ndarray, span: float, length: float) -> np.ndarray:
    """0 at both ends, rising to 1 over ``length`` [s] as a raised cosine."""
    ramp = np.clip(np.minimum(t, span - t) / length, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(math.pi * ramp)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))
