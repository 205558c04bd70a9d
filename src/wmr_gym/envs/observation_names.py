"""The entries of the environments' observation, by name: apart from the compiled observation
(:mod:`wmr_gym.envs.observation`) so that code that only names them loads no compiler."""

from __future__ import annotations

from ..layouts import index_table

TRACKING_NAMES = ("e1", "e2", "sin_e3", "cos_e3", "v", "omega", "v_r", "omega_r")
GAINS_NAMES = (*TRACKING_NAMES, "z1", "z2")
OBS = index_table("Observation", GAINS_NAMES)  # the tracking entries lead in both modes
BOUNDED_NAMES = ("sin_e3", "cos_e3")  # in [-1, 1]; every other entry is unbounded
