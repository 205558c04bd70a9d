"""``python -m tune rl {train,evaluate,compare,schedule}``: stable-baselines3 baselines on the same
robot and the same metrics, and a gain schedule fitted without RL (``schedule``) to read them by.
The commands but ``schedule`` need the ``rl`` extra; without it each says how to install it and
exits with status 2. Importing this package imports neither stable-baselines3 nor torch."""

from __future__ import annotations

import importlib.util

from ..errors import CliError

INSTALL_HINT = 'the rl commands need stable-baselines3 and torch: pip install "wmr-gym[rl]"'


def require_rl_extra() -> None:
    """CliError with the install line unless stable-baselines3 and torch are importable."""
    for module in ("stable_baselines3", "torch"):
        if importlib.util.find_spec(module) is None:
            raise CliError(INSTALL_HINT)


def add_parser(sub) -> None:
    from . import compare_command, evaluate_command, schedule_command, train_command

    p = sub.add_parser("rl", help="train and score stable-baselines3 policies (the rl extra)")
    rl_sub = p.add_subparsers(dest="rl_command", parser_class=type(p))
    for module in (train_command, evaluate_command, compare_command, schedule_command):
        module.add_parser(rl_sub)
    p.set_defaults(func=_missing_command)


def _missing_command(args) -> int:
    raise CliError(
        "python -m tune rl: a command is required (train, evaluate, compare or schedule)"
    )
