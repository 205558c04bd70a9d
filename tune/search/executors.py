"""Where a batch of evaluations (or a grid of whole searches) runs: in this process, on a Dask
cluster or on a Ray cluster.

An executor has two operations. :meth:`rollout_many` has the signature and result of
:func:`wmr_gym.rollout_many` (P gain rows x S scenarios -> ``{metric: (P, S)}``); the local
executor is that function itself, the distributed ones split the P rows into a handful of
contiguous chunks (one per worker, never one task per candidate: a rollout takes microseconds),
run each chunk as one task and concatenate the results in row order. Every member of a batch is
integrated on its own and realism noise is counter-based on each scenario's seed, so the result is
bit-identical to the local call whatever the number of workers and chunks. :meth:`imap_unordered`
runs one task per item (a sweep's cell, a whole search) and yields ``(index, result)`` as tasks
finish; a worker that dies loses only its task, which the engine runs again (Dask reschedules the
tasks of a lost worker, Ray retries them up to ``max_retries``).

Workers load the compiled kernel once, not once per task: numba's disk cache and a warm-up task
per worker when the executor starts. A cluster the executor starts itself (no address given) has
one worker process per core with one task thread and one kernel thread each (``NUMBA_NUM_THREADS=1``),
so that two workers do not fight over the cores; a cluster at an address is used as its operator set
it up. Neither engine is imported unless asked for (the ``dask`` and ``ray`` extras).
"""

from __future__ import annotations

import contextlib
import logging
import os
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

import wmr_gym
from wmr_gym.controllers import CONTROLLERS, gains_class

from ..errors import InputError
from ..interrupts import sigint_ignored

EXECUTORS = ("local", "dask", "ray")
MIN_CHUNK_RUNS = 64  # (candidate, scenario) runs per chunk below which a batch is not split
TASK_RETRIES = 3  # times a task whose worker died runs again
WORKER_ENV = {"NUMBA_NUM_THREADS": "1"}  # one kernel thread per worker of a cluster we start


class LocalExecutor:
    """Everything in this process: :func:`wmr_gym.rollout_many` itself, tasks one after another."""

    name = "local"
    workers = 1

    @property
    def worker_pids(self) -> list[int]:
        return [os.getpid()]

    def rollout_many(self, scenarios: Sequence, controller: str, gains: Any, **options) -> dict:
        return wmr_gym.rollout_many(scenarios, controller, gains, **options)

    def imap_unordered(self, fn: Callable, items: Sequence) -> Iterator[tuple[int, Any]]:
        for i, item in enumerate(items):
            yield i, fn(item)

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _rollout_chunk(job: tuple) -> dict:
    scenarios, controller, gains, options = job
    return wmr_gym.rollout_many(scenarios, controller, gains, **options)


def warm_up() -> int:
    """Compile (or load from numba's disk cache) the batch kernel in this process: one short
    rollout of each controller. Returns the process id (which worker ran it)."""
    ideal = wmr_gym.get_scenario("paper-origin")
    realistic = wmr_gym.scenario_set("realistic", 1, 0)[0]
    scenarios = [s.with_options(duration=0.01) for s in (ideal, realistic)]
    for controller in sorted(CONTROLLERS):
        gains = gains_class(controller).paper().to_array()
        for scenario in scenarios:  # the ideal and the realism builds of the kernel
            wmr_gym.rollout_many([scenario], controller, np.tile(gains, (2, 1)))
    return os.getpid()


