"""Shared fixtures: the paper's parameter set, one independent model of the plant (eq. 9 and the
kinematics, written out from docs/model.md, not from ``wmr_gym.dynamics``), the
kernel's open-loop (torque-mode) plant, and every controller the project has (for the bounds)."""

from __future__ import annotations

import json
from pathlib import Path

import tune  # noqa: F401  (first: numpy's BLAS kernels pinned before numpy loads, tune.blas)

# isort: split
import numpy as np
import pytest

import wmr_gym
from wmr_gym import LineReference, Realism, RobotParams, Scenario, bounds, kernel
from wmr_gym.simulation import build_batch


class DesignModel:
    """docs/model.md's equations from the RobotParams fields alone; numpy, so it takes arrays.

    State s = (x, y, theta, v, omega), torques (tau_R, tau_L) held.
    """

    def __init__(self, p: RobotParams):
        self.m, self.inertia = p.mass, p.inertia
        self.r, self.L, self.a = p.wheel_radius, p.track_width, p.com_offset
        self.j = self.m * self.a**2 + self.inertia  # m a^2 + I

    def velocity_rates(self, v, w, tau_r, tau_l):
        """(v_dot, omega_dot) of eq. (9)."""
        m, r, a, j = self.m, self.r, self.a, self.j
        v_dot = a * w * w + (tau_r + tau_l) / (m * r)
        w_dot = -(m * a / j) * v * w + self.L * (tau_r - tau_l) / (2 * r * j)
        return v_dot, w_dot

    def rates(self, s, tau_r, tau_l):
        x, y, th, v, w = s
        a = self.a
        v_dot, w_dot = self.velocity_rates(v, w, tau_r, tau_l)
        return [
            v * np.cos(th) - a * w * np.sin(th),
            v * np.sin(th) + a * w * np.cos(th),
            w,
            v_dot,
            w_dot,
        ]

    def rhs(self, tau_r, tau_l):
        """``f(t, s)`` for scipy's solve_ivp under held torques."""
        return lambda t, s: self.rates(s, tau_r, tau_l)

    def energy(self, v, w):
        """E = 1/2 m v^2 + 1/2 (m a^2 + I) omega^2 [J]."""
        return 0.5 * self.m * v**2 + 0.5 * self.j * w**2

    def power(self, v, w, tau_r, tau_l):
        """dE/dt of the energy identity [W]."""
        return (v * (tau_r + tau_l) + w * 0.5 * self.L * (tau_r - tau_l)) / self.r


@pytest.fixture
def params() -> RobotParams:
    return RobotParams.paper()


@pytest.fixture
def design(params) -> DesignModel:
    """The independent model of the paper's robot."""
    return DesignModel(params)


def open_loop_states(plant, state0, torques, dt, n_steps, realism=None):
    """States (n_steps + 1, 5) of the kernel's plant under wheel torque commands ``torques``:
    (tau_R, tau_L) held throughout, or one row per sample (n_steps, 2); ``realism`` a
    ``wmr_gym.Realism`` or None.

    Runs the compiled kernel in torque mode one sample per call, the envs' path.
    """
    sc = Scenario(
        "open-loop",
        LineReference(),
        tuple(state0[:3]),
        duration=n_steps * dt,
        initial_velocity=tuple(state0[3:]),
        plant=plant,
        realism=Realism() if realism is None else realism,
    )
    b = build_batch([sc], "torque", np.zeros((1, 1)), dt=dt)
    assert b.n_steps == n_steps
    commands = np.broadcast_to(np.asarray(torques, dtype=float), (n_steps, 2))
    ms = kernel.new_member_state(b.state0, n_steps, sc.realism.delay)
    out = np.empty((n_steps + 1, 5))
    out[0] = ms.state[0]
    for k in range(n_steps):
        ms.ext_tau[0] = commands[k]
        ms.k0[0], ms.k1[0] = k, k + 1
        kernel.advance_batch_serial(b.members, ms, b.horizon, b.imperfections)
        out[k + 1] = ms.state[0]
    assert ms.acc[0, kernel.ACC.diverged] == 0.0
    return out


@pytest.fixture
def open_loop():
    """``open_loop(plant, state0, torques, dt, n_steps, realism=None) -> (n_steps + 1, 5)``."""
    return open_loop_states


LATEST = Path(__file__).resolve().parents[1] / "results" / "latest"


def _every_controller() -> list[tuple[str, str, object]]:
    runs = [
        ("paper backstepping", "backstepping", "paper"),
        ("paper pid", "pid", "paper"),
        ("pole placement", "pid", wmr_gym.design_pid(RobotParams.paper())),
        ("guess", bounds.GUESS_CONTROLLER, bounds.GUESS_GAINS),  # importing needs no CasADi
    ]
    for path in sorted(LATEST.glob("*/best_gains.json")):
        doc = json.loads(path.read_text())
        runs.append((path.parent.name, doc["controller"], doc["gains"]))
    return runs


@pytest.fixture
def every_controller():
    """``[(label, controller, gains)]``: the paper's gains, the pole-placement PID, the bounds'
    guess gains and the tuned gains of results/latest."""
    return _every_controller()
