"""``python -m tune rl schedule``: a gain schedule of the position error fitted by CMA-ES on the
training split (:mod:`tune.rl.schedule`), around gains tuned on that split. Writes
``schedule.json`` (the schedule, its gains far from and on the reference, its training cost
beside the centre's, the search's settings and history) atomically into ``--out``; ``rl compare
--schedule`` scores it beside the policies. Needs no extra."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from wmr_gym.scenario_sets import ScenarioSet

from .. import report
from ..errors import CliError
from ..gains_io import resolve_gains_arg
from ..paths import probe_folder
from . import config
from .schedule import ErrorSchedule, fit_schedule
from .train_command import MAX_SEED, _deferred_interrupt, _int_in

SCHEDULE_FILE = "schedule.json"
SCHEDULE_FORMAT = 1
DEFAULT_VARIANTS = 32  # as the tuned gains of results/rl/tuned-backstepping
MAX_EVALUATIONS = 1_000_000
MAX_VARIANTS = 10_000
FAR_ERROR = 1.0  # m: an error where the far gains hold (tanh(e / band) = 1 for every band found)


def add_parser(sub) -> None:
    p = sub.add_parser("schedule", help="fit a gain schedule of the position error (CMA-ES)")
    p.add_argument(
        "--centre-gains",
        required=True,
        metavar="FILE.json",
        help=f"{config.GAINS_CONTROLLER} gains tuned on the training split (or 'paper')",
    )
    p.add_argument(
        "--evaluations",
        required=True,
        type=_int_in("--evaluations", 1, MAX_EVALUATIONS),
        metavar="N",
        help="candidate schedules to evaluate (rounded up to whole generations)",
    )
    p.add_argument("--seed", required=True, type=_int_in("--seed", 0, MAX_SEED), metavar="S")
    p.add_argument(
        "--variants",
        type=_int_in("--variants", 1, MAX_VARIANTS),
        default=DEFAULT_VARIANTS,
        metavar="N",
        help=f"training variants each candidate is scored on (default {DEFAULT_VARIANTS})",
    )
    p.add_argument("--set-seed", type=_int_in("--set-seed", 0, 2**32 - 1), default=0)
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    centre = resolve_gains_arg(args.centre_gains, config.GAINS_CONTROLLER)
    out = probe_folder("--out", args.out)
    variants = ScenarioSet(config.TRAIN_SET, "train", args.set_seed).draw(args.variants)
    bar = tqdm(total=args.evaluations, unit="eval", disable=args.no_progress)

    def progress(done: int, best: float) -> None:
        bar.update(min(done, args.evaluations) - bar.n)
        bar.set_postfix(best=f"{best:.4g}")

    start = time.perf_counter()
    try:
        result = fit_schedule(centre, variants, args.evaluations, args.seed, progress)
    finally:
        bar.close()
    wall = time.perf_counter() - start
    schedule = result.schedule
    doc: dict[str, Any] = {
        "format": SCHEDULE_FORMAT,
        "schedule": schedule.to_dict(),
        "gains_far": schedule.gains_at(FAR_ERROR),
        "gains_near": schedule.gains_at(0.0),
        "centre_gains": centre.to_dict(),
        "train": {
            "scenario_set": config.TRAIN_SET,
            "split": "train",
            "set_seed": args.set_seed,
            "variants": args.variants,
            "torque_limit": config.PAPER_TORQUE_LIMIT,
            "mean_cost": result.cost,
            "centre_mean_cost": result.centre_cost,
        },
        "search": {
            "optimizer": "cmaes",
            "seed": args.seed,
            "evaluations": result.evaluations,
            "wall_time_s": wall,
            "history": [list(row) for row in result.history],
        },
    }
    with _deferred_interrupt():
        report.write_json(out / SCHEDULE_FILE, doc)
    print(
        f"schedule: mean cost {result.cost:.6g} on {args.variants} training variants "
        f"(the centre's gains {result.centre_cost:.6g}), band {schedule.band:.3g} m, "
        f"{result.evaluations} evaluations in {wall:.0f} s"
    )
    print(f"wrote {SCHEDULE_FILE} to {out}")
    return 0


def load_schedule(path: str) -> ErrorSchedule:
    """The schedule of a ``schedule.json``; CliError naming the file and what is wrong."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise CliError(f"cannot read schedule file {path!r}: {exc.strerror}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CliError(f"schedule file {path!r} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != SCHEDULE_FORMAT:
        raise CliError(f"{path!r} is not a schedule file of format {SCHEDULE_FORMAT}")
    try:
        schedule = ErrorSchedule.from_dict(doc.get("schedule"))
    except ValueError as exc:
        raise CliError(f"schedule file {path!r}: {exc}") from None
    if schedule.controller != config.GAINS_CONTROLLER:
        raise CliError(
            f"schedule file {path!r}: controller {schedule.controller!r}, expected "
            f"{config.GAINS_CONTROLLER!r}"
        )
    return schedule
