"""Resuming from a checkpoint that cannot be resumed: missing, unreadable, corrupt, truncated,
altered (checksum), its records removed or reordered, a pickle (never unpickled), of an earlier
version, foreign (another archive, another version, other settings) or wrongly shaped. Each is
refused with a InputError whose one line names the file and the problem; on the command line
that is exit status 2 without a traceback, and the file and the folder are left as they were.

And what the append-only format gives: a record torn by a crash is dropped and the search
resumes from the one before, to the same result as an uninterrupted run; and every generation
appends the same number of bytes, however long the search has run."""

from __future__ import annotations

import io
import json
import os
import pickle
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tune.commands import build_parser, main
from tune.commands.tune import config_from_args
from tune.errors import InputError
from tune.search.checkpoint import (
    CHECKPOINT,
    CHECKPOINT_VERSION,
    EARLIER_CHECKPOINTS,
    checkpoint_digest,
    frame_record,
    load_checkpoint,
    read_records,
    records_bytes,
)
from tune.search.loop import run_search
from tune.search.settings import SearchConfig

ARGS = ["tune", "--controller", "backstepping", "--scenario", "paper-origin", "--no-progress"]
CORRUPT = "is corrupt or truncated, not a readable checkpoint"
CHECKSUM = "fails its checksum at record"


@pytest.fixture(scope="module")
def checkpoint_bytes(tmp_path_factory) -> bytes:
    """A good checkpoint of a 20-evaluation search with ``ARGS``: a header, then a record of
    each of its two generations."""
    out = tmp_path_factory.mktemp("good")
    assert main([*ARGS, "--budget", "20", "--out", str(out)]) == 0
    return (out / CHECKPOINT).read_bytes()


def refused(tmp_path, capsys, data: bytes, message: str, *options: str) -> None:
    """Resuming from ``data`` written as the checkpoint raises InputError with ``message`` (and
    fails on the command line with exit status 2 and that one line), changing nothing."""
    out = tmp_path / "run"
    out.mkdir()
    path = out / CHECKPOINT
    path.write_bytes(data)
    args = [*ARGS, "--budget", "20", *options, "--out", str(out), "--resume"]
    config = config_from_args(build_parser().parse_args(args))
    with pytest.raises(InputError, match=f"^--resume: .*{re.escape(os.fspath(path))}.*"):
        load_checkpoint(out, config)
    with pytest.raises(InputError, match=re.escape(message)):
        load_checkpoint(out, config)
    capsys.readouterr()
    assert main(args) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err
    assert captured.err.startswith("error: --resume: ") and message in captured.err
    assert path.read_bytes() == data
    assert [p.name for p in out.iterdir()] == [CHECKPOINT]


def archive(arrays: dict) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def meta_of(record: dict) -> dict:
    return json.loads(record["meta"].tobytes())


def with_meta(data: bytes, record: int = -1, **changes) -> bytes:
    """The checkpoint with record ``record``'s meta JSON changed and the checksums made right."""
    records = read_records(data)
    meta = meta_of(records[record])
    meta.update(changes)
    records[record]["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    return records_bytes(records)


def with_arrays(data: bytes, record: int, **arrays) -> bytes:
    """The checkpoint with arrays of record ``record`` replaced and the checksums made right."""
    records = read_records(data)
    records[record].update(arrays)
    return records_bytes(records)


def record_ends(data: bytes) -> list[int]:
    """Where each record of ``data`` ends."""
    ends, pos = [], 0
    while pos < len(data):
        pos += 8 + int.from_bytes(data[pos : pos + 8], "little")
        ends.append(pos)
    return ends


def test_a_good_checkpoint_resumes(tmp_path, checkpoint_bytes, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / CHECKPOINT).write_bytes(checkpoint_bytes)
    assert main([*ARGS, "--budget", "20", "--out", str(out), "--resume"]) == 0
    assert "20 evaluations" in capsys.readouterr().out
    assert len(read_records(checkpoint_bytes)) == 3


def test_records_bytes_signs_the_records_read_back_as_they_were(checkpoint_bytes):
    """The helpers tests and tools edit a checkpoint with: unedited, the file loads the same."""
    records = read_records(checkpoint_bytes)
    again = read_records(records_bytes(records))
    assert [sorted(r) for r in again] == [sorted(r) for r in records]
    for a, b in zip(again, records, strict=True):
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])


def test_random_bytes_are_refused_as_corrupt(tmp_path, capsys):
    refused(tmp_path, capsys, np.random.default_rng(0).bytes(4096), CORRUPT)


