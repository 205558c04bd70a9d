"""The search checkpoint ``checkpoint.bin``: data only, never code, appended to after every
generation so that writing it costs the same at generation 5,000 as at generation 1.

Format version 4, a sequence of records, each an 8-byte little-endian length and then that many
bytes of an uncompressed ``numpy.savez`` archive, read back with ``allow_pickle=False``. Every
record holds:

- ``meta``: UTF-8 JSON (no NaN or Infinity);
- ``sha256``: the SHA-256 (hex) of the previous record's ``sha256``, this record's meta JSON bytes
  and each other array's name, dtype, shape and bytes in name order (:func:`checkpoint_digest`);
  chained so, the last record's digest covers the whole file, and a record altered, removed
  from the middle or moved fails the check;
- the arrays below.

Record 0, the header: the format name, the version and the settings the search was run with.
Every later record: one generation (or, written for a state never written before, every
generation so far), with their ``told_sizes`` and ``history`` rows in meta, their candidates
told, ``told_x``, ``told_cost`` (and ``told_objectives`` for nsga2), and nsga2's archive rows
``archive_*``; and the state after them, of constant size: the generation and evaluation counts,
the wall time so far, the optimiser's name and best cost, and, if the best changed in these
generations, ``best_*``, the best candidate's :class:`~tune.search.objective.Evaluation`
(metric names in ``best_metrics``; the latest record holding them is the best's). pycma's and
pymoo's states are not written out: :meth:`Optimizer.replay` rebuilds them bit for bit from the
seed and the told log.

A fresh search writes the header and its first generation at once, atomically; each later
generation appends one record at the end the writer knows (:class:`CheckpointWriter`, kept on
the state), so nothing written before is read or rewritten. A crash or ``kill -9`` in the
middle of an append leaves a last record shorter than its length says (or zeros, after a power
cut): ``--resume`` continues from the record before it (``state.checkpoint.dropped`` counts the
bytes left out, and the command line says so on a warning line) and the next append cuts them
off; a file cut at a record's end is a checkpoint of fewer generations, which nothing can tell
apart. Appends are not fsynced, as no output is (:mod:`wmr_gym.atomic`).

``--resume`` loads a checkpoint only if it is of this format and version, unaltered (checksum),
written with the same settings, its log replays and every value is one a search writes (the
checksum is unkeyed, so an altered file can be re-signed): meta JSON without NaN, Infinity or
numbers beyond a float, candidates in [-1, 1], costs finite and >= 0, best gains inside the
search box (frozen ones at their start values) and those of the best candidate told. Anything
else (missing, unreadable, corrupt, truncated before its first generation ends, another format,
a checkpoint of an earlier version: ``checkpoint.npz`` of version 3 or the pickle
``checkpoint.pkl``, never read; another version, other settings, a bad value) is refused with a
one-line InputError naming the file and the problem (a bad value: the entry or field).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wmr_gym.atomic import write_atomic_bytes

from ..errors import InputError
from ..files.records import NotJSON, parse_json
from .objective import Evaluation, Objective
from .settings import SearchConfig
from .state import HISTORY_COLUMNS, Archive, SearchState, new_state

CHECKPOINT = "checkpoint.bin"
# Checkpoints of earlier versions, by name, with what they are: never read (a pickle can run
# code), refused on --resume, counted as a checkpoint a fresh run needs --overwrite for, and
# removed by it.
EARLIER_CHECKPOINTS = {
    "checkpoint.npz": "a checkpoint of an earlier version (3)",
    "checkpoint.pkl": "a pickle checkpoint of an earlier version (unpickling can run code)",
}
CHECKPOINT_NAMES = (CHECKPOINT, *EARLIER_CHECKPOINTS)
CHECKPOINT_FORMAT = "wmr-gym tune checkpoint"
# 4: records appended per generation; 3: one archive rewritten per generation; 2: a pickle
CHECKPOINT_VERSION = 4
LENGTH_BYTES = 8  # each record's length prefix, little-endian
MAX_CHECKPOINT_BYTES = 2**31  # far above what the budget cap needs (see docs/reliability.md)
# How far past a box edge a searched gain may lie, relative to the edge: denormalising +-1 by
# exp(log(low) + ... (log(high) - log(low))) lands within a few ulps of the edge, not on it.
BOX_TOLERANCE = 1e-9
# The entries a record holds a row of per candidate of its generations: concatenated on loading.
_LOG_ENTRIES = (
    "told_x",
    "told_cost",
    "told_objectives",
    "archive_x",
    "archive_gains",
    "archive_objectives",
    "archive_cost",
)


@dataclass
class CheckpointWriter:
    """Where a search's checkpoint file ends, so that the next generation is appended there
    without reading or rewriting anything before it.

    Attributes:
        path: the file.
        file_id: its ``(st_dev, st_ino)``: a file replaced or removed since is written whole again.
        end: where its last complete record ends [bytes].
        digest: that record's ``sha256``, on which the next record's is chained.
        generation: generations the file holds.
        evaluations: candidates the file holds.
        best_cost: the best cost of its latest record of the best candidate's scores (a record
            holds them only if the best changed, since they outweigh a generation's log).
        dropped: bytes after ``end`` when the file was loaded (a record cut short by a crash),
            which the next append cuts off.
    """

    path: Path
    file_id: tuple[int, int]
    end: int
    digest: str
    generation: int
    evaluations: int
    best_cost: float
    dropped: int = 0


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


def checkpoint_digest(meta: bytes, arrays: dict[str, np.ndarray], previous: str = "") -> str:
    """The ``sha256`` entry of a record whose meta JSON is ``meta``, whose other arrays (but
    ``meta`` and ``sha256``) are ``arrays`` and whose predecessor's ``sha256`` is ``previous``
    (the header has none: "")."""
    h = hashlib.sha256(previous.encode("ascii", "replace"))
    h.update(meta)
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"\0{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def frame_record(payload: bytes) -> bytes:
    """A record as the file holds it: its length, then ``payload``."""
    return len(payload).to_bytes(LENGTH_BYTES, "little") + payload


def _signed(meta_bytes: bytes, arrays: dict[str, np.ndarray], previous: str) -> tuple[bytes, str]:
    """The framed record of ``meta_bytes`` and ``arrays``, chained on ``previous``, and its
    digest."""
    digest = checkpoint_digest(meta_bytes, arrays, previous)
    buffer = io.BytesIO()
    np.savez(
        buffer,
        meta=np.frombuffer(meta_bytes, dtype=np.uint8),
        sha256=np.frombuffer(digest.encode(), dtype=np.uint8),
        **arrays,
    )
    return frame_record(buffer.getvalue()), digest


def _record(meta: dict, arrays: dict[str, np.ndarray], previous: str) -> tuple[bytes, str]:
    return _signed(json.dumps(meta, allow_nan=False, sort_keys=True).encode(), arrays, previous)


def read_records(data: bytes) -> list[dict[str, np.ndarray]]:
    """Every complete record of a checkpoint file's bytes ``data``, each ``{entry: array}`` with
    its ``meta`` and ``sha256``, unchecked: for tests and tools that edit a checkpoint
    (:func:`records_bytes` signs it again). numpy's or zipfile's exception if a record is no
    npz archive."""
    records = []
    for payload in _frames(data)[0]:
        with np.load(io.BytesIO(payload), allow_pickle=False) as npz:
            records.append({k: npz[k] for k in npz.files})
    return records


def records_bytes(records: Iterable[Mapping[str, np.ndarray]]) -> bytes:
    """A checkpoint file of ``records`` (as :func:`read_records` gives them: each with a
    ``meta`` of JSON bytes), each signed again, chained in this order."""
    out, digest = [], ""
    for record in records:
        arrays = {k: np.asarray(v) for k, v in record.items() if k not in ("meta", "sha256")}
        data, digest = _signed(np.asarray(record["meta"]).tobytes(), arrays, digest)
        out.append(data)
    return b"".join(out)


def _header(config: SearchConfig) -> dict:
    return {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "settings": config.settings(),
    }


def _generations(
    state: SearchState, generation: int, evaluations: int, best: bool = True
) -> tuple[dict, dict[str, np.ndarray]]:
    """The meta and arrays of the record of ``state``'s generations after the first
    ``generation`` (which hold ``evaluations`` candidates): their told log, history rows and
    archive rows, and the state after them, the best candidate's scores if ``best``."""
    opt = state.optimizer
    told = opt.told[generation:]
    arrays = {
        "told_x": np.concatenate([x for x, _, _ in told]),
        "told_cost": np.concatenate([c for _, c, _ in told]),
    }
    if opt.n_objectives > 1:
        arrays["told_objectives"] = np.concatenate([o for _, _, o in told])
    metric_names = []
    if best and state.best is not None:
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
            {
                f"archive_{k}": np.asarray(v, dtype=float)[evaluations:]
                for k, v in state.archive.items()
            }
        )
    meta = {
        "generation": state.generation,
        "told_sizes": [len(x) for x, _, _ in told],
        "history": state.history[generation:],
        "elapsed_s": state.elapsed_s,
        "optimizer": opt.name,
        "evaluations": opt.result.evaluations,
        "best_cost": opt.result.best_cost if state.best is not None else None,
    }
    if best:
        meta["best_metrics"] = metric_names
    return meta, arrays


