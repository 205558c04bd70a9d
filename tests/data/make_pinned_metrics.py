"""Writes ``pinned_metrics.json`` beside this file: metrics, trajectory digests and env returns of
a fixed set of runs, each float as ``float.hex`` so that the test compares them bit for bit.

It was run once with the code before the kernel took named records (commit 8032f92):
``python tests/data/make_pinned_metrics.py``; ``tests/test_regression.py`` recomputes every
entry with the current code. Rerun it only when an issue asks for a figure to move.

The gain rows of the rollouts are inputs, not figures of the model, and they are pinned too, in
``pinned_gains.json`` (as ``float.hex``): they are log-uniform draws through ``np.exp``, and
numpy's float64 ``exp`` and ``log`` take their own SIMD code on CPUs with AVX-512 and the C
library's elsewhere, which differ in the last bit for some arguments. The file holds the draws as
they came out on the machine that pinned the figures (one with AVX-512): on a CPU without it,
three of the 54 pid draws (rows 3 and 5) come out one unit in the last place apart, and moving
exactly those three back reproduces all 44 pinned rollout figures bit for bit. ``--draw-gains``
redraws the file on this machine.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import wmr_gym
from wmr_gym.controllers import gains_class

OUT = Path(__file__).with_name("pinned_metrics.json")
GAINS = Path(__file__).with_name("pinned_gains.json")
TORQUE_LIMITS = (None, 0.3)
CONTROLLERS = ("backstepping", "pid")


def draw_gain_rows(controller: str) -> np.ndarray:
    """The paper's gains and six log-uniform draws from the record's box (seeded)."""
    cls = gains_class(controller)
    rng = np.random.default_rng(7)
    draws = cls.denormalize(rng.uniform(-1.0, 1.0, size=(6, len(cls.names()))))
    return np.vstack([cls.paper().to_array(), draws])


def gain_rows(controller: str) -> np.ndarray:
    """The pinned gain rows of ``controller`` (:func:`draw_gain_rows` on the pinning machine)."""
    rows = json.loads(GAINS.read_text())[controller]
    return np.array([[float.fromhex(v) for v in row] for row in rows])


def rollout_entries() -> dict:
    out = {}
    for controller in CONTROLLERS:
        g = gain_rows(controller)
        for limit in TORQUE_LIMITS:
            m = wmr_gym.rollout_many(list(wmr_gym.SCENARIOS), controller, g, torque_limit=limit)
            for name, values in m.items():
                key = f"rollout/{controller}/{limit}/{name}"
                out[key] = [[float(v).hex() for v in row] for row in np.asarray(values, float)]
    return out


def trajectory_entries() -> dict:
    out = {}
    for controller in ("backstepping", "pid"):
        for scenario in ("paper-origin", "circle"):
            traj = wmr_gym.simulate(scenario, controller, "paper", torque_limit=0.3)
            digest = hashlib.sha256(np.ascontiguousarray(traj.data).tobytes()).hexdigest()
            out[f"simulate/{controller}/{scenario}"] = digest
    return out


def env_entries() -> dict:
    out = {}
    for env_id, kwargs in (
        ("wmr_gym/WMRTorque-v0", {"scenario": "circle", "torque_limit": 0.5}),
        ("wmr_gym/WMRGains-v0", {"controller": "pid"}),
    ):
        env = gym.make(env_id, **kwargs)
        rng = np.random.default_rng(3)
        obs, _ = env.reset(seed=11)
        total, steps = 0.0, 0
        terminated = truncated = False
        while not (terminated or truncated) and steps < 300:
            obs, reward, terminated, truncated, _ = env.step(
                rng.uniform(-1, 1, env.action_space.shape)
            )
            total += reward
            steps += 1
        out[f"env/{env_id}/return"] = float(total).hex()
        out[f"env/{env_id}/obs"] = [float(v).hex() for v in obs]
    return out


def pinned() -> dict:
    return {**rollout_entries(), **trajectory_entries(), **env_entries()}


if __name__ == "__main__":
    if "--draw-gains" in sys.argv[1:]:
        drawn = {
            c: [[float(v).hex() for v in row] for row in draw_gain_rows(c)] for c in CONTROLLERS
        }
        GAINS.write_text(json.dumps(drawn, indent=1) + "\n")
    data = pinned()
    OUT.write_text(json.dumps(data, indent=0, sort_keys=True) + "\n")
    print(f"wrote {len(data)} entries to {OUT}", file=sys.stderr)
