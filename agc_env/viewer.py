"""The ``render_mode="human"`` window: RGB frames shown with matplotlib, paced in real time.

OpenCV's own windows are not available (the package depends on opencv-python-headless),
so the window is a matplotlib figure. Without a display matplotlib falls back to a
non-interactive backend (Agg); frames are then drawn into the figure but not shown, with
one warning, the way PettingZoo's CI renders pygame envs to SDL's dummy video driver.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from gymnasium.error import DependencyNotInstalled


def require_matplotlib() -> None:
    """Raise :class:`gymnasium.error.DependencyNotInstalled` unless matplotlib imports."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise DependencyNotInstalled(
            'render_mode="human" needs matplotlib for its window: pip install matplotlib '
            '(or agc-vln[plots]); render_mode="rgb_array" returns the frames without it'
        ) from None


def can_show_windows(backend: str) -> bool:
    """Whether matplotlib backend ``backend`` opens windows (False for Agg and the other
    file backends)."""
    name = backend.lower()
    if name.startswith("module://"):
        return True  # a third-party backend: assume it can show figures
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        return name in backend_registry.list_builtin(BackendFilter.INTERACTIVE)
    except ImportError:  # matplotlib < 3.9
        from matplotlib import rcsetup

        return name in [b.lower() for b in rcsetup.interactive_bk]


class HumanViewer:
    """A window that shows ``(H, W, 3)`` uint8 frames at most ``fps`` per second.

    Attributes:
        figure: the matplotlib figure (created with the first frame).
        interactive: False when the backend cannot show windows (no display).
        frames: how many frames have been shown.
    """

    def __init__(self, title: str, fps: float):
        require_matplotlib()
        self.title = title
        self.period = 1.0 / fps if fps > 0 else 0.0
        self.figure = None
        self.interactive = True
        self.frames = 0
        self._image = None
        self._last = 0.0

    def show(self, frame: np.ndarray) -> None:
        import matplotlib.pyplot as plt

        if self.figure is None or not plt.fignum_exists(self.figure.number):
            self._open(frame)
        else:
            self._image.set_data(frame)
        self.frames += 1
        if not self.interactive:
            self.figure.canvas.draw()  # drawn off-screen: nothing to show it on
            return
        wait = self.period - (time.perf_counter() - self._last)
        self.figure.canvas.draw_idle()
        plt.pause(max(wait, 1e-3))  # runs the GUI loop: the window repaints and responds
        self._last = time.perf_counter()

    def _open(self, frame: np.ndarray) -> None:
        import matplotlib
        import matplotlib.pyplot as plt

        self.interactive = can_show_windows(matplotlib.get_backend())
        if not self.interactive:
            warnings.warn(
                f'render_mode="human": matplotlib backend {matplotlib.get_backend()!r} cannot'
                " show windows (no display?); frames are drawn off-screen."
                ' Use render_mode="rgb_array" to get them as arrays.',
                stacklevel=4,
            )
        h, w = frame.shape[:2]
        dpi = 100
        self.figure = plt.figure(figsize=(w / dpi, h / dpi), dpi=dpi)
        manager = self.figure.canvas.manager
        if manager is not None:
            manager.set_window_title(self.title)
        ax = self.figure.add_axes((0, 0, 1, 1))
        ax.set_axis_off()
        self._image = ax.imshow(frame, interpolation="nearest")
        if self.interactive:
            plt.show(block=False)

    def close(self) -> None:
        """Close the window (a no-op when none is open)."""
        if self.figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self.figure)
            self.figure = None
            self._image = None
