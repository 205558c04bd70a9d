"""Throughput of the compiled kernel for ``python -m tune perf`` (targets in the README)."""

from __future__ import annotations

import time

import numpy as np

import wmr_gym


def best_time(fn, repeats: int) -> float:
    """The shortest wall time [s] of ``repeats`` calls of ``fn()`` (the machine is shared: the
    least disturbed run is the one to keep)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def measure_kernel(repeats: int = 5) -> dict:
    """Robot-steps/s of ``rollout`` at batch 1, 16 and 256 on paper-origin, and the wall time of
    one ``simulate`` of paper-origin (trajectory kept); compilation is excluded (warm-up call)."""
    gains = wmr_gym.BacksteppingGains.paper().to_array()
    scenario = wmr_gym.get_scenario("paper-origin")
    steps = round(scenario.duration / 1e-3)
    out: dict = {"rollout_robot_steps_per_s": {}}
    for batch in (1, 16, 256):
        g = np.tile(gains, (batch, 1))
        wmr_gym.rollout(scenario, "backstepping", g)
        t = best_time(lambda g=g: wmr_gym.rollout(scenario, "backstepping", g), repeats)
        out["rollout_robot_steps_per_s"][str(batch)] = batch * steps / t
    wmr_gym.simulate(scenario, "backstepping", "paper")
    out["simulate_paper_origin_s"] = best_time(
        lambda: wmr_gym.simulate(scenario, "backstepping", "paper"), repeats
    )
    out["simulate_steps"] = steps
    out["controller_call_us"] = {
        c: controller_call_s(c, repeats) * 1e6 for c in ("backstepping", "pid")
    }
    return out


CALLS = 1000  # Controller.torques calls per timed repeat


def controller_call_s(controller: str, repeats: int) -> float:
    """Wall time [s] of one :meth:`wmr_gym.Controller.torques` call from Python (the best of
    ``repeats`` runs of ``CALLS`` calls along a paper-origin trajectory's states)."""
    traj = wmr_gym.simulate("paper-origin", controller, torque_limit=0.3)
    rows = [tuple(float(v) for v in r[:6]) for r in traj.data[:CALLS]]
    c = wmr_gym.Controller(controller, dt=traj.dt)
    c.torques(*rows[0])  # compiled

    def calls() -> None:
        c.reset()
        for row in rows:
            c.torques(*row)

    return best_time(calls, repeats) / len(rows)


def format_kernel(result: dict) -> list[str]:
    """Human-readable lines of :func:`measure_kernel`'s result."""
    lines = ["rollout throughput (paper-origin, backstepping, dt = 1 ms, 20 s):"]
    for batch, rate in result["rollout_robot_steps_per_s"].items():
        lines.append(f"  batch {batch:>4s}: {rate / 1e6:8.2f} M robot-steps/s")
    lines.append(
        f"simulate paper-origin ({result['simulate_steps']} steps, trajectory kept): "
        f"{result['simulate_paper_origin_s'] * 1e3:.2f} ms"
    )
    calls = ", ".join(f"{c} {us:.1f} us" for c, us in result["controller_call_us"].items())
    lines.append(f"wmr_gym.Controller.torques, one call from Python: {calls}")
    return lines
