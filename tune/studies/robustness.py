"""``python -m tune robustness``: does tuning for the ideal model survive the robot as it is built?

For each controller, at the paper's 0.3 N m limit, three gain sets:

- ``robust``: CMA-ES on the CVaR of the worst quarter over 32 training variants of the
  ``realistic`` scenario set (mismatch, sensor noise, friction, disturbance, delay, speed limit);
- ``nominal``: the same search on the same 32 tasks without the imperfections (mean cost);
- ``paper``: the paper's hand-tuned gains.

Each is scored on the held-out split of every scenario set (the same held-out tasks, with each
set's imperfections), then swept over the size of a model mismatch (0 to 40 %) and over the level
of sensor noise on the held-out tasks. Writes ``results/robustness.md``,
``results/figures/robustness_mismatch.png`` and ``robustness_noise.png``, and the searches'
folders under ``results/robustness/``. ``--quick`` shrinks every budget for a smoke run.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

import wmr_gym
from wmr_gym import Realism, ScenarioSet
from wmr_gym.controllers import CONTROLLERS, gains_class
from wmr_gym.robot_file import Robot
from wmr_gym.scenario_sets import SETS

from ..files.writers import write_json, write_text
from ..report.figures import new_figure, save_figure
from ..report.tables import markdown_table
from ..search.held_out import held_out_scores
from ..search.loop import run_search
from ..search.settings import PAPER_TORQUE_LIMIT, SearchConfig

RISK = "cvar:0.25"
FULL = {"variants": 32, "budget": 2000, "held_out": 100, "sweep": 40}
QUICK = {"variants": 4, "budget": 40, "held_out": 8, "sweep": 4}
MISMATCH_SIZES = (0.0, 0.1, 0.2, 0.3, 0.4)
NOISE_LEVELS = (0.0, 0.5, 1.0, 2.0, 4.0)  # times the realistic set's base standard deviations
BASE_NOISE = (0.004, 0.004, 0.01, 0.02, 0.04)  # x [m], y [m], theta [rad], v [m/s], omega [rad/s]
LABELS = ("robust", "nominal", "paper")
ROW_METRICS = (
    ("itae_position", "ITAE pos [m s^2]"),
    ("settling_time_tracking", "settle track [s]"),
    ("settling_time_velocity", "settle vel [s]"),
    ("peak_torque", "peak tau [N m]"),
    ("final_position_error", "final err [m]"),
)


def robust_config(controller: str, sizes: dict, robot: Robot | None = None) -> SearchConfig:
    """The robust search of one controller (CMA-ES, seed 0, :data:`RISK` over the realistic
    training variants, from the paper's gains), on the paper's robot or around ``robot`` at its
    file's torque limit."""
    extra = {}
    if robot is not None:
        extra = {"robot": robot.params, "torque_limit": robot.torque_limit_or(PAPER_TORQUE_LIMIT)}
    return SearchConfig(
        controller=controller,
        budget=sizes["budget"],
        scenario_set="realistic",
        variants=sizes["variants"],
        risk=RISK,
        **extra,
    )


def _swept(controller: str, gains: dict, variants: list, torque_limit: float) -> np.ndarray:
    """(3, n) ITAE of each gain set (LABELS order) on ``variants``; NaN where diverged."""
    cls = gains_class(controller)
    rows = np.array([cls.from_dict(gains[label]).to_array() for label in LABELS])
    m = wmr_gym.rollout_many(variants, controller, rows, torque_limit=torque_limit)
    return np.where(m["diverged"], np.nan, m["itae_position"])


def mismatch_and_noise_sweeps(controller: str, gains: dict, n: int, config: SearchConfig) -> dict:
    """ITAE of the three gain sets on n held-out tasks (on ``config``'s robot, at its torque
    limit) against mismatch size and noise level."""
    plant = wmr_gym.RobotParams.paper() if config.robot is None else config.robot
    tasks = ScenarioSet("nominal", "held_out", 0, plant=plant).draw(n)
    rng = np.random.default_rng(0)
    fractions = rng.uniform(-1.0, 1.0, size=(n, 5))  # scaled by each size: nested draws
    mismatch = [
        _swept(
            controller,
            gains,
            [
                t.with_options(realism=Realism(mismatch=tuple(size * fractions[i])))
                for i, t in enumerate(tasks)
            ],
            config.torque_limit,
        )
        for size in MISMATCH_SIZES
    ]
    noise = [
        _swept(
            controller,
            gains,
            [
                t.with_options(
                    realism=Realism(sensor_noise=tuple(level * s for s in BASE_NOISE), seed=i + 1)
                )
                for i, t in enumerate(tasks)
            ],
            config.torque_limit,
        )
        for level in NOISE_LEVELS
    ]
    return {"mismatch": np.array(mismatch), "noise": np.array(noise)}


def plot_sweep(path: Path, xs, sweeps: dict, key: str, xlabel: str, limit: str) -> None:
    fig, axes = new_figure((9.6, 3.8), ncols=len(CONTROLLERS))
    for ax, controller in zip(axes, CONTROLLERS, strict=True):
        values = sweeps[controller][key]  # (len(xs), 3, n)
        for j, label in enumerate(LABELS):
            median = [np.nanmedian(v[j]) if np.any(np.isfinite(v[j])) else np.nan for v in values]
            p95 = [
                np.nanpercentile(v[j], 95) if np.any(np.isfinite(v[j])) else np.nan for v in values
            ]
            (line,) = ax.plot(xs, median, "o-", label=f"{label} (median)")
            ax.plot(xs, p95, "--", color=line.get_color(), alpha=0.7, label=f"{label} (p95)")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("ITAE position [m s^2]")
        ax.set_title(f"{controller}, held-out tasks, {limit}", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.4g}"


def _p95(results: dict, controller: str, set_name: str, label: str) -> float | None:
    return results[controller]["held_out"][set_name][label]["p95"].get("itae_position")


def _order(first: float | None, second: float | None) -> str:
    """How the first of two p95 figures stands to the second: ``"2.99x lower"``, ``"1.2x
    higher"`` or ``"equal"`` (``"-"`` if either is missing)."""
    if not (first and second):
        return "-"
    if first == second:
        return "equal"
    low, high = sorted((first, second))
    return f"{high / low:.2f}x {'lower' if first < second else 'higher'}"


def _verdict(ideal_r, ideal_n, real_r, real_n) -> str:
    """Whether the robust gains pay off where they were tuned for, read off the two p95s."""
    if None in (ideal_r, ideal_n, real_r, real_n):
        return "so the comparison is incomplete"
    if real_r < real_n:
        if ideal_n < ideal_r:
            return "so the order flips: robust tuning pays off on the robot as it is built"
        return "so the robust gains are lower on both"
    if ideal_r < ideal_n:
        return "so the robust gains are lower on the ideal tasks only"
    return "so here the robust search did not pay off: the nominal gains are lower on both"


def _findings(results: dict, sweeps: dict) -> list[str]:
    """What the numbers say, each sentence filled from the measured values above."""
    lines = ["## What the numbers say", ""]
    for controller in CONTROLLERS:
        ideal_r, ideal_n = (_p95(results, controller, "nominal", k) for k in ("robust", "nominal"))
        real_r, real_n = (_p95(results, controller, "realistic", k) for k in ("robust", "nominal"))
        diverged = {
            label: sum(results[controller]["held_out"][s][label]["diverged"] for s in SETS)
            for label in LABELS
        }
        mis = sweeps[controller]["mismatch"][-1]  # the largest mismatch
        noise = sweeps[controller]["noise"][-1]  # the largest noise level
        lines.append(
            f"- {controller}: on the ideal held-out tasks the p95 ITAE is nominal "
            f"{_fmt(ideal_n)} against robust {_fmt(ideal_r)} ({_order(ideal_n, ideal_r)}); on "
            f"the realistic held-out variants it is robust {_fmt(real_r)} against nominal "
            f"{_fmt(real_n)} ({_order(real_r, real_n)}), "
            + _verdict(ideal_r, ideal_n, real_r, real_n)
            + ". Divergences over all held-out sets: "
            + ", ".join(f"{label} {n}" for label, n in diverged.items())
            + ". "
            f"Alone, a {MISMATCH_SIZES[-1]:.0%} mismatch leaves the nominal gains' median ITAE at "
            f"{_fmt(float(np.nanmedian(mis[1])))} (robust {_fmt(float(np.nanmedian(mis[0])))}), and "
            f"{NOISE_LEVELS[-1]:g}x the base sensor noise at {_fmt(float(np.nanmedian(noise[1])))} "
            f"(robust {_fmt(float(np.nanmedian(noise[0])))}): neither reproduces the realistic "
            "set's degradation on its own, so it comes from what the sweeps leave out (friction, "
            "the disturbance torque, the delay, the speed limit) or from their combination; this "
            "report does not separate those."
        )
    lines += [
        "- Settling times on the realistic set read close to the full 10 s for every gain set "
        "(see the medians above): the errors still cross the 0.02 m / 0.02 rad and 2 % "
        "thresholds near the end of the run, so these criteria do not tell the gain sets apart "
        "there; ITAE, final error and cost do.",
        "",
    ]
    return lines


def _markdown(
    results: dict,
    sweeps: dict,
    sizes: dict,
    wall: float,
    quick: bool,
    config: SearchConfig,
    robot: Robot | None,
) -> str:
    command = "python -m tune robustness" + (" --quick" if quick else "")
    on = ""
    if robot is not None:
        command += f" --robot {Path(robot.source).name}"
        on = f" on the robot of `{Path(robot.source).name}` (its variants perturb around it)"
    lines = [
        "# Robustness: tuned for the ideal model, or for the robot as it is built",
        "",
        f"Generated by `{command}` in {wall:.0f} s. Per controller{on}, at the "
        f"{config.limit_text()} per-wheel limit:",
        f"`robust` is CMA-ES (seed 0, {sizes['budget']} evaluations) on the CVaR of the worst "
        f"quarter ({RISK}) over {sizes['variants']} training variants of the `realistic` set; "
        f"`nominal` is the same search on the same {sizes['variants']} tasks without their "
        "imperfections (mean cost); `paper` is the paper's hand-tuned gains. Scores: the "
        f"{sizes['held_out']} held-out variants of each set (the same held-out tasks, each set's "
        "imperfections; see `wmr_gym.scenario_sets`). Median and p95 of the metrics cover the "
        "variants that did not diverge; `diverged` counts the others.",
        "",
    ]
    for controller in CONTROLLERS:
        r = results[controller]
        lines += [f"## {controller}", ""]
        header = ["gains", "held-out set", "diverged"]
        for _, title in ROW_METRICS:
            header += [f"{title} median", "p95"]
        header += ["cost p95"]
        rows = []
        for set_name in SETS:
            for label in LABELS:
                e = r["held_out"][set_name][label]
                row = [label, set_name, str(e["diverged"])]
                for name, _ in ROW_METRICS:
                    row += [_fmt(e["median"].get(name)), _fmt(e["p95"].get(name))]
                row.append(_fmt(e["p95"]["cost"]))
                rows.append(row)
        lines += [markdown_table(header, rows), ""]
        lines += ["p95 ITAE on the realistic held-out set against the same gains' p95 on the ideal"]
        lines += ["held-out tasks (`nominal` set):", ""]
        for label in LABELS:
            ideal = r["held_out"]["nominal"][label]["p95"].get("itae_position")
            real = r["held_out"]["realistic"][label]["p95"].get("itae_position")
            ratio = "-" if not (ideal and real) else f"{real / ideal:.2f}x"
            lines.append(f"- {label}: {_fmt(ideal)} ideal, {_fmt(real)} realistic ({ratio})")
        lines += ["", "Gains:", ""]
        names = gains_class(controller).names()
        grows = [[label, *(f"{r['gains'][label][n]:.4g}" for n in names)] for label in LABELS]
        lines += [markdown_table(["gains", *names], grows), ""]
    lines += _findings(results, sweeps)
    lines += [
        "## Against mismatch size and sensor noise",
        "",
        f"{sizes['sweep']} held-out tasks; every plant parameter off by a fraction drawn uniformly in "
        "[-s, s] (nested draws: the same direction at every size), or the sensors' noise at a "
        "multiple of the realistic set's base levels (x, y 4 mm; theta 0.01 rad; v 0.02 m/s; "
        "omega 0.04 rad/s). Solid: median ITAE; dashed: p95 (diverged runs left out; counts below).",
        "",
        "![ITAE against mismatch size](figures/robustness_mismatch.png)",
        "",
        "![ITAE against sensor noise](figures/robustness_noise.png)",
        "",
    ]
    for key, xs, what in (
        ("mismatch", MISMATCH_SIZES, "mismatch"),
        ("noise", NOISE_LEVELS, "noise x"),
    ):
        for controller in CONTROLLERS:
            counts = []
            for x, v in zip(xs, sweeps[controller][key], strict=True):
                diverged = [int(np.sum(~np.isfinite(v[j]))) for j in range(len(LABELS))]
                counts.append(
                    f"{what} {x:g}: "
                    + ", ".join(f"{name} {d}" for name, d in zip(LABELS, diverged, strict=True))
                )
            lines.append(f"- {controller}, diverged runs: " + "; ".join(counts))
    lines.append("")
    return "\n".join(lines)


def run_robustness(
    out: Path, quick: bool = False, progress: bool = True, robot: Robot | None = None
) -> Path | None:
    """Run the study of the module docstring into ``out`` (``QUICK`` sizes with ``quick``), on
    the paper's robot or around ``robot``; the report's path, or None if a search was
    interrupted (its folder keeps a checkpoint)."""
    sizes = QUICK if quick else FULL
    (out / "figures").mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results, sweeps = {}, {}
    for controller in CONTROLLERS:
        config = robust_config(controller, sizes, robot)
        folder = out / "robustness"
        robust = run_search(config, folder / f"{controller}-robust", progress=progress)
        if robust.status != "complete":
            return None
        nominal = run_search(config.nominal(), folder / f"{controller}-nominal", progress=progress)
        if nominal.status != "complete":
            return None
        gains = {
            "robust": robust.best_gains,
            "nominal": nominal.best_gains,
            "paper": gains_class(controller).paper().to_dict(),
        }
        held_out = {
            name: held_out_scores(
                dataclasses.replace(config, scenario_set=name), gains, sizes["held_out"]
            )
            for name in SETS
        }
        results[controller] = {"gains": gains, "held_out": held_out}
        sweeps[controller] = mismatch_and_noise_sweeps(controller, gains, sizes["sweep"], config)
    wall = time.perf_counter() - t0
    figures = out / "figures"
    plot_sweep(
        figures / "robustness_mismatch.png",
        MISMATCH_SIZES,
        sweeps,
        "mismatch",
        "mismatch size s",
        config.limit_text(),
    )
    plot_sweep(
        figures / "robustness_noise.png",
        NOISE_LEVELS,
        sweeps,
        "noise",
        "sensor noise level",
        config.limit_text(),
    )
    write_json(out / "robustness.json", _json(results))
    path = out / "robustness.md"
    write_text(path, _markdown(results, sweeps, sizes, wall, quick, config, robot))
    return path


def _json(results: dict) -> dict:
    """The held-out scores, finite numbers only (the metrics' medians skip diverged runs)."""
    return {
        c: {"gains": r["gains"], "held_out": r["held_out"], "risk": RISK}
        for c, r in results.items()
    }
