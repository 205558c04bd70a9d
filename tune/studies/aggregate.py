"""One gain set for both paper scenarios: the trade-off front between their cost ratios, and where
each aggregate of ``tune --aggregate`` lands on it (``python -m tune aggregate``).

For each controller, CMA-ES searches (seed 0, 0.3 N m, the main job's budget) on paper-origin and
paper-offset together, scored by each scenario's cost over its cached minimum-cost bound, r_i:

- the three aggregates: ``mean`` (the main job's), ``normalized`` (mean of r_i) and ``worst``
  (max of r_i);
- weighted minimax searches, max(r_origin / rho, r_offset) for rho in :data:`RHOS`: each lands
  where r_origin is about rho r_offset, so together they trace the front, concave parts included
  (a weighted sum of ratios finds only the convex hull);
- the main job's search on paper-origin alone, and the paper's gains, for reference.

Every gain set is scored on both scenarios; the non-dominated ones are the front. The
references are the bounds only (never the start gains' cost): a ratio of 1 is the best any
controller can do, so the front's figures read the same for both controllers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from wmr_gym.controllers import CONTROLLERS, gains_class

from ..errors import InputError
from ..files import bound_cache
from ..report.figures import new_figure, save_figure
from ..search.loop import run_search
from ..search.objective import Objective
from ..search.pareto import non_dominated
from ..search.settings import PAPER_SCENARIOS, PAPER_TORQUE_LIMIT, SearchConfig
from .main_job import SEED, Budgets

RHOS = (0.25, 0.5, 2.0, 4.0, 8.0, 16.0, 32.0)  # rho = 1 is the "worst" aggregate itself
TARGET = 3.0  # within 3x of the bound on both scenarios at once: the aggregates' target
# "At most a little worse" on a scenario, for the main job's default: within 5 % of its ratio.
LITTLE = 1.05


@dataclass
class Point:
    """One gain set, scored on both paper scenarios.

    Attributes:
        label: what produced it.
        kind: ``"aggregate"``, ``"minimax"`` (a weighted minimax search), ``"origin"`` or
            ``"paper"``.
        gains: ``{gain: value}``.
        ratios: (r_origin, r_offset), each scenario's cost over its bound.
        seconds: the search's wall time [s] (0 for the paper's gains).
    """

    label: str
    kind: str
    gains: dict
    ratios: tuple[float, float]
    seconds: float = 0.0

    @property
    def worst(self) -> float:
        return max(self.ratios)


@dataclass
class Front:
    """One controller's points, and which of them are non-dominated."""

    controller: str
    points: list[Point] = field(default_factory=list)

    def front(self) -> list[Point]:
        """The non-dominated points (the paper's gains included in the comparison), by r_origin."""
        idx = non_dominated(np.array([p.ratios for p in self.points]))
        return sorted((self.points[i] for i in idx), key=lambda p: p.ratios[0])

    def point(self, label: str) -> Point:
        return next(p for p in self.points if p.label == label)


def bound_costs() -> tuple[float, float]:
    """The two paper scenarios' cached minimum costs at 0.3 N m; InputError saying how to
    compute a missing one."""
    costs = []
    for name in PAPER_SCENARIOS:
        doc = bound_cache.cached(name, PAPER_TORQUE_LIMIT)
        if doc is None:
            raise InputError(
                f"python -m tune aggregate needs the cached bound of {name} at "
                f"{PAPER_TORQUE_LIMIT} N m: " + bound_cache.UNAVAILABLE.format(scenario=name)
            )
        costs.append(float(doc["minimum_cost"]))
    return costs[0], costs[1]


def searches(controller: str, bounds: tuple[float, float], budgets: Budgets) -> list[tuple]:
    """``(label, kind, config)`` of every search of one controller."""
    origin, offset = bounds

    def both(aggregate: str, references: dict | None = None) -> SearchConfig:
        return SearchConfig(
            controller=controller,
            scenarios=PAPER_SCENARIOS,
            budget=budgets.main,
            seed=SEED,
            aggregate=aggregate,
            references=references,
        )

    runs = [(f"--aggregate {a}", "aggregate", both(a)) for a in ("mean", "normalized", "worst")]
    for rho in RHOS:
        # max(cost_o / (rho b_o), cost_f / b_f) = max(r_o / rho, r_f)
        refs = {"paper-origin": rho * origin, "paper-offset": offset}
        runs.append((f"minimax, rho {rho:g}", "minimax", both("worst", refs)))
    alone = SearchConfig(
        controller=controller, scenarios=("paper-origin",), budget=budgets.origin, seed=SEED
    )
    runs.append(("tuned on paper-origin alone", "origin", alone))
    return runs


