"""Reading and writing gain files: ``{"controller": ..., "gains": {name: value}}``."""

from __future__ import annotations

import codecs
import json
import math
import os

import wmr_gym
from wmr_gym.controllers import Gains, gains_class

from ..errors import InputError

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
    name = repr(os.fspath(path))
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_GAINS_FILE_BYTES + 1)
    except OSError as exc:
        raise InputError(f"cannot read gains file {name}: {exc.strerror}") from None
    except ValueError as exc:  # a NUL byte in the name, possible only in-process
        raise InputError(f"cannot read gains file {name}: {exc}") from None
    if len(data) > MAX_GAINS_FILE_BYTES:
        raise InputError(f"gains file {name} is larger than {MAX_GAINS_FILE_BYTES} bytes")
    if data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)) or (
        len(data) >= 2 and (data[0] == 0) != (data[1] == 0)
    ):
        raise InputError(f"gains file {name} is UTF-16 text; save it as UTF-8")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"gains file {name} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
            f"{exc.start})"
        ) from None


def _gain_problem(name: str, value: object) -> str | None:
    """What is wrong with one gain's JSON value, None if it is a finite number."""
    if isinstance(value, _TooLarge):
        shown = value if len(value) <= 40 else f"an integer of {len(value.lstrip('-'))} digits"
        return f"gain {name!r} is {shown}, beyond a float's range"
    if isinstance(value, float) and not math.isfinite(value):
        shown = "NaN" if math.isnan(value) else ("-Infinity" if value < 0 else "Infinity")
        return f"gain {name!r} is {shown}, not a finite number"
    return None


def load_gains_file(path: str | os.PathLike, controller: str) -> Gains:
    """The gains in a JSON gains file for ``controller``; InputError naming any problem (unreadable,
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
    if not isinstance(doc, dict) or not isinstance(doc.get("gains"), dict):
        raise InputError(
            f'gains file {name} must hold an object {{"controller": ..., "gains": {{name: value}}}}'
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
