"""A training reward for torque policies, distinct from the tuner's cost (SB3 wrapper).

The env's reward is minus the increase of the tuner's cost, whose ITAE weights each error by the
time t at which it occurs. A torque policy observes no time, so to its critic that weight is an
unexplained factor of 0 to 10 on the same observation; the cost's divergence penalty (1e4 for a
whole episode) also dominates SB3's reward normalisation long after the policy has stopped
diverging. :class:`TrackingReward` is time-invariant instead, per decision:

    r = -(c(e_p) + heading |e3| + effort |a|^2)   (e_p [m], e3 [rad], a the torque action)
    c(e) = e + w s tanh(e / s)                     (w = ``FINE_COST_WEIGHT``, s [m] =
                                                    ``FINE_COST_SCALE``)

c rises 1 + w times as steeply over the last few s as far out, and like e beyond: with c = e,
the returns' spread, over which SB3 normalises the rewards and PPO its advantages, is set by the
metres of the starts' transients, and the steady offsets of a few centimetres that the policies
kept (a static map whose output crosses the needed torque off zero error) changed a normalised
reward by a few thousandths; a cost that flattens far out instead (s ln(1 + e / s), tried) made
leaving the reference cheap, and the policy learned to. A robot that is lost or diverges is
charged the discounted cost of staying at the lost bound (``lost_bound`` metres) for every
decision left to the horizon, ``c(lost_bound) (1 - gamma^left) / (1 - gamma)``, so that to the
learner leaving is never cheaper than tracking, while the penalty stays of the size of the
returns (a flat 1e4 would dominate SB3's reward normalisation for the rest of the run). The
metrics, and so every comparison, are unchanged: they are the kernel's, in ``info["metrics"]``.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from wmr_gym.envs.observation_names import OBS

HEADING_WEIGHT = 0.2  # per rad, the tuner's heading weight relative to position
EFFORT_WEIGHT = 0.01  # per unit squared action: a tie-breaker towards smooth torques
FINE_COST_WEIGHT = 9.0  # the position cost's extra slope near zero error, relative to far out
FINE_COST_SCALE = 0.05  # m: the error over which that extra slope fades


def position_cost(error: np.ndarray | float) -> np.ndarray:
    """c(e) = e + w s tanh(e / s) [m] of position errors e [m] (w = ``FINE_COST_WEIGHT``,
    s = ``FINE_COST_SCALE``)."""
    e = np.asarray(error, dtype=np.float64)
    return e + FINE_COST_WEIGHT * FINE_COST_SCALE * np.tanh(e / FINE_COST_SCALE)


def reward_weights() -> dict[str, float]:
    """The weights of the tracking reward's terms (for ``policy.json``)."""
    return {
        "position": 1.0,
        "position_fine": FINE_COST_WEIGHT,
        "position_fine_scale": FINE_COST_SCALE,
        "heading": HEADING_WEIGHT,
        "effort": EFFORT_WEIGHT,
    }


class TrackingReward(VecEnvWrapper):
    """Replace a :class:`wmr_gym.sb3.WMRVecEnv`'s rewards (torque mode) by the tracking reward.

    :param venv: the vector env (its ``max_position_error`` is ``lost_bound``).
    :param lost_bound: position error [m] at which the env counts the robot lost.
    :param gamma: the learner's discount factor.
    """

    def __init__(self, venv, lost_bound: float, gamma: float):
        super().__init__(venv)
        self.lost_bound = float(lost_bound)
        self.gamma = float(gamma)
        self._lost_cost = float(position_cost(self.lost_bound))
        self.horizon = int(venv.get_attr("episode_steps", indices=0)[0])
        self.steps = np.zeros(self.num_envs, dtype=np.int64)
        self._actions = np.zeros((self.num_envs, 2))

    def reset(self):
        self.steps[:] = 0
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, _, dones, infos = self.venv.step_wait()
        self.steps += 1
        seen = obs.astype(np.float64)
        for i in np.flatnonzero(dones):
            seen[i] = infos[i]["terminal_observation"]
        error = np.hypot(seen[:, OBS.e1], seen[:, OBS.e2])
        heading = np.abs(np.arctan2(seen[:, OBS.sin_e3], seen[:, OBS.cos_e3]))
        effort = np.sum(self._actions**2, axis=1)
        rewards = -(position_cost(error) + HEADING_WEIGHT * heading + EFFORT_WEIGHT * effort)
        for i in np.flatnonzero(dones):
            if infos[i]["diverged"]:  # lost or diverged: at the bound until the horizon
                left = max(self.horizon - self.steps[i], 0)
                rewards[i] -= self._lost_cost * (1.0 - self.gamma**left) / (1.0 - self.gamma)
            self.steps[i] = 0
        return obs, rewards.astype(np.float32), dones, infos
