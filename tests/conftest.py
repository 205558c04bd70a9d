"""Shared fixtures: the paper's parameter set and the kernel's open-loop (torque-mode) plant."""

import numpy as np
import pytest

from wmr_gym import LineReference, RobotParams, Scenario, kernel
from wmr_gym.simulation import build_batch


@pytest.fixture
def params() -> RobotParams:
    return RobotParams.paper()


def _open_loop(plant, state0, torques, dt, n_steps):
    """States (n_steps + 1, 5) of the kernel's plant under wheel torques held at ``torques``.

    Runs the compiled kernel in torque mode one sample per call, the envs' path.
    """
    sc = Scenario(
        "open-loop",
        LineReference(),
        tuple(state0[:3]),
        duration=n_steps * dt,
        initial_velocity=tuple(state0[3:]),
        plant=plant,
    )
    b = build_batch([sc], "torque", np.zeros((1, 1)), dt=dt)
    assert b.n_steps == n_steps
    state = b.state0.copy()
    cstate = np.zeros((1, kernel.N_CONTROLLER_STATE))
    acc = kernel.new_accumulators(1)
    zbuf = np.empty((1, n_steps + 1, 2))
    ext_tau = np.array([torques], dtype=float)
    k0, k1 = np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64)
    out = np.empty((n_steps + 1, 5))
    out[0] = state[0]
    for k in range(n_steps):
        k0[0], k1[0] = k, k + 1
        kernel.advance_batch_serial(
            *b.inputs,
            ext_tau,
            state,
            cstate,
            acc,
            zbuf,
            k0,
            k1,
            n_steps,
            dt,
        )
        out[k + 1] = state[0]
    assert acc[0, kernel.ACC_DIVERGED] == 0.0
    return out


@pytest.fixture
def open_loop():
    """``open_loop(plant, state0, (tau_R, tau_L), dt, n_steps) -> (n_steps + 1, 5) states``."""
    return _open_loop
