"""The search checkpoint ``checkpoint.pkl``: a pickled ``{"version", "settings", "state"}``.

Written atomically after every generation; ``--resume`` loads it only if it is a checkpoint of
this version written with the same settings.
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
    """The state in ``out``'s checkpoint; CliError if it is missing, unreadable or was written for
    other settings."""
    path = checkpoint_path(out)
    try:
        payload = pickle.loads(path.read_bytes())
    except FileNotFoundError:
        raise CliError(f"--resume: no checkpoint {os.fspath(path)!r}") from None
    except Exception as exc:
        raise CliError(f"--resume: cannot read checkpoint {os.fspath(path)!r}: {exc}") from None
    if not isinstance(payload, dict) or payload.get("version") != CHECKPOINT_VERSION:
        raise CliError(f"--resume: {os.fspath(path)!r} is not a checkpoint of this version")
    saved, now = payload["settings"], config.settings()
    differ = [k for k in sorted(set(saved) | set(now)) if saved.get(k) != now.get(k)]
    if differ:
        raise CliError(
            f"--resume: the checkpoint in {os.fspath(out)!r} was written with other settings "
            f"({', '.join(f'{k}: {saved.get(k)!r} there, {now.get(k)!r} now' for k in differ)}); "
            "resume with the same options"
        )
    return payload["state"]
