"""Camera machinery: the memo of the last clean frame, the reuse of released frames."""

import numpy as np
import pytest

from agc_env.sensors import DownwardCamera, ForwardCamera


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


@pytest.mark.parametrize("kind", ["downward", "forward"])
def test_a_released_frame_is_reused_and_a_held_one_never_changes(town, raster, kind):
    """Cameras draw into the memory of an earlier frame nobody holds any more: the
    frames are those of a camera that allocates every one, and a frame (or a view of
    it) still held is never drawn over."""
    poses = (
        [(3.0 * i, -2.0 * i, 40.0 + 10 * i, 0.3 * i * (i % 2)) for i in range(6)]
        if kind == "downward"
        else [(3.0 * i, -2.0 * i, 0.4 * i) for i in range(6)]
    )
    make = DownwardCamera if kind == "downward" else ForwardCamera
    fresh = [make().render(raster, town, [], p) for p in poses]  # a new camera each
    cam = make()
    held, view = [], None
    for i, pose in enumerate(poses):
        img = cam.render(raster, town, [], pose)
        assert np.array_equal(img, fresh[i])
        if i == 1:
            view = img[10:20]  # a view keeps its frame alive too
        elif i % 2 == 0:
            held.append((i, img))
        del img
    assert np.array_equal(view, fresh[1][10:20])
    for i, img in held:
        assert np.array_equal(img, fresh[i])
    assert len({id(f) for f in cam._frames}) < len(poses)  # memory was reused
