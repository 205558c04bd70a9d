"""Closed-loop performance metrics, SI units.

Definitions (the kernel's :func:`~wmr_gym.kernel.record_sample` and
:func:`~wmr_gym.kernel.finalize_metrics` are their one implementation):

- position error e_p = sqrt(e1^2 + e2^2) [m], heading error e3 [rad];
- ``settling_time_velocity`` [s]: the smallest t after which, at every later sample,
  |z1| <= 2% of max|z1| and |z2| <= 2% of max|z2| (the paper's 2% criterion);
- ``settling_time_tracking`` [s]: the smallest t after which, at every later sample,
  e_p <= 0.02 m and |e3| <= 0.02 rad;
- ``peak_torque`` [N m]: max over samples of max(|tau_R|, |tau_L|) as applied (after saturation,
  over the N held intervals; the last sample's torque is never applied inside the horizon);
- ``itae_position`` [m s^2] = integral of t e_p dt, ``iae_position`` [m s] = integral of e_p dt,
  ``itae_heading`` [rad s^2], ``iae_heading`` [rad s] likewise for |e3| (trapezoid rule);
- ``energy`` [N^2 m^2 s] = integral of (tau_R^2 + tau_L^2) dt over the held torques;
- ``final_position_error`` [m], ``final_heading_error`` [rad] (absolute) at the last sample;
- ``diverged``: the state or torque turned non-finite or left the kernel's bounds. A diverged
  run's settling times equal the duration and its other metrics cover the samples before it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .kernel import METRIC_NAMES, N_METRICS, Horizon, metrics_from_rows

if TYPE_CHECKING:
    from .simulation import Trajectory


def metrics_to_dict(values: np.ndarray) -> dict:
    """Kernel metric row(s) to ``{name: value}``; ``diverged`` becomes bool."""
    values = np.asarray(values)
    out = {}
    for i, name in enumerate(METRIC_NAMES):
        col = values[..., i]
        if name == "diverged":
            out[name] = col.astype(bool) if col.ndim else bool(col)
        else:
            out[name] = col.copy() if col.ndim else float(col)
    return out


def compute_metrics(trajectory: Trajectory) -> dict:
    """Metrics of a recorded :class:`~wmr_gym.simulation.Trajectory` as ``{name: value}``."""
    out = np.empty(N_METRICS)
    metrics_from_rows(
        np.ascontiguousarray(trajectory.data),
        Horizon(trajectory.n_steps, trajectory.dt, trajectory.substeps),
        trajectory.diverged,
        out,
    )
    return metrics_to_dict(out)
