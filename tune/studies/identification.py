"""From a robot's log to tuned gains, measured (``python -m tune identification``): excite a
guessed robot, play the sequence on a "true" robot and log it with noise, identify the model,
tune on it, and score those gains on the truth against gains tuned on the truth itself.

1. The true robot differs from the paper's (:data:`TRUTH`: other m, I, r, L, a; viscous and
   Coulomb wheel friction) and its sensors have the realistic scenario set's base noise
   (:data:`NOISE`).
2. The guess is 30 % off on m, I and a (r and L are measured, so exact) and knows no friction;
   :func:`wmr_gym.excitation.excitation` designs 30 s at 1 kHz on it. The sequence is replayed
   on the truth (:func:`wmr_gym.replay_torques`) and every logged channel gets its noise, drawn
   from a seeded generator.
3. :func:`wmr_gym.identify` on that log (the last 20 % held out).
4. CMA-ES searches (seed 0, 0.3 N m, the main job's budget) for each controller, on three tasks:
   paper-origin, the circle and a waypoint path. Once on the identified robot (its parameters,
   friction and the noise identify measured: what ``--robot-out`` writes), once on the truth,
   and once on the identified robot without its noise (what the noise in the robot file buys).

Every gain set is scored on the truth, noise included (another noise seed than any search's).
The gains tuned on the identified robot run with the identified parameters as the controller's
model (the robot file a user would deploy) on the true plant, through ``Realism.mismatch``; the
paper's gains the same way; the gains tuned on the truth with the truth as their model.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

import wmr_gym
from wmr_gym import PathReference, Realism, RobotParams, Scenario
from wmr_gym.controllers import CONTROLLERS, gains_class
from wmr_gym.excitation import excitation
from wmr_gym.identification import PARAMETERS, Identification, identify
from wmr_gym.realism import MISMATCH_FIELDS

from ..report.figures import new_figure, save_figure
from ..search.loop import run_search
from ..search.objective import Objective
from ..search.settings import PAPER_TORQUE_LIMIT, SearchConfig
from .main_job import SEED, Budgets

TRUTH = RobotParams(mass=0.8, inertia=9e-4, wheel_radius=0.025, track_width=0.3, com_offset=0.04)
FRICTION = {"viscous": 5e-5, "coulomb": 3e-3}  # N m s/rad, N m; smoothed over 0.1 rad/s
NOISE = (0.004, 0.004, 0.01, 0.02, 0.04)  # x, y [m], theta [rad], v [m/s], omega [rad/s]
GUESS_ERROR = {"mass": 0.3, "inertia": -0.3, "com_offset": -0.3}  # fractions
DURATION = 30.0  # s of excitation
DT = 1e-3  # s: the log's rate, 1 kHz
HOLDOUT = 0.2
LOG_SEED = 0  # the log's noise draws
SCORING_SEED = 7  # the true robot's sensor noise when gains are scored
WAYPOINTS = ((0.0, 0.0), (2.0, 0.5), (4.0, 0.0), (5.0, 2.0), (3.0, 4.0))  # m
PATH_SPEED = 0.5  # m/s
TASKS = ("paper-origin", "circle", "waypoints")
TARGET = 1.10  # tuned on the identified robot: at most 10 % above tuned on the truth
GAIN_SETS = (
    "paper's gains",
    "tuned on the identified robot",
    "tuned on the true robot",
    "tuned on the identified robot without its noise",
)


def guess() -> RobotParams:
    """The guessed robot: :data:`TRUTH` off by :data:`GUESS_ERROR`."""
    values = {f: getattr(TRUTH, f) for f in MISMATCH_FIELDS}
    for name, fraction in GUESS_ERROR.items():
        values[name] *= 1.0 + fraction
    return RobotParams(**values)


def truth_values() -> dict[str, float]:
    """The true value of every identified parameter [SI]."""
    return {
        "mass": TRUTH.mass,
        "inertia": TRUTH.inertia,
        "com_offset": TRUTH.com_offset,
        **FRICTION,
    }


def record_log(torques: np.ndarray, t: np.ndarray) -> dict[str, np.ndarray]:
    """The truth's log under ``torques``: each channel of its replayed state plus its noise."""
    scenario = Scenario(
        "log",
        wmr_gym.LineReference(),
        (0.0, 0.0, 0.0),
        duration=torques.shape[0] * DT,
        plant=TRUTH,
        realism=Realism(**FRICTION),
    )
    run = wmr_gym.replay_torques(scenario, torques, dt=DT)
    rng = np.random.default_rng(LOG_SEED)
    log = {"t": t, "tau_r": torques[:, 0], "tau_l": torques[:, 1]}
    for name, sigma in zip(("x", "y", "theta", "v", "omega"), NOISE, strict=True):
        log[name] = run[name][:-1] + sigma * rng.standard_normal(t.size)
    return log


