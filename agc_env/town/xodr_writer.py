"""A small OpenDRIVE writer for synthetic maps: the shapes of CARLA's larger towns.

CARLA's big towns (highways with ramps and overpasses, rural roads) are not shipped
here; these documents stand in for them in tests and benchmarks. A :class:`Road` is a
reference line of ``line`` / ``arc`` pieces with a lane profile and an elevation profile;
:func:`opendrive` wraps roads in a document :func:`~agc_env.town.opendrive.parse_opendrive`
reads. :func:`highway_map` is a long divided highway with a rural side road crossing
over it on a bridge; :func:`bridge_map` is just two roads crossing at two levels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Road:
    """One OpenDRIVE road.

    Attributes:
        id: the road id.
        start: ``(x, y, heading)`` of the reference line's start.
        pieces: ``[(length, curvature), ...]``; curvature 0 is a line.
        lanes: lanes each side of the reference line, centre outward, as
            ``[(type, width), ...]`` (the same on the left and the right).
        elevation: ``[(s, a, b, c, d), ...]`` cubic elevation records (metres).
        junction: the junction id (``"-1"``: none).
    """

    id: str
    start: tuple[float, float, float]
    pieces: list[tuple[float, float]]
    lanes: list[tuple[str, float]]
    elevation: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    junction: str = "-1"

    @property
    def length(self) -> float:
        return sum(length for length, _ in self.pieces)

    def to_xml(self) -> str:
        x, y, hdg = self.start
        s = 0.0
        geoms = []
        for length, k in self.pieces:
            shape = "<line/>" if k == 0 else f'<arc curvature="{k:.9g}"/>'
            geoms.append(
                f'<geometry s="{s:.6f}" x="{x:.6f}" y="{y:.6f}" hdg="{hdg:.9f}"'
                f' length="{length:.6f}">{shape}</geometry>'
            )
            if k == 0:
                x, y = x + length * math.cos(hdg), y + length * math.sin(hdg)
            else:
                h1 = hdg + k * length
                x, y = (
                    x + (math.sin(h1) - math.sin(hdg)) / k,
                    y - (math.cos(h1) - math.cos(hdg)) / k,
                )
                hdg = h1
            s += length
        elev = "".join(
            f'<elevation s="{s0}" a="{a}" b="{b}" c="{c}" d="{d}"/>'
            for s0, a, b, c, d in self.elevation
        )

        def side(sign: int) -> str:
            out = []
            for i, (kind, width) in enumerate(self.lanes, start=1):
                mark = "" if kind != "driving" else '<roadMark sOffset="0" type="broken"/>'
                out.append(
                    f'<lane id="{sign * i}" type="{kind}"><width sOffset="0" a="{width}"'
                    f' b="0" c="0" d="0"/>{mark}</lane>'
                )
            return "".join(out)

        return (
            f'<road id="{self.id}" junction="{self.junction}" length="{self.length:.6f}">'
            f"<planView>{''.join(geoms)}</planView>"
            f"<elevationProfile>{elev}</elevationProfile>"
            '<lanes><laneSection s="0">'
            f"<left>{side(1)}</left>"
            '<center><lane id="0" type="none"><roadMark sOffset="0" type="solid solid"'
            ' color="yellow"/></lane></center>'
            f"<right>{side(-1)}</right>"
            "</laneSection></lanes></road>"
        )


def opendrive(roads: list[Road], name: str = "synthetic") -> str:
    """An OpenDRIVE document of ``roads``."""
    header = f'<header revMajor="1" revMinor="4" name="{name}"/>'
    return f"<OpenDRIVE>{header}{''.join(r.to_xml() for r in roads)}</OpenDRIVE>"


def ramp(s0: float, s1: float, h: float, total: float) -> list[tuple[float, ...]]:
    """Elevation records rising smoothly to ``h`` over ``[0, s0]``, level to ``s1``, and
    back to 0 at ``total`` (cubic ease in and out)."""

    def ease(start: float, length: float, z0: float, z1: float) -> tuple[float, ...]:
        dz = z1 - z0
        return (start, z0, 0.0, 3 * dz / length**2, -2 * dz / length**3)

    return [ease(0.0, s0, 0.0, h), (s0, h, 0.0, 0.0, 0.0), ease(s1, total - s1, h, 0.0)]


def bridge_map(height: float = 7.0, length: float = 200.0) -> str:
    """Two two-lane roads crossing at right angles, one on a bridge ``height`` m up."""
    lanes = [("driving", 3.5), ("shoulder", 1.0), ("sidewalk", 2.0)]
    half = length / 2
    lower = Road("1", (-half, 0.0, 0.0), [(length, 0.0)], lanes)
    upper = Road(
        "2",
        (0.0, -half, math.pi / 2),
        [(length, 0.0)],
        lanes,
        elevation=ramp(0.35 * length, 0.65 * length, height, length),
    )
    return opendrive([lower, upper], "bridge")


def highway_map(length: float = 2000.0, lanes_each_way: int = 3, seed: int = 0) -> str:
    """A divided highway ``length`` m long through the origin (straight for 150 m each
    side of it, then gentle bends), and a rural two-lane road crossing over it at the
    origin on a bridge 8 m up; about ``length * 22`` m2 of driving lanes with the
    default three lanes each way."""
    import numpy as np

    rng = np.random.default_rng(seed)

    def bends(total: float) -> list[tuple[float, float]]:
        pieces, remaining = [(150.0, 0.0)], total - 150.0
        while remaining > 1e-6:
            piece = min(remaining, float(rng.uniform(250.0, 450.0)))
            curved = rng.random() < 0.5
            k = float(rng.choice([-1, 1]) * rng.uniform(1 / 2500, 1 / 1200)) if curved else 0.0
            pieces.append((piece, k))
            remaining -= piece
        return pieces

    carriage = [("driving", 3.6)] * lanes_each_way + [("shoulder", 3.0), ("border", 1.0)]
    east = Road("1", (0.0, 0.0, 0.0), bends(length / 2), carriage)
    west = Road("3", (0.0, 0.0, math.pi), bends(length / 2), carriage)
    rural = [("driving", 3.25), ("shoulder", 0.75)]
    cross = 600.0
    side_road = Road(
        "2",
        (0.0, -cross / 2, math.pi / 2),
        [(cross, 0.0)],
        rural,
        elevation=ramp(0.4 * cross, 0.6 * cross, 8.0, cross),
    )
    return opendrive([east, west, side_road], "highway")