def chunk_bounds(rows: int, runs_per_row: int, chunks: int) -> list[tuple[int, int]]:
    """``[(start, stop), ...]``: ``rows`` split into at most ``chunks`` contiguous, near-equal
    slices of at least :data:`MIN_CHUNK_RUNS` runs each (one slice for a small batch)."""
    n = max(1, min(chunks, rows, rows * runs_per_row // MIN_CHUNK_RUNS))
    edges = np.linspace(0, rows, n + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


class _Distributed:
    """The chunked :meth:`rollout_many` on top of an engine's ordered :meth:`map`."""

    name = ""
    workers = 1
    worker_pids: list[int] = []
    chunks: int | None = None

    def map(self, fn: Callable, items: Sequence) -> list:
        results: list = [None] * len(items)
        for i, result in self.imap_unordered(fn, items):
            results[i] = result
        return results

    def rollout_many(self, scenarios: Sequence, controller: str, gains: Any, **options) -> dict:
        g = np.atleast_2d(np.asarray(gains, dtype=float))
        scenarios = tuple(scenarios)
        bounds = chunk_bounds(g.shape[0], len(scenarios), self.chunks or self.workers)
        if len(bounds) == 1:
            return wmr_gym.rollout_many(scenarios, controller, g, **options)
        jobs = [(scenarios, controller, g[a:b], options) for a, b in bounds]
        parts = self.map(_rollout_chunk, jobs)
        return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}

    def imap_unordered(self, fn: Callable, items: Sequence) -> Iterator[tuple[int, Any]]:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _quiet_loggers(names: Sequence[str], level: int = logging.CRITICAL) -> None:
    """The engines log connection chatter while a cluster starts and shuts down; a user sees
    only this tool's own lines."""
    for name in names:
        logging.getLogger(name).setLevel(level)


def local_cluster(n_workers: int):
    """A ``dask.distributed.LocalCluster`` of ``n_workers`` processes with one task thread and one
    kernel thread each, no dashboard, and workers (restarted ones too) that log only what is
    critical: the chatter of a cancelled task when a sweep stops is not for the user."""
    import dask
    from dask.distributed import LocalCluster

    # Set before the worker process starts, so that it holds when distributed is imported there.
    quiet = {"distributed.nanny.pre-spawn-environ.DASK_LOGGING__DISTRIBUTED": "critical"}
    # multiprocessing's resource tracker (a process of its own, started with this environment)
    # warns of the cluster's semaphore when a Ctrl-C ends the command without finalisation.
    tracker = "ignore:resource_tracker:UserWarning"
    if tracker not in os.environ.get("PYTHONWARNINGS", ""):
        os.environ["PYTHONWARNINGS"] = ",".join(
            w for w in (os.environ.get("PYTHONWARNINGS"), tracker) if w
        )
    with dask.config.set(quiet), warnings.catch_warnings():
        # The scheduler's HTTP server moves to a free port if another cluster holds 8787.
        warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
        return LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            env=dict(WORKER_ENV),
        )


class DaskExecutor(_Distributed):
    """A ``dask.distributed`` Client: of a LocalCluster this executor starts (``address`` None:
    ``n_workers`` processes, default one per core) or of the scheduler at ``address``.

    Args:
        address: a scheduler address (``tcp://host:8786``) or None for a LocalCluster.
        n_workers: workers of the LocalCluster (default ``os.cpu_count()``).
        chunks: chunks a batch is split into (default: the workers' task threads).
    """

    name = "dask"

    def __init__(
        self, address: str | None = None, *, n_workers: int | None = None, chunks: int | None = None
    ) -> None:
        try:
            import dask  # noqa: F401
            from dask.distributed import Client
        except ImportError:
            raise missing_extra("dask") from None
        _quiet_loggers(["distributed", "tornado", "asyncio"])
        self.chunks = chunks
        self._cluster = None
        with sigint_ignored():
            if address is None:
                self._cluster = local_cluster(n_workers or os.cpu_count() or 1)
                address = self._cluster.scheduler_address
            self.client = Client(address, set_as_default=False)
        try:
            self.workers = max(1, sum(self.client.nthreads().values()))
            self.worker_pids = self.warm_up_workers()
        except BaseException:
            self.close()
            raise

    def warm_up_workers(self) -> list[int]:
        """:func:`warm_up` once on every worker; their process ids, sorted."""
        return sorted(self.client.run(warm_up).values())

    def imap_unordered(self, fn: Callable, items: Sequence) -> Iterator[tuple[int, Any]]:
        from dask.distributed import as_completed

        futures = self.client.map(fn, list(items), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for future in as_completed(futures, loop=self.client.loop):
                yield index[future.key], future.result()
        finally:
            # after an interrupt the generator may be finalised once close() has stopped the
            # client's loop, when cancelling raises; the closed cluster took its tasks with it
            with contextlib.suppress(Exception):
                self.client.cancel(futures)

    def close(self) -> None:
        _quiet_loggers(["distributed", "tornado", "asyncio"])
        with contextlib.suppress(Exception):
            self.client.close()
        if self._cluster is not None:
            with contextlib.suppress(Exception):
                self._cluster.close()


class RayExecutor(_Distributed):
    """Ray tasks: on a Ray instance this executor starts (``address`` None: ``num_cpus`` CPUs,
    default one per core), on the cluster at ``address`` (``auto``, ``ray://host:10001``), or on
    the instance already running in this process (which it then leaves running).

    Args:
        address: a cluster address or None for a local instance.
        num_cpus: CPUs of the local instance (default ``os.cpu_count()``).
        chunks: chunks a batch is split into (default: the cluster's CPUs).
    """

    name = "ray"

    def __init__(
        self, address: str | None = None, *, num_cpus: int | None = None, chunks: int | None = None
    ) -> None:
        try:
            import ray
        except ImportError:
            raise missing_extra("ray") from None
        self._ray = ray
        self.chunks = chunks
        self._remote: dict = {}
        self._owns = not ray.is_initialized()
        if self._owns:
            options: dict = {
                "include_dashboard": False,
                "log_to_driver": False,
                "logging_level": logging.ERROR,
                "configure_logging": True,
            }
            if address is None:  # a new instance, never one that happens to run here already
                address = "local"
                options["num_cpus"] = num_cpus or os.cpu_count() or 1
                options["runtime_env"] = {"env_vars": dict(WORKER_ENV)}
            with sigint_ignored():
                ray.init(address=address, **options)
        try:
            self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
            self.worker_pids = self.warm_up_workers()
        except BaseException:
            self.close()
            raise

    def warm_up_workers(self) -> list[int]:
        """:func:`warm_up` in two tasks per CPU (Ray places each where it likes, so that every
        worker is likely to get one); the process ids that ran them, sorted."""
        task = self._task(warm_up)
        return sorted(set(self._ray.get([task.remote() for _ in range(2 * self.workers)])))

    def _task(self, fn: Callable):
        if fn not in self._remote:
            self._remote[fn] = self._ray.remote(max_retries=TASK_RETRIES)(fn)
        return self._remote[fn]

    def imap_unordered(self, fn: Callable, items: Sequence) -> Iterator[tuple[int, Any]]:
        ray = self._ray
        task = self._task(fn)
        refs = [task.remote(item) for item in items]
        index = {ref: i for i, ref in enumerate(refs)}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    yield index[ref], ray.get(ref)
        finally:
            for ref in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._owns and self._ray.is_initialized():
            with contextlib.suppress(Exception):
                self._ray.shutdown()


Executor = LocalExecutor | DaskExecutor | RayExecutor


def missing_extra(extra: str) -> InputError:
    return InputError(f'--executor {extra} needs the {extra} extra: pip install "wmr-gym[{extra}]"')


def parse_executor(text: str) -> tuple[str, str | None]:
    """``--executor local|dask[=ADDRESS]|ray[=ADDRESS]`` -> ``(name, address or None)``; InputError
    naming the value otherwise."""
    name, sep, address = text.partition("=")
    name = name.strip().lower()
    address = address.strip()
    if name not in EXECUTORS or (sep and not address) or (name == "local" and sep):
        raise InputError(f"--executor must be local, dask[=ADDRESS] or ray[=ADDRESS], got {text!r}")
    return name, address or None


def check_executor_available(text: str) -> tuple[str, str | None]:
    """Parse ``--executor`` and check, before any work, that its extra is installed."""
    import importlib.util

    name, address = parse_executor(text)
    module = {"dask": "distributed", "ray": "ray"}.get(name)
    if module is not None and importlib.util.find_spec(module) is None:
        raise missing_extra(name)
    return name, address


def open_executor(text: str, **options) -> Executor:
    """The executor that ``--executor TEXT`` names, started (close it, or use it as a context
    manager). ``options`` go to the distributed executors (``chunks``, ``n_workers`` or
    ``num_cpus``)."""
    name, address = check_executor_available(text)
    if name == "local":
        return LocalExecutor()
    if name == "dask":
        return DaskExecutor(address, **options)
    return RayExecutor(address, **options)