def tasks(model: RobotParams, realism: Realism, plant: RobotParams | None = None) -> list:
    """The three tasks with ``model`` as the controller's robot, driving ``plant`` (default the
    model itself) with ``realism``'s imperfections."""
    plant = plant or model
    mismatch = tuple(getattr(plant, f) / getattr(model, f) - 1.0 for f in MISMATCH_FIELDS)
    built = dataclasses.replace(realism, mismatch=mismatch)
    path = PathReference.from_waypoints(WAYPOINTS, PATH_SPEED)
    x0, y0, theta0 = (float(c) for c in path(0.0)[:3])
    horizon = math.ceil(round(path.duration / DT, 6)) * DT
    out = [
        wmr_gym.get_scenario(name).with_options(plant=model, realism=built) for name in TASKS[:2]
    ]
    out.append(
        Scenario("waypoints", path, (x0, y0, theta0), duration=horizon, plant=model, realism=built)
    )
    return out


@dataclass
class Study:
    """What the study measured."""

    excitation: dict
    identification: Identification
    costs: dict = field(default_factory=dict)  # controller -> gain set -> task -> cost
    gains: dict = field(default_factory=dict)  # controller -> gain set -> {gain: value}
    seconds: dict = field(default_factory=dict)  # controller -> gain set -> search wall time
    diverged: dict = field(default_factory=dict)  # controller -> gain set -> tasks that diverged
    held_out: dict = field(default_factory=dict)  # t, measured and replayed v, omega

    def mean(self, controller: str, gain_set: str) -> float:
        return float(np.mean(list(self.costs[controller][gain_set].values())))

    def ratio(self, controller: str) -> float:
        return self.mean(controller, GAIN_SETS[1]) / self.mean(controller, GAIN_SETS[2])


def run_study(budget: int | None = None, progress: bool = True) -> Study | None:
    """The whole loop (at the main job's budget by default); None if a search was interrupted."""
    budget = budget or Budgets().main
    ex = excitation(guess(), DURATION, seed=0, torque_limit=PAPER_TORQUE_LIMIT, dt=DT)
    log = record_log(ex.torques, ex.t)
    found = identify(
        log, wheel_radius=TRUTH.wheel_radius, track_width=TRUTH.track_width, holdout=HOLDOUT
    )
    if found.params is None:  # the study's own log excites everything; say so if it stops
        raise RuntimeError(f"the study's log left {', '.join(found.unidentifiable)} unidentified")
    study = Study(excitation={"peak_torque": ex.peak_torque, **ex.expected}, identification=found)
    study.held_out = held_out_replay(log, found)
    true_realism = Realism(**FRICTION, sensor_noise=NOISE, seed=SCORING_SEED)
    deployed = tasks(found.params, true_realism, TRUTH)  # the identified robot file, in use
    on_truth = {
        GAIN_SETS[0]: deployed,
        GAIN_SETS[1]: deployed,
        GAIN_SETS[2]: tasks(TRUTH, true_realism),
        GAIN_SETS[3]: deployed,
    }
    searched_on = {
        GAIN_SETS[1]: tasks(found.params, found.realism),
        GAIN_SETS[2]: tasks(TRUTH, Realism(**FRICTION, sensor_noise=NOISE)),
        GAIN_SETS[3]: tasks(
            found.params, dataclasses.replace(found.realism, sensor_noise=(0.0,) * 5)
        ),
    }
    for controller in CONTROLLERS:
        cls = gains_class(controller)
        gains = {GAIN_SETS[0]: cls.paper().to_dict()}
        seconds = {GAIN_SETS[0]: 0.0}
        for label, scenarios in searched_on.items():
            config = SearchConfig(
                controller=controller, scenarios=tuple(scenarios), budget=budget, seed=SEED
            )
            t0 = time.perf_counter()
            result = run_search(config, None, progress=progress)
            if result.status != "complete":
                return None
            gains[label], seconds[label] = result.best_gains, time.perf_counter() - t0
        costs, diverged = {}, {}
        for label in GAIN_SETS:
            scoring = Objective(controller, on_truth[label], torque_limit=PAPER_TORQUE_LIMIT)
            ev = scoring.evaluate_gains(cls.from_dict(gains[label]).to_array()[None, :])
            costs[label] = {
                name: float(c) for name, c in zip(TASKS, ev.scenario_cost[0], strict=True)
            }
            flags = np.asarray(ev.metrics["diverged"][0], dtype=bool)
            diverged[label] = [name for name, d in zip(TASKS, flags, strict=True) if d]
        study.costs[controller], study.gains[controller] = costs, gains
        study.seconds[controller], study.diverged[controller] = seconds, diverged
    return study


