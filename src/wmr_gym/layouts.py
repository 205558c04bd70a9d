"""Index tables: each row layout of the package's arrays is declared once, as a tuple of names,
and every position is read off the table built from it.

``index_table("Metric", ("a", "b"))`` is a namedtuple instance ``Metric(a=0, b=1)``: compiled
code reads ``METRIC.b`` as the constant 1, Python code gets ``METRIC._fields`` for the names and
``len(METRIC)`` for the row width. Adding a name to a declaration adds its slot everywhere.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Sequence


def index_table(typename: str, names: Sequence[str]) -> tuple:
    """The namedtuple instance that maps each of ``names`` to its position."""
    return namedtuple(typename, names)(*range(len(names)))
