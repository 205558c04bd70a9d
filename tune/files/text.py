"""Reading a user's small text file (gains, a path) as UTF-8, every failure one InputError line."""

from __future__ import annotations

import codecs
import os

from ..errors import InputError


def read_text(path: str | os.PathLike, what: str, max_bytes: int) -> str:
    """The UTF-8 text of the ``what`` file at ``path`` (at most ``max_bytes``); InputError naming
    it if it cannot be read, is larger, or is not UTF-8 (UTF-16 is named as such)."""
    name = repr(os.fspath(path))
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise InputError(f"cannot read {what} file {name}: {exc.strerror}") from None
    except ValueError as exc:  # a NUL byte in the name, possible only in-process
        raise InputError(f"cannot read {what} file {name}: {exc}") from None
    if len(data) > max_bytes:
        raise InputError(f"{what} file {name} is larger than {max_bytes} bytes")
    if data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)) or (
        len(data) >= 2 and (data[0] == 0) != (data[1] == 0)
    ):
        raise InputError(f"{what} file {name} is UTF-16 text; save it as UTF-8")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{what} file {name} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
            f"{exc.start})"
        ) from None
