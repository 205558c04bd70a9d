"""The search checkpoint ``checkpoint.npz``: data only, never code.

An uncompressed ``numpy.savez`` archive, read back with ``allow_pickle=False``:

- ``meta``: UTF-8 JSON (no NaN or Infinity) with the format name, the version, the settings the
  search was run with, the generation count, the history, the wall time so far, the optimiser's
  name, its evaluation count and best cost, and the sizes of the generations told;
- ``told_x``, ``told_cost`` (and ``told_objectives`` for nsga2): every candidate told, generation
  after generation. pycma's and pymoo's states are not written out: :meth:`Optimizer.replay`
  rebuilds them bit for bit from the seed and this log;
- ``best_*``: the best candidate's :class:`~tune.search.objective.Evaluation`; ``archive_*``: nsga2's
  archive;
- ``sha256``: the SHA-256 of everything above (the JSON bytes, then each array's name, dtype,
  shape and bytes, in name order).

Written atomically after every generation; ``--resume`` loads it only if it is a checkpoint of
this format and version, unaltered (checksum), written with the same settings, and its log
replays. Anything else (missing, unreadable, corrupt, truncated, another format, the pickle
``checkpoint.pkl`` of earlier versions, another version, other settings) is refused with a
one-line InputError naming the file and the problem.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import zipfile
from pathlib import Path

import numpy as np

from wmr_gym.atomic import write_atomic_bytes

from ..errors import InputError
from .objective import Evaluation
from .settings import SearchConfig
from .state import HISTORY_COLUMNS, SearchState, new_state

CHECKPOINT = "checkpoint.npz"
LEGACY_CHECKPOINT = "checkpoint.pkl"
CHECKPOINT_FORMAT = "wmr-gym tune checkpoint"
CHECKPOINT_VERSION = 3  # 3: JSON and arrays with a checksum, optimisers replayed (2: a pickle)
MAX_CHECKPOINT_BYTES = 2**31  # far above what the budget cap needs (about 100 B per evaluation)


def checkpoint_path(out: str | os.PathLike) -> Path:
    return Path(out) / CHECKPOINT


def checkpoint_digest(meta: bytes, arrays: dict[str, np.ndarray]) -> str:
    """The ``sha256`` entry of a checkpoint whose meta JSON is ``meta`` and whose other arrays
    (but ``meta`` and ``sha256``) are ``arrays``."""
    h = hashlib.sha256(meta)
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"\0{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def checkpoint_bytes(config: SearchConfig, state: SearchState) -> bytes:
    """The checkpoint file's bytes for ``state`` of a search with ``config``."""
    opt = state.optimizer
    arrays: dict[str, np.ndarray] = {}
    if opt.told:
        arrays["told_x"] = np.concatenate([x for x, _, _ in opt.told])
        arrays["told_cost"] = np.concatenate([c for _, c, _ in opt.told])
        if opt.n_objectives > 1:
            arrays["told_objectives"] = np.concatenate([o for _, _, o in opt.told])
    metric_names = []
    if state.best is not None:
        b = state.best
        arrays.update(
            best_gains=b.gains,
            best_cost=b.cost,
            best_scenario_cost=b.scenario_cost,
            best_objectives=b.objectives,
        )
        metric_names = list(b.metrics)
        for i, name in enumerate(metric_names):
            arrays[f"best_metric_{i}"] = np.asarray(b.metrics[name])
    if state.archive is not None:
        arrays.update(
            {f"archive_{k}": np.asarray(v, dtype=float) for k, v in state.archive.items()}
        )
    meta = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "settings": config.settings(),
        "generation": state.generation,
        "history": state.history,
        "elapsed_s": state.elapsed_s,
        "optimizer": opt.name,
        "evaluations": opt.result.evaluations,
        "best_cost": opt.result.best_cost if state.best is not None else None,
        "told_sizes": [len(x) for x, _, _ in opt.told],
        "best_metrics": metric_names,
        "archive": sorted(state.archive) if state.archive is not None else None,
    }
    meta_bytes = json.dumps(meta, allow_nan=False, sort_keys=True).encode()
    arrays["meta"] = np.frombuffer(meta_bytes, dtype=np.uint8)
    digest = checkpoint_digest(meta_bytes, {k: v for k, v in arrays.items() if k != "meta"})
    arrays["sha256"] = np.frombuffer(digest.encode(), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def save_checkpoint(out: str | os.PathLike, config: SearchConfig, state: SearchState) -> None:
    """Write the checkpoint of ``state`` atomically."""
    write_atomic_bytes(checkpoint_path(out), checkpoint_bytes(config, state))
    # A pickle of an earlier version in the folder is superseded (a fresh run into a folder holding
    # one needs --overwrite); leaving it would make the folder look resumable from it.
    (Path(out) / LEGACY_CHECKPOINT).unlink(missing_ok=True)


def load_checkpoint(out: str | os.PathLike, config: SearchConfig) -> SearchState:
    """The state in ``out``'s checkpoint; InputError if it cannot be resumed with ``config``."""
    path = checkpoint_path(out)
    name = repr(os.fspath(path))
    legacy = Path(out) / LEGACY_CHECKPOINT
    if not path.exists() and not path.is_symlink() and legacy.exists():
        raise InputError(
            f"--resume: {os.fspath(legacy)!r} is a pickle checkpoint of an earlier version, "
            "which this tuner does not load (unpickling can run code); run again without --resume"
        )
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_CHECKPOINT_BYTES + 1)
    except FileNotFoundError:
        raise InputError(f"--resume: no checkpoint {name}") from None
    except OSError as exc:
        raise InputError(f"--resume: cannot read checkpoint {name}: {exc.strerror}") from None
    if len(data) > MAX_CHECKPOINT_BYTES:
        raise InputError(f"--resume: {name} is larger than any checkpoint ({len(data)} bytes)")
    arrays = _read_arrays(data, name)
    meta = _read_meta(arrays, name)
    saved, now = meta["settings"], config.settings()
    if not isinstance(saved, dict):
        raise InputError(f"--resume: {name} is not a tune checkpoint (no settings)")
    differ = [k for k in sorted(set(saved) | set(now)) if saved.get(k) != now.get(k)]
    if differ:
        raise InputError(
            f"--resume: the checkpoint {name} was written with other settings "
            f"({', '.join(f'{k}: {saved.get(k)!r} there, {now.get(k)!r} now' for k in differ)}); "
            "resume with the same options"
        )
    try:
        return _rebuild(config, meta, arrays)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise InputError(
            f"--resume: {name} does not rebuild a search with these settings "
            f"({type(exc).__name__}: {' '.join(str(exc).split())[:200]})"
        ) from None


