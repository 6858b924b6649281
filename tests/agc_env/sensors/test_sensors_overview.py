"""The bird's-eye overview and the composed render frame."""

import numpy as np

from agc_env.sensors import DownwardCamera, compose_frame, palette, render_overview
from agc_env.town.model import Vehicle


def near(img, uv, color, radius=14, tol=40):
    u, v = (int(round(a)) for a in uv)
    patch = img[max(0, v - radius) : v + radius, max(0, u - radius) : u + radius].astype(int)
    return int((np.abs(patch - np.array(color)).sum(-1) <= tol).sum())


def test_overview_draws_agents_target_trajectories_and_footprint(town, raster):
    target = Vehicle(40.0, -3.0, 0.0, 5.4, 2.3, 3.2, (200, 30, 30), "red", "truck", "T")
    other = Vehicle(-40.0, -3.0, 0.0, 5.4, 2.3, 3.2, (30, 30, 200), "blue", "truck", "D")
    uav = (10.0, 0.0, 60.0, 0.0)
    ugv = (-60.0, -1.75, 0.0)
    traj = {
        "ugv": np.array([[-90.0, -1.75], [-60.0, -1.75]]),
        "uav": np.array([[-60.0, -1.75, 60.0], [10.0, 0.0, 60.0]]),
    }
    fp = DownwardCamera().footprint(uav)
    img = render_overview(
        raster, town, [other], {"uav": uav, "ugv": ugv}, traj, fp, target, size=800
    )
    h, w = raster.shape
    assert img.dtype == np.uint8 and max(img.shape[:2]) == 800
    assert img.shape[0] == round(h * 0.1 * 800 / (max(h, w) * 0.1))
    s = 800 / (max(h, w) * 0.1)

    def uv(x, y):
        return ((x - raster.origin[0]) * s, (raster.origin[1] - y) * s)

    assert near(img, uv(40.0, -3.0), palette.TARGET_MARK, tol=30) > 20  # ring
    assert near(img, uv(-60.0, -1.75), palette.UGV_MARK, radius=6, tol=30) > 5
    assert near(img, uv(10.0, 0.0), palette.UAV_MARK, radius=10, tol=30) > 10
    assert near(img, uv(-75.0, -1.75), palette.TRAJECTORY["ugv"], radius=3, tol=60) > 2
    assert near(img, uv(-40.0, -3.0), other.color, radius=6, tol=30) > 10
    corner = uv(*fp[0])
    assert near(img, corner, palette.FOOTPRINT, radius=4, tol=60) > 2
    # without the dynamic things, those places are plain town
    bare = render_overview(raster, town, [], {}, {}, None, None, size=800)
    assert near(bare, uv(40.0, -3.0), palette.TARGET_MARK, tol=30) == 0
    assert near(bare, uv(10.0, 0.0), palette.UAV_MARK, radius=10, tol=30) == 0


def test_overview_accepts_vehicle_agents(town, raster):
    car = Vehicle(-60.0, -1.75, 0.0, 3.9, 1.8, 1.5, (0, 0, 0), "black", "car", "ugv")
    img = render_overview(raster, town, [], {"ugv": car}, {}, None, None, size=400)
    assert img.shape[1] <= 400 and img.shape[0] <= 400


def test_compose_frame_layout():
    ov = np.full((860, 860, 3), 10, np.uint8)
    uav = np.full((960, 1280, 3), 200, np.uint8)
    ugv = np.full((540, 960, 3), 100, np.uint8)
    fr = compose_frame(ov, uav, ugv, labels=False)
    w = 2 * round(860 / (0.75 + 0.5625) / 2)  # even: video encoders refuse odd frames
    assert fr.shape == (860, 860 + w, 3) and fr.dtype == np.uint8
    h1 = round(w * 0.75)
    assert (fr[:, :860] == 10).all()
    assert (fr[: h1 - 1, 861:] == 200).all() and (fr[h1 + 1 :, 861:] == 100).all()
    blind = compose_frame(ov, None, ugv)
    assert blind.shape == fr.shape and (blind[100:200, 900:] == 0).all()


def test_labels_never_overlap_when_agents_share_a_spot(town, raster):
    """At the start of an episode the drone hovers right above the car: their labels go
    side by side ("UAV 60 m", "UGV"), not on top of each other, and clear of the markers."""
    target = Vehicle(-52.0, -1.75, 0.0, 5.4, 2.3, 3.2, (30, 30, 200), "blue", "truck", "T")
    agents = {"uav": (-60.0, -1.75, 60.0, 0.0), "ugv": (-60.0, -1.75, 0.0)}
    img = render_overview(raster, town, [], agents, {}, None, target, size=800)
    s = 800 / (max(raster.shape) * 0.1)
    u0, v0 = round((-60.0 - raster.origin[0]) * s), round((raster.origin[1] + 1.75) * s)
    boxes = {}
    for name, color in (("uav", palette.UAV_MARK), ("ugv", palette.UGV_MARK)):
        exact = (np.abs(img.astype(int) - color).sum(-1) <= 24).astype(np.uint8)
        exact[v0 - 13 : v0 + 14, u0 - 13 : u0 + 14] = 0  # the markers themselves
        vs, us = np.nonzero(exact)
        assert len(us) > 10, f"no {name} label drawn"
        boxes[name] = (us.min(), vs.min(), us.max() + 1, vs.max() + 1)
    a, b = boxes["uav"], boxes["ugv"]
    assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]), boxes


def test_place_labels_keeps_every_label_apart_and_inside():
    from agc_env.sensors.overview import place_labels

    marker = (95, 95, 106, 106)
    for anchor in [(100, 100), (2, 2), (398, 297)]:  # the middle, two corners
        labels = [("UAV 60 m", anchor), ("UGV", anchor), ("target", anchor), ("X", anchor)]
        boxes = place_labels(labels, (400, 300), keep_clear=[marker])
        for i, (x0, y0, x1, y1) in enumerate(boxes):
            assert 0 <= x0 < x1 <= 400 and 0 <= y0 < y1 <= 300
            for other in [marker, *boxes[:i]]:
                ox0, oy0, ox1, oy1 = other
                assert not (x0 < ox1 and ox0 < x1 and y0 < oy1 and oy0 < y1), (anchor, boxes)
