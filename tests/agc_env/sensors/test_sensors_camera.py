"""Camera machinery: the memo of the last clean frame."""

import numpy as np

from agc_env.sensors import DownwardCamera


def test_repeated_view_is_copied_from_the_memo(town, raster, monkeypatch):
    cam = DownwardCamera()
    pose = (0.0, 0.0, 60.0, 0.5)
    first = cam.render(raster, town, [], pose)
    second = cam.render(raster, town, [], pose)  # the view repeats: drawn and kept
    calls = []
    monkeypatch.setattr(cam, "_draw", lambda *a: calls.append(a))
    third = cam.render(raster, town, [], pose)
    assert not calls and np.array_equal(first, third) and np.array_equal(second, third)
    third[:] = 0  # the caller owns its copy
    assert cam.render(raster, town, [], pose).any()
