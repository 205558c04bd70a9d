"""Reading a robot's log for identification: a CSV with a header naming the columns of
:mod:`wmr_gym.robot_log` (``t,tau_r,tau_l`` and ``v,omega`` or ``wheel_r,wheel_l``, optional
``x,y,theta``, in any order). Every problem is one InputError line naming the file's line."""

from __future__ import annotations

import os

from wmr_gym.robot_log import MIN_SAMPLES, UNITS, RobotLog

from ..errors import InputError
from .csv_table import read_table

MAX_LOG_FILE_BYTES = 500_000_000  # about five million samples


def load_log_csv(path: str | os.PathLike, *, wheel_radius: float, track_width: float) -> RobotLog:
    """The checked log of a CSV file; InputError naming the file (and the line) otherwise."""
    name = repr(os.fspath(path))

    def check_header(header: tuple[str, ...], line: int, text: str) -> None:
        if not header:
            raise InputError(
                f"log file {name} is empty; it needs a header such as t,tau_r,tau_l,v,omega"
            )
        unknown = [c for c in header if c not in UNITS]
        if unknown:
            raise InputError(
                f"log file {name}: line {line} names the unknown column {', '.join(unknown)}; "
                f"allowed: {', '.join(UNITS)}"
            )
        if len(set(header)) != len(header):
            raise InputError(f"log file {name}: line {line} names a column twice: {text!r}")

    header, values, lines = read_table(
        path,
        "log",
        MAX_LOG_FILE_BYTES,
        check_header,
        MIN_SAMPLES,
        "identification needs at least",
    )
    columns = {c: values[:, j] for j, c in enumerate(header)}
    try:
        return RobotLog.from_columns(
            columns,
            wheel_radius=wheel_radius,
            track_width=track_width,
            lines=lines,
            source=f"log file {name}",
        )
    except ValueError as exc:
        raise InputError(str(exc)) from None