def checkpoint_bytes(config: SearchConfig, state: SearchState) -> bytes:
    """The checkpoint file's bytes for ``state`` (after its first generation) of a search with
    ``config``, written at once: the header and one record of every generation."""
    return _whole(config, state)[0]


def _whole(config: SearchConfig, state: SearchState) -> tuple[bytes, str]:
    header, digest = _record(_header(config), {}, "")
    generations, digest = _record(*_generations(state, 0, 0), digest)
    return header + generations, digest


def save_checkpoint(out: str | os.PathLike, config: SearchConfig, state: SearchState) -> None:
    """Bring ``out``'s checkpoint up to ``state``: append its generations since the last write,
    or, for a state never written there, write the file whole, atomically.

    ValueError before the first generation (a checkpoint holds at least one); OSError naming the
    file if it cannot be written (an append cut short is a torn record, which a resume drops).
    """
    if state.generation < 1:
        raise ValueError("a checkpoint is written after a generation, not before the first")
    path = checkpoint_path(out)
    writer = state.checkpoint
    if (
        isinstance(writer, CheckpointWriter)
        and writer.path == path
        and writer.generation <= state.generation
        and writer.evaluations <= state.evaluations
    ):
        if writer.generation == state.generation or _append(writer, state):
            return
    data, digest = _whole(config, state)
    write_atomic_bytes(path, data)
    # A checkpoint of an earlier version in the folder is superseded (a fresh run into a folder
    # holding one needs --overwrite); leaving it would make the folder look resumable from it.
    for name in EARLIER_CHECKPOINTS:
        (Path(out) / name).unlink(missing_ok=True)
    st = os.stat(path)
    state.checkpoint = CheckpointWriter(
        path,
        (st.st_dev, st.st_ino),
        len(data),
        digest,
        state.generation,
        state.evaluations,
        state.best_cost,
    )


