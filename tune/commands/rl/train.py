"""``python -m tune rl train``: one SB3 policy on the fair configuration, its outputs in ``--out``.

Outputs (each written atomically; an interrupt during the writes lets them finish, then exits
with status 130): ``model.zip`` (SB3's), ``policy.json`` (the settings, the observation
normalisation statistics, the observation features and the action map, :mod:`tune.rl.policy`),
``train.csv`` (one row per training episode: timesteps, return of the training reward, length,
the kernel's final position error [m], ITAE of position [m s^2], diverged), ``train.png`` and,
when checkpoints were chosen on the validation variants (``--eval-every``), ``validation.csv``
(one row per evaluation: timesteps, median ITAE of position, median final position error,
diverged runs, whether it was the best so far, wall seconds since PPO's training started;
``policy.json``'s wall time also counts a ``--warm-start``'s cloning, timed apart there). Bad input,
and an ``--out`` that cannot be written, exit with status 2 before any training; the folder is
locked while training.
"""

from __future__ import annotations

import argparse

from wmr_gym.catalog import CONTROLLER_NAMES, SETS

from ...errors import InputError
from ...files.lock import folder_lock
from ...files.probe import probe_folder
from ...interrupts import deferred
from ...rl import config, require_rl_extra
from .. import task
from ..args import int_in, seed_arg

MAX_TIMESTEPS = 100_000_000
MAX_ENVS = 1024
MAX_VALIDATION_VARIANTS = 1000


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train a policy on the batch VecEnv")
    p.add_argument("--algo", required=True, choices=config.ALGOS)
    p.add_argument("--env", required=True, choices=config.ENVS)
    p.add_argument(
        "--controller",
        choices=CONTROLLER_NAMES,
        default=None,
        help=f"gains mode: the scheduled controller (default {config.GAINS_CONTROLLER})",
    )
    p.add_argument(
        "--centre-gains",
        default=None,
        metavar="paper|FILE.json",
        help="gains mode: the gains a zero action gives, the schedule's centre (default paper)",
    )
    p.add_argument(
        "--scenario-set",
        choices=SETS,
        default=config.TRAIN_SET,
        help=f"train on this set's training split (default {config.TRAIN_SET})",
    )
    p.add_argument(
        "--timesteps", required=True, type=int_in("--timesteps", 1, MAX_TIMESTEPS), metavar="N"
    )
    p.add_argument("--seed", required=True, type=seed_arg("--seed"), metavar="S")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument(
        "--n-envs",
        type=int_in("--n-envs", 1, MAX_ENVS),
        default=config.N_ENVS,
        metavar="N",
        help=f"robots in the batch (default {config.N_ENVS})",
    )
    p.add_argument(
        "--eval-every",
        type=int_in("--eval-every", 0, MAX_TIMESTEPS),
        default=None,
        metavar="N",
        help="score the policy on the validation variants every N steps and before the first, "
        "and save the best checkpoint; 0: save the last (default: "
        + ", ".join(f"{k} {v}" for k, v in config.EVAL_EVERY.items())
        + ")",
    )
    p.add_argument(
        "--validation-variants",
        type=int_in("--validation-variants", 1, MAX_VALIDATION_VARIANTS),
        default=config.VALIDATION_VARIANTS,
        metavar="N",
        help=f"validation variants (default {config.VALIDATION_VARIANTS}; training split, set "
        f"seed {config.VALIDATION_SET_SEED})",
    )
    p.add_argument(
        "--warm-start",
        default=None,
        metavar="schedule.json",
        help="--algo ppo --env gains: first clone this error schedule (python -m tune rl "
        "schedule, around the same --centre-gains) into the policy",
    )
    task.add_robot_option(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ...files.gains import resolve_gains_arg
    from ...rl.outputs import OUTPUTS, VALIDATION_FILE, write_outputs

    if args.env == "torque":
        for option, value in (
            ("--controller", args.controller),
            ("--centre-gains", args.centre_gains),
        ):
            if value is not None:
                raise InputError(f"{option} is for --env gains; torque policies set the torques")
        controller, centre = "torque", None
    else:
        controller = args.controller or config.GAINS_CONTROLLER
        centre = resolve_gains_arg(args.centre_gains or "paper", controller)
        from wmr_gym.policies import FixedGains

        try:
            FixedGains(centre)  # the centre must be a gains-mode action
        except ValueError as exc:
            raise InputError(f"--centre-gains: {exc}") from None
    robot = task.robot_of(args)
    if robot is not None and robot.has_realism:
        raise InputError(
            f"--robot {args.robot!r} has a [realism] table; the training set draws its own "
            "imperfections, so give a robot file without one"
        )
    if robot is not None and args.env == "torque" and robot.torque_limit_or(0.3) is None:
        raise InputError(
            f'--robot {args.robot!r} has torque_limit = "none"; torque mode scales its actions '
            "by a finite limit"
        )
    schedule = None
    if args.warm_start is not None:
        schedule = _warm_start_schedule(args.warm_start, args.algo, args.env, controller, centre)
    require_rl_extra()
    out = probe_folder("--out", args.out)
    with folder_lock(out):
        from ...rl.train import train

        result = train(
            args.algo,
            args.env,
            controller=controller,
            scenario_set=args.scenario_set,
            timesteps=args.timesteps,
            seed=args.seed,
            n_envs=args.n_envs,
            centre=centre,
            progress=not args.no_progress,
            eval_every=args.eval_every,
            validation_variants=args.validation_variants,
            warm_start=schedule,
            robot=robot,
        )
        with deferred():
            write_outputs(out, result)
    rows = result.rows[-50:]
    print(
        f"trained {args.algo} ({args.env}) for {args.timesteps} steps in {result.wall_time_s:.0f} s"
    )
    if rows:
        error = float(np.median([r[4] for r in rows]))
        print(f"last {len(rows)} training episodes: median final position error {error:.4g} m")
    selection = result.policy_doc["selection"]
    written = list(OUTPUTS)
    if selection is not None:
        written.append(VALIDATION_FILE)
        metric = selection["metric"]
        print(
            f"validation: median {metric} {selection[f'best_median_{metric}']:.4g} at "
            f"{selection['best_timesteps']} steps (initial policy "
            f"{selection[f'initial_median_{metric}']:.4g}); that checkpoint is saved"
        )
    print(f"wrote {', '.join(written)} to {out}")
    return 0


def _warm_start_schedule(path: str, algo: str, env: str, controller: str, centre):
    """The error schedule of ``--warm-start``, checked against the policy it starts."""
    from ...rl.schedule import check_fits, load_schedule

    if (algo, env) != ("ppo", "gains"):
        raise InputError(
            f"--warm-start is for --algo ppo --env gains, not --algo {algo} --env {env}"
        )
    schedule = load_schedule(path)
    try:
        check_fits(
            schedule, controller, type(centre).normalize(centre.to_array()), config.GAINS_SCALE
        )
    except ValueError as exc:
        raise InputError(f"--warm-start {path}: {exc}") from None
    return schedule
