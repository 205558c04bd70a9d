"""Parse first, import later: ``import wmr_gym``, ``python -m tune --help``, every command's
``--help`` and every usage error load none of the heavy dependencies (the compiler, SciPy, the
optimisers, matplotlib, the extras), checked by the modules a fresh interpreter holds afterwards
(the time it takes is ``python -m tune perf``'s start-up line, not a test). And the names the
command line lists before loading anything are the library's own."""

from __future__ import annotations

import json
import subprocess
import sys

import gymnasium as gym
import pytest

import tune.defaults as defaults
import wmr_gym
from wmr_gym import catalog

HEAVY = (
    "numba",
    "scipy",
    "cma",
    "matplotlib",
    "pymoo",
    "torch",
    "stable_baselines3",
    "casadi",
    "dask",
    "ray",
)


def _fresh(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; it prints one JSON line last."""
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_import_wmr_gym_loads_nothing_heavy_and_registers_the_ids():
    doc = _fresh(
        "import json, sys, gymnasium, wmr_gym\n"
        f"print(json.dumps({{'heavy': [m for m in {HEAVY!r} if m in sys.modules],\n"
        "    'ids': [i for i in gymnasium.registry if i.startswith('wmr_gym/')]}))"
    )
    assert doc["heavy"] == []
    assert sorted(doc["ids"]) == sorted(wmr_gym.envs.ENV_IDS)


def test_every_public_name_loads_on_first_use():
    import importlib

    for name in wmr_gym.__all__:
        module = importlib.import_module(f"wmr_gym.{wmr_gym._LAZY[name]}")
        assert getattr(wmr_gym, name) is getattr(module, name)
    assert set(wmr_gym.__all__) == set(wmr_gym._LAZY)
    assert set(wmr_gym.__all__) <= set(dir(wmr_gym))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        wmr_gym.nope  # noqa: B018


# usage errors and help of every layer of the command line, in one fresh interpreter
USAGE = [
    ["--help"],
    ["--aggregate", "bogus"],
    ["nope"],
    ["tune", "--controller", "foo"],
    ["tune", "--controller", "backstepping", "--budget", "0"],
    ["tune", "--controller", "pid", "--scenario", "moon"],
    ["evaluate", "--controller", "pid", "--dt", "-1"],
    ["bench-optimizers", "--seeds", "0"],
    ["benchmark", "--aggregate", "bogus"],
    ["bound", "--torque-limit", "0"],
    ["sweep"],
    ["perf", "--repeats", "0"],
    ["identify", "log.csv", "--wheel-radius", "-1", "--track-width", "0.3"],
    ["excite", "--duration", "nan"],
    ["rl", "train", "--algo", "foo"],
    ["rl", "compare", "--held-out", "0"],
    ["rl", "schedule", "--variants", "x"],
    ["rl", "evaluate"],
]


def test_help_and_usage_errors_load_nothing_heavy():
    doc = _fresh(
        "import contextlib, io, json, sys\n"
        "from tune.commands import build_parser, main\n"
        "parser = build_parser()\n"
        "commands = list(parser._subparsers._group_actions[0].choices)\n"
        "statuses = {}\n"
        f"argvs = {USAGE!r} + [[c, '--help'] for c in commands]\n"
        "for argv in argvs:\n"
        "    with contextlib.redirect_stdout(io.StringIO()), "
        "contextlib.redirect_stderr(io.StringIO()):\n"
        "        try:\n"
        "            statuses[' '.join(argv)] = main(argv)\n"
        "        except SystemExit as exc:\n"
        "            statuses[' '.join(argv)] = exc.code\n"
        f"print(json.dumps({{'heavy': [m for m in {HEAVY!r} if m in sys.modules],\n"
        "    'statuses': statuses, 'commands': commands}))"
    )
    assert doc["heavy"] == []
    for argv in USAGE:
        expected = 0 if argv == ["--help"] else 2
        assert doc["statuses"][" ".join(argv)] == expected, argv
    assert len(doc["commands"]) >= 14
    for command in doc["commands"]:
        assert doc["statuses"][f"{command} --help"] == 0, command


def test_the_catalog_names_what_the_library_has():
    from wmr_gym.controllers import CONTROLLERS
    from wmr_gym.cost import AGGREGATES
    from wmr_gym.scenario_sets import MAX_VARIANTS, SETS, ScenarioSet

    assert tuple(CONTROLLERS) == catalog.CONTROLLER_NAMES
    assert tuple(wmr_gym.SCENARIOS) == catalog.SCENARIO_NAMES
    assert (SETS, MAX_VARIANTS, AGGREGATES) == (
        catalog.SETS,
        catalog.MAX_VARIANTS,
        catalog.AGGREGATES,
    )
    for name in catalog.SETS:
        ScenarioSet(name, "train", 0)  # each listed set exists


def test_the_registration_horizon_is_the_default_scenario():
    from wmr_gym.envs import ids

    duration = wmr_gym.get_scenario("paper-origin").duration
    assert ids.EPISODE_DURATION == duration
    for env_id, period in (
        (ids.TORQUE_ID, ids.DEFAULT_CONTROL_PERIOD),
        (ids.GAINS_ID, ids.DEFAULT_DECISION_PERIOD),
    ):
        assert gym.spec(env_id).max_episode_steps == round(duration / period)


def test_each_listed_optimizer_is_made():
    import numpy as np

    from tune.search.optimizers import make_optimizer

    for name in defaults.OPTIMIZERS:
        optimizer = make_optimizer(name, np.zeros(3), 10, 0)
        assert optimizer.name == name
        assert optimizer.ask().shape[1] == 3


def test_perf_table_rows_are_the_parsers_and_bad_options_are_refused(tmp_path, capsys):
    from tune.commands import main
    from tune.studies.perf import table

    assert table.ROW_NAMES == defaults.PERF_ROWS
    assert set(defaults.PERF_SLOW_ROWS) <= set(defaults.PERF_ROWS)
    for argv, fragment in (
        (["perf", "--rows", "help"], "--rows goes with --table"),
        (["perf", "--table", "--rows", "help,moon"], "unknown moon"),
        (["perf", "--table", "--against", str(tmp_path)], "is not a source tree"),
        (["perf", "--table", "--executors"], "exclude each other"),
    ):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert fragment in err and err.count("\n") == 1, err


def test_perf_table_measures_a_row_against_another_tree():
    """The start-up row of this code and of the same tree given as the other one: both run, and
    their ratio is a finite positive number (its value is a timing, not a test)."""
    from pathlib import Path

    from tune.studies.perf.table import measure_table

    root = Path(__file__).resolve().parents[1]
    result = measure_table(["help"], root, 1)
    (row,) = result["rows"]
    assert row["name"] == "help" and row["value"] > 0 and row["against"] > 0
    assert 0 < row["ratio"] < float("inf")
    assert len(result["load_average_before"]) == 3
