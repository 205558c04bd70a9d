"""``python -m tune`` with no command: the main job (:mod:`tune.studies.main_job`), its table
printed and written to ``results/latest/``."""

from __future__ import annotations

import sys

from ..files.probe import probe_folder
from ..interrupts import INTERRUPTED_STATUS
from ..studies.main_job import DEFAULT_AGGREGATE, OUT, run_main_job, table_text


def run(aggregate: str = DEFAULT_AGGREGATE) -> int:
    probe_folder("the main job's output folder", OUT)
    job = run_main_job(OUT, aggregate=aggregate)
    if job.status == "interrupted":
        print(
            f"interrupted; {job.interrupted}/ holds the best so far and a checkpoint",
            file=sys.stderr,
        )
        return INTERRUPTED_STATUS
    print(table_text(job))
    print(f"written to {OUT}/")
    return 0
