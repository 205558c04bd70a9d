"""``python -m tune rl schedule``: a gain schedule of the position error fitted by CMA-ES on the
training split (:mod:`tune.rl.schedule`), around gains tuned on that split. Writes
``schedule.json`` (the schedule, its gains far from and on the reference, its training cost
beside the centre's, the search's settings and history) atomically into ``--out``; ``rl compare
--schedule`` scores it beside the policies. ``--out`` is probed before any work and locked for the
run (:mod:`tune.files.lock`), so a second run into it exits 2 instead of overwriting the first's
schedule. Needs no extra."""

from __future__ import annotations

import argparse
import time

from ...defaults import DEFAULT_VARIANTS  # as the tuned gains of results/rl/tuned-backstepping
from ...files.lock import folder_lock
from ...files.probe import probe_file, probe_folder
from ...files.writers import write_json
from ...interrupts import deferred
from ...rl import config
from ..args import int_in, seed_arg

MAX_EVALUATIONS = 1_000_000
MAX_VARIANTS = 10_000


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
        type=int_in("--evaluations", 1, MAX_EVALUATIONS),
        metavar="N",
        help="candidate schedules to evaluate (rounded up to whole generations)",
    )
    p.add_argument("--seed", required=True, type=seed_arg("--seed"), metavar="S")
    p.add_argument(
        "--variants",
        type=int_in("--variants", 1, MAX_VARIANTS),
        default=DEFAULT_VARIANTS,
        metavar="N",
        help=f"training variants each candidate is scored on (default {DEFAULT_VARIANTS})",
    )
    p.add_argument("--set-seed", type=seed_arg("--set-seed"), default=0)
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from wmr_gym.scenario_sets import ScenarioSet

    from ...files.gains import resolve_gains_arg
    from ...rl.schedule import SCHEDULE_FILE, schedule_document

    centre = resolve_gains_arg(args.centre_gains, config.GAINS_CONTROLLER)
    out = probe_folder("--out", args.out)
    probe_file("--out", out / SCHEDULE_FILE)  # a folder or a FIFO there: refused before the fit
    variants = ScenarioSet(config.TRAIN_SET, "train", args.set_seed).draw(args.variants)
    with folder_lock(out):
        result, wall = _fit(args, centre, variants)
        options = {"set_seed": args.set_seed, "variants": args.variants, "seed": args.seed}
        doc = schedule_document(result, centre, **options, wall=wall)
        with deferred():
            write_json(out / SCHEDULE_FILE, doc)
    print(
        f"schedule: mean cost {result.cost:.6g} on {args.variants} training variants "
        f"(the centre's gains {result.centre_cost:.6g}), band {result.schedule.band:.3g} m, "
        f"{result.evaluations} evaluations in {wall:.0f} s"
    )
    print(f"wrote {SCHEDULE_FILE} to {out}")
    return 0


def _fit(args: argparse.Namespace, centre, variants) -> tuple:
    """The CMA-ES fit of the schedule with a progress bar, and its wall time [s]."""
    from tqdm import tqdm

    from ...rl.schedule import fit_schedule

    bar = tqdm(total=args.evaluations, unit="eval", disable=args.no_progress)

    def progress(done: int, best: float) -> None:
        bar.update(min(done, args.evaluations) - bar.n)
        bar.set_postfix(best=f"{best:.4g}")

    start = time.perf_counter()
    try:
        result = fit_schedule(centre, variants, args.evaluations, args.seed, progress)
    finally:
        bar.close()
    return result, time.perf_counter() - start
