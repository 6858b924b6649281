"""Compiled geometry: batches, their normals and lighting, posed and cached vehicles, the
cached scene-and-vehicles batch."""

import numpy as np
import pytest

from agc_env.sensors import DownwardCamera, ForwardCamera, models, painter
from agc_env.sensors import batch as compiled
from agc_env.sensors.lighting import DEFAULT
from agc_env.town.model import Building, Vehicle


def assert_same_batch(a, b):
    for name in compiled.Batch.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if x.dtype.kind == "f":
            np.testing.assert_allclose(x, y, atol=1e-9, err_msg=name)
        else:
            np.testing.assert_array_equal(x, y, err_msg=name)


def truck(yaw=0.3):
    return Vehicle(5.0, -2.0, yaw, 5.4, 2.3, 3.2, (200, 30, 30), "red", "truck", "T")


def vehicle(kind="car", x=3.0, y=-2.0, yaw=0.7, color=(200, 30, 30)):
    size = {"car": (4.2, 1.8, 1.5), "van": (4.8, 2.0, 2.0), "truck": (5.4, 2.3, 3.2)}[kind]
    return Vehicle(x, y, yaw, *size, color, "red", kind, kind)


def test_compiled_batch_normals_point_outwards():
    b = Building(np.array([[0, 0], [20, 0], [20, 12], [0, 12]], float), 12.0)
    batch = compiled.compile_parts([models.building_parts(b)])
    n = batch.normal[: len(b.footprint)]
    assert np.allclose(n, [[0, -1, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0]])
    # windows were made for the walls, and roof furniture for the large roof
    assert set(batch.decal_face.tolist()) == {0, 1, 2, 3}  # every wall
    assert batch.detail.any()
    # a clockwise footprint is normalised to counter-clockwise
    cw = Building(b.footprint[::-1].copy(), 12.0)
    assert np.allclose(compiled.compile_parts([models.building_parts(cw)]).normal[:4].sum(0), 0)
    assert (
        compiled.compile_parts([models.building_parts(cw)]).normal[:4, :2] @ [0, -1]
    ).max() == pytest.approx(1)


def test_lit_keeps_flat_tops_true_and_shades_walls():
    up, south, north = DEFAULT.lit((200, 100, 50), [[0, 0, 1], [0, -1, 0], [0, 1, 0]])
    assert tuple(up) == (200, 100, 50)
    assert south.sum() > north.sum()  # the sun is in the south


def test_vehicle_batches_are_cached_and_concatenated():
    a, b = truck(0.1), truck(1.4)
    one = compiled.vehicles_batch([a])
    assert compiled.vehicles_batch([a]) is one
    both = compiled.vehicles_batch([a, b])
    assert both.n_groups == 2 and len(both.bottom) == 2 * len(one.bottom)
    assert both.nxt.max() == len(both.bottom) - 1
    assert compiled.vehicles_batch([]) is None


@pytest.mark.parametrize("kind", ["car", "van", "truck"])
@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.9])
def test_posed_vehicle_batch_equals_compiling_its_parts(kind, yaw):
    v = vehicle(kind, 12.3, -45.6, yaw)
    fast = compiled._vehicle_batch(v)
    slow = compiled.compile_parts([models.vehicle_parts(v)])
    assert_same_batch(fast, slow)


def test_movers_batch_equals_the_vehicles_posed_one_by_one():
    from agc_env.sensors.lighting import Lighting

    people = [
        Vehicle(1.0 * i, 2.0, 0.4 * i, 0.5, 0.6, 1.7, (30 * i, 90, 200), "blue", "pedestrian")
        for i in range(3)
    ]
    movers = [vehicle(k, 4.0 * i, -1.0, 0.9 - i) for i, k in enumerate(["car", "van", "truck"])]
    movers += [*people, vehicle("car", 9.0, 9.0, 2.5, (10, 200, 10)), movers[0]]
    for light in (DEFAULT, Lighting(sun_azimuth_deg=100.0, sun_elevation_deg=20.0)):
        batch = compiled.movers_batch(movers, light)
        one_by_one = compiled.concat_batches([compiled._vehicle_batch(v, light) for v in movers])
        assert_same_batch(batch, one_by_one)
        assert batch.face_paint.flags.c_contiguous and batch.top_color.flags.c_contiguous
    # the painter's arrays of the joined batch are those of the batch itself
    fresh = compiled._Fixed(one_by_one)
    for name, value in vars(batch.fixed).items():
        if isinstance(value, np.ndarray):
            np.testing.assert_allclose(value, getattr(fresh, name), atol=1e-9, err_msg=name)