@pytest.mark.parametrize("keep", [0.0, 0.1, 0.5, 0.99])
def test_a_checkpoint_truncated_before_its_first_generation_ends_is_refused_as_corrupt(
    tmp_path, capsys, checkpoint_bytes, keep
):
    """The header and the first generation are written at once, atomically: a file cut short
    inside them is damaged, not torn by a crash."""
    first = record_ends(checkpoint_bytes)[1]
    refused(tmp_path, capsys, checkpoint_bytes[: int(keep * first)], CORRUPT)


class _Boom:
    def __reduce__(self):
        return (os.system, ("touch PWNED",))


def test_a_pickle_is_never_unpickled(tmp_path, capsys, monkeypatch):
    """A crafted pickle (as the checkpoint or a record of it, or as the old checkpoint.pkl) runs
    no code."""
    monkeypatch.chdir(tmp_path)
    refused(tmp_path, capsys, pickle.dumps(_Boom()), CORRUPT)
    (tmp_path / "a").mkdir()
    refused(tmp_path / "a", capsys, frame_record(pickle.dumps(_Boom())), CORRUPT)
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.array([_Boom()], dtype=object), sha256=np.zeros(3))
    (tmp_path / "b").mkdir()
    data = frame_record(buffer.getvalue())
    refused(tmp_path / "b", capsys, data, "Object arrays cannot be loaded")
    out = tmp_path / "legacy"
    out.mkdir()
    (out / "checkpoint.pkl").write_bytes(pickle.dumps(_Boom()))
    assert main([*ARGS, "--budget", "20", "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a pickle checkpoint of an earlier version" in err
    assert not (tmp_path / "PWNED").exists()


@pytest.mark.parametrize("name", sorted(EARLIER_CHECKPOINTS))
def test_a_checkpoint_of_an_earlier_version_is_refused_and_a_fresh_run_removes_it(
    tmp_path, capsys, name
):
    out = tmp_path / "run"
    out.mkdir()
    (out / name).write_bytes(archive({"meta": np.frombuffer(b"{}", np.uint8)}))
    assert main([*ARGS, "--budget", "20", "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{name}' is {EARLIER_CHECKPOINTS[name]}" in err
    assert err.rstrip().endswith("run again without --resume")
    assert main([*ARGS, "--budget", "20", "--out", str(out)]) == 2
    assert "holds the checkpoint of an earlier search" in capsys.readouterr().err
    assert main([*ARGS, "--budget", "20", "--out", str(out), "--overwrite"]) == 0
    assert not (out / name).exists() and (out / CHECKPOINT).exists()


def test_a_checkpoint_altered_by_one_byte_fails_its_checksum(tmp_path, capsys, checkpoint_bytes):
    records = read_records(checkpoint_bytes)
    cost = records[2]["told_cost"].copy()
    cost[0] = np.nextafter(cost[0], 0)
    records[2]["told_cost"] = cost
    data = b"".join(frame_record(archive(r)) for r in records)  # the digests left as they were
    refused(tmp_path, capsys, data, f"{CHECKSUM} 2 (altered, damaged or records out of order)")


@pytest.mark.parametrize(
    ("order", "at"),
    [([0, 2], 1), ([0, 2, 1], 1), ([1, 2], 0), ([0, 1, 1, 2], 2)],
    ids=["a record removed", "two records swapped", "the header removed", "a record twice"],
)
def test_records_removed_or_reordered_fail_the_checksum(
    tmp_path, capsys, checkpoint_bytes, order, at
):
    """Each record's digest chains on the one before: the file only verifies in its order."""
    ends = [0, *record_ends(checkpoint_bytes)]
    frames = [checkpoint_bytes[a:b] for a, b in zip(ends[:-1], ends[1:], strict=True)]
    refused(tmp_path, capsys, b"".join(frames[i] for i in order), f"{CHECKSUM} {at} ")


@pytest.mark.parametrize(
    ("arrays", "message"),
    [
        ({"x": np.zeros(3)}, "is not a tune checkpoint (no meta and sha256 entries)"),
        (
            {"meta": np.frombuffer(b"[1, 2]", np.uint8),
             "sha256": np.frombuffer(checkpoint_digest(b"[1, 2]", {}).encode(), np.uint8)},
            "is not a tune checkpoint (format None)",
        ),
        (
            {"meta": np.frombuffer(b"\xff", np.uint8),
             "sha256": np.frombuffer(checkpoint_digest(b"\xff", {}).encode(), np.uint8)},
            "is not a tune checkpoint (its meta is not JSON)",
        ),
    ],
)  # fmt: skip
def test_a_foreign_archive_is_refused(tmp_path, capsys, arrays, message):
    refused(tmp_path, capsys, frame_record(archive(arrays)), message)


def test_a_checkpoint_of_another_version_is_refused(tmp_path, capsys, checkpoint_bytes):
    data = with_meta(checkpoint_bytes, 0, version=CHECKPOINT_VERSION + 1)
    refused(tmp_path, capsys, data, f"is a version {CHECKPOINT_VERSION + 1} checkpoint")


@pytest.mark.parametrize(
    ("record", "changes", "message"),
    [
        (-1, {"told_sizes": [10, 9]}, "does not rebuild a search with these settings"),
        (1, {"told_sizes": []}, "(ValueError: record 1 holds no generation)"),
        (-1, {"generation": "x"}, "does not rebuild a search with these settings (ValueError"),
        (-1, {"optimizer": "ga"}, "(ValueError: optimizer 'ga', not 'cmaes')"),
        (-1, {"evaluations": 30}, "(ValueError: 20 evaluations replayed, 30 saved)"),
        (1, {"history": [{"generation": 1}]}, "(ValueError: a history row with the columns"),
    ],
)
def test_a_wrongly_shaped_payload_is_refused(
    tmp_path, capsys, checkpoint_bytes, record, changes, message
):
    refused(tmp_path, capsys, with_meta(checkpoint_bytes, record, **changes), message)


def test_a_log_that_does_not_replay_is_refused(tmp_path, capsys, checkpoint_bytes):
    told_x = read_records(checkpoint_bytes)[1]["told_x"] * 0.5
    data = with_arrays(checkpoint_bytes, 1, told_x=told_x)
    refused(tmp_path, capsys, data, "generation 1 asked again differs from the one told")


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--seed", "3"], "written with other settings (seed: 0 there, 3 now)"),
        (
            ["--torque-limit", "0.5"],
            "written with other settings (torque_limit: 0.3 there, 0.5 now)",
        ),
    ],
)
def test_a_checkpoint_of_other_settings_is_refused(
    tmp_path, capsys, checkpoint_bytes, options, message
):
    refused(tmp_path, capsys, checkpoint_bytes, message, *options)


def test_a_checkpoint_that_cannot_be_read_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    (out / CHECKPOINT).mkdir(parents=True)  # a folder where the file should be
    args = [*ARGS, "--budget", "20", "--out", str(out), "--resume"]
    with pytest.raises(
        InputError, match=rf"^--resume: cannot read checkpoint '.*{re.escape(CHECKPOINT)}': "
    ):
        load_checkpoint(out, config_from_args(build_parser().parse_args(args)))
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot read checkpoint" in err


# --- the append-only file ------------------------------------------------------------------------


def small(optimizer: str = "cmaes", budget: int = 50) -> SearchConfig:
    return SearchConfig(
        "backstepping", optimizer=optimizer, scenarios=("paper-origin",), budget=budget, popsize=10
    )


def timeless(history: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k != "wall_time_s"} for row in history]


@pytest.mark.parametrize("optimizer", ["cmaes", "nsga2"])
@pytest.mark.parametrize("tail", ["cut", "zeros"])
def test_a_torn_last_record_resumes_from_the_one_before_to_the_same_result(
    tmp_path, optimizer, tail
):
    """A crash in the middle of an append leaves the last record shorter than its length says
    (or, after a power cut, zeros where it should be): the search resumes from the generation
    before it, the next append cuts the torn bytes off, and the result is the uninterrupted
    run's, bit for bit."""
    config = small(optimizer)
    whole = run_search(config, tmp_path / "whole", progress=False)
    out = tmp_path / "part"
    run_search(config, out, progress=False, should_stop=lambda s: s.generation == 3)
    path = out / CHECKPOINT
    data = path.read_bytes()
    ends = record_ends(data)
    assert len(ends) == 4  # the header and one record per generation
    torn = data[: ends[2] + (ends[3] - ends[2]) // 2]
    if tail == "zeros":
        torn = data[: ends[2]] + bytes(ends[3] - ends[2] - 5)
    path.write_bytes(torn)
    state = load_checkpoint(out, config)
    assert path.read_bytes() == torn  # loading changes nothing
    assert (state.generation, state.evaluations) == (2, 20)
    assert state.checkpoint.dropped == len(torn) - ends[2]
    resumed = run_search(config, out, resume=True, progress=False)
    assert resumed.status == "complete" and resumed.state.generation == 5
    assert resumed.best_gains == whole.best_gains
    assert timeless(resumed.state.history) == timeless(whole.state.history)
    final = path.read_bytes()
    assert final[: ends[2]] == data[: ends[2]]  # the records before were not rewritten
    assert len(read_records(final)) == 6 and record_ends(final)[-1] == len(final)
    again = load_checkpoint(out, config)
    assert (again.generation, again.checkpoint.dropped) == (5, 0)
    np.testing.assert_array_equal(again.best_x, whole.state.best_x)
    if optimizer == "nsga2":
        for key, values in whole.state.archive.items():
            np.testing.assert_array_equal(again.archive[key], values)
        assert (out / "pareto.csv").read_text() == (tmp_path / "whole" / "pareto.csv").read_text()


def test_the_command_line_says_a_torn_record_was_dropped(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*ARGS, "--budget", "30", "--out", str(out)]) == 0
    path = out / CHECKPOINT
    data = path.read_bytes()
    path.write_bytes(data[:-100])
    capsys.readouterr()
    assert main([*ARGS, "--budget", "30", "--out", str(out), "--resume"]) == 0
    warning = [line for line in capsys.readouterr().err.splitlines() if "cut short" in line]
    assert len(warning) == 1 and warning[0].startswith("warning: the checkpoint ")
    assert "resuming from generation 2" in warning[0]
    assert load_checkpoint(out, small(budget=30)).generation == 3


def test_every_generation_appends_the_same_number_of_bytes(tmp_path):
    """The constant cost per generation: the bytes a generation appends do not grow with the
    search (a generation that improves the best also records its scores, a constant more)."""
    path = tmp_path / "run" / CHECKPOINT
    sizes, improved = [], []

    def watch(state) -> bool:
        sizes.append(path.stat().st_size)
        rows = state.history
        improved.append(len(rows) > 1 and rows[-1]["best_cost"] < rows[-2]["best_cost"])
        return False

    run_search(small("random", 400), tmp_path / "run", progress=False, should_stop=watch)
    appended = {g: sizes[g - 1] - sizes[g - 2] for g in range(2, len(sizes) + 1)}
    for better in (False, True):
        grown = [n for g, n in appended.items() if improved[g - 1] == better]
        assert not grown or max(grown) - min(grown) <= 32, (better, grown)
    plain = [g for g in appended if not improved[g - 1]]
    assert min(plain) <= 5 and max(plain) >= 35


def test_a_checkpoint_replaced_while_the_search_runs_is_written_whole_again(tmp_path):
    out = tmp_path / "run"

    def remove(state) -> bool:
        if state.generation == 2:
            (out / CHECKPOINT).unlink()
        return False

    run_search(small(), out, progress=False, should_stop=remove)
    state = load_checkpoint(out, small())
    assert state.generation == 5 and len(read_records((out / CHECKPOINT).read_bytes())) == 4


# --- any damage: resumed or refused on one line --------------------------------------------------

_GOOD: dict = {}


def good_checkpoint(tmp_path_factory) -> bytes:
    if "data" not in _GOOD:
        out = tmp_path_factory.mktemp("fuzz-good")
        assert main([*ARGS, "--budget", "20", "--out", str(out)]) == 0
        _GOOD["data"] = (out / CHECKPOINT).read_bytes()
    return _GOOD["data"]


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner),
    max_leaves=6,
)
ARRAYS = st.sampled_from(
    [np.zeros(0), np.zeros((3, 2)), np.array(["a", "b"]), np.array([np.nan]), np.ones((2, 5)),
     np.array([True]), np.zeros((10, 5)) + 2.0, np.arange(10), np.float64(1.0)]
)  # fmt: skip


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_any_checkpoint_resumes_or_is_refused_on_one_line(tmp_path_factory, capsys, data):
    """Bytes flipped or cut, or any field or array of any record replaced with the checksums
    made right again: loading gives a state (of both generations, or of the first if the second
    record is cut short) or a one-line InputError, never another exception."""
    good = good_checkpoint(tmp_path_factory)
    how = data.draw(st.sampled_from(["bytes", "meta", "array"]))
    records = read_records(good)
    k = data.draw(st.integers(0, len(records) - 1))
    if how == "bytes":
        raw = bytearray(good)
        for _ in range(data.draw(st.integers(1, 4))):
            raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
        blob = bytes(raw[: data.draw(st.integers(0, len(raw)))])
    elif how == "meta":
        meta = meta_of(records[k])
        key = data.draw(st.sampled_from(sorted(meta)))
        blob = with_meta(good, k, **{key: data.draw(JSON_VALUES)})
    else:
        name = data.draw(st.sampled_from(sorted(set(records[k]) - {"meta", "sha256"} or {"x"})))
        blob = with_arrays(good, k, **{name: data.draw(ARRAYS)})
    out = tmp_path_factory.mktemp("fuzz")
    (out / CHECKPOINT).write_bytes(blob)
    args = [*ARGS, "--budget", "20", "--out", str(out), "--resume"]
    config = config_from_args(build_parser().parse_args(args))
    try:
        state = load_checkpoint(out, config)
    except InputError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("--resume: ")
    else:
        assert (state.generation, state.evaluations) in ((2, 20), (1, 10))
