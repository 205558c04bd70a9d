"""Writing outputs never destroys what is not a regular output file: the atomic writer replaces
only regular files (keeping their mode, following symlinks), the probe refuses devices, FIFOs,
folders and symlink loops before any work, an output equal to an input is refused, one folder
has one lock holder even when several processes take over a stale lock at once, ``rl schedule``
locks its folder, and the bound cache is named by the exact limit and read strictly."""

from __future__ import annotations

import errno
import json
import multiprocessing
import os
import shutil
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tune.commands import main
from tune.errors import InputError
from tune.files import bound_cache
from tune.files.lock import LOCK, folder_lock
from tune.files.probe import probe_file, refuse_same_file
from tune.studies import bounds as bound
from wmr_gym.atomic import NotRegularFileError, write_atomic_text

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "results" / "bounds" / "paper-origin-0.3Nm.json"


def _write(path, text: str = "new\n") -> None:
    write_atomic_text(path, lambda f: f.write(text))


def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.startswith(".tmp-")]


def _one_line_error(capsys, fragment: str) -> None:
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and captured.err.startswith("error: "), captured.err
    assert fragment in captured.err, captured.err


# --- the atomic writer (defect 1) ----------------------------------------------------------------


def test_a_fifo_is_refused_and_stays_a_fifo(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(NotRegularFileError, match="is a FIFO, not a regular file"):
        _write(fifo)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert _leftovers(tmp_path) == []


def test_a_character_device_is_refused_directly_and_through_a_symlink(tmp_path):
    link = tmp_path / "out.csv"
    link.symlink_to("/dev/full")
    for path in ("/dev/full", link):
        with pytest.raises(NotRegularFileError, match="is a character device, not a regular"):
            _write(path)
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)
    assert link.is_symlink() and os.readlink(link) == "/dev/full"
    assert _leftovers(tmp_path) == []


def test_a_proc_fd_link_to_a_pipe_is_refused(tmp_path):
    read, write = os.pipe()
    try:
        with pytest.raises(NotRegularFileError, match="FIFO"):
            _write(f"/proc/self/fd/{write}")
    finally:
        os.close(read)
        os.close(write)


def test_a_folder_is_refused_and_a_symlink_loop_is_named_as_such(tmp_path):
    (tmp_path / "folder").mkdir()
    with pytest.raises(IsADirectoryError, match="is a folder"):
        _write(tmp_path / "folder")
    loop = tmp_path / "loop"
    loop.symlink_to(tmp_path / "loop")
    with pytest.raises(OSError, match="symlink loop") as info:
        _write(loop)
    assert info.value.errno == errno.ELOOP
    assert loop.is_symlink() and _leftovers(tmp_path) == []


def test_a_replaced_file_keeps_its_mode_and_a_new_one_gets_the_umask_s(tmp_path):
    secret = tmp_path / "secret.csv"
    secret.write_text("old\n")
    secret.chmod(0o600)
    _write(secret)
    assert secret.read_text() == "new\n" and stat.S_IMODE(secret.stat().st_mode) == 0o600
    old = os.umask(0o027)
    try:
        _write(tmp_path / "fresh.csv")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "fresh.csv").stat().st_mode) == 0o640


def test_a_symlink_s_target_is_replaced_and_the_link_kept(tmp_path):
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "data.csv"
    target.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    _write(link)
    assert link.is_symlink() and target.read_text() == "new\n"
    dangling = tmp_path / "dangling.csv"
    dangling.symlink_to(tmp_path / "real" / "later.csv")
    _write(dangling)
    assert dangling.is_symlink() and (tmp_path / "real" / "later.csv").read_text() == "new\n"
    assert _leftovers(tmp_path) == [] and _leftovers(tmp_path / "real") == []


def test_a_failed_write_leaves_the_target_and_no_temporary_file(tmp_path):
    target = tmp_path / "t.csv"
    target.write_text("old\n")

    def fail(f):
        f.write("half")
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError):
        write_atomic_text(target, fail)
    assert target.read_text() == "old\n" and _leftovers(tmp_path) == []


