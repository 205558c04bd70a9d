"""Angles in (-pi, pi], the package's one convention for headings and heading errors."""

from __future__ import annotations

import math

from .jit import jit


@jit
def angle_of(sin_angle, cos_angle):
    """atan2 mapped to (-pi, pi] [rad]: atan2 itself returns -pi for a sine of -0.0."""
    angle = math.atan2(sin_angle, cos_angle)
    return math.pi if angle == -math.pi else angle


@jit
def wrap_angle(angle):
    """Angle wrapped to (-pi, pi] [rad]."""
    return angle - 2.0 * math.pi * math.ceil((angle - math.pi) / (2.0 * math.pi))
