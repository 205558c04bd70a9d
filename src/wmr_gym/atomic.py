"""Atomic file output: write beside the target, then rename, so no reader ever sees half a file."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TextIO


def write_atomic_with(path: str | os.PathLike, write: Callable[[str], object]) -> None:
    """Call ``write(tmp_path)`` for a temporary path beside ``path`` (same suffix), then rename it
    into place with the permissions a new file gets (the umask applied to 0o666). On any error
    the temporary file is removed and the target is left as it was."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=os.path.basename(path))
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_atomic_text(path: str | os.PathLike, write: Callable[[TextIO], object]) -> None:
    """Call ``write(file)`` on a temporary text file beside ``path``, then rename it into place."""

    def write_file(tmp: str) -> None:
        with open(tmp, "w", newline="") as f:
            write(f)

    write_atomic_with(path, write_file)


def write_atomic_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it into place."""
    write_atomic_with(path, lambda tmp: Path(tmp).write_bytes(data))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
