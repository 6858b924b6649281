"""Content keys of towns (and of the renderer's code), for its caches in memory and on
disk.

Towns are immutable once built, so a digest of everything the renderer reads (surfaces,
markings, dressing, bounds) tells two towns apart, and two loads of one map share one
key: one raster, one compiled scene. Digests are memoised per town object.
"""

from __future__ import annotations

import functools
import hashlib
import threading
import weakref
from pathlib import Path

import numpy as np

from agc_env.town.model import Town

_memo: dict[int, tuple[weakref.ref, dict[str, str]]] = {}
_lock = threading.Lock()


def _update(h, *values) -> None:
    for v in values:
        if isinstance(v, np.ndarray):
            a = np.ascontiguousarray(v, dtype=float)
            h.update(repr(a.shape).encode())
            h.update(a.tobytes())
        else:
            h.update(repr(v).encode())
        h.update(b"\x00")


def _ground(town: Town, h) -> None:
    _update(h, town.name, town.source, tuple(float(b) for b in town.bounds))
    for kind in sorted(town.lanes):
        _update(h, "lanes", kind, len(town.lanes[kind]), *town.lanes[kind])
    for kind in sorted(town.areas):
        _update(h, "areas", kind, len(town.areas[kind]), *town.areas[kind])
    for m in town.markings:
        _update(h, "m", m.style, m.color, float(m.width), np.asarray(m.points))
    _update(h, "crosswalks", len(town.crosswalks), *town.crosswalks)
    for c in town.centerlines:  # crosswalk stripes follow the traffic direction
        _update(h, "c", np.asarray(c.points))


def _dressing(town: Town, h) -> None:
    for b in town.buildings:
        _update(h, "b", float(b.height), b.roof_color, b.wall_color, np.asarray(b.footprint))
    trees = np.array([[t.x, t.y, t.radius, t.height, t.trunk_radius] for t in town.trees])
    _update(h, "trees", trees.reshape(-1, 5))
    for d in town.decks:
        _update(h, "d", d.kind, float(d.z), np.asarray(d.polygon))
    for v in town.parked:
        _update(h, "v", v.x, v.y, v.yaw, v.length, v.width, v.height, v.color, v.kind, v.id)


def _digests(town: Town) -> dict[str, str]:
    with _lock:
        hit = _memo.get(id(town))
        if hit is not None and hit[0]() is town:
            return hit[1]
    g = hashlib.sha256()
    _ground(town, g)
    ground = g.hexdigest()[:32]
    _dressing(town, g)
    out = {"ground": ground, "all": g.hexdigest()[:32]}
    with _lock:
        if len(_memo) > 64:
            for k in [k for k, (ref, _) in _memo.items() if ref() is None]:
                del _memo[k]
        _memo[id(town)] = (weakref.ref(town), out)
    return out


def town_key(town: Town) -> str:
    """A digest of everything the renderer draws of ``town``."""
    return _digests(town)["all"]


def ground_key(town: Town) -> str:
    """A digest of the town's ground only (surfaces, markings, crosswalks, bounds): what
    the lighting-independent ground layer is built from."""
    return _digests(town)["ground"]


@functools.lru_cache(maxsize=8)
def code_fingerprint(*modules: str) -> str:
    """A digest of the source of ``modules`` (file names in this package): what is
    cached on disk by an older version of the code that made it is never read."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in modules:
        h.update((here / name).read_bytes())
    return h.hexdigest()[:16]