def test_cached_scene_batch_draws_like_a_fresh_concatenation(town, raster):
    scene = compiled.Scene.for_town(town)
    cam = DownwardCamera()
    pose = (-60.0, 0.0, 60.0, 0.3)
    view = cam.view(pose)
    a, b, c = vehicle("truck", -55, 2, 0.1), vehicle("car", -62, -3, 1.0), vehicle("van", -58, 6)
    for vehicles in ([a, b], [a, c], [c, a, b], [b]):  # hits, partial hits, misses
        batch = scene.with_vehicles(vehicles)
        assert batch.n_groups == scene.batch.n_groups + len(vehicles)
        cached = np.zeros((cam.height, cam.width, 3), np.uint8)
        painter.paint_batch(cached, view, batch, scene.trees)
        fresh = np.zeros_like(cached)
        painter.paint_objects(fresh, view, scene, compiled.vehicles_batch(vehicles))
        assert (cached != fresh).any(axis=2).mean() < 1e-4
    assert scene.with_vehicles([a, b]) is scene.with_vehicles([a, b])


def test_joined_painter_arrays_equal_recomputed_ones(town):
    scene = compiled.Scene.for_town(town)
    parts = [
        scene.batch,
        *(
            compiled._batch_of(vehicle(k, 5.0 * i, 0.0))
            for i, k in enumerate(["car", "truck", "van"])
        ),
    ]
    joined = compiled._concat_fixed(parts).fixed
    fresh = compiled._Fixed(compiled.concat_batches(parts))
    for name, value in vars(fresh).items():
        got = getattr(joined, name)
        if isinstance(value, np.ndarray):
            assert got.dtype == value.dtype and np.array_equal(got, value), name
        else:
            assert got == value, name


def test_selected_groups_equal_their_own_compilation(town):
    scene = compiled.Scene.for_town(town)
    groups = np.array([0, 3, 4, len(town.buildings), len(town.buildings) + 2])
    parts = [models.building_parts(b) for b in town.buildings]
    parts += [models.vehicle_parts(v) for v in town.parked]
    sub = scene.batch.select(groups)
    fresh = compiled.compile_parts([parts[g] for g in groups])
    assert_same_batch(sub, fresh)


@pytest.mark.parametrize("camera", ["downward", "forward"])
def test_visible_subset_draws_what_the_whole_scene_draws(town, raster, camera):
    scene = compiled.Scene.for_town(town)
    trucks = [vehicle("truck", -55, 2, 0.1), vehicle("car", 30, -3, 1.0)]
    if camera == "downward":
        cam, poses = DownwardCamera(), [(-60.0, 0.0, 60.0, 0.3), (-58.0, 1.0, 60.0, 0.3)]
        poses.append((40.0, -30.0, 90.0, 2.0))
    else:
        cam, poses = ForwardCamera(), [(-60.0, -2.0, 0.0), (-59.0, -2.0, 0.1), (5.0, 40.0, -1.5)]
    for pose in poses:
        view = cam.view(pose)
        region = cam.footprint(pose) if camera == "downward" else cam.region(pose)
        sub = np.zeros((cam.height, cam.width, 3), np.uint8)
        painter.paint_scene(sub, view, scene, trucks, region)
        whole = np.zeros_like(sub)
        painter.paint_scene(whole, view, scene, trucks)
        assert (sub != whole).any(axis=2).mean() < 1e-4

    # a camera moving a metre reuses the subset it has
    def region(pose):
        return cam.footprint(pose) if camera == "downward" else cam.region(pose)

    assert scene.visible(region(poses[1]), [])[0] is scene.visible(region(poses[0]), [])[0]


def test_compiled_town_is_cached_on_disk(town, tmp_path, monkeypatch):
    monkeypatch.setenv("AGC_VLN_CACHE", str(tmp_path))
    first = compiled._compiled_town(town)
    files = list((tmp_path / "scene").iterdir())
    assert len(files) == 1
    assert_same_batch(first, compiled._compiled_town(town))  # read back
    files[0].write_bytes(b"not a zip")  # a damaged entry is compiled again
    np.testing.assert_array_equal(compiled._compiled_town(town).bottom, first.bottom)