def _append(writer: CheckpointWriter, state: SearchState) -> bool:
    """Append ``state``'s generations since ``writer``'s last to its file; False (nothing
    written) if the file is no longer the one it wrote."""
    # O_NONBLOCK: a FIFO put in the file's place fails at once instead of waiting for a reader
    # (and is then refused by the whole write); a regular file ignores it.
    flags = os.O_WRONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(writer.path, flags)
    except OSError:
        return False
    try:
        st = os.fstat(fd)
        if (st.st_dev, st.st_ino) != writer.file_id or st.st_size < writer.end:
            return False
        # the best improves ever more rarely as a search goes on: its scores are written only
        # when it has, and a loader takes the latest
        best = state.best_cost != writer.best_cost
        meta, arrays = _generations(state, writer.generation, writer.evaluations, best)
        data, digest = _record(meta, arrays, writer.digest)
        try:
            if st.st_size > writer.end:  # a record torn by a crash: the resumed run's tail
                os.ftruncate(fd, writer.end)
            # One pwrite (but for a short write): an interrupt, raised between bytecodes, lands
            # before or after it, so only a crash or a full disk can leave the record torn,
            # which a resume drops; one that lands before the writer is updated leaves a record
            # the next append cuts off and writes again.
            offset, view = writer.end, memoryview(data)
            while view:
                n = os.pwrite(fd, view, offset)
                offset, view = offset + n, view[n:]
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror or str(exc), os.fspath(writer.path)) from None
    finally:
        os.close(fd)
    writer.end += len(data)
    writer.digest = digest
    writer.generation, writer.evaluations = state.generation, state.evaluations
    writer.best_cost = state.best_cost
    writer.dropped = 0
    return True


