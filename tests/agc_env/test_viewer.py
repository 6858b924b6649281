"""The human-mode window: frames land in a matplotlib figure (off-screen on this headless
machine, with one warning), pacing, closing, and the error without matplotlib."""

from __future__ import annotations

import contextlib
import sys
import time

import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled

from agc_env.viewer import HumanViewer, can_show_windows, require_matplotlib

plt = pytest.importorskip("matplotlib.pyplot")
INTERACTIVE = can_show_windows(plt.get_backend())


def frame(k: int) -> np.ndarray:
    img = np.zeros((40, 60, 3), np.uint8)
    img[:, : 10 * k] = (255, 128, 0)
    return img


def test_frames_are_drawn_into_one_figure_and_closed():
    before = set(plt.get_fignums())
    viewer = HumanViewer("test", fps=1000)
    headless = pytest.warns(UserWarning, match="cannot show windows")
    with contextlib.nullcontext() if INTERACTIVE else headless:
        viewer.show(frame(1))
    viewer.show(frame(2))  # no second warning, same figure
    assert viewer.frames == 2 and len(set(plt.get_fignums()) - before) == 1
    np.testing.assert_array_equal(viewer.figure.axes[0].images[0].get_array(), frame(2))
    viewer.close()
    viewer.close()  # idempotent
    assert set(plt.get_fignums()) == before


@pytest.mark.skipif(not INTERACTIVE, reason="no window: the backend cannot show one")
def test_interactive_windows_are_paced_to_fps():
    viewer = HumanViewer("pace", fps=20)
    t0 = time.perf_counter()
    for k in range(5):
        viewer.show(frame(k))
    assert time.perf_counter() - t0 >= 4 / 20
    viewer.close()


def test_without_matplotlib_the_error_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    with pytest.raises(DependencyNotInstalled, match="pip install matplotlib"):
        require_matplotlib()