def run_study(budgets: Budgets | None = None, progress: bool = True) -> list[Front] | None:
    """Every controller's front (at the main job's budgets by default); None if a search was
    interrupted (nothing is kept)."""
    budgets = budgets or Budgets()
    bounds = bound_costs()
    fronts = []
    for controller in CONTROLLERS:
        cls = gains_class(controller)
        scoring = Objective(controller, PAPER_SCENARIOS, torque_limit=PAPER_TORQUE_LIMIT)
        found = Front(controller)
        labelled = [("paper's gains", "paper", cls.paper().to_dict(), 0.0)]
        for label, kind, config in searches(controller, bounds, budgets):
            t0 = time.perf_counter()
            result = run_search(config, None, progress=progress)
            if result.status != "complete":
                return None
            labelled.append((label, kind, result.best_gains, time.perf_counter() - t0))
        for label, kind, gains, seconds in labelled:
            ev = scoring.evaluate_gains(cls.from_dict(gains).to_array()[None, :])
            if bool(np.any(ev.metrics["diverged"][0])):
                continue  # a diverged gain set has no ratio; none of these diverges today
            costs = ev.scenario_cost[0]
            ratios = (float(costs[0] / bounds[0]), float(costs[1] / bounds[1]))
            found.points.append(Point(label, kind, gains, ratios, seconds))
        fronts.append(found)
    return fronts


def _row(p: Point, front: list[Point]) -> str:
    on = "yes" if any(q is p for q in front) else ""
    mean = 0.5 * (p.ratios[0] + p.ratios[1])
    return (
        f"| {p.label} | {p.ratios[0]:.3g} | {p.ratios[1]:.3g} | {mean:.3g} | {p.worst:.3g} | {on} |"
    )


def findings(fronts: list[Front]) -> list[str]:
    """The sentences of the report, from the measured points."""
    lines = []
    for f in fronts:
        mean, norm, worst = (f.point(f"--aggregate {a}") for a in ("mean", "normalized", "worst"))
        front = f.front()
        best = min(front, key=lambda p: p.worst)
        within = worst.worst <= TARGET
        lines.append(
            f"- **{f.controller}**: `--aggregate worst` gives {worst.ratios[0]:.3g}x the bound on "
            f"paper-origin and {worst.ratios[1]:.3g}x on paper-offset, "
            f"{'within' if within else 'not within'} {TARGET:g}x on both; the lowest worst "
            f"ratio of all the gain sets is {best.worst:.3g}x ({best.label}). "
            f"Against `mean`, `worst` is {mean.ratios[0] / worst.ratios[0]:.3g}x better on "
            f"paper-origin and {worst.ratios[1] / mean.ratios[1]:.3g}x worse on paper-offset; "
            f"`normalized` gives {norm.ratios[0]:.3g}x and {norm.ratios[1]:.3g}x."
        )
        near = [p for p in front if p.ratios[1] <= LITTLE * mean.ratios[1]]
        knee = min(near, key=lambda p: p.ratios[0]) if near else None
        on = "on the front" if any(p is mean for p in front) else "dominated"
        if knee is not None and knee is not mean:
            lines.append(
                f"  `mean` is {on}. Within {LITTLE - 1:.0%} of its paper-offset ratio, "
                f"{knee.label} reaches {knee.ratios[0]:.3g}x on paper-origin (against "
                f"{mean.ratios[0]:.3g}x) at {knee.ratios[1]:.3g}x on paper-offset."
            )
        else:
            lines.append(f"  `mean` is {on}.")
    lines.append(default_decision(fronts))
    return lines


