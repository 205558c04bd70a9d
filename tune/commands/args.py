"""Argument types and options shared by the commands (argparse reports their errors on one line,
status 2). Each type is built on the one check of :mod:`wmr_gym.validation`, so an option and the
library refuse the same values with the same words."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TypeVar

from wmr_gym.validation import SEED_MAX, integer, positive

from ..errors import InputError, SettingError

T = TypeVar("T")


def _argument_type(
    name: str, convert: Callable[[str], T], what: str, check: Callable[[T, str], T]
) -> Callable[[str], T]:
    """An argparse type: ``convert(text)`` (else "NAME must be WHAT"), then ``check(value, text)``
    of :mod:`wmr_gym.validation`, its ValueError as argparse's one-line error."""

    def parse(text: str) -> T:
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be {what}, got {text!r}") from None
        try:
            return check(value, text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def positive_float(name: str) -> Callable[[str], float]:
    """An argparse type: a finite number > 0, errors naming the option ``name``."""
    return _argument_type(
        name, float, "a number", lambda value, text: positive(name, value, given=repr(text))
    )


def int_in(name: str, low: int, high: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in [low, high] (no upper limit if ``high`` is None)."""
    return _argument_type(
        name, int, "an integer", lambda value, text: integer(name, value, low, high)
    )


def seed_arg(name: str) -> Callable[[str], int]:
    """An argparse type: a seed, an integer in [0, SEED_MAX] (every seed option's range)."""
    return int_in(name, 0, SEED_MAX)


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


def add_executor_option(parser: argparse.ArgumentParser) -> None:
    """``--executor``, shared by the commands that evaluate populations or run searches."""
    parser.add_argument(
        "--executor",
        default="local",
        metavar="local|dask[=ADDRESS]|ray[=ADDRESS]",
        help="where evaluations run: this process (default), a Dask cluster (a LocalCluster of "
        "one worker per core, or the scheduler at ADDRESS) or Ray (local, or ADDRESS: auto, "
        "ray://host:10001)",
    )


# The option of each search setting (tune.search.settings.SearchConfig's fields) that has one.
SETTING_OPTIONS = {"scenarios": "--scenario", "start": "--start"}


def option_of(error: SettingError) -> str:
    """A SearchConfig's error with the setting named by its option (``popsize``: ``--popsize``)."""
    option = SETTING_OPTIONS.get(error.setting, "--" + error.setting.replace("_", "-"))
    return error.named(option)


def names_option(option: str, text: str, allowed: tuple[str, ...] | list[str]) -> list[str]:
    """The comma-separated names of ``option`` in ``text``, once each in the order given;
    InputError naming the unknown ones (or none given) and listing ``allowed``."""
    names = list(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    unknown = [n for n in names if n not in allowed]
    if unknown or not names:
        raise InputError(
            f"{option}: unknown {', '.join(unknown) or '(none given)'}; "
            f"allowed: {', '.join(allowed)}"
        )
    return names
