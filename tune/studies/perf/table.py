"""``python -m tune perf --table``: the speed targets of issue 25 ("seconds, not minutes"), each
measured in a fresh interpreter, and with ``--against TREE`` the same measurement of another
source tree (a checkout of an earlier commit) interleaved with it, so that both see the same load.

Every row runs a small script or a command line that only uses interfaces both trees have
(``python -m tune``, ``wmr_gym.rollout_many``, ``wmr_gym.scenario_set``, ``gymnasium.make_vec``),
and keeps the best of its repeats (the machine is shared: the least disturbed run is kept). The
rows that take minutes (the robust search) run only when named with ``--rows``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

# The realistic rollout against an ideal one: 32 variants x 10 candidates of each set (10 s).
_REALISTIC = """
import sys, time
import tune, numpy as np, wmr_gym
g = wmr_gym.BacksteppingGains.paper().to_array()
G = np.tile(g, (10, 1)) * (1 + 0.05 * np.random.default_rng(0).standard_normal((10, g.size)))
def best(name):
    sc = wmr_gym.scenario_set(name, 32, 0)
    wmr_gym.rollout_many(sc, "backstepping", G, torque_limit=0.3)
    t = []
    for _ in range(3):
        t0 = time.perf_counter(); wmr_gym.rollout_many(sc, "backstepping", G, torque_limit=0.3)
        t.append(time.perf_counter() - t0)
    return min(t)
print(best("realistic") / best("nominal"))
"""

# The native vector env at 256 envs under pre-drawn random actions (episodes end and reset).
_VECTOR = """
import time
import tune, gymnasium as gym, numpy as np, wmr_gym
vec = gym.make_vec("wmr_gym/WMRTorque-v0", num_envs=256, vectorization_mode="vector_entry_point")
rng = np.random.default_rng(0)
actions = rng.uniform(-1, 1, (250, 256, 2)).astype(np.float32) * vec.single_action_space.high
vec.reset(seed=0)
for a in actions[:50]:
    vec.step(a)
best = float("inf")
for _ in range(5):
    t0 = time.perf_counter()
    for a in actions:
        vec.step(a)
    best = min(best, (time.perf_counter() - t0) / len(actions))
