"""Atomic file output: write beside the target, then rename, so no reader ever sees half a file.

Only a regular file is ever replaced. A symlink is followed and its target replaced (the link
stays a link); a dangling symlink creates its target. A folder, a device, a FIFO, a socket or a
symlink loop at the path is refused with an :class:`OSError` naming the path, before anything is
written: renaming over them would swap ``/dev/null`` or a pipe for a plain file.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import stat
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

TEMP_PREFIX = ".tmp-"  # tests and cleanup look for leftovers by this prefix


class NotRegularFileError(OSError):
    """The path names something other than a regular file (a device, a FIFO, a socket)."""


def file_kind(mode: int) -> str:
    """What an ``st_mode`` names, as a noun phrase for a message ("a character device")."""
    kinds = (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
    )
    return next((name for test, name in kinds if test(mode)), "not a regular file")


def replace_target(path: str | os.PathLike) -> tuple[str, int | None]:
    """The file a write to ``path`` replaces and its permission bits (None: no file yet).

    Symlinks are resolved (``os.path.realpath``), so the target is replaced and the link kept.
    OSError (naming ``path``) if ``path`` is empty, a folder, a symlink loop, or anything but a
    regular file; nothing is touched.
    """
    text = os.fspath(path)
    if text == "":
        raise FileNotFoundError(errno.ENOENT, "an empty path names no file", text)
    if text.endswith(("/", os.sep)):  # realpath would drop the slash and create a file
        raise IsADirectoryError(errno.EISDIR, "names a folder, not a regular file", text)
    try:
        st = os.stat(text)  # follows links, /proc's fd links too, to what a write would hit
    except FileNotFoundError:
        return os.path.realpath(text), None  # new, or a dangling link: create its target
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise OSError(errno.ELOOP, "is a symlink loop", text) from None
        raise
    _require_regular(st.st_mode, text)
    real = os.path.realpath(text)
    if not _same_file(real, st):
        # a /proc fd link to a deleted or anonymous file: no path reaches it to rename over
        raise NotRegularFileError(errno.EINVAL, "does not resolve to a file path", text)
    return real, stat.S_IMODE(st.st_mode)


def _require_regular(mode: int, text: str) -> None:
    """OSError naming ``text`` unless ``mode`` is a regular file's."""
    if stat.S_ISREG(mode):
        return
    kind = file_kind(mode)
    if stat.S_ISDIR(mode):
        raise IsADirectoryError(errno.EISDIR, f"is {kind}, not a regular file", text)
    raise NotRegularFileError(errno.EINVAL, f"is {kind}, not a regular file", text)


def _same_file(path: str, st: os.stat_result) -> bool:
    try:
        return os.path.samestat(os.stat(path), st)
    except OSError:
        return False


def _create_temp(folder: str, suffix: str, mode: int) -> str:
    """A new empty file ``.tmp-*suffix`` in ``folder`` created with ``mode`` (O_EXCL, so never
    someone else's file); the kernel applies the umask as ``open()`` would."""
    for _ in range(100):
        tmp = os.path.join(folder, f"{TEMP_PREFIX}{secrets.token_hex(6)}-{suffix}")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(errno.EEXIST, "no free temporary name", folder)


def write_atomic_with(path: str | os.PathLike, write: Callable[[str], object]) -> None:
    """Call ``write(tmp_path)`` for a temporary path beside the file ``path`` names (same
    suffix), then rename it into place. A new file gets the mode ``open()`` would give it (the
    umask applied to 0o666), a replaced one keeps its own. OSError before anything is written if
    ``path`` is not a regular file (:func:`replace_target`); on any error the temporary file is
    removed and the target is left as it was."""
    target, mode = replace_target(path)
    folder, name = os.path.split(target)
    # an existing file's copy starts private: its data may be secret until its mode is set
    tmp = _create_temp(folder, name, 0o666 if mode is None else 0o600)
    try:
        write(tmp)
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, target)
    except OSError as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if exc.filename in (None, tmp):  # a full disk says so without a name: the file's
            raise OSError(exc.errno, exc.strerror or str(exc), os.fspath(path)) from None
        raise
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_atomic_text(path: str | os.PathLike, write: Callable[[TextIO], object]) -> None:
    """Call ``write(file)`` on a temporary text file beside ``path``, then rename it into place."""

    def write_file(tmp: str) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            write(f)

    write_atomic_with(path, write_file)


def write_atomic_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it into place."""
    write_atomic_with(path, lambda tmp: Path(tmp).write_bytes(data))