def test_trajectory_to_csv_refuses_a_fifo(tmp_path):
    import wmr_gym

    fifo = tmp_path / "t.csv"
    os.mkfifo(fifo)
    tr = wmr_gym.simulate("paper-origin", "backstepping", "paper")
    with pytest.raises(OSError, match="FIFO"):
        tr.to_csv(fifo)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


# --- the probe, before any work (defect 1) -------------------------------------------------------


@pytest.mark.parametrize(
    "make, fragment",
    [
        (lambda p: os.mkfifo(p), "is a FIFO, not a regular file"),
        (lambda p: p.symlink_to("/dev/full"), "is a character device, not a regular file"),
        (lambda p: p.symlink_to(p), "is a symlink loop"),
        (lambda p: p.mkdir(), "is a folder; give a file name"),
    ],
    ids=["fifo", "device", "loop", "folder"],
)
def test_the_probe_refuses_what_the_writer_would(tmp_path, make, fragment):
    path = tmp_path / "out.csv"
    make(path)
    with pytest.raises(InputError, match=fragment) as info:
        probe_file("--save-trajectory", path)
    assert str(info.value).startswith(f"--save-trajectory {str(path)!r} ")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_the_probe_checks_the_folder_a_symlink_leads_to(tmp_path):
    link = tmp_path / "out.csv"
    link.symlink_to(tmp_path / "missing" / "deeper" / "t.csv")
    # probe_folder creates the missing folder: the target's, not the link's
    probe_file("--save-trajectory", link)
    assert (tmp_path / "missing" / "deeper").is_dir()


def test_evaluate_into_dev_full_is_one_line_and_the_device_stays(capsys):
    argv = ["evaluate", "--controller", "backstepping", "--save-trajectory", "/dev/full"]
    assert main(argv) == 2
    _one_line_error(capsys, "--save-trajectory '/dev/full' is a character device")
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


# --- an output equal to an input (defect 2) ------------------------------------------------------


def test_an_output_that_is_an_input_is_refused(tmp_path):
    gains = tmp_path / "g.json"
    gains.write_text("{}")
    (tmp_path / "sub").mkdir()
    hard = tmp_path / "hard.json"
    os.link(gains, hard)
    soft = tmp_path / "soft.json"
    soft.symlink_to(gains)
    same = [gains, tmp_path / "sub" / ".." / "g.json", hard, soft]
    for output in same:
        with pytest.raises(InputError, match="is the same file as --gains"):
            refuse_same_file("--save-trajectory", output, {"--robot": None, "--gains": gains})
    # neither exists yet: the same path once resolved is still the same file
    with pytest.raises(InputError, match="same file"):
        refuse_same_file("--out", tmp_path / "new.csv", {"--path": tmp_path / "sub/../new.csv"})
    refuse_same_file("--save-trajectory", tmp_path / "t.csv", {"--gains": gains})


# --- one lock holder (defect 3) ------------------------------------------------------------------

PROCESSES, TRIALS = 8, 30


def _dead_pid() -> int:
    run = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                         capture_output=True, text=True, check=True)  # fmt: skip
    return int(run.stdout)


def _contend(folder: str, start, done, trials: int, results) -> None:
    """One contender: in each trial, take the lock when all start; while holding it, hold an
    O_EXCL marker that a second holder could not create. Puts (held, overlaps) on ``results``."""
    marker = os.path.join(folder, "holder")
    held = overlaps = 0
    for _ in range(trials):
        start.wait()
        try:
            with folder_lock(folder):
                held += 1
                try:
                    fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                except FileExistsError:
                    overlaps += 1
                else:
                    time.sleep(0.002)  # long enough for a second taker to show up
                    os.close(fd)
                    os.unlink(marker)
        except InputError:
            pass
        done.wait()
    results.put((held, overlaps))