print(256 / best)
"""


@dataclass(frozen=True)
class Row:
    """One target: what is measured, its unit, the target and whether larger is better."""

    name: str
    what: str
    unit: str
    target: float
    larger_is_better: bool = False
    slow: bool = False


ROWS = (
    Row("help", "python -m tune --help", "s", 0.5),
    Row("bad_input", "a usage error (python -m tune tune --controller nope)", "s", 0.5),
    Row("main_job", "python -m tune, warm numba cache", "s", 15.0),
    Row("main_job_cold", "python -m tune, empty numba cache (compiles)", "s", 20.0),
    Row("realistic_step", "realistic rollout cost / ideal (32 variants x 10 candidates)", "x", 2.0),
    Row("vector_env", "vector env, 256 envs, random actions", "M env-steps/s", 1.5, True),
    Row(
        "robust_search",
        "robust search, 32 realistic variants, 2,000 candidates",
        "s",
        120.0,
        slow=True,
    ),
)
ROW_NAMES = tuple(r.name for r in ROWS)  # tune.defaults.PERF_ROWS names them for the parser


def _environment(tree: Path | None, cache: str | None = None) -> dict:
    env = dict(os.environ)
    if tree is not None:  # that tree's packages first, whatever is installed
        env["PYTHONPATH"] = os.pathsep.join([str(tree / "src"), str(tree)])
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    return env


def _wall(argv: Sequence[str], env: dict, cwd: str | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, env=env, cwd=cwd, check=True, capture_output=True, timeout=3600)
    return time.perf_counter() - t0


def _printed(script: str, env: dict) -> float:
    out = subprocess.run(
        [sys.executable, "-c", script], env=env, check=True, capture_output=True, text=True
    ).stdout
    return float(out.strip().splitlines()[-1])


def _in_scratch(tree: Path | None, argv: Sequence[str], env: dict) -> float:
    """Wall time of a command run in a scratch folder that sees the tree's bound cache (the
    main job reads it), so that nothing in the working folder is written."""
    bounds = (tree or Path.cwd()) / "results" / "bounds"
    with tempfile.TemporaryDirectory() as scratch:
        if bounds.is_dir():
            (Path(scratch) / "results").mkdir()
            (Path(scratch) / "results" / "bounds").symlink_to(bounds.resolve())
        return _wall(argv, env, cwd=scratch)


def _measure(name: str, tree: Path | None) -> float:
    """One measurement of row ``name`` for ``tree`` (None: the code this process runs)."""
    env = _environment(tree)
    tune = [sys.executable, "-m", "tune"]
    if name == "help":
        return _wall([*tune, "--help"], env)
    if name == "bad_input":
        return _wall_of_refusal([*tune, "tune", "--controller", "nope"], env)
    if name == "main_job":
        _in_scratch(tree, tune, env)  # fills the numba cache if it is empty
        return _in_scratch(tree, tune, env)
    if name == "main_job_cold":
        cache = tempfile.mkdtemp(prefix="numba-cache-")
        try:
            return _in_scratch(tree, tune, _environment(tree, cache))
        finally:
            shutil.rmtree(cache, ignore_errors=True)
    if name == "realistic_step":
        return _printed(_REALISTIC, env)
    if name == "vector_env":
        return _printed(_VECTOR, env) / 1e6
    if name == "robust_search":
        argv = [*tune, "tune", "--controller", "backstepping", "--scenario-set", "realistic"]
        argv += ["--variants", "32", "--budget", "2000", "--held-out", "1", "--no-progress"]
        with tempfile.TemporaryDirectory() as scratch:
            return _in_scratch(tree, [*argv, "--out", str(Path(scratch) / "run")], env)
    raise ValueError(f"unknown perf row {name!r}; allowed: {', '.join(ROW_NAMES)}")


def _wall_of_refusal(argv: Sequence[str], env: dict) -> float:
    """Wall time of a command line that must be refused (exit status 2)."""
    t0 = time.perf_counter()
    result = subprocess.run(argv, env=env, capture_output=True, timeout=600)
    if result.returncode != 2:
        raise RuntimeError(f"{' '.join(argv)} exited {result.returncode}, not 2")
    return time.perf_counter() - t0


def measure_table(
    names: Sequence[str],
    against: Path | None,
    repeats: int,
    on_row: Callable[[dict], None] | None = None,
) -> dict:
    """Each row of ``names``: the best of ``repeats`` measurements of this code and, with
    ``against``, of that tree, interleaved; with the load averages before and after."""
    rows = []
    load_before = os.getloadavg()
    for row in (r for r in ROWS if r.name in names):
        best = {"this": None, "against": None}
        for _ in range(repeats):
            for which, tree in (("this", None), ("against", against)):
                if which == "against" and against is None:
                    continue
                value = _measure(row.name, tree)
                keep = max if row.larger_is_better else min
                best[which] = value if best[which] is None else keep(best[which], value)
        entry = {
            "name": row.name,
            "what": row.what,
            "unit": row.unit,
            "target": row.target,
            "larger_is_better": row.larger_is_better,
            "value": best["this"],
            "meets_target": (
                best["this"] >= row.target if row.larger_is_better else best["this"] <= row.target
            ),
        }
        if against is not None:
            entry["against"] = best["against"]
            entry["ratio"] = best["this"] / best["against"]
        rows.append(entry)
        if on_row is not None:
            on_row(entry)
    return {
        "rows": rows,
        "repeats": repeats,
        "against": None if against is None else os.fspath(against),
        "load_average_before": list(load_before),
        "load_average_after": list(os.getloadavg()),
        "cpus": os.cpu_count(),
    }


def format_row(entry: dict) -> str:
    """One line of a measured row."""
    verdict = "meets" if entry["meets_target"] else "MISSES"
    line = (
        f"{entry['what']}: {entry['value']:.3g} {entry['unit']} "
        f"(target {'>=' if entry['larger_is_better'] else '<='} {entry['target']:g}: {verdict})"
    )
    if "ratio" in entry:
        line += (
            f"; the other tree {entry['against']:.3g} {entry['unit']}, ratio {entry['ratio']:.2f}"
        )
    return line
