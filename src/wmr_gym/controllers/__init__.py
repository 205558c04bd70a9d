"""Kinematic tracking law and the two torque controllers, with their gain records."""

from .backstepping import BacksteppingGains, backstepping_torques
from .gains import Gains
from .kinematic import frame_error, tracking_error, velocity_command, wrap_angle
from .pid import PAPER_LOOP2_SIGN, PIDGains, design_pid, pid_output

CONTROLLERS = {"backstepping": BacksteppingGains, "pid": PIDGains}


def gains_class(controller: str) -> type[Gains]:
    """The gain record of a controller name; ValueError naming the allowed ones otherwise."""
    try:
        return CONTROLLERS[controller]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown controller {controller!r}; allowed: {', '.join(CONTROLLERS)}"
        ) from None


__all__ = [
    "CONTROLLERS",
    "PAPER_LOOP2_SIGN",
    "BacksteppingGains",
    "Gains",
    "PIDGains",
    "backstepping_torques",
    "design_pid",
    "frame_error",
    "gains_class",
    "pid_output",
    "tracking_error",
    "velocity_command",
    "wrap_angle",
]
