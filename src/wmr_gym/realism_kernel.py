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


# The ziggurat of Marsaglia and Tsang (J. Stat. Softw. 5(8), 2000) for the standard normal
# density's right half, f(x) = exp(-x^2 / 2): LAYERS strips of equal area AREA, the base strip
# (with the tail beyond TAIL) and LAYERS - 1 rectangles stacked on it. A draw is one hash, a
# multiply and one comparison about 99 % of the time; the rest (the wedges and the tail) retries
# or takes logarithms. It replaced Box-Muller (a logarithm, a square root, a sine and a cosine
# per pair of draws), about a third of a realistic sample's cost.
LAYERS = 128
TAIL = 3.442619855899  # the base strip's edge, where the tail begins
AREA = 9.91256303526217e-3  # of each strip


def _ziggurat() -> tuple[np.ndarray, np.ndarray]:
    """The strips' right edges x_0 > x_1 = TAIL > ... > x_LAYERS = 0 (x_0 the base strip's
    width, tail included) and the density at each, f(x_i)."""
    edges = np.zeros(LAYERS + 1)
    edges[0] = AREA / math.exp(-0.5 * TAIL * TAIL)
    edges[1] = TAIL
    for i in range(2, LAYERS):  # strip i - 1 of height f(x_i) - f(x_{i-1}) has area AREA
        edges[i] = math.sqrt(
            -2.0 * math.log(AREA / edges[i - 1] + math.exp(-0.5 * edges[i - 1] ** 2))
        )
    return edges, np.exp(-0.5 * edges * edges)


EDGES, DENSITY = _ziggurat()
_TO_UNIT = 1.0 / 9007199254740992.0  # 2^-53: the top 53 bits of a hash as a float in [0, 1)


@jit
def _unit(z):
    """A float in (0, 1) of a hash's top 53 bits (never 0, so that its logarithm is finite)."""
    return (float(z >> np.uint64(11)) + 0.5) * _TO_UNIT


@jit
def standard_normal(key, stream):
    """The standard normal draw of ``stream`` of a sample's ``key`` (:func:`sample_key`): the
    ziggurat on hashes of (key, stream, attempt), so a draw depends on nothing else (not on the
    batch's layout, the thread or any other draw)."""
    attempt = 0
    while True:
        z = _splitmix(
            key ^ ((np.uint64(stream) + np.uint64(1)) << np.uint64(32)) ^ np.uint64(attempt)
        )
        layer = int(z & np.uint64(LAYERS - 1))
        sign = 1.0 if (z >> np.uint64(7)) & np.uint64(1) == np.uint64(0) else -1.0
        x = float(z >> np.uint64(11)) * _TO_UNIT * EDGES[layer]
        if x < EDGES[layer + 1]:  # inside the strip's rectangle under the curve
            return sign * x
        if layer == 0:  # beyond TAIL: Marsaglia's exponential tail method
            t = -math.log(_unit(_splitmix(z ^ np.uint64(1)))) / TAIL
            if -2.0 * math.log(_unit(_splitmix(z ^ np.uint64(2)))) > t * t:
                return sign * (TAIL + t)
        else:  # a wedge: under the curve with the density's probability there
            height = DENSITY[layer] + _unit(_splitmix(z ^ np.uint64(3))) * (
                DENSITY[layer + 1] - DENSITY[layer]
            )
            if height < math.exp(-0.5 * x * x):
                return sign * x
        attempt += 1


@jit
def normal_draw(seed, stream, k):
    """The standard normal draw of ``stream`` at sample k for ``seed``."""
    return standard_normal(sample_key(seed, k), stream)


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
