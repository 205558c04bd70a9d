"""The executors: a batch split into chunks on a Dask LocalCluster or a local Ray instance (each
started once per test session, two single-threaded workers) gives the local call's results bit for
bit, and so do a whole search and a small sweep; a worker killed mid-sweep loses nothing.

Each xdist worker that runs these tests starts its own cluster and its own Ray instance (Ray's
``address="local"`` never joins another's)."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

import wmr_gym
from tune.search import executors, sweep
from tune.search.executors import LocalExecutor, chunk_bounds
from tune.search.loop import run_search
from tune.search.sweep_spec import expand

SWEEP = {"controller": ["backstepping", "pid"], "optimizer": ["cmaes", "random"], "seed": [0, 1],
         "scenarios": "paper-origin", "budget": 100, "popsize": 10}  # fmt: skip


@pytest.fixture(scope="session")
def dask_executor():
    pytest.importorskip("distributed")
    cluster = executors.local_cluster(2)
    executor = executors.DaskExecutor(cluster.scheduler_address)
    yield executor
    executor.close()
    cluster.close()


@pytest.fixture(scope="session")
def ray_executor():
    ray = pytest.importorskip("ray")
    ray.init(
        address="local",
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": dict(executors.WORKER_ENV)},
    )
    executor = executors.RayExecutor()
    yield executor
    ray.shutdown()


@pytest.fixture(params=["dask", "ray"])
def executor(request):
    return request.getfixturevalue(f"{request.param}_executor")


def test_chunks_cover_the_rows_in_order_and_small_batches_stay_whole():
    for rows, runs, chunks in [(256, 8, 2), (10, 1, 4), (7, 64, 3), (1000, 1, 7), (64, 1, 2)]:
        bounds = chunk_bounds(rows, runs, chunks)
        assert bounds[0][0] == 0 and bounds[-1][1] == rows
        assert all(a[1] == b[0] for a, b in zip(bounds[:-1], bounds[1:], strict=True))
        assert len(bounds) <= chunks and all(b - a >= 1 for a, b in bounds)
        assert (
            all((b - a) * runs >= executors.MIN_CHUNK_RUNS for a, b in bounds) or len(bounds) == 1
        )
    assert chunk_bounds(10, 1, 4) == [(0, 10)]


def realistic_batch(n: int = 24):
    scenarios = wmr_gym.scenario_set("realistic", 3, seed=5)
    rng = np.random.default_rng(1)
    gains = wmr_gym.PIDGains.paper().to_array() * rng.uniform(0.5, 2.0, (n, 9))
    return scenarios, gains


@pytest.mark.parametrize("chunks", [2, 3, 5])
def test_a_chunked_batch_equals_the_local_call_bit_for_bit(executor, monkeypatch, chunks):
    monkeypatch.setattr(executors, "MIN_CHUNK_RUNS", 1)
    monkeypatch.setattr(executor, "chunks", chunks)
    scenarios, gains = realistic_batch()
    local = wmr_gym.rollout_many(scenarios, "pid", gains, torque_limit=0.3)
    remote = executor.rollout_many(scenarios, "pid", gains, torque_limit=0.3)
    assert remote.keys() == local.keys()
    for name in local:
        assert remote[name].shape == local[name].shape == (24, 3)
        assert remote[name].dtype == local[name].dtype
        np.testing.assert_array_equal(remote[name], local[name], err_msg=name)


def test_a_search_gives_the_same_best_gains_on_every_executor(executor, monkeypatch):
    monkeypatch.setattr(executors, "MIN_CHUNK_RUNS", 1)
    monkeypatch.setattr(executor, "chunks", 3)
    (cell,) = expand({"controller": "pid", "scenario_set": "realistic", "variants": 3,
                      "budget": 40, "popsize": 20})  # fmt: skip
    local = run_search(cell.config, None, progress=False, executor=LocalExecutor())
    remote = run_search(cell.config, None, progress=False, executor=executor)
    assert remote.best_gains == local.best_gains
    assert remote.state.best_cost == local.state.best_cost
    drop = "wall_time_s"
    assert [{k: v for k, v in r.items() if k != drop} for r in remote.state.history] == [
        {k: v for k, v in r.items() if k != drop} for r in local.state.history
    ]


@pytest.fixture(scope="module")
def local_records():
    return sweep.run_sweep(expand(SWEEP), progress=False)


def same_results(records, reference) -> None:
    assert len(records) == len(reference)
    for a, b in zip(records, reference, strict=True):
        assert a["params"] == b["params"]
        assert a["best_cost"] == b["best_cost"] and a["best_gains"] == b["best_gains"]
        assert [r["best_cost"] for r in a["history"]] == [r["best_cost"] for r in b["history"]]


def test_a_sweep_gives_the_local_results_and_runs_on_the_workers(executor, local_records):
    records = sweep.run_sweep(expand(SWEEP), executor, progress=False)
    same_results(records, local_records)
    assert os.getpid() not in {r["pid"] for r in records}


def test_a_worker_killed_mid_sweep_loses_only_its_cell_which_runs_again(
    executor, local_records, tmp_path
):
    killed = []

    def kill_the_other_worker(cell, record):
        if killed:
            return
        busy = [pid for pid in executor.worker_pids if pid != record["pid"]]
        os.kill(busy[0], signal.SIGKILL)  # it is running the next cell
        killed.append(busy[0])

    records = sweep.run_sweep(
        expand(SWEEP), executor, tmp_path, progress=False, on_record=kill_the_other_worker
    )
    same_results(records, local_records)
    assert len(sweep.finished_cells(tmp_path)) == len(records)
    assert killed
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)
    refresh_worker_pids(executor)


def refresh_worker_pids(executor) -> None:
    """The executor's pids after a worker was replaced (for the tests that follow)."""
    if isinstance(executor, executors.DaskExecutor):
        executor.client.wait_for_workers(2, timeout=60)
    executor.worker_pids = executor.warm_up_workers()


