"""The scenario aggregate of the tuning cost keeps every diverging candidate above every other."""

from __future__ import annotations

import numpy as np
import pytest

from wmr_gym import CostWeights, cost_from_metrics, mean_cost


def metrics(itae, diverged):
    itae = np.asarray(itae, dtype=float)
    zeros = np.zeros_like(itae)
    return {"itae_position": itae, "itae_heading": zeros, "energy": zeros,
            "diverged": np.asarray(diverged, dtype=bool)}  # fmt: skip


@pytest.mark.parametrize("n_scenarios", [1, 2, 3, 7])
def test_any_divergence_costs_more_than_the_worst_non_diverged_candidate(n_scenarios):
    w = CostWeights()
    worst = metrics(np.full((1, n_scenarios), 1e12), np.zeros((1, n_scenarios)))
    one_div = np.zeros((1, n_scenarios))
    one_div[0, 0] = 1
    barely = metrics(np.zeros((1, n_scenarios)), one_div)
    assert mean_cost(worst, w)[0] == pytest.approx(w.cap)
    assert mean_cost(barely, w)[0] > mean_cost(worst, w)[0]


def test_single_scenario_aggregate_is_the_per_run_cost():
    m = metrics([[3.0], [1e9], [2.0]], [[0], [0], [1]])
    np.testing.assert_array_equal(mean_cost(m), cost_from_metrics(m)[:, 0])
    assert mean_cost(m)[2] == CostWeights().diverged_penalty


def test_more_divergence_costs_more_and_no_divergence_is_the_plain_mean():
    m = metrics(
        [[1.0, 2.0, 6.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], [[0, 0, 0], [1, 0, 0], [1, 1, 0]]
    )
    c = mean_cost(m)
    assert c[0] == pytest.approx(3.0)
    assert c[0] < c[1] < c[2] < CostWeights().diverged_penalty
