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
this format and version, unaltered (checksum), written with the same settings, its log replays
and every value is one a search writes (the checksum is unkeyed, so an altered file can be
re-signed): meta JSON without NaN, Infinity or numbers beyond a float, candidates in [-1, 1],
costs finite and >= 0, best gains inside the search box (frozen ones at their start values) and
those of the best candidate told. Anything else (missing, unreadable, corrupt, truncated,
another format, the pickle ``checkpoint.pkl`` of earlier versions, another version, other
settings, a bad value) is refused with a one-line InputError naming the file and the problem
(a bad value: the entry or field).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from wmr_gym.atomic import write_atomic_bytes

from ..errors import InputError
from ..files.records import NotJSON, parse_json
from .objective import Evaluation, Objective
from .settings import SearchConfig
from .state import HISTORY_COLUMNS, SearchState, new_state

CHECKPOINT = "checkpoint.npz"
LEGACY_CHECKPOINT = "checkpoint.pkl"
CHECKPOINT_FORMAT = "wmr-gym tune checkpoint"
CHECKPOINT_VERSION = 3  # 3: JSON and arrays with a checksum, optimisers replayed (2: a pickle)
MAX_CHECKPOINT_BYTES = 2**31  # far above what the budget cap needs (about 100 B per evaluation)
# How far past a box edge a searched gain may lie, relative to the edge: denormalising +-1 by
# exp(log(low) + ... (log(high) - log(low))) lands within a few ulps of the edge, not on it.
BOX_TOLERANCE = 1e-9


class _BadValue(ValueError):
    """A checkpoint entry that has the right shape but a value no search writes."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


def gains_problem(config: SearchConfig, gains: Mapping[str, float]) -> str | None:
    """What is wrong with a search's best gains ``{name: finite value}`` (every gain of the
    controller), None if nothing: a free gain outside the search box of ``config`` (the
    overrides included), or a frozen gain away from its start value, which it keeps exactly."""
    box = config.box_record()
    for name, value in gains.items():
        if name in config.freeze:
            if value != config.start[name]:
                return f"{name} = {value!r}, but it is frozen at {config.start[name]!r}"
            continue
        low, high = box[name]
        if not low * (1 - BOX_TOLERANCE) <= value <= high * (1 + BOX_TOLERANCE):
            return f"{name} = {value!r} is outside the search box [{low:g}, {high:g}]"
    return None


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
    except _BadValue as exc:
        raise InputError(
            f"--resume: {name} holds a bad {exc.field}: {exc.problem}; not resumed"
        ) from None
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
    # The strict reader: the checksum is unkeyed, so a re-signed meta may hold NaN, Infinity or
    # 1e309 (json.loads takes them all), or nest deep enough to exhaust the stack.
    try:
        meta = parse_json(meta_bytes.decode("utf-8"), f"--resume: {name} meta")
    except (UnicodeDecodeError, NotJSON):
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


def _within(name: str, values: np.ndarray, low: float, high: float = math.inf) -> np.ndarray:
    """``values`` (finite, from :func:`_numbers`) if all lie in [low, high], else _BadValue
    naming the first that does not."""
    outside = (values < low) | (values > high)
    if outside.any():
        value = float(values[outside].flat[0])
        allowed = f">= {low:g}" if high == math.inf else f"in [{low:g}, {high:g}]"
        raise _BadValue(name, f"values must be {allowed}, found {value!r}")
    return values


def _searched_gains(config: SearchConfig, name: str, rows: np.ndarray) -> np.ndarray:
    """``rows`` (P, k) of full gains (finite) if each lies where a search of ``config`` can put
    it (:func:`gains_problem`), else _BadValue naming the first that does not. Vectorised, as
    nsga2's archive holds a row per evaluation."""
    names = list(config.box_record())
    box = np.array(list(config.box_record().values()))
    start = np.array([config.start[n] for n in names])
    frozen = np.array([n in config.freeze for n in names])
    inside = (rows >= box[:, 0] * (1 - BOX_TOLERANCE)) & (rows <= box[:, 1] * (1 + BOX_TOLERANCE))
    good = np.where(frozen, rows == start, inside).all(axis=1)
    if not good.all():
        row = rows[int(np.argmin(good))]
        problem = gains_problem(config, dict(zip(names, (float(v) for v in row), strict=True)))
        raise _BadValue(name, problem or "gains outside the search box")
    return rows


