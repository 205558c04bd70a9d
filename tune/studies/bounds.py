"""The bound cache: the optimal open-loop bounds of a scenario (:mod:`wmr_gym.bounds`, needs
CasADi to solve, not to read), their replay residuals, the torque sequences and a figure.

``python -m tune bound`` solves them and stores their JSON document in the cache
``results/bounds/`` (one file per scenario and torque limit, holding the settings it was computed
with) with an archive of the torque sequences beside it; the main job and the benchmark read it
for the ratios in their tables and never solve a bound themselves.

A cache file is named by the exact torque limit (and window), and read strictly: a document that
does not parse, holds a non-finite number, a field of the wrong type, or was computed for another
scenario, limit, window, robot or settings is ignored, with one warning line on stderr naming the
file and the field (the bound then counts as not cached).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import wmr_gym
from wmr_gym import Scenario
from wmr_gym.atomic import write_atomic_bytes
from wmr_gym.background import call as call_in_child
from wmr_gym.scenario_records import scenario_record

from ..errors import InputError
from ..files.writers import write_csv, write_json
from ..report.figures import new_figure, save_figure

CACHE = Path("results") / "bounds"
KINDS = ("minimum_time_band", "minimum_time_exact", "minimum_cost")
UNAVAILABLE = (
    'bound n/a: python -m tune bound --scenario {scenario} (pip install "wmr-gym[bounds]")'
)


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
    record = scenario_record(scenario)
    if isinstance(record, str):
        return ""
    text = json.dumps(record, sort_keys=True)
    return "-task" + hashlib.sha256(text.encode()).hexdigest()[:10]


def _name(scenario: str | Scenario) -> str:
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
    return folder / f"{_name(scenario)}{task_tag(scenario)}-{limit}Nm{given}.json"


def torques_path(json_path: Path) -> Path:
    """The archive beside a cache file holding its three torque sequences (``.npz``, one
    ``t, tau_r, tau_l`` array per kind), so that anyone can replay a cached bound."""
    return json_path.with_suffix(".npz")


def torques_archive(results: dict) -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **{kind: results[kind].torques for kind in KINDS})
    return buffer.getvalue()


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
    if doc.get("scenario") != _name(scenario):
        raise BadCache(f"scenario {doc.get('scenario')!r} is not {_name(scenario)!r}")
    limit = doc.get("torque_limit")
    if not _number(limit) or limit != torque_limit:
        raise BadCache(f"torque_limit {limit!r} is not {torque_limit!r}")
    span = _positive(doc, "window")
    if window is not None and abs(span - window) > 1e-9 * max(1.0, window):
        raise BadCache(f"window {span!r} is not {window!r}")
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


def require_casadi() -> None:
    """InputError with the install line unless CasADi (the ``bounds`` extra) is importable."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        raise InputError(
            'python -m tune bound needs CasADi: pip install "wmr-gym[bounds]"'
        ) from None


@dataclass(frozen=True)
class Solved:
    """The three bounds of (scenario, limit): the cache document, the solver's records by kind,
    the archive of their torque sequences (whose digest the document names) and the scenario."""

    doc: dict
    results: dict
    archive: bytes
    scenario: str | Scenario


def solve(scenario: str | Scenario, torque_limit: float, window: float | None = None) -> Solved:
    """The three bounds of (scenario, limit), solved in a child process (so that Ctrl-C stops
    even a long IPOPT call at once); InputError if a solve fails."""
    try:
        results = call_in_child(compute, scenario, torque_limit, window)
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"bound on {_name(scenario)}: {exc}") from None
    archive = torques_archive(results)
    doc = document(scenario, torque_limit, results)
    doc["torques_sha256"] = hashlib.sha256(archive).hexdigest()
    return Solved(doc, results, archive, scenario)


def store(solved: Solved, window: float | None = None, out: Path | None = None) -> None:
    """Cache the document and its torque archive (the archive first: a document always names
    its own torques); with ``out``, also each kind's torque sequence as CSV and the figure
    there."""
    doc, results = solved.doc, solved.results
    if out is not None:
        for kind, b in results.items():
            write_csv(out / f"{kind}.csv", ("t", "tau_r", "tau_l"), _csv_rows(b.torques))
        plot_bound(out / "bound.png", solved.scenario, doc["torque_limit"], results["minimum_cost"])
    cache = cache_path(solved.scenario, doc["torque_limit"], window=window)
    write_atomic_bytes(torques_path(cache), solved.archive)
    write_json(cache, doc)


