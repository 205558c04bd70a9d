"""Argument types shared by the commands (argparse reports their errors on one line, status 2)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def positive_float(name: str) -> Callable[[str], float]:
    """An argparse type: a finite number > 0, errors naming the option ``name``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{name} must be finite and > 0, got {text!r}")
        return value

    return parse


def torque_limit_arg(text: str) -> float | None:
    """``--torque-limit``: a finite number of N m > 0, or ``none`` for no limit."""
    if text.strip().lower() == "none":
        return None
    return positive_float("--torque-limit")(text)
