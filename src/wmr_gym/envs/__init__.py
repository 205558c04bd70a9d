"""Gymnasium environments of the robot, registered on ``import wmr_gym``.

* ``wmr_gym/WMRTorque-v0``: the action is the two wheel torques, every 10 ms.
* ``wmr_gym/WMRGains-v0``: the action is the gain vector of ``controller="backstepping"``
  (default) or ``"pid"``, every 0.1 s.

Both have a native vector env: ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")`` returns a :class:`WMRVectorEnv`.
"""

from __future__ import annotations

import gymnasium

from ..scenarios import get_scenario
from .core import DEFAULT_CONTROL_PERIOD, DEFAULT_DECISION_PERIOD
from .vector_env import WMRVectorEnv
from .wmr_env import WMREnv

TORQUE_ID = "wmr_gym/WMRTorque-v0"
GAINS_ID = "wmr_gym/WMRGains-v0"
ENV_IDS = (TORQUE_ID, GAINS_ID)


def _register() -> None:
    """Register both ids; the time limit is the default scenario's horizon in decisions."""
    duration = get_scenario("paper-origin").duration
    for env_id, controller, period in (
        (TORQUE_ID, "torque", DEFAULT_CONTROL_PERIOD),
        (GAINS_ID, "backstepping", DEFAULT_DECISION_PERIOD),
    ):
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="wmr_gym.envs.wmr_env:WMREnv",
                vector_entry_point="wmr_gym.envs.vector_env:WMRVectorEnv",
                max_episode_steps=round(duration / period),
                kwargs={"controller": controller},
            )


_register()

__all__ = ["ENV_IDS", "GAINS_ID", "TORQUE_ID", "WMREnv", "WMRVectorEnv"]
