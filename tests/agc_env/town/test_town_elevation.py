"""Road elevation: decks, railings, heights on lanes and graph, and the bridge drawn."""

from __future__ import annotations

import numpy as np
import pytest

from agc_env.town.model import DECK_HEIGHT
from agc_env.town.opendrive import parse_opendrive
from agc_env.town.xodr_writer import bridge_map, highway_map


@pytest.fixture(scope="module")
def bridge():
    return parse_opendrive(bridge_map(height=7.0))


def test_lanes_and_graph_carry_the_road_heights(bridge):
    upper = [c for c in bridge.centerlines if c.road == "2"]
    lower = [c for c in bridge.centerlines if c.road == "1"]
    assert all(c.z is not None and c.z.max() == pytest.approx(7.0) for c in upper)
    assert all(c.z is None for c in lower)
    assert bridge.graph.z is not None and bridge.graph.z.max() == pytest.approx(7.0)


def test_decks_are_the_raised_surfaces_and_carry_no_paint(bridge):
    assert {d.kind for d in bridge.decks} == {"driving", "shoulder", "sidewalk"}
    assert all(d.z >= DECK_HEIGHT for d in bridge.decks)
    # the ground keeps the lower road and the ramps' low ends, not the deck
    ground = np.concatenate(bridge.lanes["driving"])
    assert np.abs(ground[np.abs(ground[:, 0]) < 3.0][:, 1]).max() > 70.0  # ramp ends
    on_deck = [m for m in bridge.markings if np.abs(m.points[:, 1]).max() < 60.0]
    assert all(np.abs(m.points[:, 0]).max() > 10.0 for m in on_deck)  # only the lower road's
    # a deck counts as road for point queries
    assert bridge.on_surface([[1.75, 40.0]], "driving").all()


def test_the_highway_overpass_is_a_second_level():
    town = parse_opendrive(highway_map(1000.0))
    assert town.report.levels == 2 and town.report.elevation[1] == pytest.approx(8.0)
    assert [lm.kind for lm in town.landmarks].count("bridge") == 1


def test_the_bridge_is_drawn_over_the_road_below(tmp_path):
    import dataclasses

    from agc_env.sensors import DownwardCamera, ForwardCamera, TownRaster
    from agc_env.town import load_town

    path = tmp_path / "bridge.xodr"
    path.write_text(bridge_map(height=7.0))
    town = load_town(path)
    flat = dataclasses.replace(town, name="no-bridge", decks=[])  # the same town, no deck
    raster = TownRaster.for_town(town, 0.1)

    def sky_above_the_road(t) -> float:
        """The share of sky-blue pixels just above the horizon, straight ahead."""
        img = ForwardCamera().render(raster, t, [], (-35.0, -1.75, 0.0))
        h, w = img.shape[:2]
        band = img[int(0.33 * h) : int(0.48 * h), w // 2 - 60 : w // 2 + 60].reshape(-1, 3)
        band = band.astype(int)
        return float((band[:, 2] > band[:, 0] + 40).mean())

    # from the road below, the deck spans the view ahead above the horizon
    assert sky_above_the_road(town) < sky_above_the_road(flat) - 0.1
    # from above, the crossing point shows the deck's surface, not the paint below it
    down = DownwardCamera().render(raster, town, [], (0.0, 0.0, 50.0, 0.0))
    h, w = down.shape[:2]
    centre = down[h // 2 - 8 : h // 2 + 8, w // 2 - 8 : w // 2 + 8].reshape(-1, 3).astype(int)

    def yellow(px: np.ndarray) -> np.ndarray:  # the lower road's centre line, even shaded
        return (px[:, 0] - px[:, 2] > 50) & (px[:, 1] - px[:, 2] > 40)

    assert not yellow(centre).any()  # the lower road's yellow centre line is under the deck
    below = DownwardCamera().render(raster, flat, [], (0.0, 0.0, 50.0, 0.0))
    crossing = below[h // 2 - 8 : h // 2 + 8, w // 2 - 8 : w // 2 + 8].reshape(-1, 3).astype(int)
    assert yellow(crossing).any()
