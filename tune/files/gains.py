"""Reading and writing gain files: ``{"controller": ..., "gains": {name: value}}``."""

from __future__ import annotations

import json
import math
import os

import wmr_gym
from wmr_gym.controllers import Gains, gains_class

from ..errors import InputError
from .text import read_text

MAX_GAINS_FILE_BYTES = 1_000_000  # a gains file is a few hundred bytes
MAX_INTEGER_DIGITS = 308  # an integer gain with more digits is beyond a float's range


class _TooLarge(str):
    """A number literal beyond a float's range (kept as its text, for the message)."""


def _parse_int(text: str) -> int | _TooLarge:
    return _TooLarge(text) if len(text.lstrip("-")) > MAX_INTEGER_DIGITS else int(text)


def _parse_float(text: str) -> float | _TooLarge:
    value = float(text)
    return value if math.isfinite(value) else _TooLarge(text)


def _read_text(path: str | os.PathLike) -> str:
    return read_text(path, "gains", MAX_GAINS_FILE_BYTES)


def _gain_problem(name: str, value: object) -> str | None:
    """What is wrong with one gain's JSON value, None if it is a finite number."""
    if isinstance(value, _TooLarge):
        shown = value if len(value) <= 40 else f"an integer of {len(value.lstrip('-'))} digits"
        return f"gain {name!r} is {shown}, beyond a float's range"
    if isinstance(value, float) and not math.isfinite(value):
        shown = "NaN" if math.isnan(value) else ("-Infinity" if value < 0 else "Infinity")
        return f"gain {name!r} is {shown}, not a finite number"
    return None


def _as_gains_document(doc: object) -> dict | None:
    """``{"controller", "gains"}`` of a gains file, of a search's ``summary.json`` (its best
    gains) or of a sweep cell's record (its ``best_gains``); None for anything else."""
    if not isinstance(doc, dict):
        return None
    if isinstance(doc.get("gains"), dict):
        return doc
    settings = doc.get("settings")
    controller = settings.get("controller") if isinstance(settings, dict) else None
    best = doc.get("best")
    if isinstance(best, dict) and isinstance(best.get("gains"), dict):
        return {"controller": controller, "gains": best["gains"]}
    if isinstance(doc.get("best_gains"), dict):
        return {"controller": controller, "gains": doc["best_gains"]}
    return None


def load_gains_file(path: str | os.PathLike, controller: str) -> Gains:
    """The gains in a JSON gains file for ``controller`` (or the best gains of a search's
    ``summary.json`` or of a sweep cell's record); InputError naming any problem (unreadable,
    too large, not UTF-8, not JSON, nested too deeply, of another controller, a gain unknown,
    missing, not a number, not finite or beyond a float)."""
    name = repr(os.fspath(path))
    text = _read_text(path)
    try:
        doc = json.loads(text, parse_constant=float, parse_int=_parse_int, parse_float=_parse_float)
    except json.JSONDecodeError as exc:
        raise InputError(f"gains file {name} is not valid JSON: {exc}") from None
    except RecursionError:
        raise InputError(f"gains file {name} is nested too deeply to be a gains file") from None
    doc = _as_gains_document(doc)
    if doc is None:
        raise InputError(
            f'gains file {name} must hold an object {{"controller": ..., "gains": {{name: value}}}}, '
            "a search's summary.json or a sweep cell's record"
        )
    if doc.get("controller") != controller:
        shown = doc.get("controller")
        if not isinstance(shown, (str, type(None))):
            shown = type(shown).__name__
        raise InputError(f"gains file {name} is for controller {shown!r}, not {controller!r}")
    for gain, value in doc["gains"].items():
        problem = _gain_problem(gain, value)
        if problem:
            raise InputError(f"gains file {name}: {problem}")
    try:
        return gains_class(controller).from_dict(doc["gains"])
    except (ValueError, OverflowError) as exc:
        raise InputError(f"gains file {name}: {' '.join(str(exc).split())[:300]}") from None


def resolve_gains_arg(value: str, controller: str) -> Gains:
    """``paper``, ``design`` (the pole-placement PID) or a gains file."""
    cls = gains_class(controller)
    if value == "paper":
        return cls.paper()
    if value == "design":
        if controller != "pid":
            raise InputError(
                "--gains design is the pole-placement PID; use it with --controller pid"
            )
        return wmr_gym.design_pid(wmr_gym.RobotParams.paper())
    return load_gains_file(value, controller)


def gains_document(gains: Gains) -> dict:
    return {"controller": gains.controller, "gains": gains.to_dict()}
