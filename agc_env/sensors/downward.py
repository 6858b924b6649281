"""The UAV's downward RGB camera: a nadir pinhole at the drone.

Image axes: the top of the image is the drone's heading, the right of the image is the
drone's right (body right ``(sin yaw, -cos yaw)``). Square pixels, focal length
``f = (W/2) / tan(hfov/2)``, principal point ``(W/2, H/2)``, continuous pixel
coordinates (pixel ``(i, j)`` covers ``[i, i+1) x [j, j+1)``).

The ground is an affine warp of the town raster (for a nadir camera, ground to image
is a similarity), taken from the pyramid level matching the ground sampling distance;
buildings, trees and vehicles are then painted in perspective (tall buildings lean out
from the image centre and show their walls, as a real downward camera sees).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from agc_env.config import DownwardCameraConfig
from agc_env.sensors import palette
from agc_env.sensors.batch import is_mover
from agc_env.sensors.camera import Camera
from agc_env.sensors.painter import View, paint_scene
from agc_env.sensors.raster import TownRaster
from agc_env.sensors.shadows import darken_convex, shadow_outline, shadow_outlines
from agc_env.town.model import Town, Vehicle

MIN_ALTITUDE = 0.2  # metres; the camera never renders from below this height
UNDERSIDE_PX = 24.0  # vehicles smaller than this in the image show no wheels from above
ALIGN_STEPS = 64  # offsets an axis-aligned view may cut its resize at (see _aligned_ground)


class DownwardCamera(Camera):
    """A nadir pinhole camera at the drone (see module docstring for conventions)."""

    kind = "downward"

    def __init__(self, config: DownwardCameraConfig | None = None):
        super().__init__(config if config is not None else DownwardCameraConfig())

    # -- geometry ---------------------------------------------------------------------------

    @staticmethod
    def rotation(yaw: float) -> np.ndarray:
        """World -> camera rotation: rows are image right, image down, optical axis."""
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([[s, -c, 0.0], [-c, -s, 0.0], [0.0, 0.0, -1.0]])

    def view(self, pose) -> View:
        x, y, z, yaw = (float(a) for a in pose[:4])
        return View(
            C=np.array([x, y, max(z, MIN_ALTITUDE)]),
            R=self.rotation(yaw),
            f=self.f,
            width=self.width,
            height=self.height,
            near=0.3,
            trunks=False,
            min_face_px=2.0,
            underside_px=UNDERSIDE_PX,
            lighting=self.lighting,
        )

    def world_to_pixel(self, pose, points) -> np.ndarray:
        """Pixel coordinates ``(u, v)`` (N, 2) of world points (N, 2) at z = 0 or (N, 3).

        Points at or above the camera get non-finite coordinates.
        """
        x, y, z, yaw = (float(a) for a in pose[:4])
        p = np.atleast_2d(np.asarray(points, dtype=float))
        pz = p[:, 2] if p.shape[1] > 2 else np.zeros(len(p))
        dx, dy = p[:, 0] - x, p[:, 1] - y
        c, s = math.cos(yaw), math.sin(yaw)
        fwd = dx * c + dy * s
        right = dx * s - dy * c
        depth = z - pz
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(depth > 0, self.f / depth, np.nan)
        return np.column_stack([self.width / 2 + right * scale, self.height / 2 - fwd * scale])

    def pixel_to_world(self, pose, uv, z: float = 0.0) -> np.ndarray:
        """World points (N, 2) at height ``z`` seen at pixels ``uv`` (N, 2)."""
        x, y, zc, yaw = (float(a) for a in pose[:4])
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        k = (zc - z) / self.f
        right = (uv[:, 0] - self.width / 2) * k
        fwd = -(uv[:, 1] - self.height / 2) * k
        c, s = math.cos(yaw), math.sin(yaw)
        return np.column_stack([x + fwd * c + right * s, y + fwd * s - right * c])

    def footprint(self, pose) -> np.ndarray:
        """The ground (z = 0) seen by the camera: image corners top-left, top-right,
        bottom-right, bottom-left, as world points (4, 2)."""
        w, h = self.width, self.height
        return self.pixel_to_world(pose, [[0, 0], [w, 0], [w, h], [0, h]])

    def gsd(self, altitude: float) -> float:
        """Ground sampling distance (m/px) of ground seen from ``altitude`` m."""
        return max(float(altitude), MIN_ALTITUDE) / self.f

    def ground_affine(self, raster: TownRaster, pose, level_res: float) -> np.ndarray:
        """The 2x3 map from output pixel indices to pixel indices of the raster level
        with resolution ``level_res`` (for ``cv2.warpAffine`` with WARP_INVERSE_MAP)."""
        x, y, z, yaw = (float(a) for a in pose[:4])
        z = max(z, MIN_ALTITUDE)
        c, s = math.cos(yaw), math.sin(yaw)
        k = z / self.f / level_res  # level pixels per image pixel
        x0, y1 = raster.origin
        a = np.array([[k * s, -k * c], [k * c, k * s]])  # d(col, row) / d(u, v)
        base = np.array([(x - x0) / level_res, (y1 - y) / level_res])
        # index coords: u = i + 0.5 on the output, col = index + 0.5 on the raster
        centre = np.array([0.5 - self.width / 2, 0.5 - self.height / 2])
        off = base + a @ centre - 0.5
        return np.column_stack([a, off])

    # -- rendering -------------------------------------------------------------------------

    def render(
        self,
        raster: TownRaster,
        town: Town,
        vehicles: Sequence[Vehicle],
        pose,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        """The camera image (H, W, 3) uint8 RGB seen from ``pose = (x, y, z, yaw)``.

        ``vehicles`` are the dynamic ones (scenario trucks, the UGV); the town's parked
        vehicles are drawn from the town itself.
        """
        vehicles = list(vehicles)
        raster = self._lit(raster)
        img = self._memo.get(raster, town, vehicles, pose)
        if img is None:
            img = self._draw(raster, town, vehicles, pose)
            self._memo.put(raster, town, vehicles, pose, img)
        return self._finish(img, pose, rng)

    def _draw(self, raster: TownRaster, town: Town, vehicles: list[Vehicle], pose) -> np.ndarray:
        # every projection below uses the clamped height: a drone on the ground (z = 0)
        # would otherwise put the ground at zero depth (non-finite pixels)
        x, y, z, yaw = (float(a) for a in pose[:4])
        pose = (x, y, max(z, MIN_ALTITUDE), yaw)
        index = raster.pick(self.gsd(pose[2]))
        img = self._aligned_ground(raster, index, pose)
        if img is None:
            img = self._warped_ground(raster, index, pose)
        scene = self._scene(town)
        self._darken_shadows(img, pose, vehicles, scene)
        paint_scene(img, self.view(pose), scene, vehicles, self.footprint(pose))
        return img

    def _warped_ground(self, raster: TownRaster, index: int, pose) -> np.ndarray:
        """The ground of any view: one affine warp of the lit raster level."""
        res = raster.level_res(index)
        m = self.ground_affine(raster, pose, res)
        corners = np.array([[0, 0, 1], [self.width, 0, 1], [0, self.height, 1]])
        corners = np.vstack([corners, [self.width, self.height, 1]]) @ m.T
        (c0, r0), (c1, r1) = np.floor(corners.min(axis=0)), np.ceil(corners.max(axis=0))
        _, level = raster.region(index, int(r0) - 1, int(r1) + 2, int(c0) - 1, int(c1) + 2)
        ground = cv2.warpAffine(
            level,
            m,
            (self.width, self.height),
            self._scratch((self.height, self.width), 4),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=(*palette.GROUND, 255),
        )
        return cv2.cvtColor(ground, cv2.COLOR_RGBA2RGB, self._new_frame())

    def _aligned_ground(self, raster: TownRaster, index: int, pose) -> np.ndarray | None:
        """The ground of a view whose yaw is a multiple of 90 degrees (the protocol flies
        at yaw 0): a crop and a resize of the raster turned to the view, which costs a
        fraction of a warp; None for other views (or when the resize cannot sample
        where the warp would, within the warp's own 1/32 pixel).

        cv2.resize samples its output pixel ``i`` at ``(i + 0.5) k - 0.5`` from the
        crop's first pixel, which starts on a whole pixel; so the resize is made a few
        pixels larger and the image cut from it at the offset ``d`` whose ``d k`` best
        makes up the fraction."""
        x, y, z, yaw = pose
        q = round(yaw / (math.pi / 2))
        if abs(yaw - q * math.pi / 2) > 1e-9:
            return None
        res = raster.level_res(index)
        k = z / self.f / res  # raster pixels per image pixel
        if not 0.0 < k <= 4.0:
            return None
        turned = raster.turned((1 - q) % 4)
        origin = self._turned_origin(raster, turned, index, pose, k)
        d = np.arange(ALIGN_STEPS)[:, None]
        start = origin[None, :] - d * k  # crop start (turned px) for each offset d
        err = np.abs(start - np.rint(start))
        best = np.argmin(err, axis=0)  # per axis (column, row)
        if err[best, [0, 1]].max() > 1 / 32:  # the warp's own sub-pixel step
            return None
        du, dv = (int(a) for a in best)
        c0, r0 = (int(a) for a in np.rint(start[best, [0, 1]]))
        ch = math.ceil((self.height + dv) * k) + 2
        cw = math.ceil((self.width + du) * k) + 2
        _, layer = turned.region(index, r0, r0 + ch, c0, c0 + cw)
        th, tw = layer.shape[:2]
        if r0 >= 0 and c0 >= 0 and r0 + ch <= th and c0 + cw <= tw:
            crop = layer[r0 : r0 + ch, c0 : c0 + cw]
        else:  # partly outside the town: the rest is bare ground, as a warp's border
            a0, a1, b0, b1 = max(r0, 0), min(r0 + ch, th), max(c0, 0), min(c0 + cw, tw)
            if a1 <= a0 or b1 <= b0:
                crop = np.empty((ch, cw, 3), np.uint8)
                crop[:] = np.array(palette.GROUND, np.uint8)
            else:
                crop = cv2.copyMakeBorder(
                    layer[a0:a1, b0:b1],
                    a0 - r0,
                    r0 + ch - a1,
                    b0 - c0,
                    c0 + cw - b1,
                    cv2.BORDER_CONSTANT,
                    value=palette.GROUND,
                )
        size = (round(ch / k), round(cw / k))  # what cv2.resize makes of the crop
        if size[0] < self.height + dv or size[1] < self.width + du:
            return None
        out = cv2.resize(
            crop, None, self._scratch(size), 1.0 / k, 1.0 / k, interpolation=cv2.INTER_LINEAR
        )
        img = self._new_frame()
        img[:] = out[dv : dv + self.height, du : du + self.width]
        return img

    def _turned_origin(self, raster, turned, index: int, pose, k: float) -> np.ndarray:
        """Where (turned pixel index, column and row) cv2.resize must start its crop for
        the view from ``pose``: it samples output pixel ``i`` at ``(i + 0.5) k - 0.5``."""
        m = self.ground_affine(raster, pose, raster.level_res(index))
        h, w = raster.level_shape(index)
        c, r = m[:, 2]  # raster index of output pixel (0, 0)
        col, row = {0: (c, r), 1: (r, w - 1 - c), 2: (w - 1 - c, h - 1 - r), 3: (h - 1 - r, c)}[
            turned.q
        ]
        return np.array([col, row]) - 0.5 * k + 0.5

    def _darken_shadows(self, img: np.ndarray, pose, vehicles: list[Vehicle], scene) -> None:
        """The cast shadows of the vehicles in view that the raster does not hold (the
        town's parked vehicles are in it already)."""
        light = self.lighting
        if not light.casts_shadows:
            return
        # (a shadow under a vehicle a few pixels long is not worth its cost)
        big = 4.0 * pose[2] / self.f  # metres: 4 px at the ground
        seen = [
            v for v in self._in_view(pose, vehicles) if v.length >= big and not scene.is_parked(v)
        ]
        if not seen:
            return
        # the scenario's vehicles and the UGV one by one (cached by pose), then the
        # traffic's (new poses every frame) all at once; in this order, as drawn before
        movers = [v for v in seen if is_mover(v)]
        hulls = [shadow_outline(v, light) for v in seen if not is_mover(v)]
        counts = [len(h) for h in hulls]
        if movers:
            pts, n = shadow_outlines(movers, light)
            hulls.append(pts)
            counts += n.tolist()
        uv = self.world_to_pixel(pose, np.concatenate(hulls))
        k = 0
        for n in counts:
            darken_convex(img, uv[k : k + n], light.shadow_darken)
            k += n

    def _in_view(self, pose, vehicles: list[Vehicle]) -> list[Vehicle]:
        fp = self.footprint(pose)
        lo, hi = fp.min(axis=0) - 12.0, fp.max(axis=0) + 12.0
        return [v for v in vehicles if lo[0] <= v.x <= hi[0] and lo[1] <= v.y <= hi[1]]
