"""``python -m tune rl {train,evaluate,compare,schedule}``: the learned baselines of :mod:`tune.rl`.
The commands but ``schedule`` need the ``rl`` extra; without it each says how to install it and
exits with status 2."""

from __future__ import annotations

from ...errors import InputError


def add_parser(sub) -> None:
    from . import compare, evaluate, schedule, train

    p = sub.add_parser("rl", help="train and score stable-baselines3 policies (the rl extra)")
    rl_sub = p.add_subparsers(dest="rl_command", parser_class=type(p))
    for module in (train, evaluate, compare, schedule):
        module.add_parser(rl_sub)
    p.set_defaults(func=_missing_command)


def _missing_command(args) -> int:
    raise InputError(
        "python -m tune rl: a command is required (train, evaluate, compare or schedule)"
    )
