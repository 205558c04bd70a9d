"""The search checkpoint ``checkpoint.pkl``: a pickled ``{"version", "settings", "state"}``.

Written atomically after every generation; ``--resume`` loads it only if it is a checkpoint of
this version written with the same settings. Loading a file that is missing, unreadable, corrupt,
truncated, not a checkpoint, of another version or of other settings raises a one-line CliError
naming the file and the problem. Unpickling runs code named in the file: resume only from folders
this tuner wrote.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

from wmr_gym.atomic import write_atomic_bytes

from .errors import CliError
from .settings import SearchConfig
from .state import SearchState

CHECKPOINT = "checkpoint.pkl"
CHECKPOINT_VERSION = 2  # 2: the best so far lives in the optimiser's result (was state.best_x)


def checkpoint_path(out: str | os.PathLike) -> Path:
    return Path(out) / CHECKPOINT


def save_checkpoint(out: str | os.PathLike, config: SearchConfig, state: SearchState) -> None:
    """Pickle the state with the settings it belongs to, atomically."""
    payload = {"version": CHECKPOINT_VERSION, "settings": config.settings(), "state": state}
    write_atomic_bytes(checkpoint_path(out), pickle.dumps(payload))


def load_checkpoint(out: str | os.PathLike, config: SearchConfig) -> SearchState:
    """The state in ``out``'s checkpoint; CliError if it cannot be resumed with ``config``."""
    path = checkpoint_path(out)
    name = repr(os.fspath(path))
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise CliError(f"--resume: no checkpoint {name}") from None
    except OSError as exc:
        raise CliError(f"--resume: cannot read checkpoint {name}: {exc.strerror}") from None
    try:
        payload = pickle.loads(data)
    # A corrupt or truncated pickle can fail in any of the unpickler's steps (opcodes, imports,
    # constructors), each with its own exception type.
    except Exception as exc:
        raise CliError(
            f"--resume: {name} is corrupt or truncated, not a readable checkpoint "
            f"({type(exc).__name__}: {_one_line(exc)})"
        ) from None
    if not (isinstance(payload, dict) and {"version", "settings", "state"} <= set(payload)):
        raise CliError(
            f"--resume: {name} is not a tune checkpoint (it holds a {type(payload).__name__})"
        )
    if payload["version"] != CHECKPOINT_VERSION:
        raise CliError(
            f"--resume: {name} is a version {payload['version']!r} checkpoint; this tuner reads "
            f"version {CHECKPOINT_VERSION}; run again without --resume"
        )
    saved, now = payload["settings"], config.settings()
    if not (isinstance(saved, dict) and isinstance(payload["state"], SearchState)):
        raise CliError(f"--resume: {name} is not a tune checkpoint (no settings and search state)")
    differ = [k for k in sorted(set(saved) | set(now)) if saved.get(k) != now.get(k)]
    if differ:
        raise CliError(
            f"--resume: the checkpoint {name} was written with other settings "
            f"({', '.join(f'{k}: {saved.get(k)!r} there, {now.get(k)!r} now' for k in differ)}); "
            "resume with the same options"
        )
    return payload["state"]


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split()) or "no message"
