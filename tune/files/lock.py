"""One run per output folder: a lock file ``tune.lock``, held with ``flock`` and holding the
owner's pid.

:func:`folder_lock` opens (creating if missing) ``tune.lock`` in the folder and takes an exclusive
``flock`` on it without waiting. The kernel grants that lock to one open file at a time and drops
it when its holder dies, even by SIGKILL, so taking over the lock of a killed run is one atomic
step: no two processes can both see it stale and both take it. The holder writes its pid into
the file (for the messages of others) and removes the file on the way out, before releasing the
lock; whoever locked a file that has since been removed tries again with the new one.

A lock held by a live process is a one-line InputError naming the folder and the pid. So is a
lock file naming a live pid that holds no ``flock`` (written by hand or by an older version):
only a dead pid's file is taken over.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

from ..errors import InputError

LOCK = "tune.lock"
ATTEMPTS = 3  # a lock file removed under us this often in a row: the folder is busy


def _owner(path: Path) -> int | None:
    """The pid in the lock file, None if it holds none (or is gone)."""
    try:
        text = path.read_text(errors="replace").strip()
    except OSError:
        return None
    return int(text) if text.isdigit() and len(text) < 20 else None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return pid > 0
    return pid > 0


def _in_use(option: str, shown: str, path: Path, pid: int | None) -> InputError:
    who = "another run" if pid is None else f"another run (pid {pid})"
    return InputError(
        f"{option} {shown!r} is in use by {who}; wait for it to end, choose another "
        f"folder, or remove {os.fspath(path)!r} if no run is using it"
    )


def _still_there(fd: int, path: Path) -> bool:
    """Whether the open lock file ``fd`` is still the one at ``path`` (its holder removes it
    before releasing it: a lock on a removed file guards nothing)."""
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except OSError:  # removed (or unreadable): not a lock anyone else will find
        return False


def _try_lock(path: Path, option: str, shown: str) -> int | None:
    """The descriptor of ``path`` opened, flock-ed and claimed (:func:`_claim`) by this
    process, None if the file was removed meanwhile (try again); InputError if another run
    holds it."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise InputError(f"{option} {shown!r}: cannot lock it ({exc.strerror})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        if not _still_there(fd, path):
            os.close(fd)
            return None
        _claim(fd, path, option, shown)
    except BlockingIOError:
        os.close(fd)
        raise _in_use(option, shown, path, _owner(path)) from None
    except OSError as exc:
        os.close(fd)
        raise InputError(f"{option} {shown!r}: cannot lock it ({exc.strerror})") from None
    except BaseException:  # InputError from _claim, or Ctrl-C: never keep a lock by accident
        os.close(fd)
        raise
    return fd


def _claim(fd: int, path: Path, option: str, shown: str) -> None:
    """Write this process's pid into the flock-ed file ``fd``, unless it names another live
    process (a lock without flock: refused, the file left as it is)."""
    pid = _owner(path)
    if pid is not None and pid != os.getpid() and _alive(pid):
        raise _in_use(option, shown, path, pid)
    os.ftruncate(fd, 0)  # a dead pid's file: ours now, and no one else can hold it meanwhile
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)


def _acquire(path: Path, option: str, shown: str) -> int:
    """The descriptor of the lock file of the folder, flock-ed and naming this process."""
    for _ in range(ATTEMPTS):
        fd = _try_lock(path, option, shown)
        if fd is not None:
            return fd
    raise InputError(f"{option} {shown!r} is in use by another run; try again")


def _release(fd: int, path: Path) -> None:
    """Remove the lock file (if it is still ours), then drop the lock: in that order, so that a
    run waiting on this file finds it gone and locks a new one."""
    try:
        if _still_there(fd, path):
            with contextlib.suppress(OSError):
                os.unlink(path)
    finally:
        os.close(fd)


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike, option: str = "--out") -> Iterator[None]:
    """Hold the lock of ``folder`` (which must exist) while the block runs."""
    path = Path(folder) / LOCK
    fd = _acquire(path, option, os.fspath(folder))
    try:
        yield
    finally:
        _release(fd, path)
