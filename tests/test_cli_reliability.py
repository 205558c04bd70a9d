"""The command line's contract under hostile or careless use (issue 13): bad output paths, work
beyond the caps, negative-looking numbers, an interrupted benchmark, Ctrl-C and SIGTERM. Bad
input exits with status 2 and one line on stderr and writes nothing; an interrupt exits with
status 130 and the one line ``interrupted``, never a traceback."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import wmr_gym
from tune import interrupts
from tune.commands import main
from tune.search import loop, sweep
from tune.search.checkpoint import CHECKPOINT, EARLIER_CHECKPOINTS, load_checkpoint
from tune.search.settings import SearchConfig
from tune.studies import main_job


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
    monkeypatch.setattr(loop, "run_search", lambda *a, **k: pytest.fail("work started"))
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
    from tune.studies import optimizers

    monkeypatch.setattr(optimizers, "compare", lambda *a, **k: pytest.fail("work started"))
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


def test_evaluate_refuses_a_dt_that_does_not_divide_the_horizon_before_creating_folders(
    tmp_path, capsys
):
    path = tmp_path / "new" / "t.csv"
    assert main(
        ["evaluate", "--controller", "pid", "--dt", "0.003", "--save-trajectory", str(path)]
    )
    one_line_error(capsys, "duration 20.0 s is not a whole number of steps of dt = 0.003 s")
    assert not (tmp_path / "new").exists()


def test_main_job_refuses_a_results_latest_that_is_a_file(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "latest").write_text("not a folder")
    monkeypatch.setattr(main_job, "run_searches", lambda *a, **k: pytest.fail("work started"))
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
        (["bench-optimizers", "--seeds", "101"],
         "--seeds must be an integer in [1, 100], got 101"),
        (["tune", "--controller", "pid", "--seed", "-1"],
         "--seed must be an integer in [0, 4294967295], got -1"),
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
    real = loop.run_search

    def interrupted_second_run(config, out, **kw):
        calls.append(config.seed)
        if len(calls) == 2:
            kw["should_stop"] = lambda state: True  # what the first SIGINT does
        return real(config, out, **kw)

    monkeypatch.setattr(sweep, "run_search", interrupted_second_run)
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


WMR_TUNE = Path(sys.executable).parent / "wmr-tune"  # the console script of pyproject.toml
ENTRY_POINTS = {
    "python -m tune": [sys.executable, "-m", "tune"],
    "wmr-tune": [str(WMR_TUNE)],
}


def entry_point(name: str) -> list[str]:
    if name == "wmr-tune" and not WMR_TUNE.exists():
        pytest.skip("no wmr-tune script beside this interpreter (the package is not installed)")
    return ENTRY_POINTS[name]


def run_interrupted(args, delay, signals=(signal.SIGINT,), cwd=None, entry="python -m tune"):
    """Start the command line ``ARGS`` through ``entry`` (``python -m tune`` or ``wmr-tune``),
    send ``signals`` after ``delay`` s (0.3 s apart)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen(
        [*entry_point(entry), *args],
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


@pytest.mark.parametrize("entry", list(ENTRY_POINTS))
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("delay", [0.3, pytest.param(0.8, marks=pytest.mark.slow)])
def test_a_signal_during_imports_or_compilation_is_exit_130_without_traceback(
    tmp_path, sig, delay, entry
):
    """The run (200,000 steps with the trajectory kept: seconds after its imports, which alone
    take longer than the delay) is still importing when the signal comes; one that finished
    first missed the moment this test is for, and fails it."""
    status, stdout, stderr = run_interrupted(
        ["evaluate", "--controller", "pid", "--dt", "1e-4", "--save-trajectory", "t.csv"],
        delay,
        (sig,),
        tmp_path,
        entry,
    )
    assert "Traceback" not in stderr and "Exception ignored" not in stderr, stderr
    assert status == 130 and stderr.strip().splitlines()[-1] == "interrupted", (status, stderr)
    assert stdout == "" and not (tmp_path / "t.csv").exists()


# --- one output folder, one run (class 5) --------------------------------------------------------

TUNE = ["tune", "--controller", "backstepping", "--scenario", "paper-origin", "--no-progress"]


@pytest.fixture
def live_pid():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    yield proc.pid
    proc.kill()
    proc.wait()


def test_a_folder_in_use_by_a_live_run_is_refused(tmp_path, capsys, live_pid, monkeypatch):
    out = tmp_path / "run"
    out.mkdir()
    (out / "tune.lock").write_text(f"{live_pid}\n")
    assert main([*TUNE, "--budget", "20", "--out", str(out)]) == 2
    one_line_error(capsys, f"--out {str(out)!r} is in use by another run (pid {live_pid})")
    assert (out / "tune.lock").read_text() == f"{live_pid}\n"
    assert sorted(p.name for p in out.iterdir()) == ["tune.lock"]  # no search ran there


def test_a_stale_lock_is_taken_over_and_the_lock_is_removed_at_the_end(tmp_path, capsys):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    out = tmp_path / "run"
    out.mkdir()
    (out / "tune.lock").write_text(dead.stdout)
    seen = []

    def spy(state) -> bool:  # after each generation: who holds the lock
        seen.append((out / "tune.lock").read_text())
        return False

    config = SearchConfig("backstepping", scenarios=("paper-origin",), budget=20)
    result = loop.run_search(config, out, progress=False, should_stop=spy)
    assert result.status == "complete"
    assert seen == [f"{os.getpid()}\n"] * config.generations
    assert not (out / "tune.lock").exists()


def test_two_concurrent_runs_into_one_folder_the_second_exits_2(tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    args = [sys.executable, "-m", "tune", *TUNE, "--budget", "20000", "--out", str(out)]
    first = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=env)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not (out / CHECKPOINT).exists():
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        second = subprocess.run([*args, "--resume"], capture_output=True, text=True, env=env)
        assert second.returncode == 2 and second.stdout == ""
        assert second.stderr.count("\n") == 1
        assert f"is in use by another run (pid {first.pid})" in second.stderr
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=60)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 130 and not (out / "tune.lock").exists()


