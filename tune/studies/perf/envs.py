"""Throughput of the Gymnasium environments for ``python -m tune perf``.

In one process: the time per ``step`` of ``gymnasium.make("wmr_gym/WMRTorque-v0")`` (10 physics
steps inside) against ``gymnasium.make("CartPole-v1")``, both with their default wrappers, and the
env-steps per second of the native vector env at 256 envs (each env-step is 10 physics steps).
With the ``rl`` extra, also the env-steps per second of SB3's ``DummyVecEnv`` over 8
``gym.make`` copies of WMRTorque-v0 and of :class:`wmr_gym.sb3.WMRVecEnv` with 8 envs, and of
that VecEnv's one compiled call per step alone (the most any Python wrapper around it can reach).
Targets (README): WMRTorque step <= 1.0x a CartPole step; vector env >= 1e6 env-steps/s;
WMRVecEnv >= 5x DummyVecEnv.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

import wmr_gym  # noqa: F401  (registers the ids)

TORQUE_ID = "wmr_gym/WMRTorque-v0"
STEP_RATIO_TARGET = 1.0
VECTOR_TARGET = 1e6  # env-steps/s
VECTOR_ENVS = 256
SB3_ENVS = 8
SB3_RATIO_TARGET = 5.0


def _seconds_per_step(env, action, steps: int) -> float:
    """Mean wall time of one ``step`` over ``steps`` steps, resetting on episode end."""
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return (time.perf_counter() - t0) / steps


def measure_envs(repeats: int = 5) -> dict:
    """Per-step times of CartPole-v1 and WMRTorque-v0 through ``gymnasium.make`` (interleaved
    rounds, best of ``repeats``) and the vector env's throughput at 256 envs (best of
    2 ``repeats`` short rounds); a first untimed round warms each up (compilation, caches).
    The torque action is zero, so that episodes run to the horizon."""
    cartpole = gym.make("CartPole-v1")
    torque = gym.make(TORQUE_ID)
    physics_per_step = torque.unwrapped.config.n_sub
    action = np.zeros(2, dtype=np.float32)  # the robot idles: episodes run to the horizon
    steps = 20_000
    cartpole.reset(seed=0)
    torque.reset(seed=0)
    _seconds_per_step(cartpole, 1, steps)
    _seconds_per_step(torque, action, steps)
    cartpole_s = wmr_s = float("inf")
    for _ in range(repeats):
        cartpole_s = min(cartpole_s, _seconds_per_step(cartpole, 1, steps))
        wmr_s = min(wmr_s, _seconds_per_step(torque, action, steps))
    cartpole.close()
    torque.close()

    vec = gym.make_vec(TORQUE_ID, num_envs=VECTOR_ENVS, vectorization_mode="vector_entry_point")
    actions = np.zeros((VECTOR_ENVS, 2), dtype=np.float32)
    vec.reset(seed=0)
    vector_steps = 250  # short rounds: the best one is least disturbed by other processes
    best = float("inf")
    for round_ in range(2 * repeats + 1):  # round 0 warms up; the env autoresets
        t0 = time.perf_counter()
        for _ in range(vector_steps):
            vec.step(actions)
        if round_:
            best = min(best, (time.perf_counter() - t0) / vector_steps)
    vec.close()
    env_steps = VECTOR_ENVS / best
    return {
        "cartpole_step_us": cartpole_s * 1e6,
        "wmr_torque_step_us": wmr_s * 1e6,
        "step_ratio": wmr_s / cartpole_s,
        "step_ratio_target": STEP_RATIO_TARGET,
        "physics_steps_per_env_step": physics_per_step,
        "vector_num_envs": VECTOR_ENVS,
        "vector_env_steps_per_s": env_steps,
        "vector_physics_steps_per_s": env_steps * physics_per_step,
        "vector_target_env_steps_per_s": VECTOR_TARGET,
        "sb3": measure_sb3(repeats),
    }


def _seconds_per_vec_step(vec, actions, steps: int) -> float:
    t0 = time.perf_counter()
    for _ in range(steps):
        vec.step(actions)  # both autoreset
    return (time.perf_counter() - t0) / steps


def measure_sb3(repeats: int = 5) -> dict | None:
    """Env-steps/s of ``DummyVecEnv`` over 8 ``gym.make`` copies of WMRTorque-v0 and of
    ``WMRVecEnv(8)`` (interleaved rounds, best of ``repeats`` after a warm-up round), or None
    without stable-baselines3."""
    try:
        from stable_baselines3.common.vec_env import DummyVecEnv

        from wmr_gym.sb3 import WMRVecEnv
    except ImportError:
        return None
    dummy = DummyVecEnv([lambda: gym.make(TORQUE_ID) for _ in range(SB3_ENVS)])
    batch = WMRVecEnv(SB3_ENVS)
    actions = np.zeros((SB3_ENVS, 2), dtype=np.float32)
    steps = 1000
    best = {"dummy": float("inf"), "batch": float("inf")}
    for vec in (dummy, batch):
        vec.seed(0)
        vec.reset()
    best["kernel"] = float("inf")
    for round_ in range(repeats + 1):  # round 0 warms up
        for name, vec in (("dummy", dummy), ("batch", batch)):
            t = _seconds_per_vec_step(vec, actions, steps)
            if round_:
                best[name] = min(best[name], t)
        t = _seconds_per_compiled_decision(batch, steps)
        if round_:
            best["kernel"] = min(best["kernel"], t)
    dummy.close()
    batch.close()
    rates = {name: SB3_ENVS / t for name, t in best.items()}
    return {
        "num_envs": SB3_ENVS,
        "dummy_vec_env_steps_per_s": rates["dummy"],
        "wmr_vec_env_steps_per_s": rates["batch"],
        "ratio": rates["batch"] / rates["dummy"],
        "ratio_target": SB3_RATIO_TARGET,
        "compiled_decision_env_steps_per_s": rates["kernel"],
        "ratio_ceiling": rates["kernel"] / rates["dummy"],
    }


def _seconds_per_compiled_decision(batch, steps: int) -> float:
    """Mean wall time of the one compiled call of a WMRVecEnv step (every robot's decision:
    kernel, observation, rewards), without any Python around it: the ceiling of any wrapper.
    ``steps`` stays below the horizon of paper-origin's episodes, so that no episode ends."""
    batch.reset()
    decide = batch.venv.compiled_decision()  # the bound compiled call that step_wait makes
    t0 = time.perf_counter()
    for _ in range(steps):
        decide()
    elapsed = time.perf_counter() - t0
    batch.reset()
    return elapsed / steps


