"""Common behaviour of the gain records: names, bounds, conversion and validation."""

from __future__ import annotations

from dataclasses import astuple, dataclass, fields
from typing import Any, ClassVar

import numpy as np

from ..validation import finite, real_number


@dataclass(frozen=True)
class Gains:
    """Base class of a controller's gain record.

    Subclasses are frozen dataclasses whose fields are the gains, in the order the compiled kernel
    reads them, and declare ``BOUNDS``: the box [low, high] (both > 0) that the tuner and the gains
    environment search in log coordinates. A record itself may hold any finite value, including
    one outside the box (the pole-placement PID has a negative loop-2 proportional gain).
    """

    BOUNDS: ClassVar[dict[str, tuple[float, float]]] = {}
    controller: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in fields(self):
            finite(f"gain {f.name!r} of {self.controller}", getattr(self, f.name))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Gain names in kernel order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def bounds(cls) -> np.ndarray:
        """(k, 2) array of [low, high] per gain, in kernel order."""
        return np.array([cls.BOUNDS[n] for n in cls.names()], dtype=float)

    @classmethod
    def box(cls, overrides: dict[str, tuple[float, float]] | None = None) -> np.ndarray:
        """(k, 2) [low, high] per gain: ``BOUNDS`` with some gains' boxes replaced by
        ``overrides`` ``{name: (low, high)}``, 0 < low < high, both finite."""
        b = cls.bounds()
        for name, pair in (overrides or {}).items():
            if name not in cls.names():
                raise ValueError(
                    f"unknown {cls.controller} gain {name!r} in bounds; allowed: "
                    f"{', '.join(cls.names())}"
                )
            if not (isinstance(pair, (tuple, list)) and len(pair) == 2):
                raise ValueError(f"bounds of {name} must be (low, high), got {pair!r}")
            low = finite(f"low bound of {name}", real_number(f"low bound of {name}", pair[0]))
            high = finite(f"high bound of {name}", real_number(f"high bound of {name}", pair[1]))
            if not 0 < low < high:
                raise ValueError(f"bounds of {name} must have 0 < low < high, got {low!r}:{high!r}")
            b[cls.names().index(name)] = (low, high)
        return b

    @classmethod
    def denormalize(cls, x: Any, box: np.ndarray | None = None) -> np.ndarray:
        """Gains from normalised coordinates x in [-1, 1]^k (shape (..., k)), log-uniform over
        ``box`` (default ``BOUNDS``, see :meth:`box`): -1 gives the low bound, +1 the high one.
        Values outside [-1, 1] are clipped. The tuner searches, and the gains environment acts,
        in these coordinates."""
        x = np.clip(np.asarray(x, dtype=float), -1.0, 1.0)
        b = cls.bounds() if box is None else box
        if x.shape[-1] != b.shape[0]:
            raise ValueError(
                f"{cls.controller} has {b.shape[0]} gains, got {x.shape[-1]} coordinates"
            )
        log_lo, log_hi = np.log(b[:, 0]), np.log(b[:, 1])
        return np.exp(log_lo + 0.5 * (x + 1.0) * (log_hi - log_lo))

    @classmethod
    def normalize(cls, gains: Any, box: np.ndarray | None = None) -> np.ndarray:
        """Inverse of :meth:`denormalize` for positive gains (shape (..., k)); gains outside the box
        map outside [-1, 1]."""
        g = np.asarray(gains, dtype=float)
        if np.any(g <= 0):
            raise ValueError(f"only positive gains have normalised coordinates, got {g}")
        b = cls.bounds() if box is None else box
        log_lo, log_hi = np.log(b[:, 0]), np.log(b[:, 1])
        return 2.0 * (np.log(g) - log_lo) / (log_hi - log_lo) - 1.0

    def to_array(self) -> np.ndarray:
        return np.array(astuple(self), dtype=float)

    @classmethod
    def from_array(cls, values: Any) -> Gains:
        arr = np.asarray(values, dtype=float).reshape(-1)
        if arr.size != len(cls.names()):
            raise ValueError(
                f"{cls.controller} takes {len(cls.names())} gains {cls.names()}, got {arr.size}"
            )
        return cls(*(float(v) for v in arr))

    def to_dict(self) -> dict[str, float]:
        return {n: float(getattr(self, n)) for n in self.names()}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> Gains:
        """Build from ``{name: value}``; unknown, missing or non-finite gains raise ValueError."""
        if not isinstance(values, dict):
            raise ValueError(f"{cls.controller} gains must be a mapping of name to value")
        names = cls.names()
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ValueError(
                f"unknown {cls.controller} gain(s) {', '.join(unknown)}; allowed: {', '.join(names)}"
            )
        missing = [n for n in names if n not in values]
        if missing:
            raise ValueError(f"missing {cls.controller} gain(s): {', '.join(missing)}")
        return cls(**{n: real_number(f"gain {n!r}", values[n]) for n in names})
