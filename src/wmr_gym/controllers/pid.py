"""Decoupled PID torque controller and its pole-placement design (paper sec. 3, eq. 12-16).

Sign convention: u1 = tau_R + tau_L and u2 = tau_R - tau_L, so that from eq. (12) loop 1 is
103/s on u1 and loop 2 is 7159/(s + 23.3) on u2, both with a positive gain. The paper writes loop 2
as -7159/(s + 23) (eq. 14), so its loop-2 gains carry the opposite sign to ours:
``ours = PAPER_LOOP2_SIGN * paper`` for kp2, ki2 and kd2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ..dynamics import linearize
from ..jit import jit
from ..params import RobotParams
from ..validation import positive
from .backstepping import KINEMATIC_BOUNDS
from .gains import Gains

PAPER_LOOP2_SIGN = -1.0


@dataclass(frozen=True)
class PIDGains(Gains):
    """Kinematic gains k1-k3 (as in :class:`BacksteppingGains`) and two PID loops in this package's
    sign convention: loop 1 maps z1 [m/s] to u1 = tau_R + tau_L [N m], loop 2 maps z2 [rad/s] to
    u2 = tau_R - tau_L [N m]. Units: kp1 [N s], ki1 [N], kd1 [N s^2], kp2 [N m s], ki2 [N m],
    kd2 [N m s^2]. Defaults are the paper's hand-tuned set (sec. 6.2) mapped into this convention."""

    k1: float = 45.0
    k2: float = 20.0
    k3: float = 50.0
    kp1: float = 0.7596
    ki1: float = 1.165
    kd1: float = 0.0
    kp2: float = PAPER_LOOP2_SIGN * -2.613e-5
    ki2: float = PAPER_LOOP2_SIGN * -1.603e-3
    kd2: float = 0.0

    # Derivative gains are searched from effectively zero upwards (log coordinates exclude 0).
    BOUNDS: ClassVar[dict[str, tuple[float, float]]] = {
        **KINEMATIC_BOUNDS,
        "kp1": (1e-4, 10.0),
        "ki1": (1e-4, 100.0),
        "kd1": (1e-8, 1e-2),
        "kp2": (1e-7, 1.0),
        "ki2": (1e-6, 10.0),
        "kd2": (1e-9, 1e-3),
    }
    controller: ClassVar[str] = "pid"

    @classmethod
    def paper(cls) -> PIDGains:
        """The hand-tuned gains of sec. 6.2 (Kp1 = 0.7596, Ki1 = 1.165, Kp2 = -2.613e-5,
        Ki2 = -1.603e-3 in the paper's convention) with the paper's K1-K3 = 45, 20, 50."""
        return cls()


def design_pid(
    params: RobotParams,
    settling_time: float = 4.0,
    damping: float = 0.8,
    v: float = 1.4,
    kinematic: tuple[float, float, float] = (45.0, 20.0, 50.0),
) -> PIDGains:
    """Pole-placement PI design of both loops about (v [m/s], omega = 0) (eq. 13-16).

    Each closed loop gets the characteristic polynomial s^2 + 2 sigma s + w_n^2 with
    sigma = 4 / settling_time (2% criterion) and w_n = sigma / damping. For the defaults the poles are
    -1 +/- 0.75j and the polynomial s^2 + 2 s + 1.5625 (the paper misprints 1.6526), giving
    kp1 = 2/103, ki1 = 1.5625/103, kp2 = -(23.3 - 2)/7159 and ki2 = 1.5625/7159: the open-loop
    pole of loop 2 at -23.3 is faster than the target, so its proportional gain is negative.
    """
    positive("settling_time", settling_time, "s")
    positive("damping", damping)
    if damping >= 1:
        raise ValueError(f"damping must be < 1 for complex poles, got {damping!r}")
    A, B = linearize(params, v=v, omega=0.0)
    sigma = 4.0 / settling_time
    wn2 = (sigma / damping) ** 2
    b1, b2, a22 = B[0, 0], B[1, 0], A[1, 1]
    # loop 1: s^2 + b1 kp1 s + b1 ki1 (eq. 13 with kd1 = 0)
    kp1, ki1 = 2.0 * sigma / b1, wn2 / b1
    # loop 2: s^2 + (-a22 + b2 kp2) s + b2 ki2 (eq. 14 in our sign convention, kd2 = 0)
    kp2, ki2 = (2.0 * sigma + a22) / b2, wn2 / b2
    k1, k2, k3 = kinematic
    return PIDGains(k1, k2, k3, kp1, ki1, 0.0, kp2, ki2, 0.0)


@jit
def pid_output(kp, ki, kd, error, integral, previous_error, dt, first):
    """One sample of a PID on ``error`` with the integral of the samples before it (forward Euler)
    and a backward-difference derivative (zero on the first sample)."""
    derivative = 0.0 if first else (error - previous_error) / dt
    return kp * error + ki * integral + kd * derivative
