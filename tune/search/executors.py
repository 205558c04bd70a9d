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
from wmr_gym import simulation
from wmr_gym.background import Background
from wmr_gym.controllers import CONTROLLERS, gains_class
from wmr_gym.simulation import RolloutRequest

from ..errors import InputError
from ..interrupts import sigint_ignored

EXECUTORS = ("local", "dask", "ray")
CONNECT_TIMEOUT = 10.0  # s: a cluster at an address that does not answer within it is refused
DEFAULT_PORTS = {"dask": 8786, "ray": 6379, "ray://": 10001}  # the engines' own defaults
MIN_CHUNK_RUNS = 64  # (candidate, scenario) runs per chunk below which a batch is not split
LOCAL_CHUNK_RUNS = 4096  # runs of one compiled call here: a few seconds of 10 s scenarios
TASK_RETRIES = 3  # times a task whose worker died runs again
WORKER_ENV = {"NUMBA_NUM_THREADS": "1"}  # one kernel thread per worker of a cluster we start


class LocalExecutor:
    """Everything in this process: :func:`wmr_gym.rollout_many` itself, tasks one after another.

    A batch of more than ``LOCAL_CHUNK_RUNS`` runs goes through the kernel in chunks of rows: a
    compiled call runs no signal handler, so an interrupt waits at most one chunk (a few
    seconds), not one whole generation of a huge population; the result is the same, each member
    being integrated on its own."""

    name = "local"
    workers = 1

    @property
    def worker_pids(self) -> list[int]:
        return [os.getpid()]

    def rollout_many(self, scenarios: Sequence, controller: str, gains: Any, **options) -> dict:
        g = np.atleast_2d(np.asarray(gains))
        scenarios = tuple(scenarios)
        rows = max(1, LOCAL_CHUNK_RUNS // max(len(scenarios), 1))
        if g.ndim != 2 or g.shape[0] <= rows:
            return wmr_gym.rollout_many(scenarios, controller, gains, **options)
        parts = [
            wmr_gym.rollout_many(scenarios, controller, g[i : i + rows], **options)
            for i in range(0, g.shape[0], rows)
        ]
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def rollout_requests(self, requests: Sequence[RolloutRequest]) -> list[dict]:
        """:func:`wmr_gym.simulation.rollout_requests`: the requests' members in shared kernel
        calls, or, above ``LOCAL_CHUNK_RUNS`` runs in all, each request chunked on its own."""
        runs = sum(np.atleast_2d(r.gains).shape[0] * len(r.scenarios) for r in requests)
        if runs <= LOCAL_CHUNK_RUNS:
            return simulation.rollout_requests(requests)
        return _each_alone(self, requests)

    def imap_unordered(self, fn: Callable, items: Sequence) -> Iterator[tuple[int, Any]]:
        for i, item in enumerate(items):
            yield i, fn(item)

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _each_alone(executor, requests: Sequence[RolloutRequest]) -> list[dict]:
    """Each request's ``executor.rollout_many`` call, one after another (chunked on its own)."""
    out = []
    for r in requests:
        options = {"torque_limit": r.torque_limit, "dt": r.dt, "control_period": r.control_period}
        if r.nominal is not None:
            options["nominal"] = r.nominal
        out.append(executor.rollout_many(tuple(r.scenarios), r.controller, r.gains, **options))
    return out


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

    def rollout_requests(self, requests: Sequence[RolloutRequest]) -> list[dict]:
        """Each request chunked over the workers on its own."""
        return _each_alone(self, requests)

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
        if address is None:
            with sigint_ignored():  # the workers we start must not die of the user's Ctrl-C
                self._cluster = local_cluster(n_workers or os.cpu_count() or 1)
            self.client = Client(self._cluster.scheduler_address, set_as_default=False)
        else:  # nothing is started here, so Ctrl-C stays with us while we connect
            probe_cluster("dask", address)
            try:
                self.client = Client(address, set_as_default=False, timeout=CONNECT_TIMEOUT)
            except Exception as exc:  # noqa: BLE001 - whatever answers there, it is no scheduler
                raise _unreachable("dask", address, exc) from None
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
    the instance already running in this process (which it then leaves running; an ``address``
    given must still answer).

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
        if address is not None:
            # Even where this process runs Ray already (a library caller's, a test's), the
            # cluster asked for must answer: else an unreachable address would pass unnoticed.
            probe_cluster("ray", address)
        self._owns = not ray.is_initialized()
        if self._owns:
            options: dict = {
                "include_dashboard": False,
                "log_to_driver": False,
                "logging_level": logging.ERROR,
                "configure_logging": True,
            }
            if address is None:  # a new instance, never one that happens to run here already
                options["num_cpus"] = num_cpus or os.cpu_count() or 1
                options["runtime_env"] = {"env_vars": dict(WORKER_ENV)}
                with sigint_ignored(), _signals_kept():
                    ray.init(address="local", **options)
            else:  # nothing is started here, so Ctrl-C stays with us while we connect
                try:
                    with _signals_kept():
                        ray.init(address=address, **options)
                except Exception as exc:  # noqa: BLE001 - whatever answers there, it is no cluster
                    raise _unreachable("ray", address, exc) from None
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


@contextlib.contextmanager
def _signals_kept():
    """Restore the SIGINT and SIGTERM handlers after the block: ``ray.init`` installs its own,
    which would end the command without the interrupt contract (status 15, no line)."""
    import signal

    kept = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in kept.items():
            if handler is not None:
                signal.signal(sig, handler)


def _host_port(name: str, address: str) -> tuple[str, int] | None:
    """(host, port) of a cluster address, or None for one without a host (Ray's ``auto``)."""
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "", address
    if name == "ray" and rest == "auto":
        return None
    host, colon, port = rest.rpartition(":")
    if not colon:
        host, port = rest, ""
    default = DEFAULT_PORTS["ray://" if scheme == "ray" else name]
    try:
        number = int(port) if port else default
    except ValueError:
        raise InputError(
            f"--executor {name}={address}: the port {port!r} is not a number"
        ) from None
    if not host or not 0 < number < 65536:
        raise InputError(f"--executor {name}={address}: not a host:port address")
    return host.strip("[]"), number


def check_reachable(name: str, address: str) -> None:
    """InputError, within ``CONNECT_TIMEOUT``, unless a TCP connection to the address's host and
    port opens (the engines themselves retry for a minute or more before they give up)."""
    import socket

    target = _host_port(name, address)
    if target is None:
        return
    try:
        socket.create_connection(target, timeout=CONNECT_TIMEOUT).close()
    except OSError as exc:
        raise _unreachable(name, address, exc) from None


def _connects(name: str, address: str) -> bool:
    """Connect to the ``name`` cluster at ``address`` and leave (in a child process: its stderr,
    where the engines log their retries, goes nowhere)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    if name == "ray":
        import ray

        ray.init(
            address=address,
            include_dashboard=False,
            log_to_driver=False,
            logging_level=logging.ERROR,
        )
        ray.shutdown()
    else:
        from dask.distributed import Client

        Client(address, set_as_default=False, timeout=CONNECT_TIMEOUT).close()
    return True


def probe_cluster(name: str, address: str) -> None:
    """InputError within ``CONNECT_TIMEOUT`` unless a ``name`` cluster answers at ``address``.

    ``ray.init`` retries a silent address for a minute in C++ code, where no signal handler runs,
    and a Dask client can wait for a handshake that never comes, so the first attempt is made in
    a child process, which this process stops on Ctrl-C or at the deadline."""
    check_reachable(name, address)
    try:
        Background(_connects, name, address).result(timeout=CONNECT_TIMEOUT)
    except Exception as exc:  # noqa: BLE001 - the child's failure, whatever it was
        raise _unreachable(name, address, exc) from None


def _unreachable(name: str, address: str, exc: BaseException) -> InputError:
    reason = (
        getattr(exc, "strerror", None) or " ".join(str(exc).split())[:200] or type(exc).__name__
    )
    return InputError(f"--executor {name}={address}: cannot connect to the cluster ({reason})")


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