def test_a_fresh_run_into_a_folder_with_a_checkpoint_needs_resume_or_overwrite(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*TUNE, "--budget", "20", "--out", str(out)]) == 0
    capsys.readouterr()
    before = (out / CHECKPOINT).read_bytes()
    assert main([*TUNE, "--budget", "40", "--out", str(out)]) == 2
    one_line_error(capsys, "holds the checkpoint of an earlier search; continue it with --resume "
                   "or discard it with --overwrite")  # fmt: skip
    assert (out / CHECKPOINT).read_bytes() == before
    assert main([*TUNE, "--budget", "40", "--out", str(out), "--resume", "--overwrite"]) == 2
    one_line_error(capsys, "--resume and --overwrite exclude each other")
    assert main([*TUNE, "--budget", "40", "--out", str(out), "--overwrite"]) == 0
    assert json.loads((out / "summary.json").read_text())["evaluations"] == 40


def test_a_run_into_an_nsga2_folder_removes_the_stale_front(tmp_path, capsys):
    out = tmp_path / "run"
    nsga2 = [*TUNE, "--optimizer", "nsga2", "--popsize", "8", "--budget", "16", "--out", str(out)]
    assert main(nsga2) == 0
    assert (out / "pareto.csv").exists() and (out / "pareto.png").exists()
    assert main([*TUNE, "--budget", "20", "--out", str(out), "--overwrite"]) == 0
    assert not (out / "pareto.csv").exists() and not (out / "pareto.png").exists()


# --- Ctrl-C at several moments of a search (class 3) ---------------------------------------------


def outputs_complete_or_absent(out: Path, config_args: list[str]) -> list[str]:
    """Every output in ``out`` is whole (JSON parses, CSV rows have the header's width, PNGs end
    with IEND, the checkpoint resumes); returns the names present."""
    present = sorted(p.name for p in out.iterdir()) if out.exists() else []
    assert not [n for n in present if n.startswith(".tmp-") or n == "tune.lock"], present
    for name in present:
        path = out / name
        if name.endswith(".json"):
            json.loads(path.read_text())
        elif name.endswith(".csv"):
            rows = [line.split(",") for line in path.read_text().splitlines()]
            assert rows and all(len(r) == len(rows[0]) for r in rows)
        elif name.endswith(".png"):
            data = path.read_bytes()
            assert data.startswith(b"\x89PNG") and data.endswith(b"IEND\xaeB`\x82")
    if CHECKPOINT in present:
        from tune.commands import build_parser
        from tune.commands import tune as tune_command

        load_checkpoint(out, tune_command.config_from_args(build_parser().parse_args(config_args)))
    return present


def wait_for(predicate, proc, timeout=60.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.01)


