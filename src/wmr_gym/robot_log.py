"""A robot's log, checked: what :func:`wmr_gym.identification.identify` reads.

Columns (one row per sample, a fixed sample period):

- ``t`` [s], strictly increasing, evenly spaced (within 1 % of the median period);
- ``tau_r``, ``tau_l`` [N m]: the torque applied to each wheel, held until the next sample;
- the velocity, either ``v`` [m/s] and ``omega`` [rad/s] (the model's state, eq. 9) or
  ``wheel_r`` and ``wheel_l`` [rad/s], the wheel speeds, which give
  v = r (omega_R + omega_L) / 2 and omega = r (omega_R - omega_L) / L (no slip);
- optionally ``x``, ``y`` [m] of the centre of mass and ``theta`` [rad] (unwrapped on reading),
  for validation.

Every refusal is one ValueError line naming the column and the sample (or the file's line, when
the caller gives the lines), and what is allowed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .validation import positive

MIN_SAMPLES = 100
TIMING_TOLERANCE = 0.01  # of the median sample period
# A change between two samples that no robot this package models makes: a sign of a unit error
# (mm/s for m/s, deg/s or rpm for rad/s).
MAX_SPEED_JUMP = 5.0  # m/s
MAX_YAW_RATE_JUMP = 50.0  # rad/s
VELOCITY_COLUMNS = (("v", "omega"), ("wheel_r", "wheel_l"))
POSTURE_COLUMNS = ("x", "y", "theta")
REQUIRED = ("t", "tau_r", "tau_l")
UNITS = {
    "t": "s",
    "tau_r": "N m",
    "tau_l": "N m",
    "v": "m/s",
    "omega": "rad/s",
    "wheel_r": "rad/s",
    "wheel_l": "rad/s",
    "x": "m",
    "y": "m",
    "theta": "rad",
}


@dataclass(frozen=True)
class RobotLog:
    """A checked log: ``n`` samples every ``dt`` [s].

    Attributes:
        t: sample times [s], (n,).
        torques: applied (tau_R, tau_L) [N m], (n, 2); row k is held over [t_k, t_k + dt).
        v: linear speed [m/s], (n,).
        omega: yaw rate [rad/s], (n,).
        posture: (x [m], y [m], theta [rad]) rows, (n, 3), or None when not logged.
        dt: the sample period [s] (the median of the differences of ``t``).
        velocity_source: ``"v,omega"`` or ``"wheel_r,wheel_l"``, the logged columns.
    """

    t: np.ndarray
    torques: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    posture: np.ndarray | None
    dt: float
    velocity_source: str

    @property
    def size(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def from_columns(
        cls,
        columns: Mapping[str, Any],
        *,
        wheel_radius: float,
        track_width: float,
        lines: Sequence[int] | None = None,
        source: str = "log",
    ) -> RobotLog:
        """Check a mapping of column name to 1-D array (a dict, a DataFrame) and convert wheel
        speeds to (v, omega) with ``wheel_radius`` r [m] and ``track_width`` L [m]. ``lines`` are
        the file's line numbers of the rows, for messages; ``source`` names the log in them."""
        r = positive("wheel_radius", wheel_radius, "m")
        track = positive("track_width", track_width, "m")
        if not isinstance(columns, Mapping) and not hasattr(columns, "keys"):
            raise ValueError(
                f"{source}: a log is a mapping of column name to values, got {columns!r}"
            )
        names = [str(k) for k in columns.keys()]
        present = [pair for pair in VELOCITY_COLUMNS if set(pair) <= set(names)]
        velocity = present[0] if len(present) == 1 else None
        missing = [c for c in REQUIRED if c not in names]
        if len(present) > 1:
            raise ValueError(
                f"{source}: give v,omega or wheel_r,wheel_l, not both (two velocities that "
                "could disagree)"
            )
        if missing or velocity is None:
            need = list(missing) + ([] if velocity else ["v,omega or wheel_r,wheel_l"])
            raise ValueError(
                f"{source}: missing column {', '.join(need)}; a log has t,tau_r,tau_l and either "
                f"v,omega or wheel_r,wheel_l (optional x,y,theta); got {', '.join(names) or 'none'}"
            )
        partial = [c for c in POSTURE_COLUMNS if c in names]
        if partial and len(partial) != len(POSTURE_COLUMNS):
            raise ValueError(
                f"{source}: the posture columns come together: x,y,theta (got {', '.join(partial)})"
            )
        used = [*REQUIRED, *velocity, *partial]
        data = {c: _column(source, c, columns[c], lines) for c in used}
        size = {c: a.shape[0] for c, a in data.items()}
        if len(set(size.values())) != 1:
            raise ValueError(f"{source}: the columns differ in length: {size}")
        n = size["t"]
        if n < MIN_SAMPLES:
            raise ValueError(
                f"{source} has {n} samples; identification needs at least {MIN_SAMPLES}"
            )
        where = _locator(lines)
        t = data["t"]
        steps = np.diff(t)
        bad = np.flatnonzero(steps <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            raise ValueError(
                f"{source}: {where(k)}, t = {float(t[k])!r} s does not increase on the sample "
                f"before ({float(t[k - 1])!r} s)"
            )
        dt = float(np.median(steps))
        uneven = np.flatnonzero(np.abs(steps - dt) > TIMING_TOLERANCE * dt)
        if uneven.size:
            k = int(uneven[0]) + 1
            raise ValueError(
                f"{source}: {where(k)}, the sample period is {float(steps[k - 1])!r} s against the log's "
                f"{dt!r} s; a log is evenly sampled (within {TIMING_TOLERANCE:.0%}): resample it"
            )
        torques = np.column_stack([data["tau_r"], data["tau_l"]])
        if np.all(torques == torques[0]):
            raise ValueError(
                f"{source}: the torques never change (tau_r = {float(torques[0, 0])!r}, tau_l = "
                f"{float(torques[0, 1])!r} N m throughout); a log for identification needs varying torques"
            )
        if velocity == ("v", "omega"):
            v, omega = data["v"], data["omega"]
        else:
            v = 0.5 * r * (data["wheel_r"] + data["wheel_l"])
            omega = r * (data["wheel_r"] - data["wheel_l"]) / track
        for name, series, limit, unit in (
            ("v", v, MAX_SPEED_JUMP, "m/s"),
            ("omega", omega, MAX_YAW_RATE_JUMP, "rad/s"),
        ):
            jumps = np.abs(np.diff(series))
            k = int(np.argmax(jumps))
            if jumps[k] > limit:
                shown = name if velocity == ("v", "omega") else f"{name} (from wheel_r, wheel_l)"
                raise ValueError(
                    f"{source}: {where(k + 1)}, {shown} jumps by {float(jumps[k]):.4g} {unit} from "
                    f"the sample before (at most {limit:g} {unit}); "
                    f"{_unit_hint(velocity)} (a unit error?)"
                )
        posture = None
        if partial:
            # a heading logged in (-pi, pi] jumps by 2 pi where the model's turns on
            theta = np.unwrap(data["theta"])
            posture = np.column_stack([data["x"], data["y"], theta])
        return cls(t, torques, v, omega, posture, dt, ",".join(velocity))

    def split(self, holdout: float) -> int:
        """The first sample of the held-out tail that is ``holdout`` (a fraction in (0, 0.5]) of
        the log."""
        return self.size - max(int(round(holdout * self.size)), 2)


def _unit_hint(velocity: tuple[str, str]) -> str:
    if velocity == ("v", "omega"):
        return "v is in m/s and omega in rad/s"
    return "wheel speeds are in rad/s"


def _locator(lines: Sequence[int] | None):
    if lines is None:
        return lambda k: f"sample {k}"
    return lambda k: f"line {lines[k]}"


def _column(source: str, name: str, values: Any, lines: Sequence[int] | None) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{source}: column {name} is not numbers [{UNITS[name]}]") from None
    if array.ndim != 1:
        raise ValueError(
            f"{source}: column {name} must be one-dimensional, got shape {array.shape}"
        )
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        k = int(bad[0])
        raise ValueError(
            f"{source}: {_locator(lines)(k)}, {name} is {float(array[k])!r}; every value is a finite "
            f"number [{UNITS[name]}]"
        )
    return array