def compute(scenario: str | Scenario, torque_limit: float, window: float | None = None) -> dict:
    """The three bounds of (scenario, limit), by kind: the cost (over ``window`` [s], None for
    the default rule) first, whose kernel replay starts both time problems (a far better start
    than a closed loop)."""
    from wmr_gym import bounds

    task = wmr_gym.get_scenario(scenario)

    # the 2N check beside the window-doubling one where there are two cores for them
    parallel = (os.cpu_count() or 1) >= 2
    cost = bounds.minimum_cost(task, torque_limit, window=window, parallel=parallel)
    start = cost.residual.trajectory
    return {
        "minimum_time_band": bounds.minimum_time(task, torque_limit, guess=start),
        "minimum_time_exact": bounds.minimum_time(task, torque_limit, exact=True, guess=start),
        "minimum_cost": cost,
    }


def document(scenario: str | Scenario, torque_limit: float, results: dict) -> dict:
    """The ``--json`` document (and cache entry) of three bounds; a scenario of one's own is
    recorded as data (``task``)."""
    doc = {
        "scenario": _name(scenario),
        "torque_limit": torque_limit,
        **{kind: results[kind].value for kind in KINDS},
        "window": results["minimum_cost"].window,
        "residuals": {kind: results[kind].residual.to_dict() for kind in KINDS},
        "convergence": {kind: results[kind].convergence for kind in KINDS},
        "intervals": {kind: results[kind].intervals for kind in KINDS},
        "seconds": {kind: results[kind].seconds for kind in KINDS},
        "settings": settings(),
    }
    if task_tag(scenario):
        doc["task"] = scenario_record(scenario)
    if not _finite(doc):
        raise InputError(
            f"bound on {_name(scenario)}: a non-finite number in the result; nothing written"
        )
    return doc


def _finite(value) -> bool:
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(_finite(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return True


def _csv_rows(torques: np.ndarray) -> list:
    rows = [[float(t), float(r), float(ll)] for t, r, ll in torques[:-1]]
    return [*rows, [float(torques[-1, 0]), "", ""]]


def plot_bound(path: Path, scenario: str | Scenario, torque_limit: float, bound) -> None:
    """The minimum-cost trajectory beside the tuned (:data:`~wmr_gym.bounds.GUESS_GAINS`) and the
    paper's backstepping gains over the bound's window: path and position error."""
    from wmr_gym import bounds

    sc = wmr_gym.get_scenario(scenario)
    runs = [("optimal open loop (bound)", bound.residual.trajectory)]
    for label, gains in (
        ("tuned backstepping", bounds.GUESS_GAINS),
        ("paper backstepping", "paper"),
    ):
        tr = wmr_gym.simulate(sc, "backstepping", gains, torque_limit=torque_limit)
        runs.append((label, tr))
    fig, (a, b) = new_figure((11, 4.5), ncols=2)
    t_ref = np.linspace(0.0, bound.window, 200)
    ref = sc.reference(t_ref)
    a.plot(ref[:, 0], ref[:, 1], "k--", lw=1, label="reference")
    for i, (label, tr) in enumerate(runs):
        keep = tr["t"] <= bound.window + 1e-12
        a.plot(tr["x"][keep], tr["y"][keep], f"C{i}", lw=1.2, label=label)
        b.plot(tr["t"][keep], np.hypot(tr["e1"], tr["e2"])[keep], f"C{i}", lw=1.2, label=label)
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.set_aspect("equal", adjustable="datalim")
    a.legend(fontsize=8)
    b.set_xlabel("t [s]")
    b.set_ylabel("position error e_p [m]")
    b.set_yscale("symlog", linthresh=1e-3)
    b.grid(True, alpha=0.3)
    fig.suptitle(f"{sc.name}, {torque_limit:g} N m: minimum cost over {bound.window:g} s")
    fig.tight_layout()
    save_figure(fig, path)
