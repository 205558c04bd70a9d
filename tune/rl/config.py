"""The fair configuration of the learned baselines and their hyperparameters (no SB3 import).

Environment (README "RL baseline" gives the reasons):

* torque limit 0.3 N m per wheel in both modes, the limit the tuned and hand-tuned gains are
  scored at (``PAPER_TORQUE_LIMIT``);
* torque mode: decisions every 10 ms (the env's default), 10-s training episodes drawn from the
  ``nominal`` set's training split (lines and sinusoids, starts 0-2 m and up to 60 deg off),
  a robot counted lost 5 m off the reference (the default 50 m only wastes samples), a
  time-invariant tracking reward with a fine position cost (:mod:`tune.rl.reward`), the env's
  observation extended by the velocity errors, the reference accelerations, e3 and the fine
  position errors (:mod:`tune.rl.features`, ``OBSERVATION``), normalised by running
  statistics (SB3's ``VecNormalize``), and the checkpoint of lowest median final position error
  on validation variants of the training split saved (``EVAL_EVERY``, ``VALIDATION_METRIC``);
* gains mode: backstepping's gains every 0.1 s, the action scheduling them around the gains tuned
  on the same training split (:class:`tune.rl.policy.GainsMap`, half-width ``GAINS_SCALE``), the
  env's default reward (minus the tuner's cost), so a zero action is the tuned controller; the
  policy observes the tracking errors and fine position errors, not the velocities
  (``OBSERVATION``).

Hyperparameters start from rl-baselines3-zoo (``hyperparams/*.yml``) entries of comparable
continuous-control tasks; ``ZOO_ENTRY`` names each and the README says what was changed and why.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from wmr_gym.catalog import PAPER_TORQUE_LIMIT
from wmr_gym.robot_file import Robot

from .features import FEATURE_NAMES, FINE_SCALE, ReferenceRates

TRAIN_SET = "nominal"  # training split of this set; its held-out split scores the policies
TRAIN_LOST_BOUND = 5.0  # m: max_position_error while training (starts are at most 2 m off)
GAINS_CONTROLLER = "backstepping"
GAINS_SCALE = 0.3  # half-width of the scheduled gains around the centre, normalised coordinates
ALGOS = ("ppo", "sac", "td3")
ENVS = ("torque", "gains")

ZOO_ENTRY = {
    "ppo": "ppo.yml HalfCheetahBulletEnv-v0 (the pybullet defaults)",
    "sac": "sac.yml HalfCheetahBulletEnv-v0 (the pybullet defaults; also BipedalWalker-v3)",
    "td3": "td3.yml LunarLanderContinuous-v2",
}

# Keyword arguments of the SB3 constructors; ``activation`` names a torch.nn class and is resolved
# when torch is imported (tune.rl.train).
HYPERPARAMETERS: dict[str, dict[str, Any]] = {
    "ppo": {
        "n_steps": 256,  # zoo: 512 with 16 envs; 256 with 16 updates as often per sample
        "batch_size": 256,  # zoo: 128
        "gamma": 0.99,
        "gae_lambda": 0.9,
        "n_epochs": 10,  # zoo: 20; half the gradient steps per sample, for a CPU budget
        "ent_coef": 0.0,
        "sde_sample_freq": 4,
        "max_grad_norm": 0.5,
        "vf_coef": 0.5,
        # zoo: 3e-5 over 2e6 steps; ten times that for a minutes budget, falling linearly to 0
        # (the zoo's lin_ schedules) so that the last updates refine rather than move the policy
        "learning_rate": "linear:3e-4",
        "use_sde": True,
        "clip_range": 0.4,
        "policy_kwargs": {
            "log_std_init": -2.0,
            "ortho_init": False,
            "activation": "ReLU",
            "net_arch": {"pi": [256, 256], "vf": [256, 256]},
        },
    },
    "sac": {
        "learning_rate": 7.3e-4,
        "buffer_size": 300_000,
        "batch_size": 256,
        "ent_coef": "auto",
        "gamma": 0.98,
        "tau": 0.02,
        "train_freq": 1,  # zoo: 8 single-env steps; 1 step of the batch is n_envs transitions
        "gradient_steps": 2,  # zoo: 1 per transition; fewer, for a CPU budget
        "learning_starts": 10_000,
        "use_sde": True,
        "policy_kwargs": {"log_std_init": -3.0, "net_arch": [256, 256]},  # zoo: [400, 300]
    },
    "td3": {
        "batch_size": 256,
        "learning_starts": 1000,
        "train_freq": 1,
        "gradient_steps": 2,
        "noise": ("ornstein-uhlenbeck", 0.1),
        "policy_kwargs": {"net_arch": [256, 256]},  # SB3's default is [400, 300]
    },
}

# Gains mode (PPO): the action head starts at zero (tune.rl.train), so that the initial
# deterministic schedule is exactly the centre's gains, the tuned controller. Exploration is
# gSDE's, its noise drawn once per 100 decisions (one 10-s episode), so that an episode runs one
# perturbed schedule throughout, as a tuner's candidate does: per-decision Gaussian noise of the
# gains barely moves the errors, and PPO drifted on it (results/rl/README.md lists the runs).
# log_std_init -4.5, since gSDE's std is that of weights on 256 features. gamma 0.999: the cost is
# an undiscounted integral over the 100 decisions of an episode, which 0.99 would weigh down to
# a third by its end, where ITAE weighs most. Learning rate 1e-4, constant.
GAINS_MODE_CHANGES: dict[str, Any] = {
    "learning_rate": 1e-4,
    "use_sde": True,
    "sde_sample_freq": 100,
    "gamma": 0.999,
    "gae_lambda": 0.95,
    "policy_kwargs": {"log_std_init": -4.5},
}

# Checkpoint selection: every EVAL_EVERY steps of training (and before the first), the
# deterministic policy runs on VALIDATION_VARIANTS variants of the training set's training split
# drawn with another set seed, VALIDATION_SET_SEED (fresh lines and sinusoids: no training
# episode's variant and no held-out one); the checkpoint of lowest median ITAE of position
# there is the one saved. 0 turns it off (the last checkpoint is saved).
VALIDATION_SET_SEED = 1
VALIDATION_VARIANTS = 32
EVAL_EVERY = {"gains": 50_000, "torque": 100_000}
# The median the checkpoints are ranked by: the gains policy's target is ITAE, the torque
# policy's the final position error.
VALIDATION_METRIC = {"gains": "itae_position", "torque": "final_position_error"}


@dataclass(frozen=True)
class Observed:
    """What a policy observes (tune.rl.features.ReferenceRates): the env's observation without
    the entries ``drop``, followed by the ``features`` whose fine errors saturate at
    ``fine_scale`` [m]."""

    features: tuple[str, ...]
    fine_scale: float
    drop: tuple[str, ...] = ()

    def rates(self, n: int, period: float) -> ReferenceRates:
        """The features of ``n`` members deciding every ``period`` seconds."""
        return ReferenceRates(n, period, self.features, self.fine_scale, self.drop)


# The torque policy is given the velocity errors, the reference accelerations, e3 and the fine
# position errors at 5 cm. The gains policy (whose env observation already holds the kinematic
# law's velocity errors z1, z2) is given the fine position errors at 5 mm, where a first fit of
# the error schedule (tune.rl.schedule) switched (README "RL baseline"), and not the robot's and the
# reference's velocities: a schedule of the tracking errors alone cannot key on the reference
# shapes of the training split, which the held-out circles and figure-eights are not.
OBSERVATION: dict[str, Observed | None] = {
    "torque": Observed(FEATURE_NAMES, FINE_SCALE),
    "gains": Observed(("e1_fine", "e2_fine"), 0.005, ("v", "omega", "v_r", "omega_r")),
}

N_ENVS = 16  # the zoo's n_envs for this entry; the batch steps 16 robots in one call


def env_kwargs(
    env: str,
    *,
    controller: str | None = None,
    scenario_set: str = TRAIN_SET,
    robot: Robot | None = None,
) -> dict:
    """The training environment's keyword arguments for :class:`wmr_gym.sb3.WMRVecEnv`: on the
    paper's robot at the paper's torque limit, or on ``robot`` (its record, which the saved
    policy keeps) at its file's limit if it gives one."""
    kwargs: dict[str, Any] = {"torque_limit": PAPER_TORQUE_LIMIT, "scenario_set": scenario_set}
    if robot is not None:
        kwargs["torque_limit"] = robot.torque_limit_or(PAPER_TORQUE_LIMIT)
        kwargs["robot"] = robot.to_dict()
    if env == "torque":
        kwargs["max_position_error"] = TRAIN_LOST_BOUND
        return {"controller": "torque", **kwargs}
    return {"controller": controller or GAINS_CONTROLLER, **kwargs}


TRAINING_ONLY = ("controller", "scenario_set", "max_position_error")


def eval_kwargs(train_kwargs: dict) -> dict:
    """The evaluation env's keyword arguments (besides controller and scenario): the training
    ones without the set (the scenario is given) and with the env's default lost bound, so that
    every controller is scored in the same env."""
    return {k: v for k, v in train_kwargs.items() if k not in TRAINING_ONLY}
