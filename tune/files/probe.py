"""Output paths checked by trying them, before any work: create the folder, write and remove a
probe file. This is the only check that holds for root, ``/proc``, symlinks, read-only mounts and
the like; ``os.access`` is not. Every failure is a one-line :class:`InputError` naming the option."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ..errors import InputError


def _reason(exc: OSError) -> str:
    reason = exc.strerror or " ".join(str(exc).split()) or type(exc).__name__
    if exc.filename is not None:
        reason += f": {os.fspath(exc.filename)!r}"
    return reason


def probe_folder(option: str, folder: str | os.PathLike, *, shown: str | None = None) -> Path:
    """``folder`` created if missing (with its parents) and shown writable by writing and removing
    a probe file in it; InputError otherwise, naming ``option`` and ``shown`` (default: the
    folder)."""
    text = os.fspath(folder)
    if text == "":
        raise InputError(f"{option} must not be empty")
    path = Path(text)
    if shown is not None:
        option = f"{option} {shown!r}: folder"
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {text!r} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".write-probe-")
        try:
            os.write(fd, b"probe")
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise InputError(f"{option} {text!r}: cannot write there ({_reason(exc)})") from None
    except ValueError as exc:  # a NUL byte, possible only in-process
        raise InputError(f"{option} {text!r}: {exc}") from None
    return path


def probe_file(option: str, file: str | os.PathLike) -> Path:
    """An output file's folder probed as :func:`probe_folder` does; InputError if ``file`` is
    empty or names a folder."""
    text = os.fspath(file)
    if text == "":
        raise InputError(f"{option} must not be empty")
    path = Path(text)
    if path.is_dir() or text.endswith(("/", os.sep)):
        raise InputError(f"{option} {text!r} is a folder; give a file name")
    probe_folder(option, path.parent, shown=text)
    return path
