"""wmr_gym.background: a function in a child process, its result or its exception back, and a
kill that ends it at once (the bounds' Ctrl-C and their parallel 2N check stand on these)."""

from __future__ import annotations

import math
import os
import signal
import sys
import time
from pathlib import Path

import pytest

from wmr_gym.background import Background, call


def test_the_child_s_result_comes_back():
    assert call(math.hypot, 3.0, 4.0) == 5.0
    assert call(sorted, [3, 1, 2], reverse=True) == [3, 2, 1]


def test_the_child_s_exception_is_raised_in_the_parent():
    with pytest.raises(ValueError, match="invalid literal for int"):
        call(int, "not a number")


def test_kill_ends_a_running_child_at_once_and_twice_is_harmless():
    child = Background(time.sleep, 60.0)
    begun = time.monotonic()
    child.kill()
    assert time.monotonic() - begun < 5.0
    child.kill()
    assert child.exitcode is not None and child.exitcode != 0


def _start_grandchild_then_sleep(pid_file: str, seconds: float) -> None:
    """In a child: start a sleeping child of its own, write that one's pid, and sleep."""
    grandchild = Background(time.sleep, seconds)
    Path(pid_file).write_text(str(grandchild.pid))
    time.sleep(seconds)


def _alive(pid: int) -> bool:
    """Running, not a zombie waiting for a reaper (an orphan's exit status may never be read)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in status and "\nState:\tX" not in status


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl(PR_SET_PDEATHSIG)")
def test_killing_a_child_also_ends_the_children_it_started(tmp_path):
    pid_file = tmp_path / "grandchild.pid"
    middle = Background(_start_grandchild_then_sleep, str(pid_file), 60.0)
    deadline = time.monotonic() + 60.0
    while not (pid_file.exists() and pid_file.read_text()) and time.monotonic() < deadline:
        time.sleep(0.1)
    pid = int(pid_file.read_text())
    assert _alive(pid)
    middle.kill()
    deadline = time.monotonic() + 5.0
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    if _alive(pid):
        os.kill(pid, signal.SIGKILL)
        raise AssertionError(f"the grandchild {pid} outlived its killed parent")
