"""``python -m tune bound``: the missing-extra line, bad input refused before any work, and the
``--json`` document, CSVs and cache of a real (short-window) solve."""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import pytest

from tune.commands import main
from tune.files import bound_cache

INSTALL = 'pip install "wmr-gym[bounds]"'


def _one_line_error(capsys, fragment: str) -> None:
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and captured.err.startswith("error: "), captured.err
    assert fragment in captured.err, captured.err


def _files(folder) -> list:
    return sorted(p.relative_to(folder) for p in folder.rglob("*"))


@pytest.fixture
def here(tmp_path, monkeypatch):
    """The command writes its cache under ./results/bounds: run it in an empty folder."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_without_casadi_one_line_names_the_extra_and_nothing_is_written(here, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "casadi", None)  # import casadi raises ImportError
    with pytest.raises(ImportError):
        import casadi  # noqa: F401
    assert main(["bound", "--scenario", "paper-origin", "--out", str(here / "out")]) == 2
    _one_line_error(capsys, INSTALL)
    assert list((here / "results" / "bounds").glob("*.json")) == []
    assert list((here / "out").glob("*")) == []


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--scenario", "nowhere"], "nowhere"),
        (["--scenario", "paper-origin", "--torque-limit", "-1"], "--torque-limit"),
        (["--scenario", "paper-origin", "--torque-limit", "nan"], "--torque-limit"),
        (["--scenario", "paper-origin", "--torque-limit", "lots"], "'lots'"),
        (["--torque-limit", "0.3"], "--scenario"),
        (["--scenario", "paper-origin", "--window", "0"], "--window"),
        (["--scenario", "paper-origin", "--window", "21"], "longer than the scenario's 20 s"),
    ],
)
def test_bad_scenario_or_limit_is_one_line_and_writes_nothing(here, capsys, argv, fragment):
    assert main(["bound", *argv]) == 2
    _one_line_error(capsys, fragment)
    assert _files(here) == []


def test_an_out_that_is_a_file_is_one_line_before_any_work(here, capsys):
    (here / "taken").write_text("x")
    assert main(["bound", "--scenario", "paper-origin", "--out", "taken"]) == 2
    _one_line_error(capsys, "exists and is not a folder")
    assert _files(here) == [here.joinpath("taken").relative_to(here)]


def _finite_json(text: str):
    def refuse(token):
        raise AssertionError(f"non-finite {token} in the JSON")

    return json.loads(text, parse_constant=refuse)


def test_json_document_csvs_and_cache_of_a_short_window(here, capsys):
    pytest.importorskip("casadi")
    # the command's own path (solved in a child process) with a 0.2 s window: seconds
    out = here / "out"
    argv = ["bound", "--scenario", "paper-origin", "--window", "0.2", "--json", "--out", str(out)]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    doc = _finite_json(captured.out)
    issue_keys = {
        "scenario",
        "torque_limit",
        "minimum_time_band",
        "minimum_time_exact",
        "minimum_cost",
        "window",
        "residuals",
    }
    assert issue_keys <= set(doc)
    assert doc["scenario"] == "paper-origin" and doc["torque_limit"] == 0.3
    assert doc["window"] == pytest.approx(0.2)
    assert set(doc["residuals"]) == set(bound_cache.KINDS)
    for kind in bound_cache.KINDS:
        assert isinstance(doc[kind], float) and 0.0 < doc[kind] < math.inf
        assert set(doc["residuals"][kind]) == {"end_state", "value"}
    # a time bound's band is reached before the exact reference; both are under the window
    assert doc["minimum_time_band"] < doc["minimum_time_exact"] < doc["window"]
    # a given window's bound is cached apart: the main job's cached() never returns it
    assert doc["convergence"]["minimum_cost"]["window_rule"] == "given"
    assert _finite_json(bound_cache.cache_path("paper-origin", 0.3, window=0.2).read_text()) == doc
    assert not bound_cache.cache_path("paper-origin", 0.3).exists()
    assert bound_cache.cached("paper-origin", 0.3) is None
    default = bound_cache.cache_path("paper-origin", 0.3)
    default.write_text(json.dumps(doc))  # as if the default rule had computed it
    assert bound_cache.cached("paper-origin", 0.3) == doc
    for kind in bound_cache.KINDS:
        with open(out / f"{kind}.csv", newline="") as f:
            rows = list(csv.reader(f))
        assert rows[0] == ["t", "tau_r", "tau_l"]
        assert rows[-1][1:] == ["", ""] and float(rows[1][0]) == 0.0
        torques = [abs(float(v)) for row in rows[1:-1] for v in row[1:]]
        assert torques and max(torques) <= 0.3
        end = float(doc["window"]) if kind == "minimum_cost" else doc[kind]
        assert float(rows[-1][0]) == pytest.approx(end)
    assert (out / "bound.png").stat().st_size > 0


def test_ctrl_c_during_a_solve_exits_130_at_once_and_writes_nothing(tmp_path):
    """The solve runs in a child process, so an interrupt is not held up by a long IPOPT call:
    paper-offset's default bounds take a minute or more, and the interrupt lands mid-solve."""
    pytest.importorskip("casadi")
    import os
    import signal
    import subprocess
    import time

    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root / "src"), str(root)])}
    cmd = [sys.executable, "-m", "tune", "bound", "--scenario", "paper-offset", "--out", "out"]
    proc = subprocess.Popen(
        cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    time.sleep(8.0)  # past the imports and the child's start, inside the solve
    assert proc.poll() is None, proc.communicate()
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    waited = time.monotonic() - sent
    assert proc.returncode == 130, err
    assert err == "interrupted\n" and out == ""
    assert waited < 5.0, waited
    assert list((tmp_path / "results" / "bounds").glob("*")) == []
    assert list((tmp_path / "out").glob("*")) == []
