"""The compiled pieces of the realistic set (:mod:`wmr_gym.realism`) that the kernel calls: the
counter-based normal draws of sensor noise and disturbance, the wheel speeds, the back-EMF limit
and the wheel friction.

Apart from :mod:`wmr_gym.realism`'s dataclass so that reading a robot file or a scenario's
settings loads no compiler.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import jit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


@jit
def _splitmix(z):
    z = z + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@jit
def sample_key(seed, k):
    """The hash of (seed, sample k) that a sample's draws derive from."""
    return _splitmix(_splitmix(np.uint64(seed)) ^ np.uint64(k))


@jit
def normal_pair(key, pair):
    """Two independent standard normal draws of a sample's ``key`` (:func:`sample_key`) and
    ``pair`` index: Box-Muller on two hashed uniforms in (0, 1)."""
    z1 = _splitmix(key ^ np.uint64(2 * pair + 1))
    z2 = _splitmix(key ^ np.uint64(2 * pair + 2))
    u1 = (float(z1 >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)  # 2^-53
    u2 = float(z2 >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    radius = math.sqrt(-2.0 * math.log(u1))
    angle = 2.0 * math.pi * u2
    return radius * math.cos(angle), radius * math.sin(angle)


@jit
def normal_draw(seed, stream, k):
    """The standard normal draw of ``stream`` at sample k for ``seed``."""
    first, second = normal_pair(sample_key(seed, k), stream // 2)
    return first if stream % 2 == 0 else second


@jit
def wheel_speeds(v, omega, coef_r, coef_l2):
    """(omega_R, omega_L) [rad/s] from v [m/s], omega [rad/s], r [m] and L/2 [m]."""
    return (v + coef_l2 * omega) / coef_r, (v - coef_l2 * omega) / coef_r


@jit
def back_emf(tau, omega_wheel, speed_limit):
    """The torque a wheel turning at ``omega_wheel`` can deliver of a command ``tau``: reduced
    linearly to zero at ``speed_limit`` when it drives the wheel's rotation, unreduced when it
    brakes."""
    if tau * omega_wheel <= 0.0:
        return tau
    return tau * max(0.0, 1.0 - abs(omega_wheel) / speed_limit)


@jit
def friction_torque(omega_wheel, viscous, coulomb, smoothing):
    """tau_f = b omega_w + c tanh(omega_w / omega_s) [N m], opposing the wheel's rotation."""
    return viscous * omega_wheel + coulomb * math.tanh(omega_wheel / smoothing)
