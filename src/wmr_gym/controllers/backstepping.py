"""Backstepping torque controller (paper sec. 4, eq. 17-31)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ..dynamics import wheel_torques
from ..jit import jit
from ..params import COEF
from .gains import Gains

KINEMATIC_BOUNDS = {"k1": (0.1, 300.0), "k2": (0.1, 300.0), "k3": (0.1, 300.0)}


@dataclass(frozen=True)
class BacksteppingGains(Gains):
    """Gains of the kinematic law (k1 [1/s], k2 [1/m^2], k3 [1/m]) and of the backstepping
    velocity loops (k4, k5 [1/s]): z1 and z2 decay as exp(-k4 t) and exp(-k5 t) in the nominal
    model. Defaults are the paper's hand-tuned set (sec. 5)."""

    k1: float = 45.0
    k2: float = 20.0
    k3: float = 50.0
    k4: float = 200.0
    k5: float = 60.0

    # k4 and k5 stay below 1/dt at the default 1 ms step, where the sampled loop turns oscillatory.
    BOUNDS: ClassVar[dict[str, tuple[float, float]]] = {
        **KINEMATIC_BOUNDS,
        "k4": (1.0, 1000.0),
        "k5": (1.0, 1000.0),
    }
    controller: ClassVar[str] = "backstepping"

    @classmethod
    def paper(cls) -> BacksteppingGains:
        """K1..K5 = 45, 20, 50, 200, 60 (paper sec. 5)."""
        return cls()


@jit
def backstepping_torques(k4, k5, z1, z2, v, omega, v_c_dot, omega_c_dot, coef):
    """(tau_R, tau_L) [N m] that make z1 = v_c - v and z2 = omega_c - omega decay at rates k4, k5.

    ``coef`` is the controller's nominal model (it may differ from the plant).
    """
    u1 = coef[COEF.mass_radius] * (
        -coef[COEF.com_offset] * omega * omega + v_c_dot + k4 * z1
    )  # eq. (23)
    u2 = (omega_c_dot + coef[COEF.coriolis] * v * omega + k5 * z2) / coef[
        COEF.omega_gain
    ]  # eq. (28)
    return wheel_torques(u1, u2)  # eq. (30), (31)
