"""Robot files: a robot of one's own (its parameters, torque limit and realism options) in TOML.

```toml
[robot]
mass = 2.0          # m [kg], > 0
inertia = 0.02      # I [kg m^2], yaw, about the centre of mass, > 0
wheel_radius = 0.05 # r [m], > 0
track_width = 0.30  # L [m], > 0
com_offset = 0.05   # a [m], >= 0 (0: the centre of mass on the axle)
torque_limit = 1.0  # N m per wheel, > 0, or "none" for no limit (optional)

[realism]           # optional: any field of wmr_gym.Realism, in its units
viscous = 1e-5      # N m s/rad
sensor_noise = [0.004, 0.004, 0.01, 0.02, 0.04]  # tuples are TOML arrays
speed_limit = 150.0 # rad/s, or "none"
```

All five parameters are required; a missing torque limit is recorded as not given (the caller's
default applies), which differs from ``"none"`` (no limit). Every refusal is a ValueError of one
line naming the file, the table and key, and what is allowed, e.g.
``robot.toml: [robot] mass must be a finite number > 0 kg, got -2.0``.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .params import RobotParams, read_robot_file, toml_repr
from .realism import Realism
from .validation import positive

REALISM_KEYS = tuple(f.name for f in dataclasses.fields(Realism))
# Realism's tuple fields, which a TOML file (and a JSON record) gives as arrays.
TUPLE_KEYS = ("disturbance_torque", "sensor_noise", "mismatch")
# What Realism's messages about its tuple fields leave out: the entries and their units.
TUPLE_UNITS = {
    "disturbance_torque": "(right [N m], left [N m])",
    "sensor_noise": "(x [m], y [m], theta [rad], v [m/s], omega [rad/s])",
    "mismatch": "(fractions of mass, inertia, wheel_radius, track_width, com_offset)",
}
RECORD_KEYS = ("source", "params", "torque_limit", "torque_limit_given", "realism")


@dataclass(frozen=True)
class Robot:
    """A robot as a robot file describes it.

    Attributes:
        params: its rigid-body parameters (the controllers' model and, unless ``realism``
            mismatches it, the simulated robot).
        torque_limit: per-wheel torque limit [N m]; None for none, or when not given.
        torque_limit_given: whether the file gives a torque limit (a number or ``"none"``);
            if not, the caller's default applies (:meth:`torque_limit_or`).
        realism: the built robot's imperfections (all off without a ``[realism]`` table).
        source: the file's path ("" for a robot not read from a file).
    """

    params: RobotParams
    torque_limit: float | None = None
    torque_limit_given: bool = False
    realism: Realism = field(default_factory=Realism)
    source: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.params, RobotParams):
            raise ValueError(f"params must be a RobotParams, got {self.params!r}")
        if not isinstance(self.realism, Realism):
            raise ValueError(f"realism must be a Realism, got {self.realism!r}")
        if not isinstance(self.torque_limit_given, bool):
            raise ValueError(f"torque_limit_given must be a bool, got {self.torque_limit_given!r}")
        if self.torque_limit is not None:
            if not self.torque_limit_given:
                raise ValueError("a torque_limit needs torque_limit_given=True")
            positive("torque_limit", self.torque_limit, "N m")
        if not isinstance(self.source, str):
            raise ValueError(f"source must be a str, got {self.source!r}")

    @property
    def has_realism(self) -> bool:
        """Whether any realism option is set (the noise seed alone sets none)."""
        return self.realism != Realism(seed=self.realism.seed)

    def torque_limit_or(self, default: Any) -> Any:
        """The file's torque limit [N m] (None: no limit) if it gives one, else ``default``."""
        return self.torque_limit if self.torque_limit_given else default

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready record (tuples as lists); :meth:`from_dict` inverts it."""
        realism = {
            k: list(v) if isinstance(v, tuple) else v
            for k, v in dataclasses.asdict(self.realism).items()
        }
        return {
            "source": self.source,
            "params": dataclasses.asdict(self.params),
            "torque_limit": self.torque_limit,
            "torque_limit_given": self.torque_limit_given,
            "realism": realism,
        }

    @classmethod
    def from_dict(cls, record: Mapping[str, Any]) -> Robot:
        """The robot of a :meth:`to_dict` record; ValueError for a malformed one."""
        if not isinstance(record, Mapping) or set(record) != set(RECORD_KEYS):
            raise ValueError(
                f"a robot record has the keys {', '.join(RECORD_KEYS)}, got {record!r}"
            )
        params, realism = record["params"], record["realism"]
        if not isinstance(params, Mapping) or not isinstance(realism, Mapping):
            raise ValueError(f"a robot record's params and realism are mappings, got {record!r}")
        try:
            return cls(
                params=RobotParams(**params),
                torque_limit=record["torque_limit"],
                torque_limit_given=record["torque_limit_given"],
                realism=Realism(**{k: _tuple(k, v) for k, v in realism.items()}),
                source=record["source"],
            )
        except TypeError as exc:  # an unknown or missing field of RobotParams or Realism
            raise ValueError(f"malformed robot record: {exc}") from None


def _tuple(key: str, value: Any) -> Any:
    return tuple(value) if key in TUPLE_KEYS and isinstance(value, list) else value


def _realism_value(key: str, value: Any) -> Any:
    """A [realism] value as Realism takes it: arrays as tuples, ``"none"`` as no speed limit."""
    if key == "speed_limit" and value == "none":
        return None
    return _tuple(key, value)


def _realism(source: str, table: dict[str, Any]) -> Realism:
    unknown = sorted(set(table) - set(REALISM_KEYS))
    if unknown:
        raise ValueError(
            f"{source}: [realism] unknown key {', '.join(unknown)}; "
            f"allowed: {', '.join(REALISM_KEYS)}"
        )
    values = {k: _realism_value(k, v) for k, v in table.items()}
    # One key at a time first, so that the message names the key at fault; then all together
    # for the checks between keys (a noise disturbance's torque is a standard deviation).
    for key, value in values.items():
        try:
            Realism(**{key: value})
        except ValueError as exc:
            raise ValueError(f"{source}: [realism] {_naming(key, exc, table[key])}") from None
    try:
        return Realism(**values)
    except ValueError as exc:
        raise ValueError(f"{source}: [realism] {exc}") from None


def _naming(key: str, exc: ValueError, given: Any) -> str:
    """Realism's message about ``key``, led by the key where it does not name it and showing the
    value as the file spells it."""
    message, got, _ = str(exc).partition(", got ")
    if key == "speed_limit":
        message += ' or "none" (no limit)'
    elif key in TUPLE_UNITS:
        message += f" {TUPLE_UNITS[key]}"
    if key not in message:
        message = f"{key}: {message}"
    return f"{message}, got {toml_repr(given)}" if got else message


def load_robot(path: str | os.PathLike[str]) -> Robot:
    """The robot of a TOML robot file (module docstring); ValueError, one line naming the file
    and the key, for a bad one."""
    tables = read_robot_file(path)
    return Robot(
        params=tables.params,
        torque_limit=tables.torque_limit,
        torque_limit_given=tables.torque_limit_given,
        realism=_realism(tables.source, tables.realism),
        source=tables.source,
    )


def robot_toml(robot: Robot, comment: str = "") -> str:
    """The robot file of ``robot`` (:func:`load_robot` reads it back to an equal record): its
    parameters, its torque limit if given, and the realism options that differ from the
    defaults. ``comment`` lines head the file."""
    lines = [f"# {line}" if line else "#" for line in comment.splitlines()]
    lines.append("[robot]")
    for name, value in dataclasses.asdict(robot.params).items():
        lines.append(f"{name} = {value!r}")
    if robot.torque_limit_given:
        limit = '"none"' if robot.torque_limit is None else repr(robot.torque_limit)
        lines.append(f"torque_limit = {limit}")
    default = Realism()
    changed = {
        f.name: getattr(robot.realism, f.name)
        for f in dataclasses.fields(Realism)
        if getattr(robot.realism, f.name) != getattr(default, f.name)
    }
    if changed:
        lines += ["", "[realism]"]
        for name, value in changed.items():
            if value is None:
                shown = '"none"'
            elif isinstance(value, tuple):
                shown = "[" + ", ".join(repr(v) for v in value) + "]"
            elif isinstance(value, str):
                shown = f'"{value}"'
            else:
                shown = repr(value)
            lines.append(f"{name} = {shown}")
    return "\n".join(lines) + "\n"
