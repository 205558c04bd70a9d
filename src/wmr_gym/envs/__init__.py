"""Gymnasium environments of the robot, registered on ``import wmr_gym``.

* ``wmr_gym/WMRTorque-v0``: the action is the two wheel torques, every 10 ms.
* ``wmr_gym/WMRGains-v0``: the action is the gain vector of ``controller="backstepping"``
  (default) or ``"pid"``, every 0.1 s.

Both have a native vector env: ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")`` returns a :class:`WMRVectorEnv`.

The classes load on first use (registration needs only :mod:`wmr_gym.envs.ids`).
"""

from __future__ import annotations

from typing import Any

from .ids import ENV_IDS, GAINS_ID, TORQUE_ID, register_envs

register_envs()

_LAZY = {"WMREnv": "wmr_env", "WMRVectorEnv": "vector_env"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = ["ENV_IDS", "GAINS_ID", "TORQUE_ID", "WMREnv", "WMRVectorEnv"]