def _read_arrays(data: bytes, name: str) -> dict[str, np.ndarray]:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    # A corrupt or truncated archive can fail in the zip reader, the .npy header parser or the
    # array reader (each with its own exception type); none of them runs code from the file.
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise InputError(
            f"--resume: {name} is corrupt or truncated, not a readable checkpoint "
            f"({type(exc).__name__}: {' '.join(str(exc).split())[:200] or 'no message'})"
        ) from None
    if not isinstance(arrays, dict) or not {"meta", "sha256"} <= set(arrays):
        raise InputError(f"--resume: {name} is not a tune checkpoint (no meta and sha256 entries)")
    return arrays


def _read_meta(arrays: dict[str, np.ndarray], name: str) -> dict:
    meta_array, digest = arrays.pop("meta"), arrays.pop("sha256")
    if meta_array.dtype != np.uint8 or digest.dtype != np.uint8 or meta_array.ndim != 1:
        raise InputError(f"--resume: {name} is not a tune checkpoint (meta and sha256 not bytes)")
    meta_bytes = meta_array.tobytes()
    if checkpoint_digest(meta_bytes, arrays) != digest.tobytes().decode("ascii", "replace"):
        raise InputError(f"--resume: {name} fails its checksum (altered or damaged); not resumed")
    try:
        meta = json.loads(meta_bytes.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        raise InputError(
            f"--resume: {name} is not a tune checkpoint (its meta is not JSON)"
        ) from None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        raise InputError(f"--resume: {name} is not a tune checkpoint (format {_field(meta)})")
    if meta.get("version") != CHECKPOINT_VERSION:
        raise InputError(
            f"--resume: {name} is a version {meta.get('version')!r} checkpoint; this tuner reads "
            f"version {CHECKPOINT_VERSION}; run again without --resume"
        )
    return meta


def _field(meta: object) -> str:
    value = meta.get("format") if isinstance(meta, dict) else None
    return repr(value)[:60]


def _numbers(
    arrays: dict[str, np.ndarray], name: str, shape: tuple[int, ...], *, finite: bool = False
) -> np.ndarray:
    """The array ``name``, which must hold real numbers (or booleans) of ``shape`` (and be finite
    if ``finite``)."""
    a = arrays[name]
    if a.dtype.kind not in "biuf" or a.shape != shape:
        raise ValueError(f"{name} of dtype {a.dtype} and shape {a.shape}, not numbers of {shape}")
    if a.dtype.kind == "b":
        return a
    a = a.astype(float)
    if finite and not np.isfinite(a).all():
        raise ValueError(f"{name} holds non-finite numbers")
    return a


def _history(rows: object, generations: int) -> list[dict]:
    """The history rows, checked: one per generation, each with the history's columns, numbers."""
    if not isinstance(rows, list) or len(rows) != generations:
        raise ValueError(f"a history of {generations} rows expected")
    for row in rows:
        if not isinstance(row, dict) or set(row) != set(HISTORY_COLUMNS):
            raise ValueError(
                f"a history row with the columns {', '.join(HISTORY_COLUMNS)} expected"
            )
        if not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in row.values()
        ):
            raise ValueError("a history row of finite numbers expected")
    return rows


