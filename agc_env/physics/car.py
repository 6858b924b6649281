"""The UGV: a pymunk rigid box driven by a bicycle-model tyre and drivetrain model.

The car is a dynamic pymunk body (a box of the car's footprint) in a top-down space with
no gravity. Each physics substep :class:`Car` turns its held control into velocity
impulses on the body, then the space resolves contacts with the static world:

- drivetrain: engine force ``throttle * engine_force`` along the heading (forward gear);
  ``throttle < 0`` selects reverse, whose force is cut by a rev limiter near
  ``max_reverse_speed``;
- resistance: rolling resistance ``c_rr m g`` plus quadratic drag ``c_d u^2``, with
  ``c_d`` derived so full throttle balances them at exactly ``max_speed``; brakes add up
  to ``brake_force``; these never reverse the car's motion (a braked car stays put);
- tyres: front (steered) and rear axle of a bicycle model; each substep the lateral
  slip velocity at both axles is removed by impulses (a 2x2 solve), each bounded by
  ``grip * axle load * h``, so the car follows the kinematic bicycle while grip holds and
  slides when it is exceeded. ``front_grip < rear_grip`` makes it understeer.

Steering follows CARLA: ``steer > 0`` turns right (clockwise, yaw decreases) going
forward. Everything is plain float arithmetic on the body's state, so it is
deterministic. Cars are created by :meth:`agc_env.physics.PhysicsWorld.add_car`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymunk

from agc_env.config import ConfigError

try:  # chipmunk's own accessors: the same calls pymunk's properties make, without them
    from pymunk._chipmunk import lib as _cp

    def _handle(body: pymunk.Body):
        return body._body

    _get_angle = _cp.cpBodyGetAngle
    _get_position = _cp.cpBodyGetPosition
    _get_velocity = _cp.cpBodyGetVelocity
    _get_angular_velocity = _cp.cpBodyGetAngularVelocity
    _set_velocity = _cp.cpBodySetVelocity
    _set_angular_velocity = _cp.cpBodySetAngularVelocity
except (ImportError, AttributeError):  # another pymunk: its public properties

    def _handle(body: pymunk.Body):
        return body

    def _get_angle(body):
        return body.angle

    def _get_position(body):
        return body.position

    def _get_velocity(body):
        return body.velocity

    def _get_angular_velocity(body):
        return body.angular_velocity

    def _set_velocity(body, v):
        body.velocity = v

    def _set_angular_velocity(body, w):
        body.angular_velocity = w


GRAVITY = 9.81
COLLISION_KINDS = ("building", "tree", "vehicle", "target", "border", "traffic", "pedestrian")
"""What a car can hit; the keys of :attr:`Car.collisions_by_kind`. ``"traffic"`` is a
moving car of the traffic (a parked one is a ``"vehicle"``), ``"pedestrian"`` a walker."""

_REV_LIMITER_RAMP = 0.5  # m/s below max_reverse_speed over which reverse force fades out
_DEBOUNCE = 0.5  # s: a contact re-made this soon after it ended continues the same event


@dataclass(frozen=True)
class CarParams:
    """Physical parameters of the car (defaults: a Mini Cooper-sized hatchback).

    Attributes:
        length, width: box footprint, metres.
        mass: kg.
        max_speed: forward top speed at full throttle on the flat, m/s (sets the drag).
        max_reverse_speed: top speed in reverse at full throttle, m/s (rev limiter).
        engine_force: tractive force at full throttle in the forward gear, N.
        reverse_force: tractive force at full throttle in reverse, N.
        brake_force: braking force at full brake, N.
        rolling_resistance: rolling resistance coefficient (force = c * m * g).
        wheelbase: front to rear axle distance, m.
        cg_to_front: centre of mass to front axle, m (rear axle at wheelbase - this).
        max_steer: front wheel angle at full steer, radians.
        front_grip, rear_grip: tyre friction coefficients of the two axles.
        wall_friction: friction coefficient of the body against obstacles.
    """

    length: float = 3.9
    width: float = 1.8
    mass: float = 1200.0
    max_speed: float = 12.0
    max_reverse_speed: float = 5.0
    engine_force: float = 3600.0
    reverse_force: float = 2400.0
    brake_force: float = 9000.0
    rolling_resistance: float = 0.015
    wheelbase: float = 2.5
    cg_to_front: float = 1.25
    max_steer: float = math.radians(70.0)  # CARLA's default front wheel angle
    front_grip: float = 0.9
    rear_grip: float = 1.0
    wall_friction: float = 0.3

    def __post_init__(self):
        for name in (
            "length",
            "width",
            "mass",
            "max_speed",
            "max_reverse_speed",
            "engine_force",
            "reverse_force",
            "brake_force",
            "wheelbase",
            "front_grip",
            "rear_grip",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name}: must be a finite number > 0, got {value!r}")
        for name in ("rolling_resistance", "wall_friction"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name}: must be a finite number >= 0, got {value!r}")
        if self.wheelbase > self.length:
            raise ConfigError(f"wheelbase: must be <= length ({self.length}), got {self.wheelbase}")
        if not 0 < self.cg_to_front < self.wheelbase:
            raise ConfigError(
                f"cg_to_front: must be in (0, wheelbase={self.wheelbase}), got {self.cg_to_front}"
            )
        if not 0 < self.max_steer < math.radians(80):
            raise ConfigError(f"max_steer: must be in (0, 80 deg) radians, got {self.max_steer}")
        if self.max_reverse_speed <= _REV_LIMITER_RAMP:
            raise ConfigError(
                f"max_reverse_speed: must be > {_REV_LIMITER_RAMP}, got {self.max_reverse_speed}"
            )
        roll = self.rolling_force
        if self.engine_force <= roll:
            raise ConfigError(
                f"engine_force: must exceed the rolling resistance {roll:.1f} N, "
                f"got {self.engine_force}"
            )
        if self.reverse_force <= roll:
            raise ConfigError(
                f"reverse_force: must exceed the rolling resistance {roll:.1f} N, "
                f"got {self.reverse_force}"
            )

    @property
    def rolling_force(self) -> float:
        """Rolling resistance force, N."""
        return self.rolling_resistance * self.mass * GRAVITY

    @property
    def drag_coefficient(self) -> float:
        """Quadratic drag coefficient (N s^2/m^2) making ``max_speed`` the top speed."""
        return (self.engine_force - self.rolling_force) / self.max_speed**2


class Car:
    """A simulated car in a :class:`~agc_env.physics.PhysicsWorld`.

    Use :meth:`PhysicsWorld.add_car` to make one. The world owns the pymunk body; do
    not move it directly. State properties are as of the end of the last world step;
    ``throttle``, ``steer`` and ``brake`` hold the (clipped) current control.
    """

    def __init__(
        self,
        space: pymunk.Space,
        x: float,
        y: float,
        yaw: float,
        params: CarParams,
        collision_type: int,
    ):
        self.params = params
        p = params
        self._inv_m = 1.0 / p.mass
        moment = pymunk.moment_for_box(p.mass, (p.length, p.width))
        self._inv_i = 1.0 / moment
        self._a = p.cg_to_front
        self._b = p.wheelbase - p.cg_to_front
        self._roll = p.rolling_force
        self._cd = p.drag_coefficient
        self._rev_speed = p.max_reverse_speed
        # Static axle loads times grip: the largest lateral force each axle can give.
        self._fmax_f = p.front_grip * p.mass * GRAVITY * self._b / p.wheelbase
        self._fmax_r = p.rear_grip * p.mass * GRAVITY * self._a / p.wheelbase

        self._body = pymunk.Body(p.mass, moment)
        self._body.position = (float(x), float(y))
        self._body.angle = float(yaw)
        self._shape = pymunk.Poly.create_box(self._body, (p.length, p.width))
        self._shape.friction = p.wall_friction
        self._shape.elasticity = 0.0
        self._shape.collision_type = collision_type
        space.add(self._body, self._shape)
        self._ptr = _handle(self._body)

        self._collisions = 0
        self._by_kind = dict.fromkeys(COLLISION_KINDS, 0)
        self._touching: dict[int, int] = {}
        self._last_separation: dict[int, float] = {}
        self._odometer = 0.0
        self.control(0.0, 0.0, 0.0)
        self._x, self._y = self._body.position
        self._read()

    # -- control ------------------------------------------------------------------------

    def control(self, throttle: float, steer: float, brake: float) -> None:
        """Hold a control until the next call.

        ``throttle`` in [-1, 1] (negative = reverse gear), ``steer`` in [-1, 1]
        (+ = turn right, clockwise), ``brake`` in [0, 1]. Values are clipped; NaN raises.
        """
        for name, v in (("throttle", throttle), ("steer", steer), ("brake", brake)):
            if not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v!r}")
        self.throttle = min(1.0, max(-1.0, float(throttle)))
        self.steer = min(1.0, max(-1.0, float(steer)))
        self.brake = min(1.0, max(0.0, float(brake)))
        p = self.params
        self._reverse = self.throttle < 0.0
        self._drive = self.throttle * (p.reverse_force if self._reverse else p.engine_force)
        self._resist = self._roll + self.brake * p.brake_force
        # Everything that depends only on the wheel angle, solved once per control.
        delta = -self.steer * self.params.max_steer  # CCW-positive wheel angle
        sd, cd = math.sin(delta), math.cos(delta)
        inv_m, inv_i, a, b = self._inv_m, self._inv_i, self._a, self._b
        kff = inv_m + (a * cd) ** 2 * inv_i
        krr = inv_m + b * b * inv_i
        kfr = cd * (inv_m - a * b * inv_i)
        det = kff * krr - kfr * kfr
        self._sd, self._cdelta = sd, cd
        self._kff, self._krr, self._kfr = kff, krr, kfr
        self._inv_kff, self._inv_krr = 1.0 / kff, 1.0 / krr
        self._kinv = (krr / det, -kfr / det, kff / det)

    # -- one substep (called by the world) ---------------------------------------------

    def _apply(self, h: float) -> None:
        """Apply drivetrain, brakes and tyre impulses for a substep of ``h`` seconds.

        Works on the state cached by :meth:`_read` after the previous substep.
        """
        vx, vy, w = self._vx, self._vy, self._w
        c, s = self._c, self._s
        u = vx * c + vy * s  # forward speed
        lat = vy * c - vx * s  # leftward speed at the centre of mass
        hm = h * self._inv_m

        if self._reverse:
            cut = (self._rev_speed + (u if u < 0.0 else 0.0)) * (1.0 / _REV_LIMITER_RAMP)
            u += self._drive * (1.0 if cut > 1.0 else (cut if cut > 0.0 else 0.0)) * hm
        else:
            u += self._drive * hm
        loss = (self._resist + self._cd * u * u) * hm
        if u > loss:
            u -= loss
        elif u < -loss:
            u += loss
        else:
            u = 0.0

        a, b, sd, cd = self._a, self._b, self._sd, self._cdelta
        slip_f = (lat + w * a) * cd - u * sd
        slip_r = lat - w * b
        k0, k1, k2 = self._kinv
        jf = -(k0 * slip_f + k1 * slip_r)
        jr = -(k1 * slip_f + k2 * slip_r)
        lim_f, lim_r = self._fmax_f * h, self._fmax_r * h
        if jf > lim_f or jf < -lim_f or jr > lim_r or jr < -lim_r:
            # Grip exceeded: projected Gauss-Seidel on the two bounded impulses.
            jr = max(-lim_r, min(lim_r, jr))
            for _ in range(3):
                jf = max(-lim_f, min(lim_f, -(slip_f + self._kfr * jr) * self._inv_kff))
                jr = max(-lim_r, min(lim_r, -(slip_r + self._kfr * jf) * self._inv_krr))
        u -= jf * sd * self._inv_m
        lat += (jf * cd + jr) * self._inv_m
        ptr = self._ptr
        _set_velocity(ptr, (u * c - lat * s, u * s + lat * c))
        _set_angular_velocity(ptr, w + (a * cd * jf - b * jr) * self._inv_i)

    def _substeps(self, n: int, h: float, t0: float, world, space_step) -> None:
        """``n`` substeps of ``h`` for a car alone in its world: :meth:`_apply`, the
        space step (``world._now`` set first, for the contact callbacks), :meth:`_read`,
        with the car's constants and state in local variables. The arithmetic is
        exactly that of :meth:`_apply` and :meth:`_read` (same operations, same order),
        so trajectories are bit-identical to the per-car loop."""
        ptr = self._ptr
        inv_m, inv_i = self._inv_m, self._inv_i
        hm = h * inv_m
        reverse, drive, resist, cdrag, rev_speed = (
            self._reverse,
            self._drive,
            self._resist,
            self._cd,
            self._rev_speed,
        )
        a, b, sd, cd = self._a, self._b, self._sd, self._cdelta
        k0, k1, k2 = self._kinv
        kfr, inv_kff, inv_krr = self._kfr, self._inv_kff, self._inv_krr
        lim_f, lim_r = self._fmax_f * h, self._fmax_r * h
        ramp = 1.0 / _REV_LIMITER_RAMP
        vx, vy, w, c, s, yaw = self._vx, self._vy, self._w, self._c, self._s, self._yaw
        cos, sin = math.cos, math.sin
        for i in range(1, n + 1):
            u = vx * c + vy * s
            lat = vy * c - vx * s
            if reverse:
                cut = (rev_speed + (u if u < 0.0 else 0.0)) * ramp
                u += drive * (1.0 if cut > 1.0 else (cut if cut > 0.0 else 0.0)) * hm
            else:
                u += drive * hm
            loss = (resist + cdrag * u * u) * hm
            if u > loss:
                u -= loss
            elif u < -loss:
                u += loss
            else:
                u = 0.0
            slip_f = (lat + w * a) * cd - u * sd
            slip_r = lat - w * b
            jf = -(k0 * slip_f + k1 * slip_r)
            jr = -(k1 * slip_f + k2 * slip_r)
            if jf > lim_f or jf < -lim_f or jr > lim_r or jr < -lim_r:
                jr = max(-lim_r, min(lim_r, jr))
                for _ in range(3):
                    jf = max(-lim_f, min(lim_f, -(slip_f + kfr * jr) * inv_kff))
                    jr = max(-lim_r, min(lim_r, -(slip_r + kfr * jf) * inv_krr))
            u -= jf * sd * inv_m
            lat += (jf * cd + jr) * inv_m
            _set_velocity(ptr, (u * c - lat * s, u * s + lat * c))
            _set_angular_velocity(ptr, w + (a * cd * jf - b * jr) * inv_i)
            world._now = t0 + i * h
            space_step(h)
            yaw = _get_angle(ptr)
            c, s = cos(yaw), sin(yaw)
            v = _get_velocity(ptr)
            vx, vy = v.x, v.y
            w = _get_angular_velocity(ptr)
        self._yaw, self._c, self._s = yaw, c, s
        self._vx, self._vy, self._w = vx, vy, w

    def _read(self) -> None:
        """Cache the body's heading and velocities (after a space step)."""
        ptr = self._ptr
        yaw = self._yaw = _get_angle(ptr)
        self._c, self._s = math.cos(yaw), math.sin(yaw)
        v = _get_velocity(ptr)
        self._vx, self._vy = v.x, v.y
        self._w = _get_angular_velocity(ptr)

    def _end_step(self) -> None:
        x0, y0 = self._x, self._y
        p = _get_position(self._ptr)
        self._x, self._y = p.x, p.y
        self._odometer += math.hypot(self._x - x0, self._y - y0)

    # -- contact bookkeeping (called from the world's collision callbacks) --------------

    def _contact_begin(self, key: int, kind: str, now: float) -> None:
        n = self._touching.get(key, 0)
        self._touching[key] = n + 1
        if n == 0 and now - self._last_separation.get(key, -math.inf) > _DEBOUNCE:
            self._collisions += 1
            self._by_kind[kind] += 1

    def _contact_end(self, key: int, now: float) -> None:
        n = self._touching.get(key, 0) - 1
        if n <= 0:
            self._touching.pop(key, None)
            self._last_separation[key] = now
        else:
            self._touching[key] = n

    # -- state ---------------------------------------------------------------------------

    @property
    def pose(self) -> tuple[float, float, float]:
        """``(x, y, yaw)`` in the world frame, yaw wrapped to [-pi, pi)."""
        return self._x, self._y, (self._yaw + math.pi) % (2 * math.pi) - math.pi

    @property
    def velocity(self) -> tuple[float, float]:
        """``(vx, vy)`` of the centre, world frame, m/s."""
        return self._vx, self._vy

    @property
    def yaw_rate(self) -> float:
        """rad/s, counter-clockwise positive."""
        return self._w

    @property
    def speed(self) -> float:
        """Signed forward speed (negative when reversing), m/s."""
        return self._vx * math.cos(self._yaw) + self._vy * math.sin(self._yaw)

    @property
    def collisions(self) -> int:
        """Number of contact events so far (a contact held, or re-made within 0.5 s, is
        one event; touching two pieces of one obstacle at once is one event)."""
        return self._collisions

    @property
    def collisions_by_kind(self) -> dict[str, int]:
        """Contact events per obstacle kind (all of :data:`COLLISION_KINDS`)."""
        return dict(self._by_kind)

    @property
    def odometer(self) -> float:
        """Path length driven, metres (sum of per-step displacements)."""
        return self._odometer

    def corners(self) -> list[tuple[float, float]]:
        """The footprint's four world corners (front-right, front-left, rear-left,
        rear-right), CCW, as of the last step."""
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        hl, hw = self.params.length / 2, self.params.width / 2
        return [
            (self._x + c * lx - s * ly, self._y + s * lx + c * ly)
            for lx, ly in ((hl, -hw), (hl, hw), (-hl, hw), (-hl, -hw))
        ]
