"""A sweep's specification: a TOML file of grid axes, expanded into cells (one whole search each).

Every key is an axis: a single value, or a list of values to sweep. The grid is every combination
of the axes' values, in the order the keys are listed below (the last one varying fastest)::

    controller = ["backstepping", "pid"]          # default: both
    optimizer = ["cmaes", "ga", "random"]         # default: "cmaes"
    seed = [0, 1, 2, 3]                           # default: 0
    scenarios = "paper-origin+paper-offset"       # names joined by "+"; the default
    torque_limit = 0.3                            # N m, or "none"; default 0.3
    budget = 1000                                 # evaluations per search; default 1500
    popsize = 20                                  # default: the optimiser's (10 cmaes, 20 others)

and, for robust tuning instead of ``scenarios``: ``scenario_set`` (a set's name), ``variants``
(default 32), ``set_seed`` (default 0) and ``risk`` (``"mean"`` or ``"cvar:A"``). A robot and a
path of one's own: ``robot = "robot.toml"`` (a robot file; its torque_limit applies unless
``torque_limit`` is given) and ``path = "waypoints.csv"`` with ``speed = 0.5`` [m/s] for
waypoints (the cell's scenario, after any ``scenarios`` given), both relative to the spec's
folder. ``aggregate`` (``"mean"``, the default, ``"normalized"`` or ``"worst"``) is how a cell's
named scenarios' costs become one (:func:`wmr_gym.cost.aggregate_cost`). Each cell's
settings are checked exactly as ``python -m tune tune`` checks its command line
(:class:`tune.search.settings.SearchConfig`), so a cell is the search that command would run.
A grid of more than :data:`MAX_CELLS` cells is refused.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import sys
from dataclasses import dataclass

from wmr_gym import SCENARIOS
from wmr_gym.controllers import CONTROLLERS, gains_class
from wmr_gym.robot_file import load_robot
from wmr_gym.validation import positive

from ..defaults import MAX_CELLS
from ..errors import InputError, SettingError
from ..files.path_csv import load_path_scenario
from .optimizers import OPTIMIZERS, default_popsize
from .settings import (
    DEFAULT_BUDGET,
    DEFAULT_VARIANTS,
    MAX_GENERATION_RUNS,
    PAPER_SCENARIOS,
    PAPER_TORQUE_LIMIT,
    SearchConfig,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - the conditional dependency of Python 3.10
    import tomli as tomllib

MAX_SPEC_BYTES = 1_000_000
MAX_SHOWN = 60  # characters of a value or key shown in a message

_INT, _NUMBER, _NUMBER_OR_NONE, _TEXT = "an integer", "a number", "a number or 'none'", "a string"
# key: (kind of one value, default); the grid's order is this order.
AXES: dict[str, tuple[str, object]] = {
    "controller": (_TEXT, list(CONTROLLERS)),
    "optimizer": (_TEXT, "cmaes"),
    "scenarios": (_TEXT, "+".join(PAPER_SCENARIOS)),
    "scenario_set": (_TEXT, None),
    "variants": (_INT, DEFAULT_VARIANTS),
    "set_seed": (_INT, 0),
    "risk": (_TEXT, "mean"),
    "aggregate": (_TEXT, None),
    "torque_limit": (_NUMBER_OR_NONE, PAPER_TORQUE_LIMIT),
    "budget": (_INT, DEFAULT_BUDGET),
    "popsize": (_INT, None),
    "seed": (_INT, 0),
    "robot": (_TEXT, None),
    "path": (_TEXT, None),
    "speed": (_NUMBER, None),
}
ROBUST_KEYS = ("scenario_set", "variants", "set_seed", "risk")
FILE_KEYS = ("robot", "path")  # file names, relative to the spec's folder


@dataclass(frozen=True)
class Cell:
    """One search of a sweep.

    Attributes:
        params: the cell's axis values (JSON-ready; keys of :data:`AXES` that apply).
        config: the search's settings.
    """

    params: dict
    config: SearchConfig

    @property
    def key(self) -> str:
        """A name for the cell's result file, unique to its settings."""
        text = json.dumps(self.params, sort_keys=True)
        digest = hashlib.sha256(text.encode()).hexdigest()[:12]
        p = self.params
        return f"{p['controller']}-{p['optimizer']}-seed{p['seed']}-{digest}"

    @property
    def label(self) -> str:
        return ", ".join(f"{k} {v}" for k, v in self.params.items())


