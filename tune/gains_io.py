"""Reading and writing gain files: ``{"controller": ..., "gains": {name: value}}``."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import wmr_gym
from wmr_gym.atomic import write_atomic_text
from wmr_gym.controllers import Gains, gains_class

from .errors import CliError


def load_gains_file(path: str | os.PathLike, controller: str) -> Gains:
    """The gains in a JSON gains file for ``controller``; CliError naming any problem."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise CliError(f"cannot read gains file {os.fspath(path)!r}: {exc.strerror}") from None
    try:
        doc = json.loads(text, parse_constant=lambda c: math.nan)
    except json.JSONDecodeError as exc:
        raise CliError(f"gains file {os.fspath(path)!r} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("gains"), dict):
        raise CliError(
            f"gains file {os.fspath(path)!r} must hold an object "
            '{"controller": ..., "gains": {name: value}}'
        )
    if doc.get("controller") != controller:
        raise CliError(
            f"gains file {os.fspath(path)!r} is for controller {doc.get('controller')!r}, "
            f"not {controller!r}"
        )
    try:
        return gains_class(controller).from_dict(doc["gains"])
    except ValueError as exc:
        raise CliError(f"gains file {os.fspath(path)!r}: {exc}") from None


def resolve_gains_arg(value: str, controller: str) -> Gains:
    """``paper``, ``design`` (the pole-placement PID) or a gains file."""
    cls = gains_class(controller)
    if value == "paper":
        return cls.paper()
    if value == "design":
        if controller != "pid":
            raise CliError("--gains design is the pole-placement PID; use it with --controller pid")
        return wmr_gym.design_pid(wmr_gym.RobotParams.paper())
    return load_gains_file(value, controller)


def gains_document(gains: Gains) -> dict:
    return {"controller": gains.controller, "gains": gains.to_dict()}


def save_gains_file(path: str | os.PathLike, gains: Gains) -> None:
    """Write a gains file atomically."""
    write_atomic_text(path, lambda f: json.dump(gains_document(gains), f, indent=2))
