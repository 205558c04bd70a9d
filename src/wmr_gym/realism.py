"""Realism options: the robot as it is built, not as it is drawn (eq. 2's F(q_dot) and tau_d, and
what every real robot adds). Each option is off by default, and with all off the kernel runs the
ideal model's code path, so every figure of the ideal model is unchanged to the bit.

Wheel speeds (no slip, axle midpoint moving at v along the body axis) [rad/s]:

    omega_R = (v + (L/2) omega) / r,    omega_L = (v - (L/2) omega) / r

Where each option enters, in the order of one sample k (time t_k = k dt):

1. **Sensor noise** (measurement step between plant and controller): the controller sees
   x + n_x, y + n_y, theta + n_theta, v + n_v, omega + n_omega, each n ~ N(0, sigma^2) drawn
   anew at every sample; the metrics use the true state.
2. **Torque limit** (per wheel, N m): the command is clipped to [-tau_max, tau_max].
3. **Wheel speed limit** (back-EMF): a wheel turning at omega_w in the direction of its torque
   gets at most tau * max(0, 1 - |omega_w| / omega_max); braking torque is not reduced. The wheel
   speed cannot be driven past omega_max.
4. **Actuator delay** of d samples: the torque applied over [t_k, t_k + dt) is the one commanded
   at sample k - d (zero before the first command arrives).
5. **Disturbance torque** tau_d on each wheel (adds to the applied torque, positive drives the
   wheel forward), held over the sample interval: ``constant`` (tau_d,R, tau_d,L); ``step``
   (zero before ``step_time``, the constant after); ``noise``, band-limited: a first-order
   low-pass (AR(1)) sequence d_k = alpha d_{k-1} + sigma sqrt(1 - alpha^2) w_k with
   alpha = exp(-2 pi f_c dt), stationary standard deviation sigma [N m], cutoff f_c [Hz], d_0
   drawn from the stationary law.
6. **Friction** F(q_dot) of eq. (2), on each wheel, inside the dynamics (every RK4 stage):
   tau_f = b omega_w + c tanh(omega_w / omega_s), viscous b [N m s/rad] and Coulomb c [N m],
   the sign function smoothed over omega_s [rad/s] (tanh reaches 76 % of c at omega_s).
   The wheels receive tau + tau_d - tau_f in eq. (9).
7. **Model mismatch**: the plant's m, I, r, L, a are the nominal ones times (1 + f) for given
   fractions f; the controllers keep the nominal values.

Energy balance: with E = 1/2 m v^2 + 1/2 (m a^2 + I) omega^2, dE/dt = sum over wheels of
(tau + tau_d - tau_f) omega_w: wheel work - friction work + disturbance work.

Seeded noise is counter-based: the draw for (seed, stream, sample) is a hash of the three
(splitmix64), so the same seed gives the same draws whatever the batch size, thread count or the
member's position in the batch.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .layouts import index_table
from .params import RobotParams
from .validation import finite, integer, non_negative, one_of, positive

DISTURBANCE_KINDS = {"none": 0, "constant": 1, "step": 2, "noise": 3}
NO_DISTURBANCE, CONSTANT, STEP, NOISE = 0, 1, 2, 3
MAX_DELAY = 1000  # samples
NOISE_SEED_MAX = 2**63 - 1  # the noise key: any non-negative int64 (variants draw theirs)

# The per-member parameter row the kernel reads (Members.realism).
REALISM = index_table(
    "RealismSlot",
    (
        "active",  # 1.0 if any option below is on: the kernel's realistic path
        "speed_limit",  # omega_max [rad/s], inf for none
        "viscous",  # b [N m s/rad]
        "coulomb",  # c [N m]
        "smoothing",  # omega_s [rad/s]
        "delay",  # d [samples]
        "disturbance_kind",
        "disturbance_r",  # N m: constant or step value; noise: sigma
        "disturbance_l",
        "step_time",  # s
        "cutoff",  # f_c [Hz]
        "noise_x",  # sigma of the measured x [m]
        "noise_y",  # [m]
        "noise_theta",  # [rad]
        "noise_v",  # [m/s]
        "noise_omega",  # [rad/s]
    ),
)
# Counter-based noise streams of a member (one per measured quantity, one per wheel): the draw of
# stream s at sample k is realism_kernel.standard_normal(sample_key(seed, k), s).
STREAM = index_table("NoiseStream", ("x", "y", "theta", "v", "tau_d_r", "tau_d_l", "omega"))
MISMATCH_FIELDS = ("mass", "inertia", "wheel_radius", "track_width", "com_offset")


@dataclass(frozen=True)
class Realism:
    """Imperfections of the built robot, each off by default (see the module docstring for the
    equations).

    Attributes:
        speed_limit: maximum wheel speed omega_max [rad/s] (back-EMF), None for none.
        viscous: viscous wheel friction b [N m s/rad].
        coulomb: Coulomb wheel friction c [N m].
        smoothing: speed omega_s [rad/s] over which the Coulomb term's sign is smoothed.
        disturbance: ``"none"``, ``"constant"``, ``"step"`` or ``"noise"``.
        disturbance_torque: (right, left) [N m]: the constant or step value, or for ``noise``
            the standard deviation of each wheel's band-limited torque.
        step_time: when a ``step`` disturbance starts [s].
        cutoff: the noise disturbance's bandwidth f_c [Hz].
        sensor_noise: standard deviations of the measured (x [m], y [m], theta [rad],
            v [m/s], omega [rad/s]).
        delay: actuator delay in whole samples (0 to MAX_DELAY).
        mismatch: fractions f of (mass, inertia, wheel_radius, track_width, com_offset): the
            plant's value is the nominal one times (1 + f), each f > -1.
        seed: key of the member's noise draws (sensor noise and noise disturbance).
    """

    speed_limit: float | None = None
    viscous: float = 0.0
    coulomb: float = 0.0
    smoothing: float = 0.1
    disturbance: str = "none"
    disturbance_torque: tuple[float, float] = (0.0, 0.0)
    step_time: float = 0.0
    cutoff: float = 1.0
    sensor_noise: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    delay: int = 0
    mismatch: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.speed_limit is not None:
            positive("speed_limit", self.speed_limit, "rad/s")
        non_negative("viscous", self.viscous, "N m s/rad")
        non_negative("coulomb", self.coulomb, "N m")
        positive("smoothing", self.smoothing, "rad/s")
        one_of("disturbance", self.disturbance, tuple(DISTURBANCE_KINDS))
        torque = _numbers("disturbance_torque", self.disturbance_torque, 2)
        if self.disturbance == "noise" and min(torque) < 0:
            raise ValueError(
                f"disturbance_torque of a noise disturbance is a standard deviation >= 0 N m, "
                f"got {self.disturbance_torque!r}"
            )
        non_negative("step_time", self.step_time, "s")
        positive("cutoff", self.cutoff, "Hz")
        if min(_numbers("sensor_noise", self.sensor_noise, 5)) < 0:
            raise ValueError(
                f"sensor_noise must be 5 standard deviations >= 0, got {self.sensor_noise!r}"
            )
        integer("delay", self.delay, 0, MAX_DELAY, "a whole number of samples")
        if min(_numbers("mismatch", self.mismatch, 5)) <= -1:
            raise ValueError(f"mismatch fractions must be > -1, got {self.mismatch!r}")
        integer("seed", self.seed, 0, NOISE_SEED_MAX)

    @property
    def active(self) -> bool:
        """Whether an option the kernel applies is on (model mismatch is in the plant's
        coefficients alone)."""
        return (
            self.speed_limit is not None
            or self.viscous > 0
            or self.coulomb > 0
            or self.disturbance != "none"
            or any(sigma > 0 for sigma in self.sensor_noise)
            or self.delay > 0
        )

    @property
    def noisy(self) -> bool:
        """Whether the controller sees noisy measurements."""
        return any(sigma > 0 for sigma in self.sensor_noise)

    def plant(self, nominal: RobotParams) -> RobotParams:
        """The built robot: ``nominal``'s parameters times (1 + mismatch)."""
        values = asdict(nominal)
        for name, fraction in zip(MISMATCH_FIELDS, self.mismatch, strict=True):
            values[name] = values[name] * (1.0 + fraction)
        return RobotParams(**values)

    def to_array(self) -> np.ndarray:
        """The kernel's parameter row (REALISM order)."""
        row = np.zeros(len(REALISM))
        row[REALISM.active] = 1.0 if self.active else 0.0
        row[REALISM.speed_limit] = math.inf if self.speed_limit is None else self.speed_limit
        row[REALISM.viscous] = self.viscous
        row[REALISM.coulomb] = self.coulomb
        row[REALISM.smoothing] = self.smoothing
        row[REALISM.delay] = self.delay
        row[REALISM.disturbance_kind] = DISTURBANCE_KINDS[self.disturbance]
        row[REALISM.disturbance_r], row[REALISM.disturbance_l] = self.disturbance_torque
        row[REALISM.step_time] = self.step_time
        row[REALISM.cutoff] = self.cutoff
        noise = ("noise_x", "noise_y", "noise_theta", "noise_v", "noise_omega")
        for name, sigma in zip(noise, self.sensor_noise, strict=True):
            row[getattr(REALISM, name)] = sigma
        return row


def _numbers(name: str, values: tuple, size: int) -> tuple[float, ...]:
    if not isinstance(values, (tuple, list)) or len(values) != size:
        raise ValueError(f"{name} must be {size} numbers, got {values!r}")
    return tuple(finite(f"{name}[{i}]", v) for i, v in enumerate(values))