def test_a_stale_lock_taken_over_by_many_processes_at_once_has_one_holder(tmp_path):
    ctx = multiprocessing.get_context("fork")  # flock is POSIX; fork starts them in no time
    start, done = ctx.Barrier(PROCESSES + 1), ctx.Barrier(PROCESSES + 1)
    results = ctx.Queue()
    dead = _dead_pid()
    lock = tmp_path / LOCK
    args = (str(tmp_path), start, done, TRIALS, results)
    workers = [ctx.Process(target=_contend, args=args) for _ in range(PROCESSES)]
    for worker in workers:
        worker.start()
    try:
        for _ in range(TRIALS):
            lock.write_text(f"{dead}\n")  # a run killed while holding the folder
            start.wait(timeout=120)
            done.wait(timeout=60)
            assert not lock.exists()  # the holders removed it on the way out
        counts = [results.get(timeout=60) for _ in workers]
    finally:
        for worker in workers:
            worker.join(timeout=10)
            if worker.is_alive():
                worker.kill()
    assert sum(overlaps for _, overlaps in counts) == 0
    assert sum(held for held, _ in counts) >= TRIALS


def test_a_killed_holder_s_lock_is_free_at_once_and_a_live_one_names_its_pid(tmp_path):
    code = (
        "import sys, time\n"
        "from tune.files.lock import folder_lock\n"
        "with folder_lock(sys.argv[1]):\n"
        "    print('held', flush=True)\n"
        "    time.sleep(60)\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), str(ROOT)])}
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], env=env,
                            stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert proc.stdout.readline() == "held\n"
        with pytest.raises(InputError, match=rf"in use by another run \(pid {proc.pid}\)"):
            with folder_lock(tmp_path):
                pass
    finally:
        proc.kill()
        proc.wait()
    assert (tmp_path / LOCK).read_text() == f"{proc.pid}\n"  # SIGKILL: the file stays
    with folder_lock(tmp_path):
        assert (tmp_path / LOCK).read_text() == f"{os.getpid()}\n"
    assert not (tmp_path / LOCK).exists()


# --- rl schedule locks its folder (defect 4) -----------------------------------------------------

SCHEDULE = ["rl", "schedule", "--centre-gains", "paper", "--evaluations", "4", "--seed", "1"]


def test_rl_schedule_into_a_folder_in_use_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    with folder_lock(out):  # another run (this process, another open file) holds it
        assert main([*SCHEDULE, "--variants", "1", "--out", str(out), "--no-progress"]) == 2
    _one_line_error(capsys, f"--out {str(out)!r} is in use by another run (pid {os.getpid()})")
    assert list(out.iterdir()) == []


def test_rl_schedule_refuses_a_fifo_where_schedule_json_goes(tmp_path, capsys):
    os.mkfifo(tmp_path / "schedule.json")
    assert main([*SCHEDULE, "--variants", "1", "--out", str(tmp_path), "--no-progress"]) == 2
    _one_line_error(capsys, "schedule.json' is a FIFO, not a regular file")


# --- the bound cache (defect 5) ------------------------------------------------------------------


def test_cache_files_are_named_by_the_exact_limit(tmp_path):
    assert bound_cache.cache_path("paper-origin", 0.3, tmp_path).name == "paper-origin-0.3Nm.json"
    assert bound_cache.cache_path("circle", 1.0, tmp_path).name == "circle-1Nm.json"
    near = bound_cache.cache_path("paper-origin", 0.3000004, tmp_path)
    assert near.name == "paper-origin-0.3000004Nm.json"
    assert bound_cache.cache_path("paper-origin", 0.3, tmp_path, 0.2).name.endswith(
        "-window0.2s.json"
    )
    assert bound_cache.cache_path(
        "paper-origin", 0.3, tmp_path, 0.2 + 1e-12
    ) != bound_cache.cache_path("paper-origin", 0.3, tmp_path, 0.2)


