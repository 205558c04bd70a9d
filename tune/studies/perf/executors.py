"""``python -m tune perf --executors``: what distribution costs (targets in the README).

1. One generation of 256 candidates x 8 variants (``nominal`` set, the ideal kernel: the shortest
   call, where a fixed overhead shows most) through the local executor, and through Dask and Ray
   with 2 local workers of one kernel thread each, the clusters already running.
2. The 24-cell sweep (2 controllers x cmaes, ga, random x 4 seeds, 1,000 evaluations each) run
   cell after cell here (the kernel threaded over both cores) and on 2 Dask workers.
3. The scaling model: per-task overhead (a task that does nothing) and the mean time of one cell
   on 1 Dask worker (the sweep's 6 seed-0 cells), extrapolated as
   ``T(W) = T_task x N + t_cell x ceil(N / W)`` for N cells on W workers, beside the measured
   2-worker sweep.

Every time is the best of ``repeats`` runs (the machine is shared); cluster start-up is timed
apart.
"""

from __future__ import annotations

import math
import time

import numpy as np

import wmr_gym
from wmr_gym.controllers import gains_class

from ...search.executors import DaskExecutor, LocalExecutor, RayExecutor
from ...search.sweep import run_sweep
from ...search.sweep_spec import expand
from .kernel import best_time

BATCH = 256
VARIANTS = 8
SWEEP_SPEC = {
    "controller": ["backstepping", "pid"],
    "optimizer": ["cmaes", "ga", "random"],
    "seed": [0, 1, 2, 3],
    "budget": 1000,
}
NOOP_TASKS = 50
PROJECTED_WORKERS = (1, 2, 4, 8, 16, 32)


def _noop(item: int) -> int:
    return item


def _generation(executor) -> None:
    gains = gains_class("pid").paper().to_array()
    rng = np.random.default_rng(0)
    batch = gains * rng.uniform(0.5, 2.0, (BATCH, gains.size))
    variants = wmr_gym.scenario_set("nominal", VARIANTS, seed=0)
    executor.rollout_many(variants, "pid", batch, torque_limit=0.3)


def _started(cls, workers: int):
    t0 = time.perf_counter()
    option = "n_workers" if cls is DaskExecutor else "num_cpus"
    executor = cls(**{option: workers})
    return executor, time.perf_counter() - t0


def measure(repeats: int = 3) -> dict:
    """Every figure of the module docstring, in seconds."""
    out: dict = {"repeats": repeats}
    local = LocalExecutor()
    _generation(local)  # compile
    gen = {"local": best_time(lambda: _generation(local), repeats)}
    starts = {}
    for cls in (DaskExecutor, RayExecutor):
        executor, starts[cls.name] = _started(cls, 2)
        with executor:
            _generation(executor)
            gen[cls.name] = best_time(lambda ex=executor: _generation(ex), repeats)
            if cls is DaskExecutor:
                noop = best_time(lambda ex=executor: ex.map(_noop, range(NOOP_TASKS)), repeats)
                out["dask_task_overhead_s"] = noop / NOOP_TASKS
    out["generation_s"] = gen
    out["start_s"] = starts

    cells = expand(SWEEP_SPEC)
    sweep = {"cells": len(cells)}
    run_sweep(cells[:1], local, progress=False)  # compile the optimisers' paths too
    sweep["local"] = best_time(lambda: run_sweep(cells, local, progress=False), repeats)
    seed0 = [c for c in cells if c.params["seed"] == 0]
    for workers, subset in ((2, cells), (1, seed0)):
        executor, _ = _started(DaskExecutor, workers)
        with executor:
            sweep[f"dask_{workers}"] = best_time(
                lambda ex=executor, cs=subset: run_sweep(cs, ex, progress=False), repeats
            )
    sweep["dask_1_cells"] = len(seed0)
    out["sweep_s"] = sweep
    t_cell = sweep["dask_1"] / len(seed0) - out["dask_task_overhead_s"]
    out["cell_s"] = t_cell
    out["projected_sweep_s"] = {
        str(w): out["dask_task_overhead_s"] * len(cells) + t_cell * math.ceil(len(cells) / w)
        for w in PROJECTED_WORKERS
    }
    return out


def format_lines(r: dict) -> list[str]:
    g, s = r["generation_s"], r["sweep_s"]
    lines = [
        f"executors (best of {r['repeats']}; 2 local workers, one kernel thread each):",
        f"  one generation, {BATCH} candidates x {VARIANTS} variants: local {g['local']:.3f} s, "
        f"dask {g['dask']:.3f} s ({g['dask'] / g['local']:.2f}x), "
        f"ray {g['ray']:.3f} s ({g['ray'] / g['local']:.2f}x)",
        f"  cluster start with warm-up: dask {r['start_s']['dask']:.1f} s, "
        f"ray {r['start_s']['ray']:.1f} s",
        f"  sweep of {s['cells']} cells (1,000 evaluations each): local one after another "
        f"{s['local']:.1f} s, dask 2 workers {s['dask_2']:.1f} s "
        f"({s['dask_2'] / s['local']:.2f}x); {s['dask_1_cells']} of its cells on 1 dask "
        f"worker {s['dask_1']:.1f} s",
        f"  dask per-task overhead {r['dask_task_overhead_s'] * 1e3:.2f} ms; one cell on one "
        f"worker {r['cell_s']:.2f} s",
        "  projected sweep time, T(W) = overhead x N + t_cell x ceil(N / W): "
        + ", ".join(f"{w} workers {t:.0f} s" for w, t in r["projected_sweep_s"].items()),
    ]
    return lines
