"""Scenarios as JSON-ready data: what a search's ``summary.json`` and checkpoint record of a
scenario that is not one of the built-in names, and how it is rebuilt bit for bit (floats go
through JSON by their shortest repr, which reads back exactly)."""

from __future__ import annotations

import dataclasses
from typing import Any

from .params import RobotParams
from .realism import Realism
from .references import (
    CircleReference,
    FigureEightReference,
    LineReference,
    PathReference,
    Reference,
    SinusoidReference,
)
from .scenarios import SCENARIOS, Scenario

_ANALYTIC = {
    "line": LineReference,
    "circle": CircleReference,
    "figure-eight": FigureEightReference,
    "sinusoid": SinusoidReference,
}


def _plain(value: Any) -> Any:
    """Tuples as lists, recursively (JSON has no tuples)."""
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _tuples(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


def reference_to_dict(reference: Reference) -> dict:
    """``{"kind": name, ...fields}`` of a reference."""
    if isinstance(reference, PathReference):
        return {"kind": "path", **reference.to_dict()}
    for name, cls in _ANALYTIC.items():
        if type(reference) is cls:
            return {"kind": name, **_plain(dataclasses.asdict(reference))}
    raise ValueError(f"cannot record a reference of type {type(reference).__name__}")


def reference_from_dict(doc: dict) -> Reference:
    """Inverse of :func:`reference_to_dict`; ValueError for a record it did not write."""
    if not isinstance(doc, dict) or "kind" not in doc:
        raise ValueError(f"a reference record is a mapping with a 'kind', got {doc!r}")
    fields = {k: v for k, v in doc.items() if k != "kind"}
    if doc["kind"] == "path":
        return PathReference.from_dict(fields)
    cls = _ANALYTIC.get(doc["kind"])
    if cls is None:
        allowed = ", ".join([*_ANALYTIC, "path"])
        raise ValueError(f"unknown reference kind {doc['kind']!r}; allowed: {allowed}")
    try:
        return cls(**{k: _tuples(v) for k, v in fields.items()})
    except TypeError as exc:
        raise ValueError(f"bad {doc['kind']} reference record: {exc}") from None


def scenario_to_dict(scenario: Scenario) -> dict:
    """Every field of ``scenario`` as JSON-ready data."""
    return {
        "name": scenario.name,
        "reference": reference_to_dict(scenario.reference),
        "initial_posture": list(scenario.initial_posture),
        "duration": scenario.duration,
        "initial_velocity": list(scenario.initial_velocity),
        "plant": dataclasses.asdict(scenario.plant),
        "description": scenario.description,
        "realism": _plain(dataclasses.asdict(scenario.realism)),
    }


def scenario_from_dict(doc: dict) -> Scenario:
    """Inverse of :func:`scenario_to_dict`; ValueError for a record it did not write."""
    expected = set(scenario_to_dict(SCENARIOS["paper-origin"]))
    if not isinstance(doc, dict) or set(doc) != expected:
        raise ValueError(f"a scenario record has the keys {', '.join(sorted(expected))}")
    try:
        return Scenario(
            name=doc["name"],
            reference=reference_from_dict(doc["reference"]),
            initial_posture=tuple(doc["initial_posture"]),
            duration=doc["duration"],
            initial_velocity=tuple(doc["initial_velocity"]),
            plant=RobotParams(**doc["plant"]),
            description=doc["description"],
            realism=Realism(**{k: _tuples(v) for k, v in doc["realism"].items()}),
        )
    except TypeError as exc:
        raise ValueError(f"bad scenario record: {exc}") from None


def scenario_record(scenario: str | Scenario) -> str | dict:
    """A built-in scenario by its name, any other as data (:func:`scenario_to_dict`)."""
    if isinstance(scenario, str):
        return scenario
    if SCENARIOS.get(scenario.name) == scenario:
        return scenario.name
    return scenario_to_dict(scenario)
