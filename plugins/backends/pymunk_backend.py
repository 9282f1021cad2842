"""The pymunk backend: 2D top-down rigid-body physics (Chipmunk2D via pymunk).

How the interface's physics maps onto pymunk:
- Floor friction has no gravity to act through in a top-down world, so each
  movable body is tied to the static floor by a PivotJoint and a GearJoint
  whose bias is zero and whose ``max_force`` is the Coulomb friction force (the
  "tank" pattern of pymunk's examples): the joint cancels motion with up to
  that force, so a body moves only when pushed harder than its friction.
- Each robot is driven by a kinematic control body whose velocity is the
  commanded one, joined to the robot by a PivotJoint/GearJoint limited to the
  robot's traction (``max_force``). A blocked robot pushes with at most that
  force; robots in a row add their forces, as real robots do.
- Walls and doors are static boxes; a door is removed from the space to open.
- Ray casts use the shared numpy implementation (``World.ray_cast``);
  ``ray_cast_engine`` runs pymunk's own ``segment_query_first`` per ray and is
  the reference the tests hold the fast path to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

try:  # pymunk's property layer costs ~4x a direct Chipmunk call; state reads are a hot path
    from pymunk._chipmunk import lib as _cp
except ImportError:  # pragma: no cover - a pymunk without the cffi module
    _cp = None

from harness import geometry
from harness.hookspecs import hookimpl
from harness.physics import (HIT_BARRIER, HIT_BODY, HIT_NONE, HIT_ROBOT, HIT_WALL,
                             BackendConfig, BodySpec, RobotSpec, World)

_CAT_WALL, _CAT_BARRIER, _CAT_ROBOT, _CAT_BODY = 1, 2, 4, 8
_CT_ROBOT, _CT_BODY = 1, 2
BODY_BODY_FRICTION = 0.2


@dataclass
class PymunkConfig(BackendConfig):
    """pymunk options (``--set backend.KEY=VALUE``)."""


class PymunkWorld(World):
    name = "pymunk"
    description = "2D top-down rigid bodies (Chipmunk2D); floor friction by joints"
    Config = PymunkConfig
    features = frozenset({"planar"})

    def __init__(self, bounds, dt: float, config: PymunkConfig | None = None):
        super().__init__(bounds, dt, config)
        self.space = pymunk.Space()
        self.space.iterations = int(self.config.solver_iterations)
        self.space.gravity = (0.0, 0.0)
        self._robots: list[pymunk.Body] = []
        self._controls: list[pymunk.Body] = []
        self._bodies: list[pymunk.Body] = []
        self._barrier_shapes: list[list[pymunk.Shape]] = []
        self._shape_info: dict[pymunk.Shape, tuple[int, int]] = {}
        self._contacts = np.zeros((0, 0), dtype=np.int32)
        self._cache: dict[str, np.ndarray] = {}
        self.space.on_collision(_CT_ROBOT, _CT_BODY, begin=self._on_begin, separate=self._on_separate)
        self.space.on_collision(_CT_BODY, _CT_BODY, pre_solve=self._body_body)

    # ---- building -------------------------------------------------------
    def _add_robots(self, spec: RobotSpec, positions, headings):
        for i, (p, h) in enumerate(zip(positions, headings)):
            body = pymunk.Body(spec.mass, pymunk.moment_for_circle(spec.mass, 0, spec.radius))
            body.position = (float(p[0]), float(p[1]))
            body.angle = float(h)
            shape = pymunk.Circle(body, spec.radius)
            shape.friction = 1.0
            shape.elasticity = 0.0
            shape.collision_type = _CT_ROBOT
            # Group i+1 lets a robot's own rays skip its own disc.
            shape.filter = pymunk.ShapeFilter(group=i + 1, categories=_CAT_ROBOT)
            control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            control.position = body.position
            pivot = pymunk.PivotJoint(control, body, (0, 0), (0, 0))
            pivot.max_bias = 0.0
            pivot.max_force = spec.max_force
            gear = pymunk.GearJoint(control, body, 0.0, 1.0)
            gear.max_bias = 0.0
            gear.max_force = spec.max_force * spec.radius * 4.0
            self.space.add(body, shape, control, pivot, gear)
            self._robots.append(body)
            self._controls.append(control)
            self._shape_info[shape] = (HIT_ROBOT, i)
        self._contacts = np.zeros((self.n_robots, len(self._bodies)), dtype=np.int32)
        self._cache.clear()

    def _static_box(self, start, end, thickness, category):
        corners = geometry.rect_edges(start, end, thickness)[:, 0]
        shape = pymunk.Poly(self.space.static_body, [tuple(c) for c in corners])
        shape.friction = 0.5
        shape.elasticity = 0.0
        shape.filter = pymunk.ShapeFilter(categories=category)
        return shape

    def _add_wall(self, start, end, thickness):
        shape = self._static_box(start, end, thickness, _CAT_WALL)
        self.space.add(shape)
        self._shape_info[shape] = (HIT_WALL, len(self._walls) - 1)

    def _add_barrier(self, barrier_id, start, end, thickness):
        shape = self._static_box(start, end, thickness, _CAT_BARRIER)
        self.space.add(shape)
        self._barrier_shapes.append([shape])
        self._shape_info[shape] = (HIT_BARRIER, barrier_id)

    def _set_barrier(self, barrier_id, present):
        for shape in self._barrier_shapes[barrier_id]:
            if present:
                self.space.add(shape)
            else:
                self.space.remove(shape)

    def _add_body(self, body_id, spec: BodySpec, position, angle):
        pieces = geometry.convex_pieces(spec.shape, spec.size)
        if pieces:
            total = geometry.area(spec.shape, spec.size)
            moment = 0.0
            for piece in pieces:
                a = abs(_poly_area(piece))
                moment += pymunk.moment_for_poly(spec.mass * a / total, [tuple(v) for v in piece])
        else:
            moment = pymunk.moment_for_circle(spec.mass, 0, spec.size / 2)
        body = pymunk.Body(spec.mass, moment)
        body.position = (float(position[0]), float(position[1]))
        body.angle = angle
        shapes = ([pymunk.Poly(body, [tuple(v) for v in piece]) for piece in pieces]
                  if pieces else [pymunk.Circle(body, spec.size / 2)])
        for s in shapes:
            s.friction = spec.contact_friction
            s.elasticity = 0.0
            s.collision_type = _CT_BODY
            s.filter = pymunk.ShapeFilter(categories=_CAT_BODY)
            self._shape_info[s] = (HIT_BODY, body_id)
        floor = self.space.static_body
        pivot = pymunk.PivotJoint(floor, body, (0, 0), (0, 0))
        pivot.max_bias = 0.0
        pivot.max_force = spec.ground_friction
        gear = pymunk.GearJoint(floor, body, 0.0, 1.0)
        gear.max_bias = 0.0
        # Torque of uniform Coulomb friction over a disc of radius R: (2/3) F R.
        gear.max_force = spec.ground_friction * spec.size / 3.0
        self.space.add(body, *shapes, pivot, gear)
        self._bodies.append(body)
        grown = np.zeros((self.n_robots, len(self._bodies)), dtype=np.int32)
        grown[:, : self._contacts.shape[1]] = self._contacts
        self._contacts = grown
        self._cache.clear()

    # ---- contacts ---------------------------------------------------------
    def _pair(self, arbiter):
        a, b = arbiter.shapes
        ia, ib = self._shape_info.get(a), self._shape_info.get(b)
        if ia is None or ib is None:
            return None
        if ia[0] == HIT_BODY:
            ia, ib = ib, ia
        return ia[1], ib[1]

    def _on_begin(self, arbiter, space, data):
        pair = self._pair(arbiter)
        if pair:
            self._contacts[pair] += 1

    def _on_separate(self, arbiter, space, data):
        pair = self._pair(arbiter)
        if pair and self._contacts[pair] > 0:
            self._contacts[pair] -= 1

    def _body_body(self, arbiter, space, data):
        # Movable bodies slide on one another (BODY_BODY_FRICTION) rather than lock.
        arbiter.friction = BODY_BODY_FRICTION

    def robot_body_contacts(self):
        return self._contacts > 0

    # ---- control and stepping ---------------------------------------------
    def set_robot_commands(self, forward, lateral, turn):
        spec = self.robot_spec
        f = np.asarray(forward, float).reshape(-1)
        lat = np.zeros_like(f) if spec.drive == "differential" else np.asarray(lateral, float).reshape(-1)
        speed = np.hypot(f, lat)
        scale = np.where(speed > spec.max_speed, spec.max_speed / np.maximum(speed, 1e-12), 1.0)
        f, lat = f * scale, lat * scale
        w = np.clip(np.asarray(turn, float).reshape(-1), -spec.max_turn_rate, spec.max_turn_rate)
        h = self.robot_headings()
        c, s = np.cos(h), np.sin(h)
        vx = (c * f - s * lat).tolist()
        vy = (s * f + c * lat).tolist()
        if _cp is not None:
            for ctl, x, y, wi in zip(self._controls, vx, vy, w.tolist()):
                _cp.cpBodySetVelocity(ctl._body, (x, y))
                _cp.cpBodySetAngularVelocity(ctl._body, wi)
        else:
            for ctl, x, y, wi in zip(self._controls, vx, vy, w.tolist()):
                ctl.velocity = (x, y)
                ctl.angular_velocity = wi

    def step(self):
        h = self.dt / self.config.substeps
        for _ in range(self.config.substeps):
            self.space.step(h)
        self.time += self.dt
        self._cache.clear()

    # ---- state --------------------------------------------------------------
    def _state(self, key, bodies):
        out = self._cache.get(key)
        if out is None:
            kind = key.rsplit("_", 1)[1]
            if _cp is not None:
                ptrs = [b._body for b in bodies]
                if kind == "ang":
                    out = np.fromiter(map(_cp.cpBodyGetAngle, ptrs), float, len(ptrs))
                else:
                    get = _cp.cpBodyGetPosition if kind == "pos" else _cp.cpBodyGetVelocity
                    out = np.array([(v.x, v.y) for v in map(get, ptrs)], dtype=float).reshape(-1, 2)
            elif kind == "ang":
                out = np.array([b.angle for b in bodies], dtype=float)
            else:
                attr = "position" if kind == "pos" else "velocity"
                out = np.array([tuple(getattr(b, attr)) for b in bodies], dtype=float).reshape(-1, 2)
            self._cache[key] = out
        return out

    def robot_positions(self):
        return self._state("robot_pos", self._robots)

    def robot_headings(self):
        return self._state("robot_ang", self._robots)

    def robot_velocities(self):
        return self._state("robot_vel", self._robots)

    def body_positions(self):
        return self._state("body_pos", self._bodies)

    def body_angles(self):
        return self._state("body_ang", self._bodies)

    def body_velocities(self):
        return self._state("body_vel", self._bodies)

    def set_robot_poses(self, positions, headings=None):
        for i, body in enumerate(self._robots):
            body.position = tuple(map(float, positions[i]))
            body.velocity = (0.0, 0.0)
            if headings is not None:
                body.angle = float(headings[i])
            self._controls[i].position = body.position
            self.space.reindex_shapes_for_body(body)
        self._cache.clear()

    # ---- the engine's own ray queries (reference) ---------------------------
    def ray_cast_engine(self, origins, angles, max_range, exclude_robot=None):
        o = np.asarray(origins, float).reshape(-1, 2)
        ang = np.asarray(angles, float).reshape(-1)
        m = len(o)
        dist = np.full(m, float(max_range))
        cls = np.full(m, HIT_NONE)
        idx = np.full(m, -1)
        ex = np.full(m, -1) if exclude_robot is None else np.asarray(exclude_robot).reshape(-1)
        for k in range(m):
            start = (float(o[k, 0]), float(o[k, 1]))
            end = (start[0] + max_range * math.cos(ang[k]), start[1] + max_range * math.sin(ang[k]))
            flt = pymunk.ShapeFilter(group=int(ex[k]) + 1) if ex[k] >= 0 else pymunk.ShapeFilter()
            hit = self.space.segment_query_first(start, end, 0.0, flt)
            if hit is not None and hit.shape in self._shape_info:
                dist[k] = hit.alpha * max_range
                cls[k], idx[k] = self._shape_info[hit.shape]
        return dist, cls, idx


def _poly_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@hookimpl
def harness_register(registry):
    registry.add_backend(PymunkWorld)
