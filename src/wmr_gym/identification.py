"""System identification: a robot's mass m, yaw inertia I, centre-of-mass offset a and wheel
friction (b, c) from a log of applied torques and measured velocities, with r and L known
(docs/identification.md).

With the friction of :mod:`wmr_gym.realism` (tau_f = b omega_w + c tanh(omega_w / omega_s) on
each wheel, omega_w = (v +- (L/2) omega) / r), the two rows of eq. (9) read

    m v_dot - (m a) omega^2 + b 2 v / r^2 + c (t_R + t_L) / r = (tau_R + tau_L) / r
    (I + m a^2) omega_dot + (m a) v omega + b L^2 omega / (2 r^2) + c L (t_R - t_L) / (2 r)
        = L (tau_R - tau_L) / (2 r)

with t_w = tanh(omega_w / omega_s): linear in (m, m a, I + m a^2, b, c). Two steps:

1. **Equation error** (the first estimate and the reported condition number): a bounded linear
   least squares (``scipy.optimize.lsq_linear``) of those rows, with v_dot and omega_dot from a
   Savitzky-Golay filter and every other term smoothed by the same filter. Its derivatives are
   biased where the wheels reverse (the friction's tanh), most on b and c; it is kept in the
   result (``equation_error``) so that the bias can be seen.
2. **Output error** (the estimate): ``scipy.optimize.least_squares`` over the simulated speeds of
   the model, the logged torques replayed through the kernel (:func:`wmr_gym.replay_torques`),
   against the measured v and omega, on segments of 2 s whose initial speeds are estimated too
   (so no noisy measurement is taken for a true state).

A parameter is reported unidentifiable when the log cannot pin it to 5 % of its scale (its
standard error above that): m and I against their estimates, a against L/2, b and c against the
log's torque and wheel-speed levels; and I and a are whenever omega never leaves three noise
levels of zero (a log that never turns, where the noise alone could be fitted with an
inertia). It is then held (at the guess's value when a guess is given, else at the first
estimate) and never reported as identified.

The measurement noise of each logged channel is estimated from what the Savitzky-Golay
smoother leaves, and kept in ``realism.sensor_noise`` (0 for a posture not logged), so that a
search on the identified robot sees the noise its controller will see.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .catalog import FRICTION_MODELS
from .kernel import COLUMN
from .params import RobotParams
from .realism import Realism
from .realism_kernel import wheel_speeds
from .references import LineReference
from .robot_file import Robot
from .robot_log import RobotLog
from .scenarios import Scenario
from .simulation import replay_torques
from .validation import finite, one_of, positive

PARAMETERS = ("mass", "inertia", "com_offset", "viscous", "coulomb")
RIGID_BODY = PARAMETERS[:3]
UNITS = {
    "mass": "kg",
    "inertia": "kg m^2",
    "com_offset": "m",
    "viscous": "N m s/rad",
    "coulomb": "N m",
}
DEFAULT_HOLDOUT = 0.2
SEGMENT = 2.0  # s: output-error segments, each from its own estimated initial speeds
SMOOTHING_SPAN = 0.05  # s: the Savitzky-Golay window
SG_ORDER = 3
RELATIVE_RESOLUTION = 0.05  # the largest standard error, as a fraction of a parameter's scale
MAX_STEP = 1e-3  # s: the largest integration step of the replay


@dataclass(frozen=True)
class Identification:
    """What :func:`identify` found.

    Attributes:
        params: the identified robot (r and L as given); None when m, I or a is unidentifiable
            and no guess supplies it.
        realism: the identified friction (viscous b, Coulomb c, their smoothing omega_s).
        estimates: each fitted parameter [SI]; None for an unidentifiable one.
        stderr: each estimate's standard error [SI]; None for an unidentifiable one.
        unidentifiable: the parameters the log does not excite.
        from_guess: the unidentifiable parameters whose value in ``params`` is the guess's.
        condition: the condition number of the equation-error regressor (columns scaled to unit
            norm).
        fit: held-out NRMSE fit [%] of each replayed channel (v, omega, and x, y, theta when
            logged): 100 (1 - |y - y_hat| / |y - mean(y)|); None for a channel that is constant.
        noise: the measurement noise's standard deviation estimated on each logged channel:
            v [m/s], omega [rad/s], and x, y [m], theta [rad] when logged.
        equation_error: the first step's estimates [SI] (biased where the wheels reverse).
        friction: the friction model fitted, one of FRICTION_MODELS.
        samples: ``{"fit": n, "held_out": n}``, and ``dt`` [s], the log's sample period.
    """

    params: RobotParams | None
    realism: Realism
    estimates: dict[str, float | None]
    stderr: dict[str, float | None]
    unidentifiable: tuple[str, ...]
    from_guess: tuple[str, ...]
    condition: float
    fit: dict[str, float | None]
    noise: dict[str, float]
    friction: str
    equation_error: dict[str, float] = field(default_factory=dict)
    samples: dict[str, Any] = field(default_factory=dict)

    def robot(self) -> Robot:
        """The identified robot as a :class:`~wmr_gym.robot_file.Robot` (no torque limit given);
        ValueError if m, I or a is unknown."""
        if self.params is None:
            missing = [p for p in RIGID_BODY if self.estimates[p] is None]
            raise ValueError(
                f"the log does not identify {', '.join(missing)}: a robot needs them (give a guess "
                "robot to take them from)"
            )
        return Robot(params=self.params, realism=self.realism)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready record (every number finite, None for what is unknown)."""
        return {
            "params": {p: self.estimates[p] for p in RIGID_BODY},
            "friction": {
                "model": self.friction,
                "viscous": self.estimates["viscous"],
                "coulomb": self.estimates["coulomb"],
                "smoothing": self.realism.smoothing,
            },
            "stderr": dict(self.stderr),
            "unidentifiable": list(self.unidentifiable),
            "from_guess": list(self.from_guess),
            "fit": dict(self.fit),
            "condition": self.condition,
            "noise": dict(self.noise),
            "equation_error": dict(self.equation_error),
            "samples": dict(self.samples),
        }


