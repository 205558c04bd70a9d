"""What the 256-env ``WMRTorque-v0`` step costs under three kinds of action, on the serial build
(``parallel=False``) and in process CPU time, so that other load on the machine counts less
than in a wall-clock figure: ``python -m tune.studies.perf.vector_profile [--envs N]
[--steps N] [--repeats N]``.

- ``zero``: no torque from a start heading of 0 (the heading stays exactly 0);
- ``zero, heading +-0.5 rad``: no torque from start headings drawn within +-0.5 rad
  (``initial_posture_noise``), the same work at a heading whose sine and cosine libm computes
  in full;
- ``random``: uniform random torques within the action space (episodes end and restart).

Each runs ``steps`` steps after 50 of warm-up, ``repeats`` times in one process; the best is
printed in microseconds per step, with the compiled decision's share (the one numba call a step
makes) and the episodes that ended per step. docs/performance.md explains the figures.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

WARMUP = 50
KINDS = (("zero", 0.0), ("zero, heading +-0.5 rad", 0.5), ("random", 0.0))


def profile(kind: str, heading_noise: float, envs: int, steps: int, repeats: int) -> dict:
    """``{"step_us", "compiled_us", "ended_per_step"}`` of one kind of action."""
    import gymnasium as gym

    import wmr_gym  # noqa: F401  (registers the environments)

    vec = gym.make_vec(
        "wmr_gym/WMRTorque-v0",
        num_envs=envs,
        vectorization_mode="vector_entry_point",
        parallel=False,
        initial_posture_noise=[0.0, 0.0, heading_noise],
    )
    rng = np.random.default_rng(0)
    high = vec.single_action_space.high
    actions = rng.uniform(-1.0, 1.0, (WARMUP + steps, envs, 2)).astype(np.float32) * high
    if kind.startswith("zero"):
        actions[:] = 0.0
    vec.reset(seed=0)
    robots = vec._robots  # noqa: SLF001  (the compiled call is what is measured apart)
    inner = robots._step  # noqa: SLF001
    spent = [0.0]

    def timed():
        t0 = time.process_time()
        out = inner()
        spent[0] += time.process_time() - t0
        return out

    robots._step = timed  # noqa: SLF001
    for a in actions[:WARMUP]:
        vec.step(a)
    best_step = best_compiled = float("inf")
    ended = 0
    for _ in range(repeats):
        spent[0] = 0.0
        t0 = time.process_time()
        for a in actions[WARMUP:]:
            vec.step(a)
            ended += robots.done_count
        best_step = min(best_step, (time.process_time() - t0) / steps)
        best_compiled = min(best_compiled, spent[0] / steps)
    vec.close()
    return {
        "step_us": best_step * 1e6,
        "compiled_us": best_compiled * 1e6,
        "ended_per_step": ended / (steps * repeats),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--steps", type=int, default=250)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    for kind, noise in KINDS:
        r = profile(kind, noise, args.envs, args.steps, args.repeats)
        print(
            f"{kind:26s} step {r['step_us']:7.0f} us, compiled {r['compiled_us']:7.0f} us, "
            f"{r['ended_per_step']:.2f} members done per step"
        )


if __name__ == "__main__":
    main()
