"""The learned baselines: stable-baselines3 policies on the same robot and the same metrics, and a
gain schedule fitted without RL to read them by (``python -m tune rl``).

- :mod:`.config`: the fair configuration and the hyperparameters;
- :mod:`.features`, :mod:`.reward`, :mod:`.wrappers`: what a policy observes, its training
  reward, and the VecEnv wrappers that apply them in training;
- :mod:`.algos`, :mod:`.callbacks`, :mod:`.train`, :mod:`.outputs`: building, training and
  saving a model;
- :mod:`.policy`, :mod:`.forward`: a trained model as a predictor, evaluated without torch;
- :mod:`.schedule`, :mod:`.warm_start`: the error schedule and cloning it into a policy;
- :mod:`.compare`: policies beside fixed gains on the same scenarios.

Everything but :mod:`.schedule` and :mod:`.compare` needs the ``rl`` extra (stable-baselines3
and torch); importing this package imports neither."""

from __future__ import annotations

import importlib.util

from ..errors import InputError

INSTALL_HINT = 'the rl commands need stable-baselines3 and torch: pip install "wmr-gym[rl]"'


def require_rl_extra() -> None:
    """InputError with the install line unless stable-baselines3 and torch are importable."""
    for module in ("stable_baselines3", "torch"):
        if importlib.util.find_spec(module) is None:
            raise InputError(INSTALL_HINT)