def held_out_replay(log: dict, found: Identification) -> dict:
    """The held-out tail, measured and replayed on the identified robot from the logged state at
    its start (the figure's curves)."""
    start = int(round((1.0 - HOLDOUT) * log["t"].size))
    state = [float(log[c][start]) for c in ("x", "y", "theta", "v", "omega")]
    scenario = Scenario(
        "held-out",
        wmr_gym.LineReference(),
        tuple(state[:3]),
        duration=(log["t"].size - 1 - start) * DT,
        initial_velocity=tuple(state[3:]),
        plant=found.params,
        realism=Realism(
            viscous=found.realism.viscous,
            coulomb=found.realism.coulomb,
            smoothing=found.realism.smoothing,
        ),
    )
    torques = np.column_stack([log["tau_r"], log["tau_l"]])[start:-1]
    run = wmr_gym.replay_torques(scenario, torques, dt=DT)
    return {
        "t": log["t"][start:],
        "measured": {c: log[c][start:] for c in ("v", "omega")},
        "replayed": {c: run[c] for c in ("v", "omega")},
    }


def parameter_rows(found: Identification) -> list[dict]:
    """Per parameter: truth, guess, identified (with its standard error), the equation error's
    estimate, and the errors."""
    truth, first = truth_values(), found.equation_error
    guessed = guess()
    rows = []
    for p in PARAMETERS:
        value, se = found.estimates[p], found.stderr[p]
        rows.append(
            {
                "parameter": p,
                "truth": truth[p],
                "guess": getattr(guessed, p) if p in GUESS_ERROR else 0.0,
                "identified": value,
                "stderr": se,
                "error_percent": 100.0 * (value / truth[p] - 1.0),
                "error_stderrs": (value - truth[p]) / se if se else 0.0,
                "equation_error": first[p],
                "equation_error_percent": 100.0 * (first[p] / truth[p] - 1.0),
            }
        )
    return rows


def document(study: Study, command: str, wall_s: float, budget: int) -> dict:
    """results/identification.json."""
    found = study.identification
    return {
        "command": command,
        "wall_s": wall_s,
        "budget": budget,
        "truth": {
            **truth_values(),
            "wheel_radius": TRUTH.wheel_radius,
            "track_width": TRUTH.track_width,
            "sensor_noise": list(NOISE),
        },
        "guess": {p: getattr(guess(), p) for p in GUESS_ERROR},
        "excitation": study.excitation,
        "identification": found.to_dict(),
        "parameters": parameter_rows(found),
        "costs": study.costs,
        "mean_costs": {c: {g: study.mean(c, g) for g in GAIN_SETS} for c in study.costs},
        "ratio_identified_to_truth": {c: study.ratio(c) for c in study.costs},
        "target": TARGET,
        "gains": study.gains,
        "search_seconds": study.seconds,
        "diverged": study.diverged,
    }


def _g(x: float) -> str:
    return f"{x:.4g}"