def test_storing_a_nearby_limit_leaves_the_committed_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cache = tmp_path / bound_cache.CACHE
    cache.mkdir(parents=True)
    shutil.copy(COMMITTED, cache / COMMITTED.name)
    doc = {**json.loads(COMMITTED.read_text()), "torque_limit": 0.3000004}
    bound.store(bound.Solved(doc, {}, b"npz", "paper-origin"))
    assert (cache / COMMITTED.name).read_bytes() == COMMITTED.read_bytes()
    assert json.loads((cache / "paper-origin-0.3000004Nm.json").read_text()) == doc


def _committed() -> dict:
    return json.loads(COMMITTED.read_text())


def _with(field: str, value) -> dict:
    doc = _committed()
    keys = field.split(".")
    place = doc
    for key in keys[:-1]:
        place = place[key]
    place[keys[-1]] = value
    return doc


BAD = {
    "nan": (json.dumps(_with("minimum_cost", float("nan"))), "minimum_cost is NaN"),
    "1e309": (
        json.dumps(_with("minimum_time_band", "@")).replace('"@"', "1e309"),
        "minimum_time_band is inf",
    ),
    "zero": (json.dumps(_with("minimum_cost", 0)), "minimum_cost 0 is not a finite number > 0"),
    "negative window": (json.dumps(_with("window", -0.5)), "window -0.5"),
    "string seconds": (json.dumps(_with("seconds.minimum_cost", "19")), "seconds.minimum_cost"),
    "limit": (json.dumps(_with("torque_limit", 0.3000004)), "torque_limit 0.3000004 is not 0.3"),
    "scenario": (json.dumps(_with("scenario", "circle")), "scenario 'circle'"),
    "task": (json.dumps(_with("task", {"plant": {}})), "task"),
    "intervals": (json.dumps(_with("intervals.minimum_cost", 1.5)), "intervals.minimum_cost"),
    "residuals": (json.dumps(_with("residuals.minimum_cost", [1])), "residuals.minimum_cost"),
    "settings": (json.dumps(_with("settings.dt", 2e-3)), "settings"),
    "not json": ('{"scenario": ', "not JSON"),
    "a list": ("[]", "not an object"),
}


@pytest.mark.parametrize("text, field", BAD.values(), ids=BAD.keys())
def test_a_bad_cache_is_ignored_with_one_warning_naming_file_and_field(tmp_path, capsys, text,
                                                                        field):  # fmt: skip
    path = tmp_path / COMMITTED.name
    path.write_text(text)
    assert bound_cache.cached("paper-origin", 0.3, tmp_path) is None
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1, captured.err
    assert captured.err.startswith(f"warning: ignoring the bound cache {str(path)!r}: ")
    assert field in captured.err, captured.err


def test_a_good_cache_is_read_silently_and_a_missing_one_is_none(tmp_path, capsys):
    shutil.copy(COMMITTED, tmp_path / COMMITTED.name)
    assert bound_cache.cached("paper-origin", 0.3, tmp_path) == _committed()
    assert bound_cache.cached("paper-origin", 0.3000004, tmp_path) is None  # its own, absent file
    assert capsys.readouterr().err == ""


def test_a_window_cache_must_hold_the_window_asked_for(tmp_path, capsys):
    doc = _with("window", 0.5)
    bound_cache.cache_path("paper-origin", 0.3, tmp_path, 0.5).write_text(json.dumps(doc))
    assert bound_cache.cached("paper-origin", 0.3, tmp_path, window=0.5) == doc
    path = bound_cache.cache_path("paper-origin", 0.3, tmp_path, 0.25)
    path.write_text(json.dumps(doc))
    assert bound_cache.cached("paper-origin", 0.3, tmp_path, window=0.25) is None
    assert "window 0.5 is not 0.25" in capsys.readouterr().err


def test_a_path_ending_in_a_slash_is_refused_even_if_nothing_is_there(tmp_path):
    with pytest.raises(IsADirectoryError, match="names a folder"):
        _write(f"{tmp_path}/new.csv/")
    assert list(tmp_path.iterdir()) == []
