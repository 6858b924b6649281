"""The UGV's hood camera: a pinhole looking along the car's heading, pitch 0.

Mounted ``mount_forward`` m ahead of the car centre and ``mount_up`` m above the ground;
image right = the car's right, the horizon is the image row ``H/2``. Sky is a vertical
gradient; the ground is the town raster seen through a homography, in distance bands
that sample coarser pyramid levels further out (so that the far field does not alias),
fading into haze up to :data:`GROUND_RANGE`. Buildings, trees and vehicles are painted
as extruded shapes, far to near, clipped at the near plane and fogged with distance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from agc_env.config import ForwardCameraConfig
from agc_env.sensors import palette
from agc_env.sensors.camera import Camera
from agc_env.sensors.painter import View, paint_scene
from agc_env.sensors.raster import TownRaster
from agc_env.town.model import Town, Vehicle

GROUND_RANGE = 110.0  # metres of ground drawn before the haze takes over
FOG_START = 25.0
FOG_FULL = 260.0  # objects are fully hazed (and culled) at this distance
NEAR = 0.3
UNDERSIDE_PX = 10.0  # vehicles narrower than this in the image are drawn without wheels


def fog_factor(d):
    """Haze blend factor in [0, 0.9] at horizontal distance ``d`` metres."""
    x = np.clip((np.asarray(d, dtype=float) - FOG_START) / (FOG_FULL - FOG_START), 0.0, 1.0)
    return 0.9 * np.sqrt(x)


class ForwardCamera(Camera):
    """The car's forward camera (see module docstring)."""

    kind = "forward"

    def __init__(self, config: ForwardCameraConfig | None = None):
        super().__init__(config if config is not None else ForwardCameraConfig())
        self.mount_forward = float(self.config.mount_forward)
        self.mount_up = float(self.config.mount_up)
        self._sky_img: np.ndarray | None = None
        self._ground: tuple | None = None  # row bands and per-row haze, built on first use
        self._maps: tuple | None = None  # the bands' fixed maps for a raster (_band_maps)
        self.haze = fog_factor
        self.sky = (palette.SKY_TOP, palette.SKY_HORIZON)

    def set_weather(self, haze=fog_factor, sky=(palette.SKY_TOP, palette.SKY_HORIZON)) -> None:
        """The episode's haze (a function from horizontal distance in metres to a blend
        factor towards ``palette.HAZE``, for objects and ground) and sky colours (zenith,
        horizon)."""
        self.haze, self.sky = haze, (tuple(sky[0]), tuple(sky[1]))
        self._sky_img = self._ground = self._maps = None
        self.forget()

    # -- geometry ---------------------------------------------------------------------------

    @staticmethod
    def rotation(yaw: float) -> np.ndarray:
        """World -> camera rotation: rows are image right, image down, optical axis."""
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([[s, -c, 0.0], [0.0, 0.0, -1.0], [c, s, 0.0]])

    def position(self, car_pose) -> np.ndarray:
        """The camera centre (3,) in the world for ``car_pose = (x, y, yaw)``."""
        x, y, yaw = (float(a) for a in car_pose[:3])
        return np.array(
            [
                x + self.mount_forward * math.cos(yaw),
                y + self.mount_forward * math.sin(yaw),
                self.mount_up,
            ]
        )

    def view(self, car_pose) -> View:
        return View(
            C=self.position(car_pose),
            R=self.rotation(float(car_pose[2])),
            f=self.f,
            width=self.width,
            height=self.height,
            near=NEAR,
            far=FOG_FULL,
            fog=self.haze,
            details=False,
            trunks=True,
            min_decal_face_px=40.0,
            underside_px=UNDERSIDE_PX,
            lighting=self.lighting,
        )

    def region(self, car_pose) -> np.ndarray:
        """The ground the camera can see objects on: a wedge of its horizontal field of
        view out to :data:`FOG_FULL` (convex, world (N, 2))."""
        x, y, _ = self.position(car_pose)
        yaw = float(car_pose[2])
        half = min(self.fov / 2 + 0.1, math.radians(85))
        angles = yaw + np.linspace(-half, half, 9)
        arc = np.column_stack([np.cos(angles), np.sin(angles)]) * (FOG_FULL / math.cos(half / 8))
        return np.vstack([[x, y], arc + (x, y)])

    def world_to_pixel(self, car_pose, points_xyz) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N, 2) of world points (N, 3) (or (N, 2) at z = 0), and a
        mask of the points in front of the camera (depth > near plane); behind-camera
        points get non-finite coordinates."""
        p = np.atleast_2d(np.asarray(points_xyz, dtype=float))
        if p.shape[1] == 2:
            p = np.column_stack([p, np.zeros(len(p))])
        pc = (p - self.position(car_pose)) @ self.rotation(float(car_pose[2])).T
        front = pc[:, 2] > NEAR
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(front, pc[:, 2], np.nan)
            uv = np.column_stack(
                [self.width / 2 + self.f * pc[:, 0] / z, self.height / 2 + self.f * pc[:, 1] / z]
            )
        return uv, front

    def ground_distance(self, v) -> np.ndarray:
        """Forward distance (m) of the flat ground seen at image row(s) ``v`` (continuous
        coordinate; rows at or above the horizon give inf)."""
        dv = np.asarray(v, dtype=float) - self.height / 2
        with np.errstate(divide="ignore"):
            return np.where(dv > 0, self.f * self.mount_up / dv, np.inf)

    def ground_homography(self, raster: TownRaster, car_pose, level_res: float) -> np.ndarray:
        """3x3 map from output pixel indices (below the horizon) to pixel indices of the
        raster level with resolution ``level_res`` (for WARP_INVERSE_MAP)."""
        return self._to_level(raster, self._ground_rays(car_pose), level_res)

    def _ground_rays(self, car_pose) -> np.ndarray:
        """3x3 map from continuous output pixels (below the horizon) to the world's
        ground (homogeneous x, y)."""
        C = self.position(car_pose)
        yaw = float(car_pose[2])
        c, s = math.cos(yaw), math.sin(yaw)
        f, h = self.f, self.mount_up
        cx, cy = self.width / 2, self.height / 2
        # ray through continuous pixel (u, v): ground distance Z = f*h/(v-cy), right
        # X = (u-cx)*h/(v-cy); world = C + Z*F + X*R, F = (c, s), R = (s, -c).
        # In homogeneous form with w = (v - cy)/(f*h) ... all linear in (u, v, 1):
        #   world_x * w' = C_x * (v-cy) + f*h*c + h*s*(u-cx)  with w' = (v - cy)
        return np.array(
            [
                [h * s, C[0], f * h * c - h * s * cx - C[0] * cy],
                [-h * c, C[1], f * h * s + h * c * cx - C[1] * cy],
                [0.0, 1.0, -cy],
            ]
        )

    @staticmethod
    def _to_level(
        raster: TownRaster, a: np.ndarray, level_res: float, to_raster: np.ndarray | None = None
    ) -> np.ndarray:
        """:meth:`_ground_rays` ``a`` as a map from output pixel indices to pixel indices
        of the raster level with resolution ``level_res`` (``to_raster``: its world to
        raster map, if known)."""
        if to_raster is None:
            to_raster = _world_to_level(raster, level_res)
        return to_raster @ a @ _FROM_INDEX

    def _band_maps(self, raster: TownRaster) -> list[tuple]:
        """Per ground band, what does not change with the pose: the raster level, its
        world to level map, the band's row shift and corners (built once per raster)."""
        key = (*(float(a) for a in raster.origin), raster.level_res(0))
        if self._maps is not None and self._maps[0] == key:
            return self._maps[1]
        maps = []
        for r0, r1, gsd in self._ground[0]:
            index = raster.pick(gsd)
            shift = np.array([[1, 0, 0], [0, 1, r0], [0, 0, 1]], float)
            corners = np.array(
                [[0, 0, 1], [self.width, 0, 1], [0, r1 - r0, 1], [self.width, r1 - r0, 1]], float
            )
            maps.append((index, _world_to_level(raster, raster.level_res(index)), shift, corners))
        self._maps = (key, maps)
        return maps

    # -- rendering -------------------------------------------------------------------------

    def render(
        self,
        raster: TownRaster,
        town: Town,
        vehicles: Sequence[Vehicle],
        car_pose,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        """The camera image (H, W, 3) uint8 RGB for ``car_pose = (x, y, yaw)``.

        ``vehicles`` are the dynamic ones; a vehicle whose box holds the car's centre
        (the UGV itself) is not drawn.
        """
        x, y = float(car_pose[0]), float(car_pose[1])
        others = [v for v in vehicles if not _contains(v, x, y)]
        raster = self._lit(raster)
        img = self._memo.get(raster, town, others, car_pose)
        if img is None:
            sky = self._sky()
            img = self._new_frame()
            r_far = self._draw_ground(img, raster, car_pose)  # fills the rows from r_far
            img[:r_far] = sky[:r_far]
            scene = self._scene(town)
            paint_scene(img, self.view(car_pose), scene, others, self.region(car_pose))
            self._memo.put(raster, town, others, car_pose, img)
        return self._finish(img, car_pose, rng)

    def _sky(self) -> np.ndarray:
        """Sky gradient above the horizon, haze below (built once per camera)."""
        if self._sky_img is None:
            h, w = self.height, self.width
            rows = np.arange(h, dtype=np.float32) + 0.5
            t = np.clip(1.0 - rows / (h / 2), 0.0, 1.0)[:, None] ** 0.7
            top = np.asarray(self.sky[0], np.float32)
            hor = np.asarray(self.sky[1], np.float32)
            col = hor + (top - hor) * t
            col[rows >= h / 2] = np.asarray(palette.HAZE, np.float32)
            self._sky_img = np.repeat(np.rint(col).astype(np.uint8)[:, None, :], w, axis=1)
        return self._sky_img

    def _bands(self) -> list[tuple[int, int, float]]:
        """Row bands ``(r0, r1, distance)`` below the horizon, split where the ground's
        distance passes each pyramid threshold; distance is the band's nearest."""
        h = self.height
        cy = h / 2
        r_far = int(math.floor(cy + self.f * self.mount_up / GROUND_RANGE))
        rows = np.arange(r_far, h)
        dist = self.ground_distance(rows + 0.5)
        # the vertical footprint of a row (m) grows as d^2 / (f h): pick the level by it
        foot = dist**2 / (self.f * self.mount_up)
        horiz = dist / self.f
        gsd = np.sqrt(foot * horiz)
        bands = []
        start = 0
        key = np.floor(np.log2(np.maximum(gsd, 1e-6)))
        for i in range(1, len(rows) + 1):
            if i == len(rows) or key[i] != key[start]:
                bands.append((int(rows[start]), int(rows[i - 1]) + 1, float(gsd[i - 1])))
                start = i
        return bands

    def _ground_setup(self) -> tuple:
        bands = self._bands()
        rows = np.arange(self.height) + 0.5
        k = self.haze(self.ground_distance(rows))
        k[rows < self.height / 2] = 0.0
        keep = np.repeat(np.rint(255 * (1 - k)).astype(np.uint8)[:, None], self.width, axis=1)
        haze = np.rint(np.asarray(palette.HAZE, float)[None] * k[:, None]).astype(np.uint8)
        add = np.repeat(haze[:, None, :], self.width, axis=1)
        return bands, cv2.cvtColor(keep, cv2.COLOR_GRAY2RGB), add

    def _draw_ground(self, img: np.ndarray, raster: TownRaster, car_pose) -> int:
        """Fill the image rows from the far end of the drawn ground down; returns that
        first row."""
        if self._ground is None:
            self._ground = self._ground_setup()
        bands, keep, add = self._ground
        r_far = bands[0][0]
        buf = self._scratch((self.height - r_far, self.width), 4)
        rays = self._ground_rays(car_pose)
        for (r0, r1, _), (index, to_raster, shift, corners) in zip(bands, self._band_maps(raster)):
            hm = self._to_level(raster, rays, raster.level_res(index), to_raster)
            corners = corners @ (hm @ shift).T
            src = corners[:, :2] / corners[:, 2:]
            (c0, s0), (c1, s1) = np.floor(src.min(axis=0)), np.ceil(src.max(axis=0))
            _, level = raster.region(index, int(s0) - 1, int(s1) + 2, int(c0) - 1, int(c1) + 2)
            cv2.warpPerspective(
                level,
                hm @ shift,
                (self.width, r1 - r0),
                dst=buf[r0 - r_far : r1 - r_far],
                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=(*palette.GROUND, 255),
            )
        part = img[r_far:]
        cv2.cvtColor(buf, cv2.COLOR_RGBA2RGB, dst=part)
        cv2.multiply(part, keep[r_far:], part, scale=1 / 255.0)
        cv2.add(part, add[r_far:], part)
        return r_far


_FROM_INDEX = np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1]])  # output index -> continuous


def _world_to_level(raster: TownRaster, level_res: float) -> np.ndarray:
    """3x3 map from world (x, y) to pixel indices of the raster level of ``level_res``."""
    x0, y1 = raster.origin
    # world -> raster continuous -> raster index
    return np.array(
        [
            [1 / level_res, 0, -x0 / level_res - 0.5],
            [0, -1 / level_res, y1 / level_res - 0.5],
            [0, 0, 1],
        ]
    )


def _contains(v: Vehicle, x: float, y: float) -> bool:
    c, s = math.cos(v.yaw), math.sin(v.yaw)
    dx, dy = x - v.x, y - v.y
    return abs(dx * c + dy * s) <= v.length / 2 and abs(-dx * s + dy * c) <= v.width / 2