def identify(
    log: Mapping[str, Any] | RobotLog,
    *,
    wheel_radius: float,
    track_width: float,
    friction: str = "coulomb",
    holdout: float = DEFAULT_HOLDOUT,
    smoothing: float = Realism().smoothing,
    guess: Robot | RobotParams | None = None,
) -> Identification:
    """Identify m, I, a and the wheel friction from a log (:mod:`wmr_gym.robot_log`).

    Args:
        log: column name -> values (``t, tau_r, tau_l`` and ``v, omega`` or ``wheel_r,
            wheel_l``; optional ``x, y, theta``), or a checked :class:`RobotLog`.
        wheel_radius: r [m], measured.
        track_width: L [m], measured.
        friction: ``"none"``, ``"viscous"`` (b) or ``"coulomb"`` (b and c).
        holdout: the fraction of the log, at its end, kept out of the fit and replayed to report
            the fit (0 < holdout <= 0.5).
        smoothing: omega_s [rad/s] of the Coulomb term's tanh (not identified: a robot file's
            value, Realism's default).
        guess: a robot whose values stand in for the parameters the log does not excite.

    Returns:
        An :class:`Identification`. ValueError for a bad log, and for one that excites nothing.
    """
    r = positive("wheel_radius", wheel_radius, "m")
    track = positive("track_width", track_width, "m")
    one_of("friction", friction, FRICTION_MODELS)
    holdout = finite("holdout", holdout)
    if not 0 < holdout <= 0.5:
        raise ValueError(f"holdout must be a fraction in (0, 0.5], got {holdout!r}")
    omega_s = positive("smoothing", smoothing, "rad/s")
    guessed = guess.params if isinstance(guess, Robot) else guess
    if guessed is not None and not isinstance(guessed, RobotParams):
        raise ValueError(f"guess must be a Robot, RobotParams or None, got {guess!r}")
    data = (
        log
        if isinstance(log, RobotLog)
        else RobotLog.from_columns(log, wheel_radius=r, track_width=track)
    )
    split = data.split(holdout)
    problem = _Problem(data, r, track, omega_s, split)
    if problem.motionless():
        raise ValueError(
            "the log excites nothing: v and omega stay within their noise "
            f"({problem.sigma[0]:.3g} m/s, {problem.sigma[1]:.3g} rad/s); drive the robot with "
            "varying torques (python -m tune excite)"
        )
    free = {"mass", "inertia", "com_offset"} | _friction_free(friction)
    first, condition = problem.equation_error(free)
    start = _start_values(first, guessed, track)
    estimate, stderr = problem.output_error(start, free)
    scales = problem.scales(estimate)
    weak = {p for p in free if not stderr[p] < RELATIVE_RESOLUTION * scales[p]}
    if problem.never_turns():  # omega's noise alone would fit an inertia: never take it for one
        weak |= {"inertia", "com_offset"}
    if weak >= set(RIGID_BODY):
        raise ValueError(
            "the log excites nothing: no rigid-body parameter (m, I, a) is determined by it; "
            "drive both wheels together and apart (python -m tune excite)"
        )
    if weak:
        held = dict(estimate)
        for p in weak & set(RIGID_BODY):
            if guessed is not None:
                held[p] = getattr(guessed, p)
        estimate, stderr = problem.output_error(held, free - weak)
    fitted = {p: (estimate[p] if p in free - weak else None) for p in PARAMETERS}
    errors = {p: (stderr[p] if p in free - weak else None) for p in PARAMETERS}
    for p in set(PARAMETERS) - free:  # not in the friction model: zero by choice, not unknown
        fitted[p], errors[p] = 0.0, 0.0
    from_guess = tuple(p for p in RIGID_BODY if p in weak and guessed is not None)
    params = None
    if all(fitted[p] is not None or p in from_guess for p in RIGID_BODY):
        params = RobotParams(
            mass=estimate["mass"],
            inertia=estimate["inertia"],
            wheel_radius=r,
            track_width=track,
            com_offset=estimate["com_offset"],
        )
    noise = problem.noise()
    realism = Realism(
        viscous=fitted["viscous"] or 0.0,
        coulomb=fitted["coulomb"] or 0.0,
        smoothing=omega_s,
        sensor_noise=tuple(noise.get(c, 0.0) for c in ("x", "y", "theta", "v", "omega")),
    )
    fit = problem.held_out_fit(estimate)
    return Identification(
        params=params,
        realism=realism,
        estimates=fitted,
        stderr=errors,
        unidentifiable=tuple(p for p in PARAMETERS if p in weak),
        from_guess=from_guess,
        condition=condition,
        fit=fit,
        noise=noise,
        friction=friction,
        equation_error={p: first[p] for p in PARAMETERS if p in free},
        samples={"fit": split, "held_out": data.size - split, "dt": data.dt},
    )


