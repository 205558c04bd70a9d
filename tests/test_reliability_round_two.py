"""Reliability, round two (the parts outside policy loading, writes and records): clusters that
do not answer, the lock taken before the folder is looked at, envs that pickle, interrupts within
a long generation, refused runs that leave no folder, names that are not UTF-8, a full disk that
names its file."""

import errno
import os
import pickle
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import wmr_gym
from tune.commands import main
from tune.files.lock import folder_lock
from tune.search.executors import LOCAL_CHUNK_RUNS, LocalExecutor
from wmr_gym.envs import WMRVectorEnv

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.fixture
def silent_server():
    """A TCP port that accepts connections and never answers (a cluster that hangs)."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held = []
    stop = threading.Event()

    def accept():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(server.accept()[0])
            except OSError:
                pass

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield server.getsockname()[1]
    stop.set()
    thread.join()
    for c in held:
        c.close()
    server.close()


@pytest.mark.parametrize("executor", ["dask=tcp://127.0.0.1:1", "ray=127.0.0.1:1",
                                      "ray=ray://127.0.0.1:1", "dask=no-such-host.invalid:8786",
                                      "ray=127.0.0.1:notaport"])  # fmt: skip
def test_an_unreachable_cluster_is_one_line_and_nothing_written(tmp_path, capsys, executor):
    pytest.importorskip("distributed" if executor.startswith("dask") else "ray")
    out = tmp_path / "out"
    t0 = time.perf_counter()
    assert main(["tune", "--controller", "pid", "--budget", "20", "--out", str(out),
                 "--executor", executor]) == 2  # fmt: skip
    assert time.perf_counter() - t0 < 15
    assert f"--executor {executor}" in one_line(capsys)
    assert not out.exists()


@pytest.mark.parametrize("engine", ["dask", "ray"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_while_connecting_is_honoured(tmp_path, silent_server, engine, sig):
    pytest.importorskip("distributed" if engine == "dask" else "ray")
    address = (
        f"tcp://127.0.0.1:{silent_server}" if engine == "dask" else f"127.0.0.1:{silent_server}"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "tune", "tune", "--controller", "pid", "--budget", "20", "--out",
         str(tmp_path / "out"), "--executor", f"{engine}={address}"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT,
    )  # fmt: skip
    time.sleep(5.0)  # past the imports, in the connection
    assert proc.poll() is None
    t0 = time.perf_counter()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert time.perf_counter() - t0 < 5
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "interrupted" and "Traceback" not in err


def test_a_silent_cluster_is_refused_within_the_connect_timeout(tmp_path, capsys, silent_server):
    pytest.importorskip("distributed")
    t0 = time.perf_counter()
    assert main(["tune", "--controller", "pid", "--budget", "20", "--out", str(tmp_path / "o"),
                 "--executor", f"dask=tcp://127.0.0.1:{silent_server}"]) == 2  # fmt: skip
    assert time.perf_counter() - t0 < 20
    assert "cannot connect to the cluster" in one_line(capsys)


@pytest.mark.parametrize("command", [["tune", "--controller", "pid", "--budget", "20"],
                                     ["sweep", "SPEC"]])  # fmt: skip
def test_the_lock_is_taken_before_the_folder_is_looked_at(tmp_path, capsys, command):
    """A run into a folder another run holds is refused at once, whatever the folder holds."""
    out = tmp_path / "out"
    out.mkdir()
    spec = tmp_path / "spec.toml"
    spec.write_text('controller = "pid"\nbudget = 20\n')
    command = [str(spec) if c == "SPEC" else c for c in command]
    with folder_lock(out):
        assert main([*command, "--out", str(out), "--no-progress"]) == 2
        assert "in use by another run" in one_line(capsys)
    assert sorted(p.name for p in out.iterdir()) == []  # nothing of the refused run


def test_a_refused_run_leaves_no_folder_it_created(tmp_path, capsys):
    out = tmp_path / "new" / "deeper"
    # --resume with nothing to resume is refused after the folder is probed and locked
    assert main(["tune", "--controller", "pid", "--out", str(out), "--resume"]) == 2
    one_line(capsys)
    assert not (tmp_path / "new").exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    assert main(["tune", "--controller", "pid", "--out", str(kept), "--resume"]) == 2
    one_line(capsys)
    assert kept.is_dir()  # a folder that was there before stays


@pytest.mark.parametrize("option", ["--out", "--save-trajectory"])
def test_an_output_name_that_is_not_utf8_is_refused_before_any_work(tmp_path, capsys, option):
    name = os.fsdecode(os.fsencode(str(tmp_path)) + b"/r\xe9sultat")
    command = ["tune", "--controller", "pid", "--budget", "20"] if option == "--out" else [
        "evaluate", "--controller", "pid"]  # fmt: skip
    assert main([*command, option, name]) == 2
    assert "is not valid UTF-8" in one_line(capsys)
    assert os.listdir(tmp_path) == []


def test_a_full_disk_names_the_file(tmp_path, capsys, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savetxt", full)
    path = tmp_path / "t.csv"
    assert main(["evaluate", "--controller", "pid", "--save-trajectory", str(path)]) == 2
    err = one_line(capsys)
    assert repr(str(path)) in err and "No space left on device" in err
    assert os.listdir(tmp_path) == []


def _stepped(env, action, n):
    for _ in range(n):
        env.step(action)


@pytest.mark.parametrize(
    "make",
    [
        lambda: wmr_gym.envs.WMREnv("torque", scenario_set="realistic"),
        lambda: wmr_gym.envs.WMREnv("backstepping", scenario="figure-eight"),
        lambda: WMRVectorEnv(3, "pid", scenario_set="mismatch-20"),
    ],
)
def test_a_stepped_env_pickles_and_continues_identically(make):
    env = make()
    env.reset(seed=3)
    action = np.full(env.action_space.shape, 0.2, dtype=np.float32)
    _stepped(env, action, 7)
    twin = pickle.loads(pickle.dumps(env))
    for _ in range(40):
        a, b = env.step(action), twin.step(action)
        for x, y in zip(a[:4], b[:4], strict=True):
            np.testing.assert_array_equal(x, y)


def test_a_huge_generation_goes_through_the_kernel_in_chunks_with_the_same_result(monkeypatch):
    scenarios = wmr_gym.scenario_set("nominal", 3)
    scenarios = [s.with_options(duration=0.05) for s in scenarios]
    rng = np.random.default_rng(0)
    gains = wmr_gym.BacksteppingGains.denormalize(
        rng.uniform(-1, 1, (LOCAL_CHUNK_RUNS // 3 + 7, 5))
    )
    calls = []
    real = wmr_gym.rollout_many

    def counted(*args, **kwargs):
        calls.append(len(args[2]))
        return real(*args, **kwargs)

    monkeypatch.setattr(wmr_gym, "rollout_many", counted)
    chunked = LocalExecutor().rollout_many(scenarios, "backstepping", gains, torque_limit=0.3)
    assert len(calls) == 2 and max(calls) * 3 <= LOCAL_CHUNK_RUNS
    whole = real(scenarios, "backstepping", gains, torque_limit=0.3)
    for name in whole:
        np.testing.assert_array_equal(chunked[name], whole[name])
