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
import contextlib
import signal
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from wmr_gym.atomic import write_atomic_text, write_atomic_with
from wmr_gym.controllers import CONTROLLERS
from wmr_gym.scenario_sets import SETS

from .. import report
from ..errors import CliError
from ..gains_io import resolve_gains_arg
from ..lock import folder_lock
from ..paths import probe_folder
from . import config, require_rl_extra
from .policy import POLICY_FILE, policy_text

MAX_TIMESTEPS = 100_000_000
MAX_ENVS = 1024
MAX_SEED = 2**32 - 1  # SB3 seeds numpy's legacy global generator, which takes 32 bits
OUTPUTS = ("model.zip", "policy.json", "train.csv", "train.png")
VALIDATION_FILE = "validation.csv"  # with checkpoint selection only
MAX_VALIDATION_VARIANTS = 1000


def _int_in(name: str, low: int, high: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{name} must be in {low}..{high}, got {value}")
        return value

    return parse


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train a policy on the batch VecEnv")
    p.add_argument("--algo", required=True, choices=config.ALGOS)
    p.add_argument("--env", required=True, choices=config.ENVS)
    p.add_argument(
        "--controller",
        choices=sorted(CONTROLLERS),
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
        "--timesteps", required=True, type=_int_in("--timesteps", 1, MAX_TIMESTEPS), metavar="N"
    )
    p.add_argument("--seed", required=True, type=_int_in("--seed", 0, MAX_SEED), metavar="S")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument(
        "--n-envs",
        type=_int_in("--n-envs", 1, MAX_ENVS),
        default=config.N_ENVS,
        metavar="N",
        help=f"robots in the batch (default {config.N_ENVS})",
    )
    p.add_argument(
        "--eval-every",
        type=_int_in("--eval-every", 0, MAX_TIMESTEPS),
        default=None,
        metavar="N",
        help="score the policy on the validation variants every N steps and before the first, "
        "and save the best checkpoint; 0: save the last (default: "
        + ", ".join(f"{k} {v}" for k, v in config.EVAL_EVERY.items())
        + ")",
    )
    p.add_argument(
        "--validation-variants",
        type=_int_in("--validation-variants", 1, MAX_VALIDATION_VARIANTS),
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
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.env == "torque":
        for option, value in (
            ("--controller", args.controller),
            ("--centre-gains", args.centre_gains),
        ):
            if value is not None:
                raise CliError(f"{option} is for --env gains; torque policies set the torques")
        controller, centre = "torque", None
    else:
        controller = args.controller or config.GAINS_CONTROLLER
        centre = resolve_gains_arg(args.centre_gains or "paper", controller)
        from wmr_gym.policies import FixedGains

        try:
            FixedGains(centre)  # the centre must be a gains-mode action
        except ValueError as exc:
            raise CliError(f"--centre-gains: {exc}") from None
    schedule = None
    if args.warm_start is not None:
        schedule = warm_start_schedule(args.warm_start, args.algo, args.env, controller, centre)
    require_rl_extra()
    out = probe_folder("--out", args.out)
    with folder_lock(out):
        from .train import train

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
        )
        with _deferred_interrupt():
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


def warm_start_schedule(path: str, algo: str, env: str, controller: str, centre):
    """The error schedule of ``--warm-start``, checked against the policy it starts."""
    from .schedule import check_fits
    from .schedule_command import load_schedule

    if (algo, env) != ("ppo", "gains"):
        raise CliError(f"--warm-start is for --algo ppo --env gains, not --algo {algo} --env {env}")
    schedule = load_schedule(path)
    try:
        check_fits(
            schedule, controller, type(centre).normalize(centre.to_array()), config.GAINS_SCALE
        )
    except ValueError as exc:
        raise CliError(f"--warm-start {path}: {exc}") from None
    return schedule


def write_outputs(out: Path, result) -> None:
    """The four outputs; earlier ones of the folder are removed first, so that none of another
    run stays beside them."""
    from .train import LOG_COLUMNS, VALIDATION_COLUMNS

    text = policy_text(result.policy_doc)  # checked before anything is written
    for name in (*OUTPUTS, VALIDATION_FILE):
        (out / name).unlink(missing_ok=True)
    report.write_csv(out / "train.csv", LOG_COLUMNS, result.rows)
    if result.validation_rows:
        report.write_csv(out / VALIDATION_FILE, VALIDATION_COLUMNS, result.validation_rows)
    plot_training(out / "train.png", result.rows, result.policy_doc)
    write_atomic_text(out / POLICY_FILE, lambda f: f.write(text))
    write_atomic_with(out / "model.zip", lambda tmp: result.model.save(tmp))


def plot_training(path: Path, rows: list[tuple], doc: dict) -> None:
    """Return, final position error and ITAE of every training episode against timesteps, with
    the running median of 25 episodes."""
    fig, axes = report.new_figure((13, 3.8), ncols=3)
    data = np.array(rows, dtype=float).reshape(-1, 7)
    steps = data[:, 0]
    for ax, column, label, log in (
        (axes[0], 2, "episode return (training reward)", False),
        (axes[1], 4, "final position error [m]", True),
        (axes[2], 5, "ITAE position [m s^2]", True),
    ):
        values = data[:, column]
        ax.plot(steps, values, ".", ms=2, alpha=0.3, color="C0")
        if len(values) >= 25:
            med = np.array([np.median(values[max(0, i - 24) : i + 1]) for i in range(len(values))])
            ax.plot(steps, med, color="C1", lw=1.5, label="median of 25")
            ax.legend(fontsize=8)
        if log and np.all(values > 0):
            ax.set_yscale("log")
        ax.set_xlabel("timesteps")
        ax.set_title(label, fontsize=10)
    fig.suptitle(
        f"{doc['algo']} on {doc['env']} mode ({doc['controller']}), {doc['scenario_set']} "
        f"training split, seed {doc['seed']}, {doc['wall_time_s']:.0f} s",
        fontsize=10,
    )
    fig.tight_layout()
    report.save_figure(fig, path)


@contextlib.contextmanager
def _deferred_interrupt() -> Iterator[None]:
    """SIGINT waits until the block is done (the outputs are written whole), then interrupts."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if pending:
        raise KeyboardInterrupt
