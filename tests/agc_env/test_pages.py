"""lazy_zeros: town-sized zero arrays that cost memory only where written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agc_env.pages import PAGE, lazy_zeros

SMAPS = Path("/proc/self/smaps")


def resident_bytes(array: np.ndarray) -> int:
    """Resident bytes of the mapping that holds ``array`` (Linux)."""
    addr = array.__array_interface__["data"][0]
    inside = False
    for line in SMAPS.read_text().splitlines():
        head = line.split()[0]
        if not head.endswith(":"):
            lo, hi = (int(v, 16) for v in head.split("-"))
            inside = lo <= addr < hi
        elif inside and head == "Rss:":
            return int(line.split()[1]) * 1024
    raise AssertionError("mapping not found")


def test_values_shape_and_dtype_are_those_of_np_zeros():
    for page_rows in (False, True):
        a = lazy_zeros((7, 5, 3), page_rows=page_rows)
        assert a.shape == (7, 5, 3) and a.dtype == np.uint8 and not a.any()
        a[2, 1:3] = 9
        want = np.zeros((7, 5, 3), np.uint8)
        want[2, 1:3] = 9
        assert np.array_equal(a, want)
    h = lazy_zeros((4, 6), np.float32)
    h[1, 2] = 2.5
    assert h.dtype == np.float32 and h.sum() == 2.5 and h.flags.c_contiguous
    assert lazy_zeros((0, 4)).shape == (0, 4)
    assert lazy_zeros((3, 5, 4), page_rows=True).strides == (PAGE, 4, 1)


@pytest.mark.skipif(not SMAPS.exists(), reason="needs /proc/self/smaps")
def test_a_tile_written_into_a_wide_level_commits_about_its_own_bytes():
    tile = np.full((512, 512, 4), 7, np.uint8)  # a raster tile: 2 KB, half a page, a row

    def cost(page_rows: bool) -> float:
        level = lazy_zeros((4096, 44240, 4), page_rows=page_rows)  # a 4.4 km town's width
        assert resident_bytes(level) == 0
        level[1024:1536, 2 * 512 : 3 * 512] = tile
        level[1024:1536, 3 * 512 : 4 * 512] = tile  # its neighbour shares the pages
        return resident_bytes(level) / (2 * tile.nbytes)

    assert cost(page_rows=True) <= 1.05
    assert cost(page_rows=False) >= 1.2  # rows straddle pages
