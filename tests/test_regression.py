"""Every figure of the ideal model is pinned: the metrics, trajectories and env returns recorded
by ``tests/data/make_pinned_metrics.py`` before the kernel took named records must come out of
the current code to the last bit."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).with_name("data")
sys.path.insert(0, str(DATA))
import make_pinned_metrics  # noqa: E402

PINNED = json.loads((DATA / "pinned_metrics.json").read_text())


@pytest.fixture(scope="module")
def current() -> dict:
    return make_pinned_metrics.pinned()


def test_the_pinned_set_covers_rollouts_trajectories_and_envs():
    kinds = {key.split("/")[0] for key in PINNED}
    assert kinds == {"rollout", "simulate", "env"}
    assert len(PINNED) == 52


@pytest.mark.parametrize("key", sorted(PINNED))
def test_figure_is_bit_identical_to_the_pinned_one(current, key):
    assert current[key] == PINNED[key]