# The Ray case failed once in seven runs under a loaded machine (exit status 1 and a line of Ray's
# own log instead of 130 and "interrupted"), not yet understood: it runs with -m slow.
@pytest.mark.parametrize(
    "engine, module",
    [("dask", "distributed"), pytest.param("ray", "ray", marks=pytest.mark.slow)],
)
def test_ctrl_c_at_the_terminal_stops_the_sweep_with_130_one_line_and_no_process_left(
    tmp_path, engine, module
):
    """SIGINT to the whole process group, as Ctrl-C at a terminal sends it: the command closes
    its cluster, keeps the finished cells, writes no sweep.csv and says only ``interrupted``."""
    import subprocess
    import sys
    import time

    pytest.importorskip(module)
    spec = tmp_path / "grid.toml"
    spec.write_text('controller = "pid"\noptimizer = "random"\nseed = [0, 1, 2, 3, 4, 5, 6, 7]\n'
                    'scenarios = "paper-origin"\nbudget = 300\n')  # fmt: skip
    out = tmp_path / "out"
    command = [sys.executable, "-m", "tune", "sweep", str(spec), "--executor", engine,
               "--out", str(out), "--no-progress"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, env=env)  # fmt: skip
    deadline = time.monotonic() + 120
    while not list((out / sweep.CELLS).glob("*.json")) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert (proc.returncode, stdout, stderr) == (130, "", "interrupted\n")
    assert 1 <= len(sweep.finished_cells(out)) < 8 and not (out / "sweep.csv").exists()
    while time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.2)
    else:
        pytest.fail("processes of the cluster outlived the command")


def test_a_dask_batch_abandoned_after_its_executor_closed_finishes_quietly(dask_executor):
    """After an interrupt the batch's generator can be finalised once its executor is closed
    (its client's loop stopped): that must not raise (it would be printed as a traceback)."""
    executor = executors.DaskExecutor(dask_executor.client.scheduler.address)
    batch = executor.imap_unordered(abs, [-1, -2, -3])
    assert next(batch)[1] in (1, 2, 3)
    executor.close()
    batch.close()  # runs the generator's cleanup on the closed client


def test_an_unreachable_address_is_refused_even_where_ray_runs_already(ray_executor):
    """With Ray running in this process (here the session's instance), an executor asked for a
    cluster at an address must still find one there; it once took the running instance and
    ran the search, so `--executor ray=127.0.0.1:1` passed after another test had started Ray."""
    from tune.errors import InputError

    with pytest.raises(InputError, match=r"--executor ray=127\.0\.0\.1:1: cannot connect"):
        executors.RayExecutor("127.0.0.1:1")
