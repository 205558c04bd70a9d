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
    """ITAE 3 costs 3; ITAE 1e9 is capped at half the penalty; a diverged run costs the penalty."""
    m = metrics([[3.0], [1e9], [2.0]], [[0], [0], [1]])
    np.testing.assert_array_equal(cost_from_metrics(m)[:, 0], [3.0, 5e3, 1e4])
    np.testing.assert_array_equal(mean_cost(m), [3.0, 5e3, 1e4])


def test_more_divergence_costs_more_and_no_divergence_is_the_plain_mean():
    m = metrics(
        [[1.0, 2.0, 6.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], [[0, 0, 0], [1, 0, 0], [1, 1, 0]]
    )
    c = mean_cost(m)
    # the mean of 1, 2, 6; then cap + (penalty - cap) f for f = 1/3 and 2/3 of the runs diverged
    np.testing.assert_allclose(c, [3.0, 5e3 + 5e3 / 3, 5e3 + 2 * 5e3 / 3], rtol=1e-12)
