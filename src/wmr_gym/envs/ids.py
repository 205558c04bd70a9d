"""The environments' Gymnasium ids and the defaults their registration needs, in a module that
imports nothing heavy, so that ``import wmr_gym`` registers the ids without loading the kernel."""

from __future__ import annotations

TORQUE_ID = "wmr_gym/WMRTorque-v0"
GAINS_ID = "wmr_gym/WMRGains-v0"
ENV_IDS = (TORQUE_ID, GAINS_ID)

DEFAULT_CONTROL_PERIOD = 0.01  # s, torque mode
DEFAULT_DECISION_PERIOD = 0.1  # s, gains mode
# s: the horizon of the default scenario, paper-origin (tests/test_envs.py checks it against
# wmr_gym.get_scenario("paper-origin").duration, which the kernel's modules define)
EPISODE_DURATION = 20.0


def register_envs() -> None:
    """Register both ids; the time limit is the default scenario's horizon in decisions.
    Registered by entry-point strings, so that nothing is imported until an env is made."""
    import gymnasium

    for env_id, controller, period in (
        (TORQUE_ID, "torque", DEFAULT_CONTROL_PERIOD),
        (GAINS_ID, "backstepping", DEFAULT_DECISION_PERIOD),
    ):
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="wmr_gym.envs.wmr_env:WMREnv",
                vector_entry_point="wmr_gym.envs.vector_env:WMRVectorEnv",
                max_episode_steps=round(EPISODE_DURATION / period),
                kwargs={"controller": controller},
            )