def default_decision(fronts: list[Front]) -> str:
    """The main job's default, decided from the points: a ratio aggregate replaces the mean
    only if, for both controllers, it is better on one scenario and at most :data:`LITTLE`
    worse on the other."""
    verdicts = {}
    for aggregate in ("normalized", "worst"):
        ok = True
        for f in fronts:
            mean, other = f.point("--aggregate mean"), f.point(f"--aggregate {aggregate}")
            ratio = [o / m for o, m in zip(other.ratios, mean.ratios, strict=True)]
            ok &= min(ratio) < 1.0 and max(ratio) <= LITTLE
        verdicts[aggregate] = ok
    chosen = [a for a, ok in verdicts.items() if ok]
    if not chosen:
        return (
            "- **The main job's default stays `mean`.** Neither ratio aggregate is better on one "
            f"scenario and at most {LITTLE - 1:.0%} worse on the other, for both controllers: each "
            "trades paper-offset's ratio (about doubled) for paper-origin's."
        )
    return f"- **A ratio aggregate qualifies as the main job's default: {', '.join(chosen)}.**"


def markdown(fronts: list[Front], command: str, wall_s: float, budget: int) -> str:
    """``results/aggregate.md``; ``budget``: evaluations per two-scenario search."""
    parts = [
        "# One gain set for both paper scenarios: the front",
        "",
        f"Generated by `{command}` in {wall_s:.0f} s. CMA-ES, seed {SEED}, torque limit "
        f"{PAPER_TORQUE_LIMIT} N m, {budget} evaluations per two-scenario search. "
        "r_origin and r_offset are each gain set's cost over the scenario's cached minimum-cost "
        "bound (`python -m tune bound`); 1 is the best any controller can do. The weighted "
        "minimax searches, max(r_origin / rho, r_offset), trace the front; a point is on it "
        "('front') when no other gain set here is better on both scenarios. Figure: "
        "`figures/aggregate.png`.",
        "",
        *findings(fronts),
    ]
    for f in fronts:
        front = f.front()
        parts += [
            "",
            f"## {f.controller}",
            "",
            "| gains | r_origin | r_offset | mean ratio | worst ratio | front |",
            "|---|---|---|---|---|---|",
            *(_row(p, front) for p in sorted(f.points, key=lambda p: p.ratios[0])),
        ]
    return "\n".join(parts) + "\n"


MARKERS = {
    "--aggregate mean": ("o", "mean"),
    "--aggregate normalized": ("s", "normalized"),
    "--aggregate worst": ("D", "worst"),
    "tuned on paper-origin alone": ("^", "paper-origin alone"),
    "paper's gains": ("x", "paper's gains"),
}


def plot(path, fronts: list[Front]) -> None:
    """Each controller's points and front, r_offset against r_origin, log-log."""
    fig, axes = new_figure((11.0, 4.6), ncols=len(fronts))
    for ax, f in zip(np.atleast_1d(axes), fronts, strict=True):
        front = f.front()
        xy = np.array([p.ratios for p in front])
        ax.plot(xy[:, 0], xy[:, 1], "-", color="0.5", lw=1, label="front", zorder=1)
        minimax = np.array([p.ratios for p in f.points if p.kind == "minimax"])
        ax.scatter(minimax[:, 0], minimax[:, 1], s=14, c="0.4", label="weighted minimax")
        for p in f.points:
            if p.label in MARKERS:
                marker, name = MARKERS[p.label]
                ax.scatter(*p.ratios, s=48, marker=marker, label=name, zorder=3)
        top = max(max(p.ratios) for p in f.points) * 1.5
        ax.plot([1, top], [1, top], ":", color="0.6", lw=1, label="r_origin = r_offset")
        ax.fill_between([1, TARGET], 1, TARGET, color="g", alpha=0.08, label=f"within {TARGET:g}x")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("paper-origin cost / bound")
        ax.set_ylabel("paper-offset cost / bound")
        ax.set_title(f.controller, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def document(fronts: list[Front]) -> dict:
    """``results/aggregate.json``: every point."""
    doc = {}
    for f in fronts:
        front = f.front()
        doc[f.controller] = [
            {
                "label": p.label,
                "kind": p.kind,
                "gains": p.gains,
                "ratios": {"paper-origin": p.ratios[0], "paper-offset": p.ratios[1]},
                "on_front": any(q is p for q in front),
                "seconds": p.seconds,
            }
            for p in f.points
        ]
    return doc
