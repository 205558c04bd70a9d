"""Physical parameters of the differential-drive robot (docs/model.md).

The paper gives no parameter set; its linearisation (eq. 10-12) pins four combinations
(a = 0.03 m, m a / (m a^2 + I) = 16.67 1/m, 1/(m r) = 103 1/(kg m), L / (2 r (m a^2 + I)) = 7159)
and :meth:`RobotParams.paper` is one physical set that reproduces all four.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .layouts import index_table
from .validation import non_negative, positive

# The coefficient vector the compiled kernel reads (one row per robot): the raw parameters, then
# the derived combinations of eq. (9), each a property of RobotParams of the same name.
COEFFICIENT_NAMES = (
    "mass",
    "inertia",
    "wheel_radius",
    "track_width",
    "com_offset",
    "mass_radius",
    "yaw_inertia_axle",
    "coriolis",
    "omega_gain",
    "v_gain",
)
COEF = index_table("Coefficient", COEFFICIENT_NAMES)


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
            check = non_negative if name == "com_offset" else positive  # a = 0: CoM on the axle
            check(f"RobotParams.{name}", value)

    @classmethod
    def paper(cls) -> RobotParams:
        """The parameter set of docs/model.md, consistent with the paper's eq. (10)-(12)."""
        return cls()

    @property
    def mass_radius(self) -> float:
        """m r [kg m], the linear loop's input scale of eq. (23)."""
        return self.mass * self.wheel_radius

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
        return np.array([float(getattr(self, name)) for name in COEFFICIENT_NAMES])
