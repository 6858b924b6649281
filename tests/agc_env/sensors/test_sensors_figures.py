"""Pedestrian figures: the parts of a person and how the downward camera sees one."""

import math

import numpy as np

from agc_env.sensors import DownwardCamera
from agc_env.sensors.figures import HAIR, pedestrian_parts
from agc_env.sensors.models import vehicle_parts
from agc_env.town.model import Vehicle

PERSON = Vehicle(10.0, 5.0, 0.7, 0.3, 0.5, 1.75, (200, 40, 40), "", "pedestrian", "p")


def test_a_pedestrian_is_legs_torso_arms_and_head_within_its_shoulders():
    parts = pedestrian_parts(PERSON)
    assert vehicle_parts(PERSON) and len(vehicle_parts(PERSON)) == len(parts)
    tops = [p.z1 for p in parts]
    assert max(tops) == PERSON.height
    head = parts[int(np.argmax(tops))]
    assert tuple(head.top_color) in HAIR  # from above: a dark dot
    torso = [p for p in parts if tuple(np.asarray(p.face_colors).ravel()) == PERSON.color]
    assert torso and all(p.z0 > 0.4 * PERSON.height for p in torso)
    pts = np.concatenate([p.bottom for p in parts])
    c, s = math.cos(PERSON.yaw), math.sin(PERSON.yaw)
    d = pts - (PERSON.x, PERSON.y)
    across = np.abs(-d[:, 0] * s + d[:, 1] * c)
    along = np.abs(d[:, 0] * c + d[:, 1] * s)
    assert across.max() <= PERSON.width / 2 + 1e-9 and along.max() <= PERSON.length / 2 + 0.05


def test_the_downward_camera_sees_the_head_between_the_shoulders(raster, town):
    cam = DownwardCamera()
    pose = (PERSON.x, PERSON.y, 8.0, PERSON.yaw)
    img = cam.render(raster, town, [PERSON], pose).astype(int)
    u, v = cam.world_to_pixel(pose, [[PERSON.x, PERSON.y]])[0]
    centre = img[int(v), int(u)]
    assert min(np.abs(centre - np.array(h)).sum() for h in HAIR) < 60
    side = cam.world_to_pixel(pose, [[PERSON.x - 0.19 * math.sin(PERSON.yaw),
                                      PERSON.y + 0.19 * math.cos(PERSON.yaw)]])[0]  # fmt: skip
    shoulder = img[int(side[1]), int(side[0])]
    assert shoulder[0] > shoulder[1] + 60 and shoulder[0] > shoulder[2] + 60  # red shirt
