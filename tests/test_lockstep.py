"""Searches in lockstep (:func:`tune.search.loop.run_searches`) give each search exactly what it
gives alone, and a batch of rollout requests (:func:`wmr_gym.simulation.rollout_requests`) gives
each request exactly what its own :func:`wmr_gym.rollout_many` call gives: the kernel integrates
every member on its own, so sharing a call must not move a bit."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import wmr_gym
from tune.search.checkpoint import CHECKPOINT
from tune.search.loop import run_search, run_searches
from tune.search.settings import SearchConfig
from wmr_gym.simulation import RolloutRequest, rollout_requests


def _same_metrics(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)  # NaN where NaN


def test_shared_calls_give_each_request_its_own_figures():
    rng = np.random.default_rng(3)
    paper = {
        c: wmr_gym.controllers.gains_class(c).paper().to_array() for c in ("backstepping", "pid")
    }
    variants = wmr_gym.scenario_set("realistic", 2, 5)  # realism on: the other kernel build
    short = wmr_gym.get_scenario("circle", duration=3.0)  # another horizon
    requests = [
        RolloutRequest(
            ("paper-origin", "paper-offset"),
            "backstepping",
            paper["backstepping"] * rng.uniform(0.5, 2, (4, 5)),
            torque_limit=0.3,
        ),  # fmt: skip
        RolloutRequest(
            ("paper-origin",), "backstepping", paper["backstepping"][None, :], torque_limit=None
        ),  # fmt: skip
        RolloutRequest(
            ("paper-origin", short),
            "pid",
            paper["pid"] * rng.uniform(0.5, 2, (3, 9)),
            torque_limit=0.3,
        ),  # fmt: skip
        RolloutRequest(
            tuple(variants),
            "backstepping",
            paper["backstepping"] * rng.uniform(0.5, 2, (2, 5)),
            torque_limit=0.3,
        ),  # fmt: skip
        RolloutRequest(
            ("paper-origin",),
            "backstepping",
            paper["backstepping"][None, :],
            torque_limit=0.3,
            nominal=dataclasses.replace(wmr_gym.RobotParams.paper(), mass=1.2),
            control_period=2e-3,
        ),  # fmt: skip
    ]
    together = rollout_requests(requests)
    for request, shared in zip(requests, together, strict=True):
        options = {"torque_limit": request.torque_limit, "control_period": request.control_period}
        if request.nominal is not None:
            options["nominal"] = request.nominal
        alone = wmr_gym.rollout_many(
            request.scenarios, request.controller, request.gains, **options
        )
        _same_metrics(shared, alone)


def _config(controller, optimizer, scenarios, budget, seed=0) -> SearchConfig:
    return SearchConfig(
        controller=controller,
        optimizer=optimizer,
        scenarios=scenarios,
        torque_limit=0.3,
        budget=budget,
        seed=seed,
    )


def _comparable(folder) -> dict:
    """A search folder's outputs without its wall times: the summary, history and best gains."""
    summary = json.loads((folder / "summary.json").read_text())
    summary.pop("wall_time_s", None)
    rows = [line.split(",") for line in (folder / "history.csv").read_text().splitlines()]
    wall = rows[0].index("wall_time_s")
    history = [[v for j, v in enumerate(r) if j != wall] for r in rows]
    return {
        "summary": summary,
        "history": history,
        "best_gains": (folder / "best_gains.json").read_text(),
    }


def test_lockstep_searches_are_the_searches_alone(tmp_path):
    configs = [
        _config("backstepping", "cmaes", ("paper-origin", "paper-offset"), 60),
        _config("pid", "cmaes", ("paper-origin",), 40, seed=3),  # ends first
        _config("backstepping", "ga", ("paper-origin",), 60),
        _config("pid", "nsga2", ("paper-origin", "paper-offset"), 60),
    ]
    together = run_searches(
        configs, [tmp_path / "together" / str(i) for i in range(4)], progress=False
    )
    for i, (config, shared) in enumerate(zip(configs, together, strict=True)):
        alone = run_search(config, tmp_path / "alone" / str(i), progress=False)
        assert shared.status == alone.status == "complete"
        assert shared.best_gains == alone.best_gains
        told_shared = np.concatenate([t[0] for t in shared.state.optimizer.told])
        told_alone = np.concatenate([t[0] for t in alone.state.optimizer.told])
        np.testing.assert_array_equal(told_shared, told_alone)
        assert _comparable(tmp_path / "together" / str(i)) == _comparable(
            tmp_path / "alone" / str(i)
        )
        assert (tmp_path / "together" / str(i) / CHECKPOINT).exists()


def test_lockstep_needs_a_folder_per_search():
    config = _config("pid", "cmaes", ("paper-origin",), 20)
    with pytest.raises(ValueError, match="2 searches need as many folders"):
        run_searches([config, config], [None])
