"""Physical parameters of the differential-drive robot (docs/model.md).

The paper gives no parameter set; its linearisation (eq. 10-12) pins four combinations
(a = 0.03 m, m a / (m a^2 + I) = 16.67 1/m, 1/(m r) = 103 1/(kg m), L / (2 r (m a^2 + I)) = 7159)
and :meth:`RobotParams.paper` is one physical set that reproduces all four.

A robot of one's own comes from a TOML robot file: :func:`read_robot_file` reads and checks its
``[robot]`` table here (the layer under :mod:`wmr_gym.realism`, which imports this module), and
:func:`wmr_gym.robot_file.load_robot` adds the ``[realism]`` table's checks and the record.
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from .layouts import index_table
from .validation import non_negative, positive

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - the pyproject's tomli backport
    import tomli as tomllib

# The coefficient vector the compiled kernel reads (one row per robot): the raw parameters, then
# the derived combinations of eq. (9), each a property of RobotParams of the same name.
COEFFICIENT_NAMES = (
    "mass",
    "inertia",
    "wheel_radius",
    "track_width",
    "com_offset",
    "mass_radius",
    "yaw_inertia_axle",
    "coriolis",
    "omega_gain",
    "v_gain",
)
COEF = index_table("Coefficient", COEFFICIENT_NAMES)


@dataclass(frozen=True)
class RobotParams:
    """Rigid-body parameters of the robot, SI units.

    Attributes:
        mass: m, total mass [kg].
        inertia: I, yaw moment of inertia about the centre of mass [kg m^2].
        wheel_radius: r, radius of each driven wheel [m].
        track_width: L, distance between the two driven wheels [m]; each wheel's lever arm is L/2.
        com_offset: a, distance of the centre of mass ahead of the wheel axle [m].
    """

    mass: float = 0.5
    inertia: float = 4.5e-4
    wheel_radius: float = 0.0194
    track_width: float = 0.25
    com_offset: float = 0.03

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            check = non_negative if name == "com_offset" else positive  # a = 0: CoM on the axle
            check(f"RobotParams.{name}", value)

    @classmethod
    def paper(cls) -> RobotParams:
        """The parameter set of docs/model.md, consistent with the paper's eq. (10)-(12)."""
        return cls()

    @property
    def mass_radius(self) -> float:
        """m r [kg m], the linear loop's input scale of eq. (23)."""
        return self.mass * self.wheel_radius

    @property
    def yaw_inertia_axle(self) -> float:
        """m a^2 + I, the yaw inertia about the wheel axle's midpoint [kg m^2] (eq. 9)."""
        return self.mass * self.com_offset**2 + self.inertia

    @property
    def coriolis(self) -> float:
        """m a / (m a^2 + I) [1/m], the v-omega coupling of eq. (9) and (11)."""
        return self.mass * self.com_offset / self.yaw_inertia_axle

    @property
    def v_gain(self) -> float:
        """1 / (m r) [1/(kg m)]: linear acceleration per unit of tau_R + tau_L (eq. 12)."""
        return 1.0 / (self.mass * self.wheel_radius)

    @property
    def omega_gain(self) -> float:
        """L / (2 r (m a^2 + I)) [1/(kg m^2)]: angular acceleration per unit of tau_R - tau_L."""
        return self.track_width / (2.0 * self.wheel_radius * self.yaw_inertia_axle)

    def coefficients(self) -> np.ndarray:
        """The float64 vector the compiled kernel reads: raw parameters, then derived ones."""
        return np.array([float(getattr(self, name)) for name in COEFFICIENT_NAMES])

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> RobotParams:
        """The parameters of a TOML robot file's ``[robot]`` table (:func:`read_robot_file`).

        Only the parameters: the file's torque limit and its ``[realism]`` options live on the
        record of :func:`wmr_gym.robot_file.load_robot`, which also checks the ``[realism]``
        table (this method checks the ``[robot]`` table and the file's tables, not the realism
        options' values). ValueError, one line naming the file and the key, for a bad file.
        """
        return read_robot_file(path).params


# --- robot files ------------------------------------------------------------------------------

# The [robot] table's required keys: (unit, whether 0 is allowed). a = 0 puts the CoM on the axle.
ROBOT_KEYS = {
    "mass": ("kg", False),
    "inertia": ("kg m^2", False),
    "wheel_radius": ("m", False),
    "track_width": ("m", False),
    "com_offset": ("m", True),
}
TORQUE_LIMIT_KEY = "torque_limit"  # optional: N m per wheel, or "none" for no limit
ROBOT_FILE_TABLES = ("robot", "realism")


