"""Physical parameters of the differential-drive robot (DESIGN.md section 1).

The paper gives no parameter set; its linearisation (eq. 10-12) pins four combinations
(a = 0.03 m, m a / (m a^2 + I) = 16.67 1/m, 1/(m r) = 103 1/(kg m), L / (2 r (m a^2 + I)) = 7159)
and :meth:`RobotParams.paper` is one physical set that reproduces all four.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

# Layout of the coefficient vector the compiled kernel reads (one row per robot).
MASS, INERTIA, WHEEL_RADIUS, TRACK_WIDTH, COM_OFFSET = 0, 1, 2, 3, 4
MASS_RADIUS, YAW_INERTIA_AXLE, CORIOLIS, OMEGA_GAIN, V_GAIN = 5, 6, 7, 8, 9
N_COEFFICIENTS = 10


@dataclass(frozen=True)
class RobotParams:
    """Rigid-body parameters of the robot, SI units.

    Attributes:
        mass: m, total mass [kg].
        inertia: I, yaw moment of inertia about the centre of mass [kg m^2].
        wheel_radius: r, radius of each driven wheel [m].
        track_width: L, distance between the two driven wheels [m]; each wheel's lever arm is L/2.
        com_offset: a, distance of the centre of mass ahead of the wheel axle [m].
    """

    mass: float = 0.5
    inertia: float = 4.5e-4
    wheel_radius: float = 0.0194
    track_width: float = 0.25
    com_offset: float = 0.03

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not math.isfinite(value):
                raise ValueError(f"RobotParams.{name} must be finite, got {value!r}")
            allowed_zero = name == "com_offset"
            if value < 0 or (value == 0 and not allowed_zero):
                bound = ">= 0" if allowed_zero else "> 0"
                raise ValueError(f"RobotParams.{name} must be {bound}, got {value!r}")

    @classmethod
    def paper(cls) -> RobotParams:
        """The parameter set of DESIGN.md section 1, consistent with the paper's eq. (10)-(12)."""
        return cls()

    @property
    def yaw_inertia_axle(self) -> float:
        """m a^2 + I, the yaw inertia about the wheel axle's midpoint [kg m^2] (eq. 9)."""
        return self.mass * self.com_offset**2 + self.inertia

    @property
    def coriolis(self) -> float:
        """m a / (m a^2 + I) [1/m], the v-omega coupling of eq. (9) and (11)."""
        return self.mass * self.com_offset / self.yaw_inertia_axle

    @property
    def v_gain(self) -> float:
        """1 / (m r) [1/(kg m)]: linear acceleration per unit of tau_R + tau_L (eq. 12)."""
        return 1.0 / (self.mass * self.wheel_radius)

    @property
    def omega_gain(self) -> float:
        """L / (2 r (m a^2 + I)) [1/(kg m^2)]: angular acceleration per unit of tau_R - tau_L."""
        return self.track_width / (2.0 * self.wheel_radius * self.yaw_inertia_axle)

    def coefficients(self) -> np.ndarray:
        """The float64 vector the compiled kernel reads: raw parameters, then derived ones."""
        c = np.empty(N_COEFFICIENTS)
        c[MASS] = self.mass
        c[INERTIA] = self.inertia
        c[WHEEL_RADIUS] = self.wheel_radius
        c[TRACK_WIDTH] = self.track_width
        c[COM_OFFSET] = self.com_offset
        c[MASS_RADIUS] = self.mass * self.wheel_radius
        c[YAW_INERTIA_AXLE] = self.yaw_inertia_axle
        c[CORIOLIS] = self.coriolis
        c[OMEGA_GAIN] = self.omega_gain
        c[V_GAIN] = self.v_gain
        return c
