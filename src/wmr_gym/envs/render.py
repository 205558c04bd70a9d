"""Drawing of an environment's scene with matplotlib: the reference path, the robot's trail, its
body and heading. matplotlib is imported only when a :class:`SceneRenderer` is created, so
training without rendering never loads it."""

from __future__ import annotations

import math

import numpy as np

from ..scenarios import Scenario

FRAME_SIZE = (480, 480)  # (width, height) of an rgb_array frame [pixels]
_DPI = 80
_REFERENCE_POINTS = 600
_NON_INTERACTIVE_BACKENDS = ("agg", "cairo", "pdf", "pgf", "ps", "svg", "template")


def reference_path(scenario: Scenario) -> np.ndarray:
    """(M, 2) points [m] of the scenario's reference over its horizon."""
    t = np.linspace(0.0, scenario.duration, _REFERENCE_POINTS)
    return scenario.reference(t)[:, :2]


def body_outline(state: np.ndarray, com_offset: float, track_width: float, scale: float):
    """(5, 2) corners [m] of the drawn body: the tracked point (x, y) is ``com_offset`` ahead of the
    axle midpoint; the outline is ``scale`` times the true track width wide and points along theta."""
    x, y, theta = state[0], state[1], state[2]
    c, s = math.cos(theta), math.sin(theta)
    half = 0.5 * track_width * scale
    length = 1.2 * track_width * scale
    local = np.array(
        [
            (-0.35 * length, -half),
            (0.45 * length, -half),
            (0.65 * length, 0.0),
            (0.45 * length, half),
            (-0.35 * length, half),
        ]
    )
    ax_x, ax_y = x - com_offset * c, y - com_offset * s
    return np.column_stack(
        (ax_x + c * local[:, 0] - s * local[:, 1], ax_y + s * local[:, 0] + c * local[:, 1])
    )


class SceneRenderer:
    """One matplotlib figure, reused from frame to frame.

    ``mode`` ``"rgb_array"`` draws off-screen with the Agg canvas and returns (H, W, 3) uint8
    frames; ``"human"`` draws in a pyplot window and pauses 1 / ``fps`` seconds (when the
    backend is interactive).
    """

    def __init__(self, mode: str, fps: float):
        try:
            import matplotlib
        except ImportError as exc:  # pragma: no cover - matplotlib is a core dependency
            from gymnasium.error import DependencyNotInstalled

            raise DependencyNotInstalled(
                'rendering needs matplotlib; install it with "pip install matplotlib"'
            ) from exc
        self.mode = mode
        self.fps = fps
        size = (FRAME_SIZE[0] / _DPI, FRAME_SIZE[1] / _DPI)
        if mode == "human":
            import matplotlib.pyplot as plt

            self._plt = plt
            plt.ion()
            self.figure = plt.figure(figsize=size, dpi=_DPI)
            self._pause = matplotlib.get_backend().lower() not in _NON_INTERACTIVE_BACKENDS
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self._plt = None
            self.figure = Figure(figsize=size, dpi=_DPI)
            FigureCanvasAgg(self.figure)
            self._pause = False
        ax = self.figure.add_axes((0.11, 0.09, 0.86, 0.84))
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, alpha=0.3)
        (self._reference,) = ax.plot([], [], "--", color="0.55", lw=1.2, label="reference")
        (self._trail,) = ax.plot([], [], "-", color="tab:blue", lw=1.5, label="robot")
        (self._target,) = ax.plot(
            [], [], "x", color="tab:red", ms=8, mew=2, zorder=5, label="reference now"
        )
        from matplotlib.patches import Polygon

        self._body = Polygon(np.zeros((5, 2)), closed=True, fc="tab:orange", ec="k", lw=1.0)
        ax.add_patch(self._body)
        self._heading = ax.quiver(
            [0.0], [0.0], [1.0], [0.0], angles="xy", scale_units="xy", scale=1.0, color="k"
        )
        ax.legend(loc="upper left", fontsize=8, framealpha=0.7)
        self.axes = ax

    def draw(
        self,
        path: np.ndarray,
        trail: np.ndarray,
        state: np.ndarray,
        target: tuple[float, float],
        com_offset: float,
        track_width: float,
        title: str,
    ) -> np.ndarray | None:
        """Draw one frame; returns it in ``"rgb_array"`` mode, None in ``"human"`` mode."""
        points = np.vstack((path, trail, state[None, :2]))
        lo, hi = points.min(axis=0), points.max(axis=0)
        span = max(float(np.max(hi - lo)), 1.0)
        centre = 0.5 * (lo + hi)
        half = 0.58 * span  # a square view with an 8% margin
        # the body is drawn at least 3% of the view wide, so that it stays visible
        scale = max(1.0, 0.03 * span / track_width)
        self._reference.set_data(path[:, 0], path[:, 1])
        self._trail.set_data(trail[:, 0], trail[:, 1])
        self._target.set_data([target[0]], [target[1]])
        self._body.set_xy(body_outline(state, com_offset, track_width, scale))
        arrow = 2.0 * track_width * scale
        self._heading.set_offsets([[state[0], state[1]]])
        self._heading.set_UVC([arrow * math.cos(state[2])], [arrow * math.sin(state[2])])
        self.axes.set_xlim(centre[0] - half, centre[0] + half)
        self.axes.set_ylim(centre[1] - half, centre[1] + half)
        self.axes.set_title(title, fontsize=10)
        if self.mode == "human":
            self.figure.canvas.draw_idle()
            self.figure.canvas.flush_events()
            if self._pause:
                self._plt.pause(1.0 / self.fps)
            return None
        self.figure.canvas.draw()
        return np.asarray(self.figure.canvas.buffer_rgba())[:, :, :3].copy()

    def close(self) -> None:
        if self._plt is not None:
            self._plt.close(self.figure)
        self.figure = None