class RobotFileTables(NamedTuple):
    """A robot file as :func:`read_robot_file` reads it.

    Attributes:
        source: the file's path, as given.
        params: the ``[robot]`` table's parameters.
        torque_limit: per-wheel limit [N m], None for ``"none"`` or when the file gives none.
        torque_limit_given: whether the file has a ``torque_limit`` key.
        realism: the raw ``[realism]`` table (empty without one), for
            :func:`wmr_gym.robot_file.load_robot` to check.
    """

    source: str
    params: RobotParams
    torque_limit: float | None
    torque_limit_given: bool
    realism: dict[str, Any]


def toml_repr(value: Any) -> str:
    """A TOML value as the file spells it (true, "text", nan), for error messages."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


def _number(value: Any) -> float | None:
    """``value`` as a float if it is a TOML number (bools are not), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)


def _parse_toml(source: str, path: str | os.PathLike[str]) -> dict[str, Any]:
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise ValueError(f"{source}: cannot read the robot file: {exc.strerror or exc}") from None
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ValueError(f"{source}: not UTF-8 text (byte {exc.start}): not a robot file") from None
    except tomllib.TOMLDecodeError as exc:
        message = " ".join(str(exc).split())  # one line, whatever the parser's formatting
        raise ValueError(f"{source}: invalid TOML: {message}") from None


def _robot_table(source: str, doc: dict[str, Any]) -> dict[str, Any]:
    for key, value in doc.items():
        if key not in ROBOT_FILE_TABLES:
            what = f"table [{key}]" if isinstance(value, dict) else f"top-level key {key}"
            raise ValueError(f"{source}: unknown {what}; allowed: the tables [robot] and [realism]")
        if not isinstance(value, dict):
            raise ValueError(f"{source}: {key} must be a table [{key}], got {toml_repr(value)}")
    if "robot" not in doc:
        keys = ", ".join(f"{k} [{unit}]" for k, (unit, _) in ROBOT_KEYS.items())
        raise ValueError(
            f"{source}: missing the [robot] table (keys {keys}; optional {TORQUE_LIMIT_KEY} [N m])"
        )
    table = doc["robot"]
    unknown = sorted(set(table) - set(ROBOT_KEYS) - {TORQUE_LIMIT_KEY})
    if unknown:
        allowed = ", ".join([*ROBOT_KEYS, TORQUE_LIMIT_KEY])
        raise ValueError(f"{source}: [robot] unknown key {', '.join(unknown)}; allowed: {allowed}")
    missing = [k for k in ROBOT_KEYS if k not in table]
    if missing:
        raise ValueError(
            f"{source}: [robot] missing key {', '.join(missing)}; all of "
            f"{', '.join(ROBOT_KEYS)} are required"
        )
    return table


def _parameter(source: str, key: str, value: Any) -> float:
    unit, zero_allowed = ROBOT_KEYS[key]
    number = _number(value)
    if (
        number is None
        or not math.isfinite(number)
        or number < 0
        or (number == 0 and not zero_allowed)
    ):
        bound = ">= 0" if zero_allowed else "> 0"
        raise ValueError(
            f"{source}: [robot] {key} must be a finite number {bound} {unit}, got {toml_repr(value)}"
        )
    return number


def _torque_limit(source: str, value: Any) -> float | None:
    if value == "none":
        return None
    number = _number(value)
    if number is None or not (math.isfinite(number) and number > 0):
        raise ValueError(
            f'{source}: [robot] {TORQUE_LIMIT_KEY} must be a finite number > 0 N m or "none" '
            f"(no limit), got {toml_repr(value)}"
        )
    return number


def read_robot_file(path: str | os.PathLike[str]) -> RobotFileTables:
    """Read and check a TOML robot file's ``[robot]`` table (module docstring of
    :mod:`wmr_gym.robot_file` for the format).

    ValueError, one line naming the file, for an unreadable file, invalid TOML (with its line),
    a table other than ``[robot]`` and ``[realism]``, a missing ``[robot]`` table, a missing or
    unknown key in it, or a value outside what its key allows (a finite number > 0 in its unit;
    com_offset may be 0; torque_limit a finite number > 0 N m or ``"none"``).
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"a robot file is a path (str or os.PathLike), got {path!r}")
    source = os.fsdecode(path)
    doc = _parse_toml(source, path)
    table = _robot_table(source, doc)
    params = RobotParams(**{k: _parameter(source, k, table[k]) for k in ROBOT_KEYS})
    given = TORQUE_LIMIT_KEY in table
    limit = _torque_limit(source, table[TORQUE_LIMIT_KEY]) if given else None
    return RobotFileTables(source, params, limit, given, dict(doc.get("realism", {})))
