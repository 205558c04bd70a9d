"""Reading a path file: CSV with a header of ``x,y`` (waypoints [m]) or ``t,x,y`` (time-stamped
samples [s, m, m]). Every problem is one InputError line that names the file's line."""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wmr_gym import SCENARIOS, Scenario
from wmr_gym.references import PathReference
from wmr_gym.robot_file import Robot

from ..errors import InputError
from .csv_table import read_table

MAX_PATH_FILE_BYTES = 50_000_000  # about a million samples
MIN_POINTS = 3
HEADERS = (("x", "y"), ("t", "x", "y"))


@dataclass(frozen=True)
class PathFile:
    """A path file's numbers: ``t`` [s] (None for waypoints) and ``xy`` (n, 2) [m]; ``lines``
    are the file's line numbers of the rows, for messages."""

    name: str
    t: np.ndarray | None
    xy: np.ndarray
    lines: tuple[int, ...]

    def line_of(self, index: int) -> int:
        """The file's line number of row ``index``."""
        return self.lines[min(max(index, 0), len(self.lines) - 1)]


def load_path_csv(path: str | os.PathLike) -> PathFile:
    """The rows of a path CSV, checked: a known header, at least three rows, every cell a finite
    number, ``t`` strictly increasing and no point repeating the one before it."""
    name = repr(os.fspath(path))

    def check_header(header: tuple[str, ...], line: int, text: str) -> None:
        if not header:
            raise InputError(f"path file {name} is empty; it needs a header x,y or t,x,y")
        if header not in HEADERS:
            raise InputError(
                f"path file {name}: line {line} is {text!r}; the header must be x,y or t,x,y"
            )

    header, values, lines = read_table(
        path, "path", MAX_PATH_FILE_BYTES, check_header, MIN_POINTS, "a path needs at least"
    )
    t = values[:, 0] if header[0] == "t" else None
    xy = values[:, -2:]
    if t is not None:
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            raise InputError(
                f"path file {name}: line {lines[k]}, t = {float(t[k])!r} s does not increase on the line "
                f"before ({float(t[k - 1])!r} s)"
            )
    repeated = np.flatnonzero(np.all(np.diff(xy, axis=0) == 0, axis=1))
    if repeated.size:
        k = int(repeated[0]) + 1
        raise InputError(
            f"path file {name}: line {lines[k]} repeats the point of the line before "
            f"({float(xy[k, 0])!r}, {float(xy[k, 1])!r}); a path cannot stand still"
        )
    return PathFile(os.fspath(path), t, xy, lines)


def _with_line(message: str, data: PathFile) -> str:
    """A fit's message naming a waypoint or sample by index, with that row's line of the file."""
    found = re.search(r"\b(waypoint|sample) (\d+)\b", message)
    if found is None:
        return message
    line = data.line_of(int(found.group(2)))
    return message[: found.end()] + f" (line {line})" + message[found.end() :]


def load_path_scenario(
    path: str | os.PathLike,
    speed: float | None,
    start: tuple[float, float, float] | None,
    robot: Robot | None,
    period: float,
    *,
    option: str = "path",
) -> Scenario:
    """The scenario of a path file: its curve (waypoints at ``speed`` [m/s], or a fit to
    time-stamped samples), the ``robot``'s parameters and realism (None: the paper's robot), a
    ``start`` (x [m], y [m], theta [rad]) on the path heading along it unless given, and a
    horizon of the path's duration rounded up to a whole number of control periods [s]. It is
    named after the file. InputError (naming ``option``) for anything that cannot be followed."""
    shown = f"{option} {os.fspath(path)!r}"
    data = load_path_csv(path)
    try:
        if data.t is None:
            if speed is None:
                raise InputError(f"{shown} holds waypoints (x,y): give a speed")
            reference = PathReference.from_waypoints(data.xy, speed)
        else:
            if speed is not None:
                raise InputError(
                    f"{shown} holds time-stamped samples (t,x,y); a speed is for waypoints"
                )
            reference = PathReference.from_samples(data.t, data.xy[:, 0], data.xy[:, 1])
    except ValueError as exc:
        raise InputError(f"{shown}: {_with_line(str(exc), data)}") from None
    if start is None:
        x_r, y_r, theta_r = reference(0.0)[:3]
        start = (float(x_r), float(y_r), float(theta_r))
    duration = math.ceil(round(reference.duration / period, 6)) * period
    name = Path(path).stem
    if name in SCENARIOS:
        name = f"path-{name}"
    extra = {} if robot is None else {"plant": robot.params, "realism": robot.realism}
    try:
        return Scenario(
            name,
            reference,
            start,
            duration=float(duration),
            description=f"path {Path(path).name}",
            **extra,
        )
    except ValueError as exc:
        raise InputError(f"{shown}: start: {exc}") from None


def feedforward_warning(scenario: Scenario, limit: float | None) -> str | None:
    """A warning line if following ``scenario``'s path exactly asks for more torque than
    ``limit`` [N m] allows, else None."""
    if limit is None or not isinstance(scenario.reference, PathReference):
        return None
    need = scenario.reference.peak_feedforward_torque(scenario.plant)
    if not np.isfinite(need) or need <= limit:
        return None
    return (
        f"warning: following {scenario.name} exactly needs up to {need:.3g} N m per wheel, above "
        f"the torque limit {limit:g} N m; the robot will lag where the path is tight or fast "
        "(a lower speed re-times it)"
    )
