"""The bound command under the search's pinned BLAS kernels: `import tune` pins OpenBLAS to the
Prescott kernels, which CasADi's bundled OpenBLAS would also read; under them IPOPT's MUMPS
failed on paper-origin (Error_In_Step_Computation). The solves' child process gets the CPU's
own kernels back, and solves the committed bound again."""

from __future__ import annotations

import json
import multiprocessing
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tune import blas

ROOT = Path(__file__).resolve().parents[1]


def _environment(queue) -> None:
    queue.put({k: os.environ.get(k) for k in ("OPENBLAS_CORETYPE", blas.NATIVE_VARIABLE)})


def test_children_started_in_the_block_see_the_environment_before_the_pin(monkeypatch):
    monkeypatch.setattr(blas, "_replaced", None)  # as if pin_blas had set it over nothing
    monkeypatch.setenv("OPENBLAS_CORETYPE", blas.CORETYPE)
    monkeypatch.delenv(blas.NATIVE_VARIABLE, raising=False)
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    with blas.native_blas_children():
        child = ctx.Process(target=_environment, args=(queue,))
        child.start()
        seen = queue.get(timeout=60)
        child.join(60)
    assert seen == {"OPENBLAS_CORETYPE": None, blas.NATIVE_VARIABLE: "1"}
    assert os.environ["OPENBLAS_CORETYPE"] == blas.CORETYPE  # restored after the block
    assert blas.NATIVE_VARIABLE not in os.environ


def test_the_bound_command_solves_paper_origin_as_committed(tmp_path):
    pytest.importorskip("casadi")
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE",)}
    env.pop(blas.NATIVE_VARIABLE, None)  # the pin as a user gets it
    result = subprocess.run(
        [sys.executable, "-m", "tune", "bound", "--scenario", "paper-origin", "--json"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert result.returncode == 0, result.stderr
    got = json.loads(result.stdout)
    want = json.loads((ROOT / "results" / "bounds" / "paper-origin-0.3Nm.json").read_text())
    for name in ("minimum_time_band", "minimum_time_exact", "minimum_cost"):
        assert got[name] == pytest.approx(want[name], rel=1e-9), name
