"""Output paths checked by trying them, before any work: create the folder, write and remove a
probe file. This is the only check that holds for root, ``/proc``, symlinks, read-only mounts and
the like; ``os.access`` is not. An output file is checked as the atomic writer will treat it
(:func:`wmr_gym.atomic.replace_target`): only a regular file is replaced, so a device, a FIFO or a
symlink loop is refused here, before any work. Every failure is a one-line :class:`InputError`
naming the option."""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

from wmr_gym.atomic import NotRegularFileError, replace_target

from ..errors import InputError


def _reason(exc: OSError) -> str:
    reason = exc.strerror or " ".join(str(exc).split()) or type(exc).__name__
    if exc.filename is not None:
        reason += f": {os.fspath(exc.filename)!r}"
    return reason


# The folders the probes of this process created, so that a command refused afterwards can take
# them away again (:func:`remove_created_folders`): a refused run leaves nothing behind.
_CREATED: list[Path] = []


def _check_text(option: str, text: str) -> None:
    """InputError unless the path is valid UTF-8: reports and summaries name their outputs, and
    a name the OS gave as undecodable bytes would fail there, after all the work."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        shown = text.encode("utf-8", "surrogateescape").decode("utf-8", "replace")
        raise InputError(f"{option} {shown!r} is not valid UTF-8; give a UTF-8 name") from None


def _make_folder(path: Path) -> None:
    """``path`` and its missing parents, each new one remembered in ``_CREATED``."""
    missing = []
    for folder in (path, *path.parents):
        if folder.exists() or folder.is_symlink():
            break
        missing.append(folder)
    path.mkdir(parents=True, exist_ok=True)
    _CREATED.extend(reversed(missing))


def remove_created_folders() -> None:
    """Remove the folders the probes created that are still empty (deepest first): what a
    command refused after its probes calls, so that it leaves no empty ``--out`` behind."""
    while _CREATED:
        folder = _CREATED.pop()
        try:
            folder.rmdir()
        except OSError:
            pass  # not empty (or gone): it holds something of someone's


def forget_created_folders() -> None:
    """The probes' folders are the command's now (it has started to write there)."""
    _CREATED.clear()


def probe_folder(option: str, folder: str | os.PathLike, *, shown: str | None = None) -> Path:
    """``folder`` created if missing (with its parents) and shown writable by writing and removing
    a probe file in it; InputError otherwise, naming ``option`` and ``shown`` (default: the
    folder)."""
    text = os.fspath(folder)
    if text == "":
        raise InputError(f"{option} must not be empty")
    _check_text(option, text)
    path = Path(text)
    if shown is not None:
        option = f"{option} {shown!r}: folder"
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {text!r} exists and is not a folder")
    try:
        _make_folder(path)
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
    """``file`` checked as an output: InputError if it is empty, names a folder, or names
    anything but a regular file (a device, a FIFO, a symlink loop); its folder, and the folder of
    the file a symlink there leads to, probed as :func:`probe_folder` does. Returns ``file``."""
    text = os.fspath(file)
    if text == "":
        raise InputError(f"{option} must not be empty")
    _check_text(option, text)
    path = Path(text)
    if path.is_dir() or text.endswith(("/", os.sep)):
        raise InputError(f"{option} {text!r} is a folder; give a file name")
    _replace_target(option, text, strict=False)  # a device: refused before writing a probe by it
    probe_folder(option, path.parent, shown=text)
    target = Path(_replace_target(option, text, strict=True))
    if target.parent != Path(os.path.realpath(path.parent)):
        probe_folder(option, target.parent, shown=text)  # a symlink into another folder
    return path


def _replace_target(option: str, text: str, *, strict: bool) -> str | None:
    """The file a write to ``text`` replaces (:func:`~wmr_gym.atomic.replace_target`), its
    refusals as InputError; any other failure too if ``strict``, else None (left to
    :func:`probe_folder` to name in its own words)."""
    try:
        target, _ = replace_target(text)
    except (NotRegularFileError, IsADirectoryError) as exc:
        raise InputError(f"{option} {text!r} {exc.strerror}") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise InputError(f"{option} {text!r} {exc.strerror}") from None
        if not strict:
            return None
        raise InputError(f"{option} {text!r}: cannot write there ({_reason(exc)})") from None
    except ValueError as exc:  # a NUL byte, possible only in-process
        if not strict:
            return None
        raise InputError(f"{option} {text!r}: {exc}") from None
    return target


def refuse_same_file(
    option: str,
    output: str | os.PathLike,
    inputs: Mapping[str, str | os.PathLike | None],
) -> None:
    """InputError if the output file ``output`` (given as ``option``) is one of ``inputs`` (an
    input option -> the file it names; None: not given), which the atomic write would replace
    with the output. Pass only options that name files (not a keyword such as ``paper``)."""
    shown = os.fspath(output)
    for name, given in inputs.items():
        if given is not None and _same_file(shown, os.fspath(given)):
            raise InputError(
                f"{option} {shown!r} is the same file as {name} {os.fspath(given)!r}; writing it "
                "would replace that input: give another output file"
            )


def _same_file(a: str, b: str) -> bool:
    """Whether paths ``a`` and ``b`` reach one file: the same inode if both exist (a hard link
    too), else the same path once symlinks are resolved."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        pass  # one does not exist (yet): compare where each would be
    except ValueError:
        return False
    return os.path.realpath(a) == os.path.realpath(b)