def load_checkpoint(out: str | os.PathLike, config: SearchConfig) -> SearchState:
    """The state in ``out``'s checkpoint, with the writer that appends to it
    (``state.checkpoint``; its ``dropped`` counts the bytes of a torn last record left out);
    InputError if it cannot be resumed with ``config``. The file is not changed."""
    path = checkpoint_path(out)
    name = repr(os.fspath(path))
    if not path.exists() and not path.is_symlink():
        for earlier, what in EARLIER_CHECKPOINTS.items():
            legacy = Path(out) / earlier
            if legacy.exists():
                raise InputError(
                    f"--resume: {os.fspath(legacy)!r} is {what}, which this tuner does not "
                    f"read (it reads version {CHECKPOINT_VERSION}); run again without --resume"
                )
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_CHECKPOINT_BYTES + 1)
            st = os.fstat(f.fileno())
    except FileNotFoundError:
        raise InputError(f"--resume: no checkpoint {name}") from None
    except OSError as exc:
        raise InputError(f"--resume: cannot read checkpoint {name}: {exc.strerror}") from None
    if len(data) > MAX_CHECKPOINT_BYTES:
        raise InputError(f"--resume: {name} is larger than any checkpoint ({len(data)} bytes)")
    payloads, end = _frames(data)
    if not payloads:
        raise InputError(
            f"--resume: {name} is corrupt or truncated, not a readable checkpoint "
            "(no complete record)"
        )
    metas, records, digest = [], [], ""
    for k, payload in enumerate(payloads):
        arrays = _read_arrays(payload, name, k)
        meta, digest = _read_meta(arrays, name, k, digest)
        metas.append(meta)
        records.append(arrays)
    header = metas[0]
    if not isinstance(header, dict) or header.get("format") != CHECKPOINT_FORMAT:
        raise InputError(f"--resume: {name} is not a tune checkpoint (format {_field(header)})")
    if header.get("version") != CHECKPOINT_VERSION:
        raise InputError(
            f"--resume: {name} is a version {header.get('version')!r} checkpoint; this tuner "
            f"reads version {CHECKPOINT_VERSION}; run again without --resume"
        )
    saved, now = header.get("settings"), config.settings()
    if not isinstance(saved, dict):
        raise InputError(f"--resume: {name} is not a tune checkpoint (no settings)")
    differ = [k for k in sorted(set(saved) | set(now)) if saved.get(k) != now.get(k)]
    if differ:
        raise InputError(
            f"--resume: the checkpoint {name} was written with other settings "
            f"({', '.join(f'{k}: {saved.get(k)!r} there, {now.get(k)!r} now' for k in differ)}); "
            "resume with the same options"
        )
    # The header and the first generation are written at once, atomically: a file that ends
    # before them is damaged, not torn by a crash.
    if len(payloads) < 2:
        raise InputError(
            f"--resume: {name} is corrupt or truncated, not a readable checkpoint "
            "(a header but no complete record of a generation)"
        )
    try:
        state = _rebuild(config, *_assemble(metas[1:], records[1:]))
    except _BadValue as exc:
        raise InputError(
            f"--resume: {name} holds a bad {exc.field}: {exc.problem}; not resumed"
        ) from None
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise InputError(
            f"--resume: {name} does not rebuild a search with these settings "
            f"({type(exc).__name__}: {' '.join(str(exc).split())[:200]})"
        ) from None
    state.checkpoint = CheckpointWriter(
        path,
        (st.st_dev, st.st_ino),
        end,
        digest,
        state.generation,
        state.evaluations,
        state.best_cost,
        dropped=len(data) - end,
    )
    return state


def _frames(data: bytes) -> tuple[list[bytes], int]:
    """The payloads of ``data``'s complete records and where the last of them ends (the length
    of ``data`` unless a last record is torn: shorter than its length says, or zero bytes where
    its length should be, as a file extended but not written before a power cut holds)."""
    payloads, pos, view = [], 0, memoryview(data)
    while len(data) - pos >= LENGTH_BYTES:
        n = int.from_bytes(view[pos : pos + LENGTH_BYTES], "little")
        if n > len(data) - pos - LENGTH_BYTES or (n == 0 and not any(view[pos:])):
            break
        payloads.append(bytes(view[pos + LENGTH_BYTES : pos + LENGTH_BYTES + n]))
        pos += LENGTH_BYTES + n
    return payloads, pos


def _where(k: int) -> str:
    return "" if k == 0 else f" in record {k}"


