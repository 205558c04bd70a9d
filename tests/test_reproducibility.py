"""The same search gives the same gains, to the bit, whatever BLAS kernels the CPU would select
(:mod:`tune.blas`): a search of 600 evaluations, where the native Haswell kernels and the
baseline ones were measured to differ in k1's 13th digit, run under two ``OPENBLAS_CORETYPE``
values in fresh interpreters."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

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
