"""Resuming from a checkpoint that cannot be resumed: missing, unreadable, corrupt, truncated,
altered (checksum), a pickle (never unpickled), foreign (another archive, another version, other
settings) or wrongly shaped. Each is refused with a InputError whose
one line names the file and the problem; on the command line that is exit status 2 without a
traceback, and the file and the folder are left as they were."""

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
    checkpoint_digest,
    load_checkpoint,
)

ARGS = ["tune", "--controller", "backstepping", "--scenario", "paper-origin", "--no-progress"]
CORRUPT = "is corrupt or truncated, not a readable checkpoint"


@pytest.fixture(scope="module")
def checkpoint_bytes(tmp_path_factory) -> bytes:
    """A good checkpoint of a 20-evaluation search with ``ARGS``."""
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


def test_a_good_checkpoint_resumes(tmp_path, checkpoint_bytes, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / CHECKPOINT).write_bytes(checkpoint_bytes)
    assert main([*ARGS, "--budget", "20", "--out", str(out), "--resume"]) == 0
    assert "20 evaluations" in capsys.readouterr().out


def test_random_bytes_are_refused_as_corrupt(tmp_path, capsys):
    refused(tmp_path, capsys, np.random.default_rng(0).bytes(4096), CORRUPT)


@pytest.mark.parametrize("keep", [0.0, 0.1, 0.5, 0.99])
def test_a_truncated_checkpoint_is_refused_as_corrupt(tmp_path, capsys, checkpoint_bytes, keep):
    data = checkpoint_bytes[: int(keep * len(checkpoint_bytes))]
    refused(tmp_path, capsys, data, CORRUPT)


class _Boom:
    def __reduce__(self):
        return (os.system, ("touch PWNED",))


def test_a_pickle_is_never_unpickled(tmp_path, capsys, monkeypatch):
    """A crafted pickle (as checkpoint.npz, or as the old checkpoint.pkl) runs no code."""
    monkeypatch.chdir(tmp_path)
    refused(tmp_path, capsys, pickle.dumps(_Boom()), CORRUPT)
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.array([_Boom()], dtype=object), sha256=np.zeros(3))
    (tmp_path / "b").mkdir()
    refused(tmp_path / "b", capsys, buffer.getvalue(), "Object arrays cannot be loaded")
    out = tmp_path / "legacy"
    out.mkdir()
    (out / "checkpoint.pkl").write_bytes(pickle.dumps(_Boom()))
    assert main([*ARGS, "--budget", "20", "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a pickle checkpoint of an earlier version" in err
    assert not (tmp_path / "PWNED").exists()


def archive(arrays: dict) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def entries(data: bytes) -> dict:
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def with_meta(data: bytes, **changes) -> bytes:
    """The checkpoint with its meta JSON changed and its checksum made right again."""
    arrays = entries(data)
    meta = json.loads(arrays.pop("meta").tobytes())
    meta.update(changes)
    meta_bytes = json.dumps(meta).encode()
    arrays.pop("sha256")
    digest = checkpoint_digest(meta_bytes, arrays)
    arrays["meta"] = np.frombuffer(meta_bytes, np.uint8)
    arrays["sha256"] = np.frombuffer(digest.encode(), np.uint8)
    return archive(arrays)


def test_a_checkpoint_altered_by_one_byte_fails_its_checksum(tmp_path, capsys, checkpoint_bytes):
    arrays = entries(checkpoint_bytes)
    arrays["told_cost"] = arrays["told_cost"].copy()
    arrays["told_cost"][0] = np.nextafter(arrays["told_cost"][0], 0)
    refused(tmp_path, capsys, archive(arrays), "fails its checksum (altered or damaged)")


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
    refused(tmp_path, capsys, archive(arrays), message)


def test_a_checkpoint_of_another_version_is_refused(tmp_path, capsys, checkpoint_bytes):
    data = with_meta(checkpoint_bytes, version=CHECKPOINT_VERSION + 1)
    refused(tmp_path, capsys, data, f"is a version {CHECKPOINT_VERSION + 1} checkpoint")


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"told_sizes": [10, 9]}, "does not rebuild a search with these settings"),
        ({"generation": "x"}, "does not rebuild a search with these settings (ValueError"),
        ({"optimizer": "ga"}, "(ValueError: optimizer 'ga', not 'cmaes')"),
        ({"evaluations": 30}, "(ValueError: 20 evaluations replayed, 30 saved)"),
    ],
)
def test_a_wrongly_shaped_payload_is_refused(tmp_path, capsys, checkpoint_bytes, changes, message):
    refused(tmp_path, capsys, with_meta(checkpoint_bytes, **changes), message)


def test_a_log_that_does_not_replay_is_refused(tmp_path, capsys, checkpoint_bytes):
    arrays = entries(checkpoint_bytes)
    meta = arrays.pop("meta").tobytes()
    arrays.pop("sha256")
    arrays["told_x"] = arrays["told_x"] * 0.5
    arrays["meta"] = np.frombuffer(meta, np.uint8)
    arrays["sha256"] = np.frombuffer(
        checkpoint_digest(meta, {k: v for k, v in arrays.items() if k != "meta"}).encode(), np.uint8
    )
    refused(tmp_path, capsys, archive(arrays), "generation 1 asked again differs from the one told")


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
        InputError, match=r"^--resume: cannot read checkpoint '.*checkpoint\.npz': "
    ):
        load_checkpoint(out, config_from_args(build_parser().parse_args(args)))
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot read checkpoint" in err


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
     np.array([True]), np.zeros((20, 5)) + 2.0, np.arange(20)]
)  # fmt: skip


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_any_checkpoint_resumes_or_is_refused_on_one_line(tmp_path_factory, capsys, data):
    """Bytes flipped or cut, or any field or array replaced with its checksum made right again:
    loading gives a state or a one-line InputError, never another exception."""
    good = good_checkpoint(tmp_path_factory)
    how = data.draw(st.sampled_from(["bytes", "meta", "array"]))
    if how == "bytes":
        raw = bytearray(good)
        for _ in range(data.draw(st.integers(1, 4))):
            raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
        blob = bytes(raw[: data.draw(st.integers(0, len(raw)))])
    elif how == "meta":
        meta = json.loads(entries(good)["meta"].tobytes())
        key = data.draw(st.sampled_from(sorted(meta)))
        blob = with_meta(good, **{key: data.draw(JSON_VALUES)})
    else:
        arrays = entries(good)
        meta_bytes = arrays.pop("meta").tobytes()
        arrays.pop("sha256")
        arrays[data.draw(st.sampled_from(sorted(arrays)))] = data.draw(ARRAYS)
        arrays["meta"] = np.frombuffer(meta_bytes, np.uint8)
        digest = checkpoint_digest(meta_bytes, {k: v for k, v in arrays.items() if k != "meta"})
        arrays["sha256"] = np.frombuffer(digest.encode(), np.uint8)
        blob = archive(arrays)
    out = tmp_path_factory.mktemp("fuzz")
    (out / CHECKPOINT).write_bytes(blob)
    args = [*ARGS, "--budget", "20", "--out", str(out), "--resume"]
    config = config_from_args(build_parser().parse_args(args))
    try:
        state = load_checkpoint(out, config)
    except InputError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("--resume: ")
    else:
        assert state.generation == 2 and state.evaluations == 20
