"""``python -m tune bound``: the optimal open-loop bounds of a scenario (needs CasADi), their
replay residuals, and optionally the torque sequences and a figure; each run stores its document
in the bound cache ``results/bounds/`` (:mod:`tune.studies.bounds`), which the main job and the
benchmark read."""

from __future__ import annotations

import argparse
import json

import wmr_gym

from ..errors import InputError
from ..files.probe import probe_folder
from ..search.settings import PAPER_TORQUE_LIMIT
from ..studies import bounds as bound_cache
from ..studies.bounds import CACHE, KINDS
from .args import positive_float


def add_parser(sub) -> None:
    p = sub.add_parser("bound", help="optimal open-loop bounds (needs CasADi)")
    p.add_argument("--scenario", required=True, choices=list(wmr_gym.SCENARIOS))
    p.add_argument(
        "--torque-limit",
        type=positive_float("--torque-limit"),
        default=PAPER_TORQUE_LIMIT,
        metavar="NM",
        help=f"per-wheel torque limit [N m] (default {PAPER_TORQUE_LIMIT})",
    )
    p.add_argument(
        "--window",
        type=positive_float("--window"),
        metavar="S",
        help="the cost window [s] (default: chosen by doubling, see README); a bound over a"
        " given window is cached apart from the default one, which the main job reads",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", metavar="DIR", help="write the torque sequences and a figure here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.window is not None:
        from wmr_gym.bounds import horizon_steps_within

        try:
            horizon_steps_within(args.window, 1e-3, wmr_gym.get_scenario(args.scenario).duration)
        except ValueError as exc:
            raise InputError(f"--window: {exc}") from None
    out = probe_folder("--out", args.out) if args.out is not None else None
    probe_folder("the bound cache", CACHE)
    bound_cache.require_casadi()
    solved = bound_cache.solve(args.scenario, args.torque_limit, args.window)
    bound_cache.store(solved, args.window, out)
    if args.json:
        print(json.dumps(solved.doc, allow_nan=False))
    else:
        print(_text(solved.doc, solved.results))
    return 0


def _text(doc: dict, results: dict) -> str:
    lines = [f"bounds on {doc['scenario']} at {doc['torque_limit']:g} N m per wheel"]
    units = {"minimum_time_band": "s", "minimum_time_exact": "s", "minimum_cost": "cost units"}
    for kind in KINDS:
        b = results[kind]
        c = b.convergence
        extra = f", window {b.window:g} s" if b.window is not None else ""
        lines.append(
            f"  {kind:20s} {b.value:.6g} {units[kind]} (N = {b.intervals}, h = {b.step:.3g} s"
            f"{extra}; 2N: {c['value']:.6g}, change {c['relative_change']:.2g}; "
            f"{b.seconds:.1f} s)"
        )
        lines.append(
            f"  {'':20s} replay residual: end state {b.residual.end_state:.2g}, value "
            f"{b.residual.value:.2g}"
        )
        if c.get("window_rule") == "horizon":
            tried = ", ".join(f"{w:g} s: {v:.4g}" for w, v in c["windows_tried"][:-1])
            lines.append(
                f"  {'':20s} the errors do not settle ({tried}): the window is the"
                f" scenario's whole {b.window:g} s"
            )
        if "window_change" in c:
            lines.append(
                f"  {'':20s} window doubled to {c['window_doubled']:g} s: "
                f"{c['value_doubled']:.6g} (change {c['window_change']:.2g})"
            )
    return "\n".join(lines)