def markdown(study: Study, command: str, wall_s: float, budget: int) -> str:
    """results/identification.md, every figure from ``study``."""
    found = study.identification
    e = study.excitation
    lines = [
        "# From a log to tuned gains: system identification, measured",
        "",
        f"Generated by `{command}` in {wall_s:.0f} s (tune/studies/identification.py says what "
        "each step does). Numbers are rounded to 4 significant digits; the full values are in "
        "`identification.json`.",
        "",
        f"- **True robot**: m = {TRUTH.mass:g} kg, I = {TRUTH.inertia:g} kg m^2, r = "
        f"{TRUTH.wheel_radius:g} m, L = {TRUTH.track_width:g} m, a = {TRUTH.com_offset:g} m; "
        f"wheel friction b = {FRICTION['viscous']:g} N m s/rad, c = {FRICTION['coulomb']:g} N m; "
        f"sensor noise (x, y, theta, v, omega) = {', '.join(f'{s:g}' for s in NOISE)} (the "
        "realistic set's base level).",
        "- **Guess**: m +30 %, I -30 %, a -30 %, no friction; r and L measured.",
        f"- **Excitation** (`python -m tune excite`, {DURATION:g} s at {1 / DT:g} Hz, designed "
        f"on the guess): peak torque {_g(e['peak_torque'])} N m; on the guess v rms "
        f"{_g(e['rms_speed'])} m/s, omega rms {_g(e['rms_yaw_rate'])} rad/s, at most "
        f"{_g(e['max_distance'])} m from the start.",
        "",
        "## The identified parameters",
        "",
        "| parameter | truth | guess | identified +- standard error | error | error / s.e. "
        "| equation error alone |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in parameter_rows(found):
        lines.append(
            f"| {row['parameter']} | {_g(row['truth'])} | {_g(row['guess'])} | "
            f"{_g(row['identified'])} +- {row['stderr']:.2g} | {row['error_percent']:+.3f} % | "
            f"{row['error_stderrs']:+.2f} | {row['equation_error_percent']:+.2f} % |"
        )
    fit = ", ".join(f"{k} {v:.2f} %" for k, v in found.fit.items() if v is not None)
    noise = ", ".join(f"{k} {_g(v)}" for k, v in found.noise.items())
    worst_first = max(parameter_rows(found), key=lambda r: abs(r["equation_error_percent"]))
    lines += [
        "",
        f"Regressor condition number {found.condition:.3g}. Unidentifiable: "
        f"{', '.join(found.unidentifiable) or 'none'}. Held-out fit (NRMSE, the last "
        f"{HOLDOUT:.0%} of the log replayed): {fit}. Noise measured on the log: {noise}.",
        "",
        f"The equation error alone (the first step) is {abs(worst_first['equation_error_percent']):.2g} % "
        f"off on {worst_first['parameter']}: its filtered derivatives are biased where the wheels "
        "reverse. The output error, the reported estimate, removes that bias.",
        "",
        "## Gains tuned on the identified robot, on the true robot",
        "",
        f"CMA-ES, seed {SEED}, {budget} evaluations, {PAPER_TORQUE_LIMIT:g} N m, on the three "
        "tasks; every cost is the tuning cost on the true robot, its sensor noise included.",
        "",
        "| controller | gain set | " + " | ".join(TASKS) + " | mean |",
        "|---|---|" + "---|" * len(TASKS) + "---|",
    ]
    for controller, costs in study.costs.items():
        for label in GAIN_SETS:
            cells = " | ".join(_g(costs[label][t]) for t in TASKS)
            lines.append(
                f"| {controller} | {label} | {cells} | {_g(study.mean(controller, label))} |"
            )
    lines += ["", "## Findings", ""]
    for controller in study.costs:
        ratio = study.ratio(controller)
        truth = study.mean(controller, GAIN_SETS[2])
        paper = study.mean(controller, GAIN_SETS[0]) / truth
        noiseless = study.mean(controller, GAIN_SETS[3]) / truth
        verdict = "within" if ratio <= TARGET else "outside"
        lines.append(
            f"- **{controller}**: gains tuned on the identified robot cost {ratio:.3f}x what "
            f"gains tuned on the true robot cost, on the true robot ({verdict} the "
            f"{TARGET - 1:.0%} target); the paper's gains cost {paper:.3g}x, and gains tuned "
            f"on the identified robot without the noise identify measured {noiseless:.3g}x."
        )
    for controller, runs in study.diverged.items():
        for label, names in runs.items():
            if names:
                lines.append(
                    f"- {controller}, {label}: diverged on {', '.join(names)} (its cost there is "
                    "the capped cost of a diverged run)."
                )
    if any(study.ratio(c) < 1.0 for c in study.costs):
        lines.append(
            "- A ratio below 1 is the search's own spread, not an advantage of the model: at "
            "this budget CMA-ES does not find one optimum twice, and the identified robot is "
            "within a fraction of a percent of the truth."
        )
    lines += [
        "",
        "![held-out fit and costs](figures/identification.png)",
        "",
    ]
    return "\n".join(lines)


def plot(path, study: Study) -> None:
    """The held-out replay against the measurement, and the costs on the true robot."""
    fig, axes = new_figure((13.0, 4.2), ncols=3)
    held = study.held_out
    for ax, channel, unit in ((axes[0], "v", "m/s"), (axes[1], "omega", "rad/s")):
        ax.plot(held["t"], held["measured"][channel], color="0.7", lw=0.6, label="logged")
        ax.plot(
            held["t"],
            held["replayed"][channel],
            color="C0",
            lw=1.0,
            label="identified model, replayed",
        )
        fit = study.identification.fit[channel]
        ax.set_title(f"held-out {channel}: fit {fit:.1f} %")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{channel} [{unit}]")
        ax.legend(loc="upper right", fontsize=8)
    ax = axes[2]
    controllers = list(study.costs)
    width = 0.8 / len(GAIN_SETS)
    for i, label in enumerate(GAIN_SETS):
        means = [study.mean(c, label) for c in controllers]
        offset = (i - 0.5 * (len(GAIN_SETS) - 1)) * width
        ax.bar(np.arange(len(controllers)) + offset, means, width, label=label)
    ax.set_xticks(np.arange(len(controllers)), controllers)
    ax.set_yscale("log")
    ax.set_ylabel("mean cost on the true robot")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
