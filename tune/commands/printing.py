"""Printing shared by the commands."""

from __future__ import annotations

import json


def print_result(fields: dict, metrics: dict, as_json: bool, heading: list[str]) -> None:
    """One run's metrics: one JSON object of ``fields`` and ``metrics``, or the ``heading``
    lines and one line per metric (``evaluate`` and ``rl evaluate`` print alike)."""
    if as_json:
        print(json.dumps({**fields, "metrics": metrics}, allow_nan=False))
        return
    for line in heading:
        print(line)
    for name, value in metrics.items():
        print(f"  {name:24s} {value}")
