"""JSON and CSV outputs, written atomically (a temporary file beside the target, then
``os.replace``: :mod:`wmr_gym.atomic`). Only a regular file is replaced, keeping its mode; a
symlink's target is written; a folder, a device or a FIFO at the path is an OSError naming it,
before anything is written."""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Sequence

from wmr_gym.atomic import write_atomic_text


def write_json(path: str | os.PathLike, doc: dict) -> None:
    """Write a JSON document atomically, indented; ValueError (before anything is written) if it
    holds a non-finite number, which JSON cannot."""
    text = json.dumps(doc, indent=2, allow_nan=False) + "\n"
    write_atomic_text(path, lambda f: f.write(text))


def write_csv(path: str | os.PathLike, header: Sequence[str], rows: Sequence[Sequence]) -> None:
    """Write a CSV file with a header line, atomically; floats with 17 significant digits."""

    def fmt(v):
        return f"{v:.17g}" if isinstance(v, float) else v

    def write(f):
        w = csv.writer(f)
        w.writerow(header)
        for row in rows:
            w.writerow([fmt(v) for v in row])

    write_atomic_text(path, write)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write a text file (a Markdown report) atomically."""
    write_atomic_text(path, lambda f: f.write(text))
