"""Resuming from a checkpoint that cannot be resumed: missing, unreadable, corrupt, truncated or
foreign (another object, another version, other settings). Each is refused with a CliError whose
one line names the file and the problem; on the command line that is exit status 2 without a
traceback, and the file and the folder are left as they were."""

from __future__ import annotations

import os
import pickle
import re

import numpy as np
import pytest

from tune.checkpoint import CHECKPOINT, CHECKPOINT_VERSION, load_checkpoint
from tune.cli import build_parser, main
from tune.errors import CliError
from tune.tune_command import config_from_args

ARGS = ["tune", "--controller", "backstepping", "--scenario", "paper-origin", "--no-progress"]
CORRUPT = "is corrupt or truncated, not a readable checkpoint"


@pytest.fixture(scope="module")
def checkpoint_bytes(tmp_path_factory) -> bytes:
    """A good checkpoint of a 20-evaluation search with ``ARGS``."""
    out = tmp_path_factory.mktemp("good")
    assert main([*ARGS, "--budget", "20", "--out", str(out)]) == 0
    return (out / CHECKPOINT).read_bytes()


def refused(tmp_path, capsys, data: bytes, message: str, *options: str) -> None:
    """Resuming from ``data`` written as the checkpoint raises CliError with ``message`` (and
    fails on the command line with exit status 2 and that one line), changing nothing."""
    out = tmp_path / "run"
    out.mkdir()
    path = out / CHECKPOINT
    path.write_bytes(data)
    args = [*ARGS, "--budget", "20", *options, "--out", str(out), "--resume"]
    config = config_from_args(build_parser().parse_args(args))
    with pytest.raises(CliError, match=f"^--resume: .*{re.escape(os.fspath(path))}.*"):
        load_checkpoint(out, config)
    with pytest.raises(CliError, match=re.escape(message)):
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


@pytest.mark.parametrize(
    ("seed", "error"),
    [
        (0, "UnpicklingError: invalid load key"),
        (35, "UnicodeDecodeError: 'utf-8' codec can't decode"),
        (38, "OverflowError: BINBYTES exceeds"),
        (73, "ValueError: could not convert string to int"),
    ],
)
def test_garbage_after_a_pickle_header_is_refused_as_corrupt(tmp_path, capsys, seed, error):
    data = pickle.PROTO + bytes([4]) + np.random.default_rng(seed).bytes(2048)
    refused(tmp_path, capsys, data, f"{CORRUPT} ({error}")


@pytest.mark.parametrize("keep", [0.0, 0.1, 0.5, 0.99])
def test_a_truncated_checkpoint_is_refused_as_corrupt(tmp_path, capsys, checkpoint_bytes, keep):
    data = checkpoint_bytes[: int(keep * len(checkpoint_bytes))]
    refused(tmp_path, capsys, data, CORRUPT)


@pytest.mark.parametrize(
    ("data", "error"),
    [
        (b"cno_such_module\nState\n.", "ModuleNotFoundError: No module named 'no_such_module'"),
        (b"ctune.state\nNoSuchState\n.", "AttributeError: Can't get attribute 'NoSuchState'"),
    ],
)
def test_a_pickle_naming_code_this_tuner_lacks_is_refused(tmp_path, capsys, data, error):
    refused(tmp_path, capsys, data, f"{CORRUPT} ({error}")


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        ([1, 2, 3], "is not a tune checkpoint (it holds a list)"),
        ({"version": CHECKPOINT_VERSION}, "is not a tune checkpoint (it holds a dict)"),
        (
            {"version": CHECKPOINT_VERSION, "settings": {}, "state": "a string"},
            "is not a tune checkpoint (no settings and search state)",
        ),
        (
            {"version": 1, "settings": {}, "state": None},
            f"is a version 1 checkpoint; this tuner reads version {CHECKPOINT_VERSION}; "
            "run again without --resume",
        ),
    ],
)
def test_a_foreign_pickle_is_refused(tmp_path, capsys, payload, message):
    refused(tmp_path, capsys, pickle.dumps(payload), message)


def test_a_checkpoint_of_another_version_is_refused(tmp_path, capsys, checkpoint_bytes):
    payload = pickle.loads(checkpoint_bytes)
    payload["version"] = CHECKPOINT_VERSION + 1
    message = f"is a version {CHECKPOINT_VERSION + 1} checkpoint"
    refused(tmp_path, capsys, pickle.dumps(payload), message)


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
    with pytest.raises(CliError, match=r"^--resume: cannot read checkpoint '.*checkpoint\.pkl': "):
        load_checkpoint(out, config_from_args(build_parser().parse_args(args)))
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot read checkpoint" in err