def _shown(value: object) -> str:
    """A spec value for a message: its repr cut short (a key or list can be as long, or nested
    as deep, as the file allows)."""
    try:
        text = repr(value)
    except RecursionError:
        text = f"a {type(value).__name__} nested too deeply to show"
    return text if len(text) <= MAX_SHOWN else text[: MAX_SHOWN - 3] + "..."


def _check_value(key: str, kind: str, value: object) -> object:
    ok = {
        _INT: isinstance(value, int) and not isinstance(value, bool),
        _TEXT: isinstance(value, str),
        _NUMBER: isinstance(value, (int, float)) and not isinstance(value, bool),
        _NUMBER_OR_NONE: (isinstance(value, (int, float)) and not isinstance(value, bool))
        or (isinstance(value, str) and value.strip().lower() == "none"),
    }[kind]
    if not ok:
        raise InputError(f"{key} must be {kind} or a list of them, got {_shown(value)}")
    if kind == _NUMBER_OR_NONE and isinstance(value, str):
        return None
    if kind in (_NUMBER, _NUMBER_OR_NONE):
        try:
            return positive(key, value, "m/s" if key == "speed" else "N m")
        except ValueError as exc:
            raise InputError(str(exc)) from None
    return value


def _axis(key: str, raw: object) -> list:
    kind, _ = AXES[key]
    values = raw if isinstance(raw, list) else [raw]
    if not values:
        raise InputError(f"{key} is an empty list; give at least one value")
    values = [_check_value(key, kind, v) for v in values]
    repeated = sorted({repr(v) for v in values if values.count(v) > 1})
    if repeated:
        raise InputError(f"{key} lists {', '.join(repeated)} more than once")
    return values


def check_generation_runs(params: dict) -> None:
    """SettingError unless a robust cell's generation, its candidates x ``variants`` runs, is
    within tune's cap (:data:`MAX_GENERATION_RUNS`): SearchConfig checks the same, but only after
    drawing the variants, which takes about 20 s per cell at 100,000 of them."""
    if params.get("scenario_set") is None or not isinstance(params.get("variants"), int):
        return
    controller, optimizer = params.get("controller"), params.get("optimizer")
    popsize = params.get("popsize")
    if popsize is None:
        if controller not in CONTROLLERS or optimizer not in OPTIMIZERS:
            return  # SearchConfig names the unknown one
        popsize = default_popsize(optimizer, len(gains_class(controller).names()))
    runs = popsize * params["variants"]
    if runs > MAX_GENERATION_RUNS:
        raise SettingError(
            "variants",
            f"{params['variants']} x popsize {popsize} is {runs} runs per generation; at most "
            f"{MAX_GENERATION_RUNS}",
        )


