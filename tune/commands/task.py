"""The options that say which robot, path and timing a command runs: ``--robot FILE.toml``,
``--path FILE.csv`` with ``--speed`` and ``--path-start``, ``--dt`` and ``--control-period``, and
the torque limit they settle between them. Shared by ``tune``, ``evaluate`` and the commands that
take a robot, so that each option means one thing everywhere."""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from wmr_gym.catalog import PAPER_TORQUE_LIMIT
from wmr_gym.robot_file import Robot, load_robot

from ..errors import InputError
from .args import positive_float, torque_limit_arg

if TYPE_CHECKING:
    from wmr_gym import Scenario

NOT_GIVEN = ...  # an option's default when "not given" differs from every value


def add_robot_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--robot",
        default=None,
        metavar="FILE.toml",
        help="the robot's parameters (a [robot] table, optional torque_limit and [realism]; "
        "default: the paper's robot)",
    )


def add_limit_option(parser: argparse.ArgumentParser) -> None:
    """``--torque-limit``, whose default is the robot file's limit, else the paper's."""
    parser.add_argument(
        "--torque-limit",
        type=torque_limit_arg,
        default=NOT_GIVEN,
        metavar="NM",
        help=f"per-wheel torque limit [N m] or 'none' (default: the --robot file's torque_limit, "
        f"else the paper's {PAPER_TORQUE_LIMIT:g})",
    )


def add_finite_limit_option(parser: argparse.ArgumentParser, what: str) -> None:
    """``--torque-limit`` for a command that needs a finite limit (``what`` uses it)."""
    parser.add_argument(
        "--torque-limit",
        type=positive_float("--torque-limit"),
        default=None,
        metavar="NM",
        help=f"per-wheel torque limit [N m], {what} (default: the --robot file's torque_limit, "
        f"else {PAPER_TORQUE_LIMIT:g})",
    )


def finite_limit_of(args: argparse.Namespace, robot: Robot | None, what: str) -> float:
    """The ``--torque-limit`` of :func:`add_finite_limit_option`, else the robot file's, else
    the paper's; InputError where the robot file says "none" (``what`` needs a finite one)."""
    limit = args.torque_limit
    if limit is None:
        limit = PAPER_TORQUE_LIMIT if robot is None else robot.torque_limit_or(PAPER_TORQUE_LIMIT)
    if limit is None:
        raise InputError(
            f'--robot {args.robot!r} has torque_limit = "none"; {what} needs a finite limit: '
            "give --torque-limit"
        )
    return limit


def add_scenario_option(parser: argparse.ArgumentParser) -> None:
    """``--scenario`` of a command that runs one scenario (the built-in one by name, default
    paper-origin, unless ``--path`` gives one; :func:`one_scenario`)."""
    from wmr_gym.catalog import SCENARIO_NAMES

    parser.add_argument(
        "--scenario",
        default=None,
        choices=SCENARIO_NAMES,
        help="a built-in scenario (default paper-origin, unless --path)",
    )


def one_scenario(args: argparse.Namespace, robot: Robot | None, period: float) -> Scenario:
    """The one scenario ``--scenario`` or ``--path`` names (on ``--robot``)."""
    path = path_scenario(args, robot, period)
    if path is not None:
        if args.scenario is not None:
            raise InputError("--scenario and --path exclude each other; give one")
        return path
    import wmr_gym

    return wmr_gym.get_scenario(named_scenarios([args.scenario or "paper-origin"], robot)[0])


def add_path_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--path",
        default=None,
        metavar="FILE.csv",
        help="a path of one's own: waypoints (columns x,y [m], with --speed) or time-stamped "
        "samples (t,x,y [s, m, m]); a scenario named after the file",
    )
    parser.add_argument(
        "--speed",
        type=positive_float("--speed"),
        default=None,
        metavar="M_PER_S",
        help="the speed along a waypoint path [m/s]",
    )
    parser.add_argument(
        "--path-start",
        default=None,
        metavar="X,Y,THETA",
        help="the robot's start on a --path [m, m, rad] (default: on the path, heading along it)",
    )


def add_timing_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--dt",
        type=positive_float("--dt"),
        default=1e-3,
        metavar="S",
        help="integration step [s] (default 0.001, the paper's)",
    )
    parser.add_argument(
        "--control-period",
        type=positive_float("--control-period"),
        default=None,
        metavar="S",
        help="the controller's sample period [s], a whole number of --dt; the torques are held "
        "between samples (default: --dt)",
    )


def robot_of(args: argparse.Namespace) -> Robot | None:
    """The ``--robot`` file's record, or None; InputError for a bad file."""
    if getattr(args, "robot", None) is None:
        return None
    try:
        return load_robot(args.robot)
    except ValueError as exc:
        raise InputError(f"--robot: {exc}") from None


def torque_limit_of(args: argparse.Namespace, robot: Robot | None) -> float | None:
    """``--torque-limit`` if given, else the robot file's, else the paper's 0.3 N m."""
    if args.torque_limit is not NOT_GIVEN:
        return args.torque_limit
    if robot is not None and robot.torque_limit_given:
        return robot.torque_limit
    return PAPER_TORQUE_LIMIT


def period_of(args: argparse.Namespace) -> float:
    """The control period [s] of ``--dt`` and ``--control-period``; InputError if it is not a
    whole number of steps."""
    from wmr_gym.validation import sampling

    try:
        return sampling(args.dt, args.control_period)[0]
    except ValueError as exc:
        raise InputError(f"--control-period: {exc}") from None


def _posture(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise InputError(f"--path-start must be three finite numbers x,y,theta, got {text!r}")
    return values  # type: ignore[return-value]


def path_scenario(args: argparse.Namespace, robot: Robot | None, period: float) -> Scenario | None:
    """The ``--path`` scenario (None without one; :func:`tune.files.path_csv.path_scenario`)."""
    if args.path is None:
        for option in ("speed", "path_start"):
            if getattr(args, option) is not None:
                raise InputError(
                    f"--{option.replace('_', '-')} goes with --path, which is not given"
                )
        return None
    from ..files.path_csv import load_path_scenario

    start = None if args.path_start is None else _posture(args.path_start)
    return load_path_scenario(args.path, args.speed, start, robot, period, option="--path")


def named_scenarios(names: list[str], robot: Robot | None) -> list[str | Scenario]:
    """Built-in scenarios by name, each on the ``--robot`` (a Scenario then, with the robot's
    plant and realism, under the built-in name)."""
    if robot is None:
        return list(names)
    from wmr_gym import SCENARIOS

    return [SCENARIOS[n].with_options(plant=robot.params, realism=robot.realism) for n in names]
