"""Scenario sets: seeded, prefix-stable, disjoint splits, the families and imperfections each set
promises, and one batched rollout over a whole set."""

from __future__ import annotations

import numpy as np
import pytest

import wmr_gym
from wmr_gym import ScenarioSet, scenario_set
from wmr_gym.references import (
    CircleReference,
    FigureEightReference,
    LineReference,
    SinusoidReference,
)


def test_a_set_is_reproducible_and_prefix_stable():
    a = scenario_set("realistic", 12, seed=3)
    b = scenario_set("realistic", 5, seed=3)
    assert a[:5] == b
    assert scenario_set("realistic", 12, seed=4) != a


def test_training_and_held_out_splits_are_disjoint_and_differ_in_families():
    train = scenario_set("nominal", 200, seed=0, split="train")
    held = scenario_set("nominal", 200, seed=0, split="held_out")
    assert not {(s.reference, s.initial_posture) for s in train} & {
        (s.reference, s.initial_posture) for s in held
    }
    assert {type(s.reference) for s in train} == {LineReference, SinusoidReference}
    assert {type(s.reference) for s in held} == {
        LineReference,
        SinusoidReference,
        CircleReference,
        FigureEightReference,
    }


def test_each_set_carries_the_imperfections_it_names():
    nominal = scenario_set("nominal", 20)
    assert all(not s.realism.active and s.realism.mismatch == (0.0,) * 5 for s in nominal)
    mismatch = np.array([s.realism.mismatch for s in scenario_set("mismatch-20", 200)])
    assert np.all(np.abs(mismatch) <= 0.2) and np.all(np.abs(mismatch).max(axis=0) > 0.18)
    assert all(not s.realism.active for s in scenario_set("mismatch-20", 20))
    realistic = scenario_set("realistic", 50)
    assert all(s.realism.active and s.realism.noisy for s in realistic)
    assert {s.realism.delay for s in realistic} == {0, 1, 2, 3}
    assert len({s.realism.seed for s in realistic}) == 50  # each variant its own noise


def test_starts_are_within_two_metres_of_the_reference_and_headings_within_sixty_degrees():
    for s in scenario_set("nominal", 100, split="held_out"):
        x_r, y_r, theta_r = s.reference(0.0)[:3]
        x, y, theta = s.initial_posture
        assert np.hypot(x - x_r, y - y_r) <= 2.0
        assert abs(np.angle(np.exp(1j * (theta - theta_r)))) <= np.pi / 3 + 1e-12
        assert s.duration == 10.0


def test_a_whole_set_runs_in_one_batched_call_with_finite_metrics():
    variants = scenario_set("realistic", 16, split="held_out")
    m = wmr_gym.rollout_many(variants, "backstepping", wmr_gym.BacksteppingGains.paper().to_array())
    assert m["itae_position"].shape == (1, 16)
    assert all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in m.values())


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: scenario_set("windy", 3), r"unknown scenario set 'windy'; allowed: nominal"),
        (lambda: scenario_set("nominal", 0), r"n must be an integer in \[1, 100000\], got 0"),
        (lambda: scenario_set("nominal", 2.5), r"n must be an integer .* got 2\.5"),
        (
            lambda: scenario_set("nominal", 3, seed=-1),
            r"seed must be an integer in \[0, 4294967295\], got -1",
        ),
        (lambda: scenario_set("nominal", 3, split="test"), r"unknown split 'test'; allowed"),
        (lambda: ScenarioSet("nominal").variant(-1), r"variant index must be .* got -1"),
    ],
)
def test_bad_arguments_raise_naming_them(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_variant_i_is_the_same_task_in_every_set():
    """Only the imperfections differ, so nominal and robust tuning see the same tasks."""
    for i, (a, b, c) in enumerate(
        zip(
            *(scenario_set(name, 10, seed=1) for name in ("nominal", "mismatch-20", "realistic")),
            strict=True,
        )
    ):
        assert a.reference == b.reference == c.reference, i
        assert a.initial_posture == b.initial_posture == c.initial_posture, i
        assert not a.realism.active and c.realism.active