def cell_config(params: dict, base: str | os.PathLike = ".") -> SearchConfig:
    """The search of one cell, its settings checked by :class:`SearchConfig` as every search's
    are; InputError naming the cell and the bad setting. ``robot`` and ``path`` files are read
    relative to the folder ``base``."""
    label = ", ".join(f"{k} {v}" for k, v in params.items())
    settings = {k: v for k, v in params.items() if k not in ("scenarios", *FILE_KEYS, "speed")}
    try:
        robot = None
        if params.get("robot") is not None:
            try:
                robot = load_robot(os.path.join(base, params["robot"]))
            except ValueError as exc:
                raise InputError(f"robot: {exc}") from None
            settings["robot"] = robot.params
            if robot.torque_limit_given and "torque_limit" not in params:
                settings["torque_limit"] = robot.torque_limit
        if params.get("scenario_set") is None:
            names = params["scenarios"].split("+") if params.get("scenarios") else []
            scenarios = [
                SCENARIOS[n].with_options(plant=robot.params, realism=robot.realism)
                if robot is not None and n in SCENARIOS
                else n
                for n in names
            ]
            if params.get("path") is not None:
                scenarios.append(
                    load_path_scenario(
                        os.path.join(base, params["path"]),
                        params.get("speed"),
                        None,
                        robot,
                        settings.get("dt", 1e-3),
                    )
                )
            settings["scenarios"] = tuple(scenarios)
        elif params.get("path") is not None:
            raise InputError("path and scenario_set exclude each other; give one")
        check_generation_runs(params)
        return SearchConfig(**settings)
    except (SettingError, InputError) as exc:
        raise InputError(f"cell ({label}): {exc}") from None


def expand(spec: dict, base: str | os.PathLike = ".") -> list[Cell]:
    """Every cell of a parsed spec, checked; InputError naming the first bad key or value. Files
    (``robot``, ``path``) are relative to the folder ``base``."""
    unknown = sorted(set(spec) - set(AXES))
    if unknown:
        raise InputError(f"unknown key {_shown(unknown[0])}; allowed: {', '.join(AXES)}")
    robust = "scenario_set" in spec
    if robust and "scenarios" in spec:
        raise InputError("scenarios and scenario_set exclude each other; give one")
    if not robust:
        stray = [k for k in ROBUST_KEYS if k in spec]
        if stray:
            raise InputError(f"{stray[0]} goes with scenario_set")
    axes = {}
    for key, (_, default) in AXES.items():
        if key in spec:
            axes[key] = _axis(key, spec[key])
        elif key == "scenarios" and "path" in spec:
            continue  # a path alone is the cell's one scenario
        elif key == "torque_limit" and "robot" in spec:
            continue  # the robot file's limit, else the search's default
        elif default is not None and (robust or key not in ROBUST_KEYS):
            axes[key] = _axis(key, default)
    if "speed" in spec and "path" not in spec:
        raise InputError("speed goes with path")
    if robust:
        axes.pop("scenarios", None)
    n = 1
    for values in axes.values():
        n *= len(values)
    if n > MAX_CELLS:
        raise InputError(f"the grid has {n} cells, more than the {MAX_CELLS} a sweep may hold")
    cells = []
    for combo in itertools.product(*axes.values()):
        params = dict(zip(axes, combo, strict=True))
        cells.append(Cell(params, cell_config(params, base)))
    return cells


def load_spec(path: str | os.PathLike) -> list[Cell]:
    """The cells of the TOML spec at ``path``; InputError (one line, naming the file) if it cannot
    be read, is not TOML, or holds a bad key or value."""
    shown = os.fspath(path)
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_SPEC_BYTES + 1)
    except OSError as exc:
        raise InputError(f"{shown!r}: cannot read the spec ({exc.strerror or exc})") from None
    if len(data) > MAX_SPEC_BYTES:
        raise InputError(f"{shown!r}: a spec is at most {MAX_SPEC_BYTES} bytes")
    # tomllib parses arrays and tables by recursion, so a spec nested thousands deep raises
    # RecursionError (thousands of lines of traceback); so could a walk over such a value.
    too_deep = f"{shown!r}: the spec is nested too deeply to be read (a spec's values are flat)"
    try:
        spec = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError(f"{shown!r}: the spec is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{shown!r}: not valid TOML ({exc})") from None
    except RecursionError:
        raise InputError(too_deep) from None
    try:
        return expand(spec, os.path.dirname(os.path.abspath(path)))
    except InputError as exc:
        raise InputError(f"{shown!r}: {exc}") from None
    except RecursionError:
        raise InputError(too_deep) from None