def _told(arrays: dict[str, np.ndarray], sizes: list[int], objective: Objective, n_obj: int):
    """The told log: per generation (x, cost, objectives or None), each checked to be what an
    optimiser asks (x in [-1, 1]) and a cost gives (finite, >= 0)."""
    bounds = np.cumsum([0, *sizes])
    n = int(bounds[-1])
    x = _within("told_x", _numbers(arrays, "told_x", (n, objective.n_free), finite=True), -1, 1)
    cost = _within("told_cost", _numbers(arrays, "told_cost", (n,), finite=True), 0.0)
    objectives = None
    if n_obj > 1:
        objectives = _numbers(arrays, "told_objectives", (n, 2), finite=True)
        objectives = _within("told_objectives", objectives, 0.0)
    return [
        (x[a:b], cost[a:b], None if objectives is None else objectives[a:b])
        for a, b in zip(bounds[:-1], bounds[1:], strict=True)
    ]


def _best(
    config: SearchConfig, objective: Objective, meta: dict, arrays: dict[str, np.ndarray], opt
) -> Evaluation:
    """The best candidate's evaluation, checked: its gains are those of the best candidate
    replayed (so inside the box), its costs finite and >= 0, its metrics >= 0."""
    n_gains, n_scenarios = len(objective.cls.names()), len(config.scenarios)
    names = meta["best_metrics"]
    if not (isinstance(names, list) and names and all(isinstance(m, str) for m in names)):
        raise ValueError("best metric names expected")
    gains = _numbers(arrays, "best_gains", (1, n_gains), finite=True)
    _searched_gains(config, "best_gains", gains)
    # rtol: the replayed gains are computed again, on a batch of one instead of a generation
    if not np.allclose(gains, objective.gains(opt.result.best_x), rtol=BOX_TOLERANCE, atol=0.0):
        raise _BadValue("best_gains", "they are not the gains of the best candidate told")
    metrics = {}
    for i, m in enumerate(names):
        values = _numbers(arrays, f"best_metric_{i}", (1, n_scenarios))
        # A diverged run may carry an infinite metric (scenario_metrics shows it as None); NaN
        # or a negative value is no metric (every one is a time, an integral or a magnitude).
        if values.dtype.kind == "f" and not (values >= 0).all():
            raise _BadValue(f"best_metric_{i} ({m})", "values must be >= 0")
        metrics[m] = values
    cost = _within("best_cost", _numbers(arrays, "best_cost", (1,), finite=True), 0.0)
    scenario_cost = _numbers(arrays, "best_scenario_cost", (1, n_scenarios), finite=True)
    objectives = _numbers(arrays, "best_objectives", (1, 2), finite=True)
    return Evaluation(
        gains=gains,
        cost=cost,
        scenario_cost=_within("best_scenario_cost", scenario_cost, 0.0),
        metrics=metrics,
        objectives=_within("best_objectives", objectives, 0.0),
    )


def _archive(
    config: SearchConfig, objective: Objective, arrays: dict[str, np.ndarray], keys, n: int
) -> dict:
    """nsga2's archive of ``n`` candidates, each entry checked like the told log and the best."""
    n_gains = len(objective.cls.names())
    widths = {"x": (n, objective.n_free), "gains": (n, n_gains), "objectives": (n, 2)}
    archive = {}
    for k in keys:
        values = _numbers(arrays, f"archive_{k}", widths.get(k, (n,)), finite=True)
        if k == "x":
            values = _within("archive_x", values, -1, 1)
        elif k == "gains":
            values = _searched_gains(config, "archive_gains", values)
        else:
            values = _within(f"archive_{k}", values, 0.0)
        archive[k] = values.astype(float)
    return archive


def _rebuild(config: SearchConfig, meta: dict, arrays: dict[str, np.ndarray]) -> SearchState:
    """The state the checkpoint describes: a fresh state of ``config`` whose optimiser is replayed
    through the told log, with the counts, history, best and archive read back. The checksum is
    unkeyed (anyone can re-sign an altered file), so every value is checked, not only the digest."""
    objective = config.objective()
    state = new_state(config, objective)
    opt = state.optimizer
    if meta["optimizer"] != opt.name:
        raise ValueError(f"optimizer {meta['optimizer']!r}, not {opt.name!r}")
    sizes = [int(n) for n in meta["told_sizes"]]
    if any(n < 1 for n in sizes):
        raise ValueError("generation sizes must be >= 1")
    opt.replay(_told(arrays, sizes, objective, opt.n_objectives) if sizes else [])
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
    if sizes:
        state.best = _best(config, objective, meta, arrays, opt)
        if float(state.best.cost[0]) != opt.result.best_cost:
            raise ValueError("the best evaluation saved is not the best candidate replayed")
    if state.archive is not None:
        state.archive = _archive(
            config, objective, arrays, list(state.archive), opt.result.evaluations
        )
    return state
