"""``python -m tune rl evaluate MODEL.zip --scenario NAME``: one deterministic episode of a trained
policy, scored by :func:`wmr_gym.policies.run_policy` (the path fixed gains are scored by too),
printed as ``evaluate`` prints its metrics. The model's ``policy.json`` beside it gives the env
settings it was trained for (torque limit, mode, controller) and its normalisation."""

from __future__ import annotations

import argparse
import math
import os

from wmr_gym.robot_file import Robot

from ...errors import InputError
from ...files.probe import probe_file, refuse_same_file
from ...files.writers import write_csv
from ...rl import require_rl_extra
from ..printing import print_result
from ..task import add_path_options, add_scenario_option, path_scenario, robot_of

DECISION_GRID = 0.1  # s: a multiple of both modes' decision periods


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="score a trained policy on one scenario")
    p.add_argument("model", metavar="MODEL.zip", help="a model.zip written by 'rl train'")
    add_scenario_option(p)
    add_path_options(p)
    p.add_argument(
        "--robot",
        default=None,
        metavar="FILE.toml",
        help="run the policy on this robot (default: the robot it was trained on); the torque "
        "limit stays the policy's",
    )
    p.add_argument("--save-trajectory", metavar="FILE.csv", help="write one row per decision")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    require_rl_extra()
    if args.save_trajectory is not None:
        refuse_same_file(
            "--save-trajectory",
            args.save_trajectory,
            {"MODEL.zip": args.model, "--robot": args.robot, "--path": args.path},
        )
        probe_file("--save-trajectory", args.save_trajectory)
    robot = robot_of(args)
    # a path's horizon in whole decisions of either mode (10 ms torques, 0.1 s gains)
    scenario = path_scenario(args, robot, DECISION_GRID)
    if scenario is not None and args.scenario is not None:
        raise InputError("--scenario and --path exclude each other; give one")
    scenario = scenario or args.scenario or "paper-origin"
    name = scenario if isinstance(scenario, str) else scenario.name
    from ...rl.policy import load_policy

    policy, doc = load_policy(args.model)
    from wmr_gym.policies import run_policy

    env_kwargs = dict(doc["eval_kwargs"])
    if robot is not None:
        env_kwargs["robot"] = Robot(robot.params, realism=robot.realism, source=robot.source)
    result = run_policy(
        policy,
        scenario,
        doc["controller"],
        record=args.save_trajectory is not None,
        **env_kwargs,
    )
    metrics = result.metrics
    bad = [name for name, value in metrics.items() if not math.isfinite(float(value))]
    if bad:
        raise InputError(f"the policy's metrics on {name} are not finite: {', '.join(bad)}")
    if args.save_trajectory is not None:
        write_csv(args.save_trajectory, result.columns, result.trajectory.tolist())
    settings = ", ".join(f"{k} = {v}" for k, v in doc["eval_kwargs"].items() if k != "robot")
    shown = (
        robot.source
        if robot is not None
        else ("its training robot" if "robot" in doc["eval_kwargs"] else "the paper's robot")
    )
    settings += f", robot = {shown}"
    print_result(
        {
            "model": os.fspath(args.model),
            "algo": doc["algo"],
            "env": doc["env"],
            "controller": doc["controller"],
            "scenario": name,
        },
        metrics,
        args.json,
        [f"{doc['algo']} policy ({doc['env']} mode, {doc['controller']}) on {name} ({settings})"],
    )
    return 0
