"""wmr-gym: modelling, control and automatic tuning of a differential-drive wheeled mobile robot
whose centre of mass sits a distance ``a`` ahead of the wheel axle."""

from . import envs  # noqa: F401  (registers the Gymnasium ids)
from .control_loop import Controller
from .controllers import BacksteppingGains, Gains, PIDGains, design_pid
from .cost import CostWeights, cost_from_metrics, mean_cost
from .dynamics import jacobian, linearize
from .identification import Identification, identify
from .metrics import compute_metrics
from .params import RobotParams
from .realism import Realism
from .references import (
    CircleReference,
    FigureEightReference,
    LineReference,
    PathReference,
    Reference,
    SinusoidReference,
)
from .robot_file import Robot, load_robot
from .scenario_sets import ScenarioSet, scenario_set
from .scenarios import SCENARIOS, Scenario, get_scenario
from .simulation import Trajectory, replay_torques, rollout, rollout_many, simulate

__version__ = "0.1.0"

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
