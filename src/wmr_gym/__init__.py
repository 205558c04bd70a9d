"""wmr-gym: modelling, control and automatic tuning of a differential-drive wheeled mobile robot
whose centre of mass sits a distance ``a`` ahead of the wheel axle."""

from __future__ import annotations

from typing import Any

from . import envs  # noqa: F401  (registers the Gymnasium ids; nothing heavy)

__version__ = "0.1.0"

# Each public name and the module that holds it. They load on first use (PEP 562), so that
# ``import wmr_gym`` (and a command line that only parses its arguments) does not compile or
# load the kernel, SciPy or anything else heavy.
_LAZY = {
    "Controller": "control_loop",
    "BacksteppingGains": "controllers",
    "Gains": "controllers",
    "PIDGains": "controllers",
    "design_pid": "controllers",
    "CostWeights": "cost",
    "cost_from_metrics": "cost",
    "mean_cost": "cost",
    "jacobian": "dynamics",
    "linearize": "dynamics",
    "Identification": "identification",
    "identify": "identification",
    "compute_metrics": "metrics",
    "RobotParams": "params",
    "Realism": "realism",
    "CircleReference": "references",
    "FigureEightReference": "references",
    "LineReference": "references",
    "PathReference": "references",
    "Reference": "references",
    "SinusoidReference": "references",
    "Robot": "robot_file",
    "load_robot": "robot_file",
    "ScenarioSet": "scenario_sets",
    "scenario_set": "scenario_sets",
    "SCENARIOS": "scenarios",
    "Scenario": "scenarios",
    "get_scenario": "scenarios",
    "Trajectory": "simulation",
    "replay_torques": "simulation",
    "rollout": "simulation",
    "rollout_many": "simulation",
    "simulate": "simulation",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value  # once loaded, an ordinary attribute
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "SCENARIOS",
    "BacksteppingGains",
    "CircleReference",
    "Controller",
    "CostWeights",
    "FigureEightReference",
    "Gains",
    "Identification",
    "LineReference",
    "PIDGains",
    "PathReference",
    "Realism",
    "Reference",
    "Robot",
    "RobotParams",
    "Scenario",
    "ScenarioSet",
    "SinusoidReference",
    "Trajectory",
    "compute_metrics",
    "cost_from_metrics",
    "mean_cost",
    "design_pid",
    "get_scenario",
    "identify",
    "jacobian",
    "linearize",
    "load_robot",
    "replay_torques",
    "rollout",
    "rollout_many",
    "scenario_set",
    "simulate",
]
