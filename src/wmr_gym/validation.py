"""The one set of input checks of the package: the library, the envs and the command line all
call these, so every bad value gets the same kind of message, naming the value and what is
allowed.

Numbers are real numbers: Python ints and floats and numpy's integer and floating scalars
(``np.float32`` as well as ``np.float64``); bools, complex numbers and strings are not.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

# The largest seed a user gives (of a search, a scenario set, a policy's training): SB3 seeds
# numpy's legacy global generator, which takes 32 bits, so one range serves every seed.
SEED_MAX = 2**32 - 1
# The most integration steps one run may take: about 5 minutes of one core for one robot, and far
# below where a step count stops being exact in a float or overflows the kernel's int64 counters.
MAX_STEPS = 10**9


def real_number(name: str, value: Any) -> float:
    """``value`` as a float if it is a real number (NaN and infinities included), else ValueError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(
        value, (int, float, np.integer, np.floating)
    ):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    return float(value)


def _units(unit: str) -> str:
    return f" {unit}" if unit else ""


def finite(name: str, value: Any, unit: str = "", *, given: str | None = None) -> float:
    """A finite real number [unit]; ``given`` is how the error shows the value (its repr by
    default; the command line shows the text as typed)."""
    number = real_number(name, value)
    if not math.isfinite(number):
        raise ValueError(
            f"{name} must be a finite number{_units(unit)}, got {given or repr(value)}"
        )
    return number


def positive(name: str, value: Any, unit: str = "", *, given: str | None = None) -> float:
    """A finite real number > 0 [unit]."""
    number = real_number(name, value)
    if not (math.isfinite(number) and number > 0):
        raise ValueError(f"{name} must be finite and > 0{_units(unit)}, got {given or repr(value)}")
    return number


def non_negative(name: str, value: Any, unit: str = "", *, given: str | None = None) -> float:
    """A finite real number >= 0 [unit]."""
    number = real_number(name, value)
    if not (math.isfinite(number) and number >= 0):
        raise ValueError(
            f"{name} must be finite and >= 0{_units(unit)}, got {given or repr(value)}"
        )
    return number


def finite_vector(name: str, value: Any, size: int, what: str = "numbers") -> np.ndarray:
    """``size`` finite real numbers as a float64 array; ``what`` describes them in the error."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):
        array = None
    if (
        array is None
        or array.shape != (size,)
        or not (np.issubdtype(array.dtype, np.integer) or np.issubdtype(array.dtype, np.floating))
        or not np.all(np.isfinite(array))
    ):
        raise ValueError(f"{name} must be {size} finite {what}, got {value!r}")
    return array.astype(float)


def integer(
    name: str, value: Any, low: int, high: int | None = None, what: str = "an integer"
) -> int:
    """A whole number in [low, high] (no upper limit if ``high`` is None): Python's and numpy's
    integers, not bools; ``what`` describes it in the error (``"a whole number of samples"``)."""
    if (
        isinstance(value, (bool, np.bool_))
        or not isinstance(value, (int, np.integer))
        or value < low
        or (high is not None and value > high)
    ):
        allowed = f"{what} >= {low}" if high is None else f"{what} in [{low}, {high}]"
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    return int(value)


def seed_value(name: str, value: Any) -> int:
    """A seed: an integer in [0, SEED_MAX]."""
    return integer(name, value, 0, SEED_MAX)


def whole_steps(name: str, span: float, dt: float) -> int:
    """The number of steps n >= 1 of ``dt`` [s] in ``span`` [s], which must be a whole number."""
    ratio = span / dt
    if not math.isfinite(ratio) or ratio > MAX_STEPS:
        raise ValueError(
            f"{name} {span!r} s is {ratio:.3g} steps of dt = {dt!r} s; at most {MAX_STEPS:.0e}"
        )
    n = round(ratio)
    if n < 1 or abs(n * dt - span) > 1e-9 * max(1.0, span):
        raise ValueError(f"{name} {span!r} s is not a whole number of steps of dt = {dt!r} s")
    return int(n)


def horizon_intervals(
    horizon: float, period: float, names: tuple[str, str] = ("horizon", "period")
) -> int:
    """The number of periods in a prediction ``horizon`` [s], at least one and whole;
    ValueError naming ``names`` (the horizon's, the period's) otherwise."""
    horizon_name, period_name = names
    if horizon < period * (1 - 1e-9):
        raise ValueError(f"{horizon_name} {horizon:g} s is shorter than {period_name} {period:g} s")
    n = round(horizon / period)
    if abs(n * period - horizon) > 1e-9 * horizon:
        raise ValueError(
            f"{horizon_name} {horizon:g} s is not a whole number of {period_name} {period:g} s"
        )
    return int(n)


def one_of(name: str, value: Any, allowed: Sequence[Any]) -> Any:
    """``value`` if it is one of ``allowed``, else ValueError listing them."""
    if not any(value is a or (type(value) is type(a) and value == a) for a in allowed):
        names = ", ".join(str(a) for a in allowed)
        raise ValueError(f"unknown {name} {value!r}; allowed: {names}")
    return value


# --- timing: integration step, control period, horizon and torque limit ----------------------


def validate_dt(dt: float) -> float:
    """The integration step [s]: a finite number > 0."""
    return positive("dt", dt, "s")


def sampling(dt: float, control_period: float | None = None) -> tuple[float, int]:
    """(control period [s], RK4 steps per period) of an integration step ``dt`` [s] and a
    ``control_period`` [s] (None: ``dt``, the paper's setting), which must be a whole number
    of steps."""
    dt = validate_dt(dt)
    if control_period is None:
        return dt, 1
    period = positive("control_period", control_period, "s")
    return period, whole_steps("control_period", period, dt)


def validate_torque_limit(torque_limit: float | None) -> float:
    """The kernel's per-wheel limit [N m]: inf for None, else a finite number > 0."""
    return math.inf if torque_limit is None else positive("torque_limit", torque_limit, "N m")


def horizon_steps(duration: float, dt: float) -> int:
    """Number of integration steps N = duration / dt, which must be a whole number."""
    return whole_steps("duration", duration, dt)
