"""What the library offers, by name, and the limits a caller is checked against: in a module
that imports nothing, so that a command line can list and check them before it loads the kernel.

The modules that implement each one take the names from here (:mod:`wmr_gym.controllers`,
:mod:`wmr_gym.scenarios`, :mod:`wmr_gym.scenario_sets`, :mod:`wmr_gym.cost`,
:mod:`wmr_gym.identification`, :mod:`wmr_gym.simulation`); ``tests/test_startup.py`` checks that
the built-in dictionaries hold exactly these names.
"""

from __future__ import annotations

CONTROLLER_NAMES = ("backstepping", "pid")
SCENARIO_NAMES = ("paper-origin", "paper-offset", "circle", "figure-eight", "sinusoid")
SETS = ("nominal", "mismatch-20", "realistic")  # the scenario sets of wmr_gym.scenario_sets
MAX_VARIANTS = 100_000  # variants of one scenario-set split
# How a gain set's costs on several named scenarios (tasks) become one figure.
AGGREGATES = ("mean", "normalized", "worst")
FRICTION_MODELS = ("none", "viscous", "coulomb")  # coulomb: viscous and Coulomb together
PAPER_TORQUE_LIMIT = 0.3  # N m per wheel: the paper's saturation (sec. 6.1)
# The model predictive controller's defaults (wmr_gym.mpc): control period and horizon [s].
MPC_PERIOD = 0.02
MPC_HORIZON = 1.0
