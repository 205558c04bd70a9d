"""A user's numeric CSV file (a path, a robot's log): a header, then rows of finite numbers.
Every problem is one InputError line that names the file and its line."""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable

import numpy as np

from ..errors import InputError
from .text import read_text


def read_table(
    path: str | os.PathLike,
    what: str,
    max_bytes: int,
    check_header: Callable[[tuple[str, ...], int, str], None],
    min_rows: int,
    rows_needed: str,
) -> tuple[tuple[str, ...], np.ndarray, tuple[int, ...]]:
    """(header, values (n, columns), the file's line number of each row) of a CSV file. Blank
    lines are skipped; the header is lower-cased and checked by ``check_header(header, line,
    text)`` (which raises InputError); at least ``min_rows`` rows are needed (``rows_needed``
    says for what)."""
    name = repr(os.fspath(path))
    text = read_text(path, what, max_bytes)
    rows = [
        (number, row)
        for number, row in enumerate(csv.reader(text.splitlines()), start=1)
        if row and any(cell.strip() for cell in row)
    ]
    if not rows:
        check_header((), 0, "")
    header = tuple(cell.strip().lower() for cell in rows[0][1])
    check_header(header, rows[0][0], ",".join(rows[0][1]))
    body = rows[1:]
    if len(body) < min_rows:
        raise InputError(f"{what} file {name} has {len(body)} rows; {rows_needed} {min_rows}")
    values = np.empty((len(body), len(header)))
    for i, (number, row) in enumerate(body):
        if len(row) != len(header):
            raise InputError(
                f"{what} file {name}: line {number} has {len(row)} cells; the header has "
                f"{len(header)}"
            )
        for j, cell in enumerate(row):
            try:
                value = float(cell)
            except ValueError:
                raise InputError(
                    f"{what} file {name}: line {number}, column {header[j]} is {cell.strip()!r}, "
                    "not a number"
                ) from None
            if not math.isfinite(value):
                raise InputError(
                    f"{what} file {name}: line {number}, column {header[j]} is {cell.strip()}, "
                    "not a finite number"
                )
            values[i, j] = value
    return header, values, tuple(number for number, _ in body)
