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


def test_cvar_is_the_mean_of_the_worst_fraction_and_mean_is_mean_cost():
    from wmr_gym.cost import risk_cost

    itae = np.array([[1.0, 5.0, 2.0, 9.0], [3.0, 3.0, 3.0, 3.0]])
    metrics = {
        "itae_position": itae,
        "itae_heading": np.zeros_like(itae),
        "energy": np.zeros_like(itae),
        "diverged": np.zeros_like(itae, dtype=bool),
    }
    np.testing.assert_array_equal(risk_cost(metrics, risk="cvar:0.5"), [7.0, 3.0])
    np.testing.assert_array_equal(risk_cost(metrics, risk="cvar:0.1"), [9.0, 3.0])  # ceil: 1 run
    np.testing.assert_array_equal(risk_cost(metrics, risk="mean"), mean_cost(metrics))
    metrics["diverged"] = np.array([[False, False, False, True], [False] * 4])
    w = CostWeights()
    assert risk_cost(metrics, risk="cvar:0.5")[0] == w.cap + (w.diverged_penalty - w.cap) * 0.25


@pytest.mark.parametrize("risk", ["cvar:0", "cvar:1.5", "cvar:x", "var:0.1", "", "cvar:nan"])
def test_bad_risk_measures_raise_naming_them(risk):
    from wmr_gym.cost import parse_risk

    with pytest.raises(ValueError, match=r"risk must be 'mean' or 'cvar:A' with 0 < A <= 1, got"):
        parse_risk(risk)