def _friction_free(friction: str) -> set[str]:
    return {"none": set(), "viscous": {"viscous"}, "coulomb": {"viscous", "coulomb"}}[friction]


def _start_values(
    first: dict[str, float], guess: RobotParams | None, track: float
) -> dict[str, float]:
    """The output error's start: the equation error's estimate, with the guess (or a generic
    robot of this track) where that estimate is not physical."""
    start = dict(first)
    if not start["mass"] > 0:
        start["mass"] = guess.mass if guess else 1.0
    if not start["inertia"] > 0:
        start["inertia"] = guess.inertia if guess else start["mass"] * (0.25 * track) ** 2
    start["com_offset"] = max(start["com_offset"], 1e-4 * track)
    return start


class _Problem:
    """The log's signals for both steps, the fit segments and the held-out tail."""

    def __init__(self, log: RobotLog, r: float, track: float, omega_s: float, split: int):
        from scipy.signal import savgol_coeffs, savgol_filter

        self.log, self.r, self.track, self.omega_s, self.split = log, r, track, omega_s, split
        window = max(SG_ORDER + 4, int(round(SMOOTHING_SPAN / log.dt)) | 1)
        self.window = min(window, split if split % 2 else split - 1)

        def smooth(x: np.ndarray, deriv: int = 0) -> np.ndarray:
            return savgol_filter(x, self.window, SG_ORDER, deriv=deriv, delta=log.dt)

        self.smooth = smooth
        self.v_s, self.w_s = smooth(log.v), smooth(log.omega)
        centre = savgol_coeffs(self.window, SG_ORDER)[self.window // 2]
        self.spread = 1.0 / math.sqrt(1.0 - centre)  # a smoother's residual keeps 1 - h0 of it
        self.sigma = (
            self._sigma(log.v, self.v_s),
            self._sigma(log.omega, self.w_s),
        )
        self.weights = tuple(
            1.0 / max(s, 1e-9 + 1e-6 * float(np.sqrt(np.mean(raw**2))))
            for s, raw in zip(self.sigma, (log.v, log.omega), strict=True)
        )
        self.substeps = max(1, math.ceil(log.dt / MAX_STEP - 1e-9))
        length = max(50, int(round(SEGMENT / log.dt)))
        self.segments = [(s, min(s + length, split - 1)) for s in range(0, split - 1, length)]
        if len(self.segments) > 1 and self.segments[-1][1] - self.segments[-1][0] < length // 2:
            last = self.segments.pop()
            self.segments[-1] = (self.segments[-1][0], last[1])

    def _sigma(self, raw: np.ndarray, smoothed: np.ndarray) -> float:
        """The noise's standard deviation on a channel: what the smoother leaves, rescaled."""
        return float(np.std(raw - smoothed) * self.spread)

    def noise(self) -> dict[str, float]:
        """Each logged channel's noise (see :attr:`Identification.noise`)."""
        noise = {"v": self.sigma[0], "omega": self.sigma[1]}
        if self.log.posture is not None:
            for j, name in enumerate(("x", "y", "theta")):
                channel = self.log.posture[:, j]
                noise[name] = self._sigma(channel, self.smooth(channel))
        return noise

    def motionless(self) -> bool:
        """Whether v and omega never leave three noise levels."""
        return all(
            float(np.max(np.abs(s - np.mean(s)))) < 3.0 * sigma + 1e-12
            for s, sigma in zip((self.v_s, self.w_s), self.sigma, strict=True)
        )

    def never_turns(self) -> bool:
        """Whether omega never leaves three noise levels of zero."""
        return float(np.max(np.abs(self.w_s))) < 3.0 * self.sigma[1] + 1e-12

    def wheel_speeds(self, v: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(omega_R, omega_L) [rad/s] of speeds v, omega: the kernel's own function, on arrays."""
        return wheel_speeds.py_func(v, w, self.r, 0.5 * self.track)

    def equation_error(self, free: set[str]) -> tuple[dict[str, float], float]:
        """The bounded linear least squares of eq. (9)'s two rows, with its regressor's
        condition number."""
        from scipy.optimize import lsq_linear

        log, r, half = self.log, self.r, 0.5 * self.track
        tau = log.torques
        # a held torque's centre is half a sample after its sample
        centred = 0.5 * (np.vstack([tau[:1], tau[:-1]]) + tau)
        u1 = self.smooth(centred[:, 0] + centred[:, 1])
        u2 = self.smooth(centred[:, 0] - centred[:, 1])
        v, w = self.v_s, self.w_s
        v_dot, w_dot = self.smooth(log.v, 1), self.smooth(log.omega, 1)
        w_r, w_l = self.wheel_speeds(v, w)
        # the terms of realism_kernel.friction_torque, b omega_w + c tanh(omega_w / omega_s), per unit
        # of b and of c on each wheel (written on arrays: the compiled law takes scalars)
        viscous = [w_r, w_l]
        coulomb = [np.tanh(w_r / self.omega_s), np.tanh(w_l / self.omega_s)]
        zero = np.zeros_like(v)
        # columns: m, m a, I + m a^2, b, c; the wheels' friction enters as their torques do
        row1 = [  # eq. (9), row 1
            v_dot,
            -(w**2),
            zero,
            (viscous[0] + viscous[1]) / r,
            (coulomb[0] + coulomb[1]) / r,
        ]
        row2 = [  # eq. (9), row 2
            zero,
            v * w,
            w_dot,
            half * (viscous[0] - viscous[1]) / r,
            half * (coulomb[0] - coulomb[1]) / r,
        ]
        keep = [True, True, True, "viscous" in free, "coulomb" in free]
        edge = self.window // 2
        fit = slice(edge, self.split - edge)
        y1, y2 = u1[fit] / r, half * u2[fit] / r
        a1 = np.column_stack([c[fit] for c, k in zip(row1, keep, strict=True) if k])
        a2 = np.column_stack([c[fit] for c, k in zip(row2, keep, strict=True) if k])
        s1, s2 = _row_scale(y1, a1), _row_scale(y2, a2)
        a = np.vstack([a1 / s1, a2 / s2])
        y = np.concatenate([y1 / s1, y2 / s2])
        norms = np.linalg.norm(a, axis=0)
        scaled = a / np.where(norms > 0, norms, 1.0)
        singular = np.linalg.svd(scaled, compute_uv=False)
        condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf
        theta = lsq_linear(scaled, y, bounds=(0.0, np.inf)).x / np.where(norms > 0, norms, 1.0)
        columns = [
            n for n, k in zip(("m", "ma", "J", "viscous", "coulomb"), keep, strict=True) if k
        ]
        values = dict(zip(columns, theta, strict=True))
        m = float(values["m"])
        a_hat = float(values["ma"]) / m if m > 0 else 0.0
        return (
            {
                "mass": m,
                "com_offset": a_hat,
                "inertia": float(values["J"]) - m * a_hat**2,
                "viscous": float(values.get("viscous", 0.0)),
                "coulomb": float(values.get("coulomb", 0.0)),
            },
            condition if math.isfinite(condition) else 1e300,
        )

    def _replay(
        self,
        values: dict[str, float],
        start: int,
        stop: int,
        v0: float,
        w0: float,
        posture: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> np.ndarray | None:
        """The model's trajectory over samples start..stop from speeds (v0, w0) under the logged
        torques; None if it diverges."""
        params = RobotParams(
            mass=values["mass"],
            inertia=values["inertia"],
            wheel_radius=self.r,
            track_width=self.track,
            com_offset=values["com_offset"],
        )
        realism = Realism(
            viscous=values["viscous"], coulomb=values["coulomb"], smoothing=self.omega_s
        )
        period = self.log.dt
        scenario = Scenario(
            "log",
            LineReference(),
            posture,
            duration=(stop - start) * period,
            initial_velocity=(v0, w0),
            plant=params,
            realism=realism,
        )
        trajectory = replay_torques(
            scenario,
            self.log.torques[start:stop],
            dt=period / self.substeps,
            control_period=period if self.substeps > 1 else None,
        )
        if trajectory.diverged or trajectory.data.shape[0] != stop - start + 1:
            return None
        return trajectory.data

    def output_error(
        self, start: dict[str, float], free: set[str]
    ) -> tuple[dict[str, float], dict[str, float]]:
        """Simulated against measured speeds on the fit segments: the estimate and its standard
        errors (from the Jacobian at the optimum, the residuals' variance)."""
        from scipy.optimize import least_squares
        from scipy.sparse import lil_matrix

        names = [p for p in PARAMETERS if p in free]
        logged = {"mass", "inertia"}  # positive: fitted as logarithms
        wv, ww = self.weights
        n_seg = len(self.segments)

        def unpack(z: np.ndarray) -> dict[str, float]:
            values = dict(start)
            for i, p in enumerate(names):
                values[p] = math.exp(z[i]) if p in logged else float(z[i])
            return values

        def residuals(z: np.ndarray) -> np.ndarray:
            values = unpack(z)
            out = []
            for j, (a, b) in enumerate(self.segments):
                v0, w0 = z[len(names) + 2 * j], z[len(names) + 2 * j + 1]
                rows = self._replay(values, a, b, v0, w0) if _physical(values) else None
                if rows is None:
                    out.append(np.full(2 * (b - a + 1), 1e6))
                    continue
                out.append(wv * (rows[:, COLUMN.v] - self.log.v[a : b + 1]))
                out.append(ww * (rows[:, COLUMN.omega] - self.log.omega[a : b + 1]))
            return np.concatenate(out)

        z0 = [math.log(start[p]) if p in logged else start[p] for p in names]
        for a, _ in self.segments:
            z0 += [float(self.v_s[a]), float(self.w_s[a])]
        lower = [-np.inf if p in logged else 0.0 for p in names] + [-np.inf] * (2 * n_seg)
        z0 = np.maximum(np.array(z0), np.array(lower) + 1e-12)
        n_rows = sum(2 * (b - a + 1) for a, b in self.segments)
        sparsity = lil_matrix((n_rows, len(z0)), dtype=int)
        sparsity[:, : len(names)] = 1
        row = 0
        for j, (a, b) in enumerate(self.segments):
            size = b - a + 1
            sparsity[row : row + 2 * size, len(names) + 2 * j] = 1
            sparsity[row : row + 2 * size, len(names) + 2 * j + 1] = 1
            row += 2 * size
        result = least_squares(
            residuals,
            z0,
            bounds=(np.array(lower), np.full(len(z0), np.inf)),
            jac_sparsity=sparsity,
            x_scale="jac",
            method="trf",
        )
        values = unpack(result.x)
        jac = result.jac.toarray() if hasattr(result.jac, "toarray") else result.jac
        dof = max(result.fun.size - len(z0), 1)
        variance = float(np.sum(result.fun**2)) / dof
        information = jac.T @ jac
        errors = {p: math.inf for p in PARAMETERS}
        diagonal = np.diag(information)
        ok = diagonal[: len(names)] > 0
        if np.all(ok):
            try:
                covariance = np.linalg.inv(information) * variance
            except np.linalg.LinAlgError:
                covariance = None
            if covariance is not None:
                for i, p in enumerate(names):
                    se = math.sqrt(max(covariance[i, i], 0.0))
                    errors[p] = se * values[p] if p in logged else se
        else:
            for i, p in enumerate(names):
                if ok[i]:
                    # an unexcited neighbour leaves the others' errors undefined: take their
                    # conditional errors, which the refit without it reports properly
                    errors[p] = math.sqrt(variance / diagonal[i]) * (
                        values[p] if p in logged else 1.0
                    )
        for p in PARAMETERS:
            if not math.isfinite(errors[p]):
                errors[p] = math.inf
        return values, errors

    def scales(self, values: dict[str, float]) -> dict[str, float]:
        """What a parameter's standard error is measured against (see the module docstring)."""
        half = 0.5 * self.track
        speeds = np.concatenate(self.wheel_speeds(self.v_s, self.w_s))
        torque = float(np.sqrt(np.mean(self.log.torques**2)))
        return {
            "mass": abs(values["mass"]),
            "inertia": abs(values["inertia"]),
            "com_offset": half,
            "viscous": torque / max(float(np.sqrt(np.mean(speeds**2))), 1e-12),
            "coulomb": torque,
        }

    def held_out_fit(self, values: dict[str, float]) -> dict[str, float | None]:
        """NRMSE fit [%] of the replayed held-out tail, from its smoothed initial speeds and its
        first logged posture."""
        log, a, b = self.log, self.split, self.log.size - 1
        posture = tuple(log.posture[a]) if log.posture is not None else (0.0, 0.0, 0.0)
        rows = self._replay(values, a, b, float(self.v_s[a]), float(self.w_s[a]), posture)
        channels = {"v": log.v, "omega": log.omega}
        if log.posture is not None:
            channels.update(x=log.posture[:, 0], y=log.posture[:, 1], theta=log.posture[:, 2])
        fit: dict[str, float | None] = {}
        for name, measured in channels.items():
            y = measured[a : b + 1]
            spread = float(np.linalg.norm(y - np.mean(y)))
            if rows is None or spread == 0:  # a diverged replay, or nothing to fit
                fit[name] = None
                continue
            error = float(np.linalg.norm(y - rows[:, getattr(COLUMN, name)]))
            fit[name] = 100.0 * (1.0 - error / spread)
        return fit


def _row_scale(y: np.ndarray, a: np.ndarray) -> float:
    """What a row of eq. (9) is divided by, so that both rows weigh alike: its torque side's
    spread, or, for a row with no torque (a log that never turns has tau_R - tau_L = 0), its
    regressor's; 1 for a row of zeros."""
    spread = float(np.std(y))
    if spread > 0:
        return spread
    size = float(np.sqrt(np.mean(a**2)))
    return size if size > 0 else 1.0


def _physical(values: dict[str, float]) -> bool:
    return (
        values["mass"] > 0
        and values["inertia"] > 0
        and values["com_offset"] >= 0
        and values["viscous"] >= 0
        and values["coulomb"] >= 0
        and all(math.isfinite(v) for v in values.values())
    )
