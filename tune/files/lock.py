"""One run per output folder: a lock file holding the owner's pid.

:func:`folder_lock` creates ``tune.lock`` in the folder with ``O_CREAT | O_EXCL`` (atomic on a
local file system), writes its pid, and removes it on the way out, however the run ends short of
SIGKILL. A lock whose pid is no longer alive (the run was killed) is stale: it is removed and
taken over. A lock held by a live process is a one-line InputError naming the folder and the pid.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator
from pathlib import Path

from ..errors import InputError

LOCK = "tune.lock"
FRESH_S = 10.0  # s: an empty lock younger than this is being written by its owner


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


def _held(path: Path) -> int | None:
    """The pid of a live owner of the lock (-1 if one is still writing it), else None."""
    pid = _owner(path)
    if pid is not None:
        return pid if _alive(pid) else None
    try:
        young = time.time() - path.stat().st_mtime < FRESH_S
    except OSError:
        return None
    return -1 if young else None


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike, option: str = "--out") -> Iterator[None]:
    """Hold the lock of ``folder`` (which must exist) while the block runs."""
    path = Path(folder) / LOCK
    shown = os.fspath(folder)
    for _ in range(3):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            pid = _held(path)
            if pid is not None:
                who = "another run" if pid < 0 else f"another run (pid {pid})"
                raise InputError(
                    f"{option} {shown!r} is in use by {who}; wait for it to end, choose another "
                    f"folder, or remove {os.fspath(path)!r} if no run is using it"
                ) from None
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)  # stale: its owner is gone
            continue
        except OSError as exc:
            raise InputError(f"{option} {shown!r}: cannot lock it ({exc.strerror})") from None
        with os.fdopen(fd, "w") as f:
            f.write(f"{os.getpid()}\n")
        break
    else:
        raise InputError(f"{option} {shown!r} is in use by another run; try again")
    try:
        yield
    finally:
        if _owner(path) == os.getpid():
            with contextlib.suppress(OSError):
                os.unlink(path)
