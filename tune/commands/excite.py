"""``python -m tune excite``: a torque sequence (``t,tau_r,tau_l``) to play on a robot and log
for ``python -m tune identify`` (:func:`wmr_gym.excitation.excitation`)."""

from __future__ import annotations

import argparse

from ..errors import InputError
from ..files.probe import probe_file
from .args import positive_float, seed_arg
from .task import add_limit_option, add_robot_option, robot_of, torque_limit_of


def add_parser(sub) -> None:
    p = sub.add_parser(
        "excite",
        help="write an excitation torque sequence for a guessed robot (for identify)",
        description="Two multisines, on the wheels' torque sum and difference (0.2-4 Hz), scaled "
        "on the guessed robot to about 0.6 m/s and 1.5 rad/s about a 0.8 m circle, within the "
        "torque limit; prints the speeds and the excursion it expects.",
    )
    add_robot_option(p)
    p.add_argument(
        "--duration",
        type=positive_float("--duration"),
        default=30.0,
        metavar="S",
        help="length [s] (default 30)",
    )
    p.add_argument("--out", required=True, metavar="FILE.csv", help="the sequence (t,tau_r,tau_l)")
    p.add_argument("--seed", type=seed_arg("--seed"), default=0, help="phases' seed (default 0)")
    p.add_argument(
        "--amplitude",
        type=positive_float("--amplitude"),
        default=None,
        metavar="NM",
        help="peak torque per wheel [N m] (default: what reaches the target speeds)",
    )
    p.add_argument(
        "--dt",
        type=positive_float("--dt"),
        default=1e-3,
        metavar="S",
        help="sample period [s] (default 0.001, a 1 kHz log)",
    )
    add_limit_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robot = robot_of(args)
    limit = torque_limit_of(args, robot)
    if limit is None:
        raise InputError("excite: --torque-limit none: an excitation needs a finite torque limit")
    probe_file("--out", args.out)
    from wmr_gym import RobotParams
    from wmr_gym.excitation import excitation

    from ..files.writers import write_csv

    guess = robot if robot is not None else RobotParams.paper()
    try:
        ex = excitation(
            guess,
            args.duration,
            seed=args.seed,
            amplitude=args.amplitude,
            torque_limit=limit,
            dt=args.dt,
        )
    except ValueError as exc:
        raise InputError(f"excite: {exc}") from None
    rows = [
        (float(t), float(right), float(left))
        for t, (right, left) in zip(ex.t, ex.torques, strict=True)
    ]
    write_csv(args.out, ("t", "tau_r", "tau_l"), rows)
    e = ex.expected
    print(
        f"robot: {args.robot or 'the paper robot'}; torque limit {limit:g} N m; peak torque "
        f"{ex.peak_torque:.4g} N m"
    )
    print(
        f"expected on this robot: v rms {e['rms_speed']:.3g} m/s (max {e['max_speed']:.3g}), "
        f"omega rms {e['rms_yaw_rate']:.3g} rad/s (max {e['max_yaw_rate']:.3g}), wheels up to "
        f"{e['max_wheel_speed']:.4g} rad/s, at most {e['max_distance']:.3g} m from the start"
    )
    print(f"wrote {args.out} ({ex.t.size} samples every {ex.dt:g} s)")
    return 0