def _read_arrays(payload: bytes, name: str, k: int) -> dict[str, np.ndarray]:
    try:
        loaded = np.load(io.BytesIO(payload), allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise ValueError("an .npy array, not an npz archive")
        with loaded as npz:
            arrays = {key: npz[key] for key in npz.files}
    # A corrupt or truncated archive can fail in the zip reader, a decompressor, the .npy header
    # parser or the array reader, each with exceptions of its own: every one means bytes that
    # are no checkpoint (none of them runs code from the file: allow_pickle=False).
    except Exception as exc:
        raise InputError(
            f"--resume: {name} is corrupt or truncated, not a readable checkpoint "
            f"({type(exc).__name__}{_where(k)}: "
            f"{' '.join(str(exc).split())[:200] or 'no message'})"
        ) from None
    if not {"meta", "sha256"} <= set(arrays):
        raise InputError(
            f"--resume: {name} is not a tune checkpoint (no meta and sha256 entries{_where(k)})"
        )
    return arrays


def _read_meta(arrays: dict[str, np.ndarray], name: str, k: int, previous: str) -> tuple:
    """Record ``k``'s meta, parsed, and its digest, checked to chain on ``previous``."""
    meta_array, digest = arrays.pop("meta"), arrays.pop("sha256")
    if meta_array.dtype != np.uint8 or digest.dtype != np.uint8 or meta_array.ndim != 1:
        raise InputError(
            f"--resume: {name} is not a tune checkpoint (meta and sha256 not bytes{_where(k)})"
        )
    meta_bytes = meta_array.tobytes()
    digest_text = digest.tobytes().decode("ascii", "replace")
    if checkpoint_digest(meta_bytes, arrays, previous) != digest_text:
        raise InputError(
            f"--resume: {name} fails its checksum at record {k} (altered, damaged or records "
            "out of order); not resumed"
        )
    # The strict reader: the checksum is unkeyed, so a re-signed meta may hold NaN, Infinity or
    # 1e309 (json.loads takes them all), or nest deep enough to exhaust the stack.
    label = f"--resume: {name} meta" if k == 0 else f"--resume: {name} record {k} meta"
    try:
        meta = parse_json(meta_bytes.decode("utf-8"), label)
    except (UnicodeDecodeError, NotJSON):
        raise InputError(
            f"--resume: {name} is not a tune checkpoint (its meta is not JSON{_where(k)})"
        ) from None
    return meta, digest_text


def _field(meta: object) -> str:
    value = meta.get("format") if isinstance(meta, dict) else None
    return repr(value)[:60]


def _assemble(metas: list, records: list[dict[str, np.ndarray]]) -> tuple[dict, dict]:
    """The meta and arrays of the whole search from its generations' records, as one file of
    version 3 held them: the told log, history and archive concatenated, the best candidate's
    scores the latest record's that holds them, the rest the last record's (the state after
    every generation); checked only for shape here, for values by :func:`_rebuild`."""
    sizes: list = []
    history: list = []
    logs: dict[str, list[np.ndarray]] = {}
    for k, (meta, arrays) in enumerate(zip(metas, records, strict=True), 1):
        if not isinstance(meta, dict):
            raise ValueError(f"record {k}'s meta is not an object")
        told, rows = meta["told_sizes"], meta["history"]
        if not (isinstance(told, list) and told and isinstance(rows, list)):
            raise ValueError(f"record {k} holds no generation")
        n = sum(int(size) for size in told)
        for entry in _LOG_ENTRIES:
            if entry in arrays:
                a = arrays[entry]
                if a.ndim == 0 or len(a) != n:
                    raise ValueError(f"record {k}'s {entry} of shape {a.shape}, {n} rows expected")
                logs.setdefault(entry, []).append(a)
        sizes += told
        history += rows
    # an entry some record lacks is missing, for _rebuild to refuse if it needs it
    arrays = {k: np.concatenate(v) for k, v in logs.items() if len(v) == len(records)}
    meta = {**metas[-1], "told_sizes": sizes, "history": history}
    for k in reversed(range(len(records))):
        if any(entry.startswith("best_") for entry in records[k]):
            arrays.update({e: v for e, v in records[k].items() if e.startswith("best_")})
            meta["best_metrics"] = metas[k].get("best_metrics")
            break
    return meta, arrays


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
        state.archive = Archive(
            _archive(config, objective, arrays, list(state.archive), opt.result.evaluations)
        )
    return state
