"""The bound cache's files: where a cached bound of a scenario and torque limit lives, and reading
it strictly (:func:`cached`), with no CasADi.

``python -m tune bound`` (:mod:`tune.studies.bounds`) solves the bounds and writes one JSON file
per scenario and torque limit into ``results/bounds/``; the main job, the benchmark and the
tuner's references (:mod:`tune.search.references`) read them here.

A cache file is named by the exact torque limit (and window), and read strictly: a document that
does not parse, holds a non-finite number, a field of the wrong type, or was computed for another
scenario, limit, window, robot or settings is ignored, with one warning line on stderr naming the
file and the field (the bound then counts as not cached).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import wmr_gym

if TYPE_CHECKING:
    from wmr_gym import Scenario

UNAVAILABLE = (
    'bound n/a: python -m tune bound --scenario {scenario} (pip install "wmr-gym[bounds]")'
)

CACHE = Path("results") / "bounds"
KINDS = ("minimum_time_band", "minimum_time_exact", "minimum_cost")


def settings() -> dict:
    """What a cached bound depends on besides (scenario, torque limit); needs no CasADi
    (:mod:`wmr_gym.bounds` imports it only to solve)."""
    from wmr_gym import bounds

    return {
        "dt": 1e-3,
        "guess": {bounds.GUESS_CONTROLLER: bounds.GUESS_GAINS.to_dict()},
        "weights": vars(wmr_gym.CostWeights()),
        "window_change": bounds.WINDOW_CHANGE,
        "unsettled": bounds.UNSETTLED,
        "band_margin": bounds.BAND_MARGIN,
    }


def task_tag(scenario: str | Scenario) -> str:
    """The part of a cache file's name that tells a scenario of one's own (another robot, a
    path of one's own) from the built-in one of its name: empty for a built-in scenario, else
    ``-task`` and a digest of its record (:mod:`wmr_gym.scenario_records`)."""
    from wmr_gym.scenario_records import scenario_record

    record = scenario_record(scenario)
    if isinstance(record, str):
        return ""
    text = json.dumps(record, sort_keys=True)
    return "-task" + hashlib.sha256(text.encode()).hexdigest()[:10]


def scenario_name(scenario: str | Scenario) -> str:
    """A scenario's name, given the name or the Scenario."""
    return scenario if isinstance(scenario, str) else scenario.name


def number_tag(value: float) -> str:
    """A number as it appears in a cache file's name: ``{:g}`` where that is exact (0.3 -> "0.3",
    1.0 -> "1", the committed names), else the shortest exact form (0.3000004 -> "0.3000004"),
    so that two limits never share a file."""
    short = f"{value:g}"
    return short if float(short) == value else repr(float(value))


def cache_path(
    scenario: str | Scenario,
    torque_limit: float,
    folder: Path = CACHE,
    window: float | None = None,
) -> Path:
    """The cache file of (scenario, limit), or of a bound over a given cost ``window`` [s]; a
    scenario of one's own is cached apart from the built-in one of its name (:func:`task_tag`)."""
    given = "" if window is None else f"-window{number_tag(window)}s"
    limit = number_tag(torque_limit)
    return folder / f"{scenario_name(scenario)}{task_tag(scenario)}-{limit}Nm{given}.json"


def torques_path(json_path: Path) -> Path:
    """The archive beside a cache file holding its three torque sequences (``.npz``, one
    ``t, tau_r, tau_l`` array per kind), so that anyone can replay a cached bound."""
    return json_path.with_suffix(".npz")


def cached(
    scenario: str | Scenario,
    torque_limit: float,
    folder: Path = CACHE,
    window: float | None = None,
) -> dict | None:
    """The cached document of (scenario, limit[, window]) if it exists, is valid
    (:func:`check_document`) and was computed for exactly these and today's :func:`settings`;
    else None, with one warning line on stderr if a file is there but unusable. Needs no
    CasADi."""
    path = cache_path(scenario, torque_limit, folder, window)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"), parse_constant=_NonFinite)
        check_document(doc, scenario, torque_limit, window)
    except FileNotFoundError:
        return None  # not computed yet: no warning, the callers say how to compute it
    except (OSError, ValueError, RecursionError, BadCache) as exc:  # RecursionError: nesting
        warning = f"warning: ignoring the bound cache {os.fspath(path)!r}: {_problem(exc)}"
        print(warning, file=sys.stderr)
        return None
    return doc


class BadCache(Exception):
    """A cache document that cannot be used; the message names the field."""


class _NonFinite:
    """What JSON's NaN / Infinity / -Infinity parse to (``parse_constant``): no number, so every
    check of a field holding one fails, naming the field."""

    def __init__(self, token: str) -> None:
        self.token = token

    def __repr__(self) -> str:
        return self.token


def _problem(exc: BaseException) -> str:
    """What is wrong with a cache file, for its warning line."""
    if isinstance(exc, UnicodeDecodeError):
        return "not UTF-8 text"
    if isinstance(exc, json.JSONDecodeError):
        return f"not JSON ({exc.msg}, line {exc.lineno})"
    if isinstance(exc, OSError):
        return f"cannot read it ({exc.strerror or exc})"
    return " ".join(str(exc).split())


def check_document(
    doc, scenario: str | Scenario, torque_limit: float, window: float | None = None
) -> None:
    """BadCache naming the first field of ``doc`` that is not what a bound of (scenario,
    limit[, window]) computed with today's :func:`settings` holds, or that is not a finite
    number where one is read downstream."""
    if not isinstance(doc, dict):
        raise BadCache(f"the document is a {type(doc).__name__}, not an object")
    found = _non_finite(doc, "")
    if found is not None:
        where, value = found
        raise BadCache(f"{where} is {value!r}, not a finite number")
    _check_task(doc, scenario, torque_limit, window)
    for kind in KINDS:
        _positive(doc, kind)
    _check_records(doc)
    if doc.get("settings") != json.loads(json.dumps(settings())):
        raise BadCache("settings differ from today's (python -m tune bound recomputes it)")


def _check_task(doc: dict, scenario: str | Scenario, torque_limit: float, window) -> None:
    """The scenario, limit, window and robot the document was computed for are the ones asked
    for."""
    if doc.get("scenario") != scenario_name(scenario):
        raise BadCache(f"scenario {doc.get('scenario')!r} is not {scenario_name(scenario)!r}")
    limit = doc.get("torque_limit")
    if not _number(limit) or limit != torque_limit:
        raise BadCache(f"torque_limit {limit!r} is not {torque_limit!r}")
    span = _positive(doc, "window")
    if window is not None and abs(span - window) > 1e-9 * max(1.0, window):
        raise BadCache(f"window {span!r} is not {window!r}")
    from wmr_gym.scenario_records import scenario_record

    record = scenario_record(scenario)
    own = None if isinstance(record, str) else json.loads(json.dumps(record))
    if doc.get("task") != own:
        raise BadCache("task is not the record of this scenario and robot")


def _check_records(doc: dict) -> None:
    """The per-kind records are of the types ``python -m tune bound`` writes."""
    for field in ("residuals", "convergence", "intervals", "seconds"):
        records = doc.get(field)
        if not isinstance(records, dict) or set(records) != set(KINDS):
            raise BadCache(f"{field} is not an object with one entry per kind ({', '.join(KINDS)})")
    for kind in KINDS:
        residual = doc["residuals"][kind]
        if not isinstance(residual, dict) or not all(_number(v) for v in residual.values()):
            raise BadCache(f"residuals.{kind} is not an object of numbers")
        if not isinstance(doc["convergence"][kind], dict):
            raise BadCache(f"convergence.{kind} is not an object")
        n = doc["intervals"][kind]
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise BadCache(f"intervals.{kind} {n!r} is not a whole number >= 1")
        t = doc["seconds"][kind]
        if not _number(t) or t < 0:
            raise BadCache(f"seconds.{kind} {t!r} is not a number >= 0")
    if not isinstance(doc.get("torques_sha256", ""), str):
        raise BadCache("torques_sha256 is not a string")


def _number(value) -> bool:
    """A finite int or float (not a bool, which JSON's true would be)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _positive(doc: dict, field: str) -> float:
    """``doc[field]``, BadCache unless a finite number > 0 (a 0 would divide the ratios by
    zero downstream)."""
    value = doc.get(field)
    if not _number(value) or value <= 0:
        raise BadCache(f"{field} {value!r} is not a finite number > 0")
    return value


def _non_finite(value, where: str) -> tuple[str, object] | None:
    """The dotted name and value of the first NaN or infinity in ``value`` (1e309 parses as
    inf), else None."""
    if isinstance(value, _NonFinite) or (isinstance(value, float) and not math.isfinite(value)):
        return where or "the document", value
    if isinstance(value, dict):
        items = value.items()
    elif isinstance(value, list):
        items = enumerate(value)
    else:
        return None
    for key, item in items:
        found = _non_finite(item, f"{where}.{key}" if where else str(key))
        if found is not None:
            return found
    return None
