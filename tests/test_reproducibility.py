"""The same search gives the same gains, to the bit, whatever BLAS kernels the CPU would select
(:mod:`tune.blas`): a search of 600 evaluations, where the native Haswell kernels and the
baseline ones were measured to differ in k1's 13th digit, run under two ``OPENBLAS_CORETYPE``
values in fresh interpreters."""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tune.blas import CORETYPE, NATIVE_VARIABLE, X86_64

pytestmark = pytest.mark.skipif(
    platform.machine().lower() not in X86_64, reason="the pin is OpenBLAS's x86-64 core type"
)


def _search(tmp_path, coretype: str) -> subprocess.Popen:
    env = {**os.environ, "OPENBLAS_CORETYPE": coretype, "OPENBLAS_VERBOSE": "2"}
    env.pop(NATIVE_VARIABLE, None)
    out = tmp_path / coretype
    argv = ["tune", "--controller", "backstepping", "--budget", "600", "--out", str(out)]
    return subprocess.Popen(
        [sys.executable, "-m", "tune", *argv, "--json", "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _finish(process: subprocess.Popen) -> tuple[dict, str]:
    stdout, stderr = process.communicate(timeout=600)
    assert process.returncode == 0, stderr
    return json.loads(stdout), stderr


def test_the_best_gains_do_not_depend_on_the_cpus_blas_kernels(tmp_path):
    runs = [_search(tmp_path, coretype) for coretype in ("Haswell", CORETYPE)]
    (first, first_log), (second, second_log) = (_finish(p) for p in runs)
    assert first["best"]["gains"] == second["best"]["gains"]  # floats from JSON: bit for bit
    assert first["best"]["metrics"] == second["best"]["metrics"]
    # OpenBLAS reports the kernels it loaded: the pinned ones in both, whatever was asked
    cores = [line for line in first_log.splitlines() if line.startswith("Core:")]
    assert cores and cores == [s for s in second_log.splitlines() if s.startswith("Core:")]


def _core_loaded(native: bool) -> str:
    """The kernels OpenBLAS reports loading after ``import tune, numpy`` with SandyBridge asked."""
    env = {**os.environ, "OPENBLAS_CORETYPE": "SandyBridge", "OPENBLAS_VERBOSE": "2"}
    env.pop(NATIVE_VARIABLE, None)
    if native:
        env[NATIVE_VARIABLE] = "1"
    log = subprocess.run(
        [sys.executable, "-c", "import tune, numpy"],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    ).stderr
    return next(line for line in log.splitlines() if line.startswith("Core:"))


def test_the_pin_overrides_the_cpus_choice_unless_native_is_asked():
    assert _core_loaded(native=True) == "Core: Sandybridge"
    assert _core_loaded(native=False) != "Core: Sandybridge"


ROOT = Path(__file__).resolve().parents[1]


def _without_wall_times(path: Path) -> object:
    """A main-job output with its wall times left out (the only figures that vary)."""
    text = path.read_text() if path.suffix != ".png" else None
    if path.suffix == ".json":
        doc = json.loads(text)
        doc.pop("wall_time_s", None)
        return doc
    if path.suffix == ".csv":
        rows = [line.split(",") for line in text.splitlines()]
        if "wall_time_s" in rows[0]:
            j = rows[0].index("wall_time_s")
            rows = [[v for k, v in enumerate(r) if k != j] for r in rows]
        return rows
    if path.suffix == ".md":
        return re.sub(r"Wall time [0-9.]+ s", "", text)
    return path.read_bytes()


@pytest.mark.slow
def test_the_main_job_reproduces_the_committed_results_latest(tmp_path):
    """``python -m tune`` on this machine type writes ``results/latest`` byte for byte, but for
    wall times (the checkpoints are not committed; about a minute: kept out of the default
    run)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    env.pop(NATIVE_VARIABLE, None)
    (tmp_path / "results").mkdir()
    bounds = ROOT / "results" / "bounds"
    (tmp_path / "results" / "bounds").symlink_to(bounds)  # the main job reads the bound cache
    subprocess.run(
        [sys.executable, "-m", "tune"], cwd=tmp_path, env=env, check=True, capture_output=True
    )
    committed = ROOT / "results" / "latest"
    for path in sorted(p for p in committed.rglob("*") if p.is_file() and p.suffix != ".npz"):
        fresh = tmp_path / "results" / "latest" / path.relative_to(committed)
        assert _without_wall_times(fresh) == _without_wall_times(path), path