def _rebuild(config: SearchConfig, meta: dict, arrays: dict[str, np.ndarray]) -> SearchState:
    """The state the checkpoint describes: a fresh state of ``config`` whose optimiser is replayed
    through the told log, with the counts, history, best and archive read back."""
    objective = config.objective()
    state = new_state(config, objective)
    opt = state.optimizer
    if meta["optimizer"] != opt.name:
        raise ValueError(f"optimizer {meta['optimizer']!r}, not {opt.name!r}")
    sizes = [int(n) for n in meta["told_sizes"]]
    told = []
    if any(n < 1 for n in sizes):
        raise ValueError("generation sizes must be >= 1")
    if sizes:
        bounds = np.cumsum([0, *sizes])
        n = int(bounds[-1])
        x = _numbers(arrays, "told_x", (n, objective.n_free), finite=True)
        cost = _numbers(arrays, "told_cost", (n,), finite=True)
        objectives = (
            _numbers(arrays, "told_objectives", (n, 2), finite=True)
            if opt.n_objectives > 1
            else None
        )
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            told.append((x[a:b], cost[a:b], None if objectives is None else objectives[a:b]))
    opt.replay(told)
    if opt.result.evaluations != meta["evaluations"]:
        raise ValueError(
            f"{opt.result.evaluations} evaluations replayed, {meta['evaluations']} saved"
        )
    state.generation = int(meta["generation"])
    if state.generation != len(sizes):
        raise ValueError(f"{state.generation} generations, {len(sizes)} told")
    state.history = _history(meta["history"], state.generation)
    state.elapsed_s = float(meta["elapsed_s"])
    if not (math.isfinite(state.elapsed_s) and state.elapsed_s >= 0):
        raise ValueError(f"elapsed time {state.elapsed_s!r}")
    n_gains, n_scenarios = len(objective.cls.names()), len(config.scenarios)
    if sizes:
        names = meta["best_metrics"]
        if not (isinstance(names, list) and names and all(isinstance(m, str) for m in names)):
            raise ValueError("best metric names expected")
        state.best = Evaluation(
            gains=_numbers(arrays, "best_gains", (1, n_gains)),
            cost=_numbers(arrays, "best_cost", (1,)),
            scenario_cost=_numbers(arrays, "best_scenario_cost", (1, n_scenarios)),
            metrics={
                m: _numbers(arrays, f"best_metric_{i}", (1, n_scenarios))
                for i, m in enumerate(names)
            },
            objectives=_numbers(arrays, "best_objectives", (1, 2)),
        )
        if float(state.best.cost[0]) != opt.result.best_cost:
            raise ValueError("the best evaluation saved is not the best candidate replayed")
    if state.archive is not None:
        n = opt.result.evaluations
        widths = {"x": (n, objective.n_free), "gains": (n, n_gains), "objectives": (n, 2)}
        state.archive = {
            k: _numbers(arrays, f"archive_{k}", widths.get(k, (n,))).astype(float)
            for k in state.archive
        }
    return state
