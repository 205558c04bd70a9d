"""Argument types shared by the commands (argparse reports their errors on one line, status 2)."""

from __future__ import annotations

import argparse
from collections.abc import Callable

from wmr_gym.validation import positive


def positive_float(name: str) -> Callable[[str], float]:
    """An argparse type: a finite number > 0, errors naming the option ``name``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        try:
            return positive(name, value, given=repr(text))
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def torque_limit_arg(text: str) -> float | None:
    """``--torque-limit``: a finite number of N m > 0, or ``none`` for no limit."""
    if text.strip().lower() == "none":
        return None
    return positive_float("--torque-limit")(text)


def add_torque_limit_option(parser: argparse.ArgumentParser, default: float | None) -> None:
    """``--torque-limit NM|none``, the per-wheel limit shared by the search commands."""
    parser.add_argument(
        "--torque-limit",
        type=torque_limit_arg,
        default=default,
        metavar="NM",
        help=f"per-wheel torque limit [N m] or 'none' (default {default})",
    )