def format_envs(result: dict) -> list[str]:
    """Human-readable lines of :func:`measure_envs`' result."""

    def verdict(ok: bool) -> str:
        return "meets target" if ok else "MISSES target"

    ratio = result["step_ratio"]
    rate = result["vector_env_steps_per_s"]
    lines = [
        f"env step through gymnasium.make ({result['physics_steps_per_env_step']} physics steps "
        "inside WMRTorque):",
        f"  CartPole-v1          {result['cartpole_step_us']:8.2f} us/step",
        f"  wmr_gym/WMRTorque-v0 {result['wmr_torque_step_us']:8.2f} us/step "
        f"({ratio:.2f}x CartPole; target <= {result['step_ratio_target']:g}x: "
        f"{verdict(ratio <= result['step_ratio_target'])})",
        f"vector env, {result['vector_num_envs']} envs: {rate / 1e6:.3f} M env-steps/s = "
        f"{result['vector_physics_steps_per_s'] / 1e6:.2f} M physics steps/s "
        f"(target >= {result['vector_target_env_steps_per_s'] / 1e6:g} M env-steps/s: "
        f"{verdict(rate >= result['vector_target_env_steps_per_s'])})",
    ]
    sb3 = result.get("sb3")
    if sb3 is None:
        lines.append('SB3 VecEnvs: skipped (pip install "wmr-gym[rl]")')
    else:
        ratio = sb3["ratio"]
        lines += [
            f"SB3 VecEnvs, {sb3['num_envs']} envs of WMRTorque (autoreset):",
            f"  DummyVecEnv(gym.make) {sb3['dummy_vec_env_steps_per_s'] / 1e3:8.1f} k env-steps/s",
            f"  wmr_gym.sb3.WMRVecEnv {sb3['wmr_vec_env_steps_per_s'] / 1e3:8.1f} k env-steps/s "
            f"({ratio:.2f}x; target >= {sb3['ratio_target']:g}x: "
            f"{verdict(ratio >= sb3['ratio_target'])})",
            f"  its compiled call alone {sb3['compiled_decision_env_steps_per_s'] / 1e3:6.1f} k "
            f"env-steps/s ({sb3['ratio_ceiling']:.2f}x: the ceiling of any Python wrapper)",
        ]
    return lines
