"""``python -m tune identify``: a robot's m, I, a and wheel friction from its log
(:func:`wmr_gym.identification.identify`), optionally written as a robot file."""

from __future__ import annotations

import argparse
import json

from wmr_gym.catalog import FRICTION_MODELS

from ..errors import InputError
from ..files.probe import probe_file
from .args import positive_float
from .task import robot_of


def _fraction(text: str) -> float:
    value = positive_float("--holdout")(text)
    if value > 0.5:
        raise argparse.ArgumentTypeError(f"--holdout must be a fraction in (0, 0.5], got {text!r}")
    return value


def add_parser(sub) -> None:
    p = sub.add_parser(
        "identify",
        help="identify a robot's mass, inertia, centre-of-mass offset and friction from a log",
        description="The log: CSV with t,tau_r,tau_l [s, N m] and v,omega [m/s, rad/s] or "
        "wheel_r,wheel_l [rad/s]; optional x,y,theta. Equation-error least squares, then an "
        "output-error fit of the replayed torques; reports standard errors, the parameters the "
        "log does not excite, and the fit on the held-out tail.",
    )
    p.add_argument("log", metavar="LOG.csv")
    p.add_argument(
        "--wheel-radius",
        type=positive_float("--wheel-radius"),
        required=True,
        metavar="R",
        help="r [m], measured",
    )
    p.add_argument(
        "--track-width",
        type=positive_float("--track-width"),
        required=True,
        metavar="L",
        help="L [m], measured",
    )
    p.add_argument(
        "--friction",
        choices=FRICTION_MODELS,
        default="coulomb",
        help="none, viscous (b) or coulomb (b and c; the default)",
    )
    p.add_argument(
        "--holdout",
        type=_fraction,
        default=0.2,
        metavar="FRACTION",
        help="the log's tail kept out of the fit and replayed (default 0.2)",
    )
    p.add_argument(
        "--smoothing",
        type=positive_float("--smoothing"),
        default=None,
        metavar="RAD_S",
        help="omega_s of the Coulomb term [rad/s] (default: the --robot file's, else 0.1)",
    )
    p.add_argument(
        "--robot",
        default=None,
        metavar="GUESS.toml",
        help="a guess whose values stand in for what the log does not excite",
    )
    p.add_argument(
        "--robot-out",
        default=None,
        metavar="FILE.toml",
        help="write the identified robot file (friction and sensor noise in [realism])",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    guess = robot_of(args)
    if args.robot_out is not None:
        probe_file("--robot-out", args.robot_out)
    from wmr_gym import Realism
    from wmr_gym.identification import identify
    from wmr_gym.robot_file import robot_toml

    from ..files.log_csv import load_log_csv
    from ..files.writers import write_text

    log = load_log_csv(args.log, wheel_radius=args.wheel_radius, track_width=args.track_width)
    smoothing = args.smoothing
    if smoothing is None:
        smoothing = (guess.realism if guess is not None else Realism()).smoothing
    try:
        result = identify(
            log,
            wheel_radius=args.wheel_radius,
            track_width=args.track_width,
            friction=args.friction,
            holdout=args.holdout,
            smoothing=smoothing,
            guess=guess,
        )
    except ValueError as exc:
        raise InputError(f"identify {args.log!r}: {exc}") from None
    if args.robot_out is not None:
        try:
            robot = result.robot()
        except ValueError as exc:
            raise InputError(f"--robot-out: {exc}") from None
        comment = (
            f"identified by python -m tune identify from {args.log}\n"
            f"held-out fit [%]: "
            + ", ".join(f"{k} {v:.2f}" for k, v in result.fit.items() if v is not None)
        )
        write_text(args.robot_out, robot_toml(robot, comment))
    if args.json:
        print(json.dumps(result.to_dict(), allow_nan=False))
    else:
        _print(result, args)
    return 0


def _print(result, args: argparse.Namespace) -> None:
    from wmr_gym.identification import PARAMETERS, UNITS

    s = result.samples
    print(
        f"log {args.log}: {s['fit']} samples fitted, {s['held_out']} held out, every "
        f"{s['dt']:g} s; friction model {result.friction}"
    )
    for p in PARAMETERS:
        value, se = result.estimates[p], result.stderr[p]
        if value is None:
            note = " (from the guess)" if p in result.from_guess else ""
            print(f"  {p:<11} not excited by the log{note}")
        else:
            print(f"  {p:<11} {value:.6g} {UNITS[p]} +- {se:.2g}")
    print(
        f"regressor condition number {result.condition:.3g}; noise v {result.noise['v']:.3g} "
        f"m/s, omega {result.noise['omega']:.3g} rad/s"
    )
    fit = ", ".join(f"{k} {'n/a' if v is None else f'{v:.2f} %'}" for k, v in result.fit.items())
    print(f"held-out fit (NRMSE): {fit}")
    if result.unidentifiable:
        print(f"unidentifiable: {', '.join(result.unidentifiable)}")
    if args.robot_out is not None:
        print(f"wrote {args.robot_out}")