@pytest.mark.parametrize(
    "moment, signals, entry",
    [
        ("imports", (signal.SIGINT,), "python -m tune"),
        ("search", (signal.SIGINT,), "wmr-tune"),
        pytest.param("search", (signal.SIGINT,), "python -m tune", marks=pytest.mark.slow),
        pytest.param("search", (signal.SIGTERM,), "python -m tune", marks=pytest.mark.slow),
        pytest.param("search", (signal.SIGINT,) * 2, "python -m tune", marks=pytest.mark.slow),
        pytest.param("writing", (signal.SIGINT,), "python -m tune", marks=pytest.mark.slow),
        ("writing", (signal.SIGINT, signal.SIGINT), "python -m tune"),
    ],
)
def test_ctrl_c_at_any_moment_of_a_search_exits_130_with_outputs_whole_or_absent(
    tmp_path, moment, signals, entry
):
    out = tmp_path / "run"
    budget = "40" if moment == "writing" else "20000"
    args = [*TUNE, "--budget", budget, "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([*entry_point(entry), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)  # fmt: skip
    try:
        if moment == "imports":
            time.sleep(0.3)
        elif moment == "search":
            wait_for(lambda: (out / CHECKPOINT).exists(), proc)
        else:  # best_gains.json is the first output written, convergence.png comes later
            wait_for(lambda: (out / "best_gains.json").exists(), proc)
        for sig in signals:
            proc.send_signal(sig)
            time.sleep(0.05)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "Exception ignored" not in stderr, stderr
    assert stderr.strip().splitlines()[-1] == "interrupted", stderr  # always the last line
    present = outputs_complete_or_absent(out, args)
    if moment == "imports":
        assert present == []
    elif moment == "search" and len(signals) == 1:
        assert {CHECKPOINT, "summary.json", "best_gains.json", "history.csv"} <= set(present)
        assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    elif moment == "writing" and len(signals) == 1:  # the search had ended: outputs written whole
        assert json.loads((out / "summary.json").read_text())["status"] == "complete"
        assert "convergence.png" in present


def test_the_reliability_contract_states_the_limits_the_command_line_enforces():
    from tune import defaults
    from tune.commands import evaluate
    from tune.files import gains as gains_io
    from tune.search import settings

    contract = (Path(__file__).resolve().parents[1] / "docs" / "reliability.md").read_text()
    limits = " ".join(contract.split("## Limits")[1].split("\n## ")[0].split())
    for text in (
        f"`--popsize` <= {settings.MAX_POPSIZE:,}",
        f"`--budget` <= {settings.MAX_BUDGET:,} evaluations",
        f"`--seeds` <= {defaults.MAX_SEEDS}",
        f"`perf --repeats` <= {defaults.MAX_REPEATS:,}",
        f"at most {evaluate.MAX_STEPS:,} steps",
        f"at most {gains_io.MAX_GAINS_FILE_BYTES // 10**6} MB",
        f"about {evaluate.BYTES_PER_STEP} B per step",
    ):
        assert text in limits, text


# --- no non-finite number out (defence in depth of class 4) --------------------------------------


def strict_json(text: str):
    def refuse(constant):
        raise AssertionError(f"non-finite {constant} in JSON")

    return json.loads(text, parse_constant=refuse)


class InfiniteEnergy:
    """A trajectory whose run diverged beyond what floats hold (what class 4 guards against)."""

    def __init__(self, traj):
        self.data = traj.data
        self.metrics = {**traj.metrics, "energy": float("inf"), "diverged": True}

    def to_csv(self, path):
        pytest.fail("a trajectory with a non-finite metric was written")


def test_evaluate_reports_a_non_finite_metric_as_diverged_on_one_line(tmp_path, capsys):
    real = wmr_gym.simulate
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(wmr_gym, "simulate", lambda *a, **k: InfiniteEnergy(real(*a, **k)))
        path = tmp_path / "t.csv"
        args = ["evaluate", "--controller", "pid", "--json", "--save-trajectory", str(path)]
        assert main(args) == 2
    one_line_error(capsys, "pid on paper-origin diverged beyond what the model represents "
                   "(non-finite energy); nothing written")  # fmt: skip
    assert not path.exists()


def test_a_search_whose_runs_give_non_finite_metrics_writes_and_prints_valid_json(tmp_path, capsys):
    from wmr_gym import simulation

    real = simulation.rollout_requests

    def infinite_energy_for_the_first(*args, **kwargs):
        results = real(*args, **kwargs)
        for metrics in results:
            metrics["energy"][0, :] = np.inf
            metrics["diverged"][0, :] = True
        return results

    out = tmp_path / "run"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(simulation, "rollout_requests", infinite_energy_for_the_first)
        assert main([*TUNE, "--budget", "20", "--out", str(out), "--json"]) == 0
        doc = strict_json(capsys.readouterr().out)
        summary = strict_json((out / "summary.json").read_text())
        assert doc["hand_tuned"]["metrics"]["scenarios"]["paper-origin"]["energy"] is None
        assert summary["hand_tuned"] == doc["hand_tuned"]
        assert main([*TUNE, "--budget", "20", "--out", str(out), "--overwrite"]) == 0
    table = capsys.readouterr().out
    assert "paper-origin (diverged)" in table and "inf" not in table and "nan" not in table


def sigint_while_writing(monkeypatch):
    """SIGINT delivered to this process as a search starts writing its outputs."""
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers need the main thread")
    real = loop.write_outputs

    def write_after_sigint(*args, **kwargs):
        signal.raise_signal(signal.SIGINT)
        return real(*args, **kwargs)

    monkeypatch.setattr(loop, "write_outputs", write_after_sigint)


def test_sigint_while_outputs_are_written_lets_them_finish_then_exits_130(
    tmp_path, capsys, monkeypatch
):
    sigint_while_writing(monkeypatch)
    out = tmp_path / "run"
    assert main([*TUNE, "--budget", "20", "--out", str(out)]) == 130
    assert capsys.readouterr().err == "interrupted\n"
    assert json.loads((out / "summary.json").read_text())["status"] == "complete"
    assert (out / "convergence.png").read_bytes().endswith(b"IEND\xaeB`\x82")


def test_sigint_while_the_main_job_writes_a_search_stops_the_main_job(
    tmp_path, capsys, monkeypatch
):
    sigint_while_writing(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        main_job.run_main_job(out=tmp_path, budgets=main_job.Budgets(20, 10), progress=False)
    # the four searches run in lockstep: each folder holds its checkpoint; the first one's
    # outputs are written whole (the SIGINT as it starts asks to stop), then the second SIGINT, as
    # the next one starts writing, stops the job at once, every file whole or absent
    searches = {
        "backstepping": ["--controller", "backstepping", "--budget", "20"],
        "backstepping-paper-origin": ["--controller", "backstepping", "--budget", "10"],
        "pid": ["--controller", "pid", "--budget", "20"],
        "pid-paper-origin": ["--controller", "pid", "--budget", "10"],
    }
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(searches)
    for folder, options in searches.items():
        scenarios = ["--scenario", "paper-origin"] if folder.endswith("paper-origin") else []
        present = outputs_complete_or_absent(tmp_path / folder, ["tune", *options, *scenarios])
        assert ("summary.json" in present) == (folder == "backstepping"), (folder, present)
    assert not (tmp_path / "table.md").exists()


@pytest.mark.parametrize("name", sorted(EARLIER_CHECKPOINTS))
def test_overwrite_also_discards_a_checkpoint_of_an_earlier_version(tmp_path, capsys, name):
    """The pickle checkpoint.pkl (version 2) and the archive checkpoint.npz (version 3)."""
    out = tmp_path / "run"
    out.mkdir()
    (out / name).write_bytes(b"not loaded")
    assert main([*TUNE, "--budget", "20", "--out", str(out)]) == 2
    one_line_error(capsys, "holds the checkpoint of an earlier search")
    assert main([*TUNE, "--budget", "20", "--out", str(out), "--overwrite"]) == 0
    assert not (out / name).exists() and (out / CHECKPOINT).exists()


def test_a_reader_that_closes_stdout_ends_the_command_quietly_with_the_sigpipe_status():
    """``python -m tune evaluate --json | true``: status 141 (128 + SIGPIPE), nothing on stderr."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first write
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "tune", "evaluate", "--controller", "pid", "--json"],
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            timeout=120,
        )
    finally:
        os.close(write_end)
    assert proc.returncode == 141 and proc.stderr == ""


def test_a_generation_beyond_the_run_cap_is_refused_before_any_work(tmp_path, capsys):
    """10,000 candidates x 101 variants is over the 1,000,000 runs a generation may have."""
    args = ["tune", "--controller", "pid", "--scenario-set", "nominal", "--variants", "101"]
    assert main([*args, "--popsize", "10000", "--out", str(tmp_path / "x")]) == 2
    one_line_error(
        capsys, "--popsize 10000 x 101 scenarios is 1010000 runs per generation; at most 1000000"
    )
    assert not (tmp_path / "x").exists()


def test_an_interrupt_inside_code_whose_exceptions_python_drops_is_deferred(monkeypatch):
    """A KeyboardInterrupt raised in the import system's module-lock callback or in a finaliser
    would be printed as 'Exception ignored' and lost: the handler defers it by 50 ms instead."""

    timers = []
    monkeypatch.setattr(signal, "setitimer", lambda which, seconds: timers.append(seconds))
    monkeypatch.setattr(signal, "signal", lambda *args: None)
    namespace: dict = {}
    importlib_callback = "def cb(f):\n    return f()\n"
    exec(compile(importlib_callback, "<frozen importlib._bootstrap>", "exec"), namespace)
    exec("def __del__(f):\n    return f()\n", namespace)  # a finaliser's frame, by its name
    for wrapper in (namespace["cb"], namespace["__del__"]):
        try:
            wrapper(lambda: interrupts.raise_interrupt(signal.SIGINT, sys._getframe()))
        except KeyboardInterrupt:
            pytest.fail(f"raised inside {wrapper.__name__}, where Python would drop it")
    assert timers == [0.05, 0.05]
    with pytest.raises(KeyboardInterrupt):  # anywhere else it is raised at once
        interrupts.raise_interrupt(signal.SIGINT, sys._getframe())
