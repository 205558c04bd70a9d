"""Every figure of the ideal model is pinned: the metrics, trajectories and env returns recorded
by ``tests/data/make_pinned_metrics.py`` before the kernel took named records must come out of
the current code to the last bit."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from wmr_gym.controllers import gains_class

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


@pytest.mark.parametrize("controller", make_pinned_metrics.CONTROLLERS)
def test_the_pinned_gain_rows_are_the_seeded_draws_within_one_unit_in_the_last_place(controller):
    """The rollouts' inputs are the documented draws: this machine's numpy gives each of them
    exactly or one ulp apart (its exp may take other code than the pinning machine's)."""
    pinned = make_pinned_metrics.gain_rows(controller)
    drawn = make_pinned_metrics.draw_gain_rows(controller)
    assert pinned.shape == drawn.shape == (7, len(gains_class(controller).names()))
    assert np.all(np.abs(pinned - drawn) <= np.spacing(np.maximum(np.abs(pinned), np.abs(drawn))))


@pytest.mark.parametrize("key", sorted(PINNED))
def test_figure_is_bit_identical_to_the_pinned_one(current, key):
    assert current[key] == PINNED[key]
