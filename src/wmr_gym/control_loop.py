"""The tuned control law in a caller's own loop: one sample at a time, PID memory included.

:class:`Controller` runs the compiled kernel's own per-sample law
(:func:`~wmr_gym.kernel.sample_torques`: the kinematic law, the torque controller and the
saturation), so its torques on the states of a :func:`~wmr_gym.simulate` trajectory equal that
trajectory's torques sample for sample.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import kernel
from .catalog import PAPER_TORQUE_LIMIT
from .params import RobotParams
from .references import LineReference, Reference, reference_rows
from .simulation import controller_kind, pad_gains, resolve_gains
from .validation import validate_dt, validate_torque_limit

_SAMPLE_NAMES = ("t", "x", "y", "theta", "v", "omega")


class Controller:
    """The kinematic law (gains k1-k3) and a torque controller (backstepping or PID) as one
    sampled controller.

    Args:
        controller: ``"backstepping"`` or ``"pid"``.
        gains: a Gains record of that controller, a ``{name: value}`` dict, an array in the
            record's field order, or ``"paper"``.
        params: the controller's model of the robot (default: the paper's robot).
        reference: the trajectory to track (default: the paper's 45 degree line at 1.4 m/s).
        torque_limit: per-wheel saturation [N m], None for none (default: the paper's 0.3 N m).
        dt: the sample period [s] the PID integrates and differences over; call
            :meth:`torques` once per period.

    Example: a 100 Hz loop is ``c = Controller("backstepping", gains, dt=0.01)``, then every
    10 ms ``tau_r, tau_l = c.torques(t, x, y, theta, v, omega)``.
    """

    def __init__(
        self,
        controller: str,
        gains: Any = "paper",
        *,
        params: RobotParams | None = None,
        reference: Reference | None = None,
        torque_limit: float | None = PAPER_TORQUE_LIMIT,
        dt: float = 1e-3,
    ) -> None:
        self._kind = controller_kind(controller)
        if self._kind == kernel.TORQUE:
            raise ValueError("controller must be 'backstepping' or 'pid', got 'torque'")
        self.controller = controller
        self.gains = resolve_gains(controller, gains)
        params = RobotParams.paper() if params is None else params
        if not isinstance(params, RobotParams):
            raise ValueError(f"params must be a RobotParams, got {params!r}")
        self.params = params
        self.reference = LineReference() if reference is None else reference
        kinds, rows = reference_rows([self.reference])
        self._ref_kind = int(kinds[0])
        self._ref = rows[0]
        self._gain_row = pad_gains(self.gains.to_array())[0]
        self._nominal = params.coefficients()
        self.torque_limit = torque_limit
        self._limit = validate_torque_limit(torque_limit)
        self.dt = validate_dt(dt)
        self._memory = np.zeros(len(kernel.MEMORY))
        self._first = True
        self._member = (self._kind, self._gain_row, self._nominal, self._ref_kind, self._ref)

    def reset(self) -> None:
        """Forget the PID's integrals and previous errors, as at the start of a run."""
        self._memory[:] = 0.0
        self._first = True

    def torques(
        self, t: float, x: float, y: float, theta: float, v: float, omega: float
    ) -> tuple[float, float]:
        """(tau_R, tau_L) [N m] for the measurement at time t [s]: position (x, y) [m] of the
        tracked point, heading theta [rad], forward speed v [m/s] and yaw rate omega [rad/s]."""
        sample = (t, x, y, theta, v, omega)
        for name, value in zip(_SAMPLE_NAMES, sample, strict=True):
            if not (
                isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value)
            ):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        tau = kernel.sample_torques(
            self._member,
            self._memory,
            tuple(float(value) for value in sample),
            self.dt,
            self._first,
            self._limit,
        )
        self._first = False
        return tau
