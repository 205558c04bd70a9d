"""The command line's contract under hostile or careless use (issue 13): bad output paths, work
beyond the caps, negative-looking numbers, an interrupted benchmark, Ctrl-C and SIGTERM. Bad
input exits with status 2 and one line on stderr and writes nothing; an interrupt exits with
status 130 and the one line ``interrupted``, never a traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from tune import bench_optimizers, search
from tune.cli import main


def one_line_error(capsys, fragment: str) -> str:
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and captured.err.startswith("error: "), captured.err
    assert fragment in captured.err, captured.err
    return captured.err


@pytest.fixture
def bad_places(tmp_path):
    """Output places no run can write to, even as root: under /proc, under a regular file, a
    dangling symlink, a regular file where a folder is wanted."""
    regular = tmp_path / "regular"
    regular.write_text("x")
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "missing" / "folder")
    return {
        "proc": ("/proc/x", "cannot write there (No such file or directory"),
        "under a file": (str(regular / "sub"), "cannot write there (Not a directory"),
        "dangling symlink": (str(dangling), "cannot write there (File exists"),
        "a file": (str(regular), "exists and is not a folder"),
    }


PLACES = ["proc", "under a file", "dangling symlink", "a file"]


def snapshot(folder) -> dict:
    return {p: p.lstat().st_mtime_ns for p in folder.rglob("*")} if folder.exists() else {}


@pytest.mark.parametrize("place", PLACES)
def test_tune_out_that_cannot_be_written_is_one_line_before_any_work(
    tmp_path, capsys, bad_places, place, monkeypatch
):
    out, fragment = bad_places[place]
    monkeypatch.setattr(search, "run_search", lambda *a, **k: pytest.fail("work started"))
    before = snapshot(tmp_path)
    args = ["tune", "--controller", "pid", "--budget", "20", "--no-progress", "--out", out]
    assert main(args) == 2
    assert f"--out {out!r}" in one_line_error(capsys, fragment)
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("place", PLACES)
def test_bench_out_that_cannot_be_written_is_one_line_before_any_work(
    tmp_path, capsys, bad_places, place, monkeypatch
):
    folder, fragment = bad_places[place]
    monkeypatch.setattr(bench_optimizers, "compare", lambda *a, **k: pytest.fail("work started"))
    assert main(["bench-optimizers", "--seeds", "1", "--out", f"{folder}/b.md"]) == 2
    one_line_error(capsys, fragment)


@pytest.mark.parametrize("place", PLACES)
def test_evaluate_trajectory_that_cannot_be_written_is_one_line(
    tmp_path, capsys, bad_places, place
):
    folder, fragment = bad_places[place]
    path = f"{folder}/t.csv"
    assert main(["evaluate", "--controller", "pid", "--save-trajectory", path]) == 2
    assert f"--save-trajectory {path!r}" in one_line_error(capsys, fragment)


@pytest.mark.parametrize("place", PLACES)
def test_reproduce_out_that_cannot_be_written_is_one_line(tmp_path, capsys, bad_places, place):
    out, fragment = bad_places[place]
    assert main(["reproduce", "--out", out]) == 2
    one_line_error(capsys, fragment)


def test_main_job_refuses_a_results_latest_that_is_a_file(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "latest").write_text("not a folder")
    monkeypatch.setattr(search, "run_search", lambda *a, **k: pytest.fail("work started"))
    assert main([]) == 2
    one_line_error(capsys, "'results/latest' exists and is not a folder")
    assert (tmp_path / "results" / "latest").read_text() == "not a folder"


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["tune", "--controller", "pid", "--out", ""], "--out must not be empty"),
        (["bench-optimizers", "--out", ""], "--out must not be empty"),
        (["reproduce", "--out", ""], "--out must not be empty"),
        (["evaluate", "--controller", "pid", "--save-trajectory", ""],
         "--save-trajectory must not be empty"),
        (["bench-optimizers", "--out", "."], "--out '.' is a folder; give a file name"),
    ],
)  # fmt: skip
def test_empty_output_paths_are_errors(tmp_path, capsys, monkeypatch, args, fragment):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    one_line_error(capsys, fragment)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "args, message",
    [
        (["tune", "--controller", "pid", "--popsize", "100000000"],
         "--popsize must be <= 10000, got 100000000"),
        (["tune", "--controller", "pid", "--budget", "100001"],
         "--budget must be <= 100000 evaluations, got 100001"),
        (["bench-optimizers", "--budget", "1000000"],
         "--budget must be <= 100000 evaluations, got 1000000"),
        (["bench-optimizers", "--seeds", "101"], "--seeds must be in 1..100, got 101"),
        (["tune", "--controller", "pid", "--seed", "-1"], "--seed must be >= 0, got -1"),
        (["tune", "--controller", "pid", "--torque-limit", "-1e-3"],
         "--torque-limit must be finite and > 0, got '-1e-3'"),
        (["evaluate", "--controller", "pid", "--dt", "-1E+2"],
         "--dt must be finite and > 0, got '-1E+2'"),
    ],
)  # fmt: skip
def test_work_caps_and_negative_numbers_are_one_line_errors(
    tmp_path, capsys, monkeypatch, args, message
):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    assert one_line_error(capsys, message)
    assert list(tmp_path.iterdir()) == []


def test_an_interrupted_benchmark_stops_and_writes_no_table(tmp_path, capsys, monkeypatch):
    """A run cut short by SIGINT is not a result at the budget: the whole benchmark stops."""
    calls = []
    real = search.run_search

    def interrupted_second_run(config, out, **kw):
        calls.append(config.seed)
        if len(calls) == 2:
            kw["should_stop"] = lambda state: True  # what the first SIGINT does
        return real(config, out, **kw)

    monkeypatch.setattr(bench_optimizers, "run_search", interrupted_second_run)
    out = tmp_path / "b.md"
    args = ["bench-optimizers", "--controller", "pid", "--optimizers", "random", "--seeds", "3",
            "--budget", "40", "--scenario", "paper-origin", "--out", str(out)]  # fmt: skip
    assert main(args) == 130
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.endswith("interrupted\n")
    assert calls == [0, 1] and not out.exists()


def test_keyboard_interrupt_anywhere_in_a_command_is_exit_130_and_one_line(capsys, monkeypatch):
    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("wmr_gym.simulate", interrupt)
    assert main(["evaluate", "--controller", "pid"]) == 130
    assert capsys.readouterr().err == "interrupted\n"


def test_an_os_error_while_writing_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device", str(tmp_path / "t.csv"))

    monkeypatch.setattr("wmr_gym.simulation.Trajectory.to_csv", full_disk)
    assert main(["evaluate", "--controller", "pid", "--save-trajectory", str(tmp_path / "t.csv")])
    err = one_line_error(capsys, "No space left on device")
    assert err == f"error: {str(tmp_path / 't.csv')!r}: No space left on device\n"


def run_interrupted(args, delay, signals=(signal.SIGINT,), cwd=None):
    """Start ``python -m tune ARGS``, send ``signals`` after ``delay`` s (0.3 s apart)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "tune", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        env=env,
    )
    try:
        time.sleep(delay)
        for sig in signals:
            proc.send_signal(sig)
            time.sleep(0.3)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, stdout, stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("delay", [0.3, 0.8])
def test_a_signal_during_imports_or_compilation_is_exit_130_without_traceback(tmp_path, sig, delay):
    status, stdout, stderr = run_interrupted(
        ["evaluate", "--controller", "pid", "--save-trajectory", "t.csv"], delay, (sig,), tmp_path
    )
    assert "Traceback" not in stderr
    if status == 0:  # finished before the signal arrived
        assert (tmp_path / "t.csv").exists()
    else:
        assert status == 130 and stderr.strip().splitlines()[-1] == "interrupted"
        assert not (tmp_path / "t.csv").exists()
