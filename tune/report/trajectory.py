"""Trajectory figures in the layout of the paper's figures 4-14 (matplotlib, Agg backend)."""

from __future__ import annotations

import os

import numpy as np

import wmr_gym
from wmr_gym.simulation import Trajectory

from .figures import pyplot, save_figure


def plot_run(traj: Trajectory, path: str | os.PathLike, title: str) -> None:
    """Four panels: path with reference (paper fig. 4/7/12), tracking errors e1-e3 (fig. 5/8/13),
    velocity errors z1, z2 (fig. 6/9/14) and wheel torques."""
    plt = pyplot()
    scenario = wmr_gym.get_scenario(traj.scenario)
    t = traj["t"]
    t_ref = np.linspace(0.0, traj.duration, 400)
    ref = scenario.reference(t_ref)
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    a = ax[0, 0]
    a.plot(ref[:, 0], ref[:, 1], "k--", lw=1, label="reference")
    a.plot(traj["x"], traj["y"], "C0", lw=1.2, label="robot (centre of mass)")
    a.plot(traj["x"][:1], traj["y"][:1], "C0o")
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.set_aspect("equal", adjustable="datalim")
    a.legend(loc="best", fontsize=8)
    a.set_title("path")
    a = ax[0, 1]
    for name in ("e1", "e2", "e3"):
        a.plot(t, traj[name], lw=1, label=name + (" [rad]" if name == "e3" else " [m]"))
    a.set_xlabel("t [s]")
    a.set_title("tracking errors (robot frame)")
    a.legend(fontsize=8)
    a = ax[1, 0]
    a.plot(t, traj["z1"], lw=1, label="z1 = v_c - v [m/s]")
    a.plot(t, traj["z2"], lw=1, label="z2 = omega_c - omega [rad/s]")
    a.set_xlabel("t [s]")
    a.set_title("velocity errors")
    a.legend(fontsize=8)
    a = ax[1, 1]
    a.plot(t, traj["tau_r"], lw=1, label="tau_R")
    a.plot(t, traj["tau_l"], lw=1, label="tau_L")
    a.set_xlabel("t [s]")
    a.set_ylabel("[N m]")
    a.set_title("wheel torques (as applied)")
    a.legend(fontsize=8)
    status = "DIVERGED" if traj.diverged else ""
    fig.suptitle(f"{title} {status}".strip())
    fig.tight_layout()
    save_figure(fig, path)
