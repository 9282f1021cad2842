"""The pymunk backend: 2D top-down rigid-body physics (Chipmunk2D via pymunk).

How the interface's physics maps onto pymunk:
- Floor friction has no gravity to act through in a top-down world, so each
  movable body is tied to the static floor by a PivotJoint and a GearJoint
  whose bias is zero and whose ``max_force`` is the Coulomb friction force (the
  "tank" pattern of pymunk's examples): the joint cancels motion with up to
  that force, so a body moves only when pushed harder than its friction.
- Each robot is driven by a kinematic control body whose velocity is the
  commanded one, joined to the robot by a PivotJoint limited to the robot's
  traction (``max_force``). A blocked robot pushes with at most that force;
  robots in a row add their forces, as real robots do. A robot's moment of
  inertia is infinite and its angular velocity is the commanded turn rate, so
  its heading follows the command exactly from the first substep (a gear joint
  reached the rate one substep late: 5.85 rad instead of 6 in 20 steps at
  3 rad/s) and contacts never turn it, as on pybullet.
- Units are SI (``PymunkConfig``): ``collision_slop`` 1 mm (pymunk's default 0.1
  is meant for pixels), ``overlap_correction`` 30 % of an overlap removed every
  0.01 s, and 10 substeps at dt = 0.1 s. Chipmunk finds a contact only once two
  shapes overlap, by up to their relative speed times the substep; with these
  no two bodies overlap by more than 5 mm in the conformance scenarios.
- Walls and doors are static boxes; a door is removed from the space to open.
- Ray casts use the shared numpy implementation (``World.ray_cast``);
  ``ray_cast_engine`` runs pymunk's own ``segment_query_first`` per ray and is
  the reference the tests hold the fast path to.

The vertical axis (features "vertical" and "ball") is a 2.5D model layered on
the planar engine, integrated in numpy after each pymunk substep of length h:

- Robots. The plane stays pymunk's; each robot also has a base height z
  (0 standing) and a vertical speed vz. ``set_gravity(g, robots)`` switches it
  on (robots fall with their own g where ``robots`` gives one, else with g);
  ``robot_jump`` gives standing robots vz = speed (airborne ones ignore it).
  Airborne robots follow free flight with the exact constant-gravity update
  z += vz·h - g·h²/2, vz -= g·h (exact, so a jump at speed v peaks at v²/2g
  whatever dt is; plain Euler would overshoot by about v·h/2, 15 cm for a 2 m
  jump at h = 0.05 s); on reaching z <= 0 they land: z = 0, vz = 0. Planar
  control goes on in the air (a robot may steer mid-jump), and robots collide
  with one another and with walls in the plane whatever their heights: a
  jumping robot does not pass over another one (a simplification; the
  thesis's agents never jump over each other).
- The ball is a sphere of radius r that lives outside the pymunk space: the
  backend integrates it in 3D with the same exact update (gravity g once
  set_gravity is called, none before). Each substep is split into as many
  ball steps as keep the ball's motion relative to walls and robots under r
  per step, so it cannot tunnel through a wall or a robot; where the ball is
  far from every wall and robot (its reach over the whole step is checked
  once, vectorised) the whole step is one ballistic update, and so is the
  flight of the airborne robots (``_step_free``: the substeps' numbers up to
  rounding; a ball reaching the floor within the step is flown substep by
  substep).
- Floor: the bounce is solved at the exact time of impact inside a ball step
  (vz -> -restitution·vz, horizontal velocity kept: no rolling friction), so
  the first bounce of a ball dropped from height H peaks at r + e²(H - r).
- Walls are oriented boxes from the floor to ``wall_heights[i]`` (None and
  present barriers: unbounded). The ball is pushed out along the normal from
  the closest point of the box to its centre, and the inward normal component
  of its velocity is reflected with restitution. So a ball above a low wall (a
  net) flies over it, one striking its side bounces back, and one falling on
  its top bounces up as from a floor at that height; edges give the oblique
  normal. A centre inside a box leaves by the face of least penetration.
- Robots are vertical cylinders (radius and height from RobotSpec, from z to
  z + height), at positions interpolated over the substep. On contact the
  ball is pushed out along the closest-point normal and its velocity relative
  to the robot's 3D velocity (planar velocity and vz) is reflected about the
  normal with restitution. Robots are treated as immovable in this exchange
  (they are far heavier than the ball: 20 kg against a few hundred grams), so
  the ball's mass moves nothing and a hit never slows a robot.
- The ball's one restitution e serves for the floor, walls and robots alike.
  Contacts: ``ball_robot_contacts()`` and ``ball_floor_contact()`` report what
  happened at any time during the last step (a ball resting on a robot's top
  touches it every step: count touches on rising edges).

Without a ball and with no robot in the air, ``step`` is the planar loop
alone: the vertical axis costs nothing to tasks that do not use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymunk

try:  # pymunk's property layer costs ~4x a direct Chipmunk call; state reads are a hot path
    from pymunk._chipmunk import lib as _cp
except ImportError:  # pragma: no cover - a pymunk without the cffi module
    _cp = None
try:  # pymunk >= 7: every body's state in one C call (the same doubles the getters return)
    import pymunk.batch as _batch

    _BATCH_FIELDS = (_batch.BodyFields.BODY_ID | _batch.BodyFields.ANGLE
                     | _batch.BodyFields.POSITION | _batch.BodyFields.VELOCITY)
    _BATCH_LAYOUT = _batch.get_body_layout(_BATCH_FIELDS)
    # Looked up once: the layout's lookups hash enums on every call (a per-step cost).
    _BATCH_STRIDE = _BATCH_LAYOUT.float_stride
    _BATCH_ANG, _BATCH_POS, _BATCH_VEL = (_BATCH_LAYOUT[f][0] for f in (
        _batch.BodyFields.ANGLE, _batch.BodyFields.POSITION, _batch.BodyFields.VELOCITY))
except (ImportError, AttributeError):  # pragma: no cover - pymunk 6: one getter per body
    _batch = None

_DIRECT_STEP = all(hasattr(pymunk.Space(), a) for a in (
    "_space", "_locked", "_bodies_to_check", "_add_later", "_remove_later", "_post_step_callbacks",
    "_removed_shapes", "threaded"))
"""Whether ``Space.step``'s bookkeeping is the one ``PymunkWorld._space_steps`` knows (pymunk 7's)."""

from harness.config import Range, option
from harness.hookspecs import hookimpl
from harness.sim import ballistic, geometry
from harness.sim.ballistic import cylinder_gaps, fly_ball
from harness.sim.hits import HIT_BARRIER, HIT_BODY, HIT_NONE, HIT_ROBOT, HIT_WALL
from harness.sim.physics import BackendConfig, BodySpec, RobotSpec, World

_CAT_WALL, _CAT_BARRIER, _CAT_ROBOT, _CAT_BODY = 1, 2, 4, 8
_STATE_KEYS = (("robot_ang", "robot_pos", "robot_vel"), ("body_ang", "body_pos", "body_vel"))
_CT_ROBOT, _CT_BODY = 1, 2
MAX_BALL_STEPS = 64
"""Most ball steps per physics substep (a ball faster than 64 radii per substep may tunnel)."""


@dataclass
class PymunkConfig(BackendConfig):
    """pymunk options (``--set backend.KEY=VALUE``)."""

    substeps: int = option(10, "Physics steps per world step. Chipmunk finds a contact only once the "
                           "shapes overlap, by up to the relative speed times the step: 10 at dt = 0.1 s "
                           "(0.01 s) keeps robots at 1 m/s under 5 mm deep.", domain="at_least_one")
    collision_slop: float = option(1e-3, "Overlap, m, that Chipmunk leaves uncorrected between touching "
                                   "shapes (pymunk's default 0.1 is meant for pixel units).",
                                   domain="non_negative")
    overlap_correction: float = option(0.3, "Share of a contact's overlap (beyond the slop) removed every "
                                       "0.01 s (Chipmunk's collision_bias, which is per second; its default "
                                       "0.1 per 1/60 s leaves a robot 6 mm deep in a wall at 1 m/s).",
                                       domain=Range(0, 1, low_open=True, high_open=True))


class PymunkWorld(World):
    name = "pymunk"
    description = "2D top-down rigid bodies (Chipmunk2D); floor friction by joints"
    Config = PymunkConfig
    features = frozenset({"planar", "vertical", "ball"})

    def __init__(self, bounds, dt: float, config: PymunkConfig | None = None):
        super().__init__(bounds, dt, config)
        self.space = pymunk.Space()
        self.space.iterations = int(self.config.solver_iterations)
        # SI units (module docstring): Chipmunk's default slop, 0.1, is meant for pixels.
        self.space.collision_slop = float(self.config.collision_slop)
        self.space.collision_bias = (1.0 - float(self.config.overlap_correction)) ** 100
        self.space.gravity = (0.0, 0.0)
        self._robots: list[pymunk.Body] = []
        self._controls: list[pymunk.Body] = []
        self._bodies: list[pymunk.Body] = []
        self._barrier_shapes: list[list[pymunk.Shape]] = []
        self._shape_info: dict[pymunk.Shape, tuple[int, int]] = {}
        self._cache: dict[str, np.ndarray] = {}
        self._batch_buf = None
        self._batch_rows: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._gravity: float | None = None       # None: the vertical axis is off
        self._robot_gravity: float | None = None  # jumping robots' g (set_gravity)
        self._z = np.zeros(0)                    # robot base heights
        self._vz = np.zeros(0)
        self._airborne = False                   # any robot in the air
        self._ball: _Ball | None = None

    # ---- building -------------------------------------------------------
    def _add_robots(self, spec: RobotSpec, positions, headings):
        for i, (p, h) in enumerate(zip(positions, headings)):
            # Infinite moment: contacts never turn a robot; its heading follows the commanded
            # turn rate exactly (set as its angular velocity), as on pybullet.
            body = pymunk.Body(spec.mass, float("inf"))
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
            self.space.add(body, shape, control, pivot)
            self._robots.append(body)
            self._controls.append(control)
            self._shape_info[shape] = (HIT_ROBOT, i)
        self._z = np.zeros(self.n_robots)
        self._vz = np.zeros(self.n_robots)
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
        self._cache.clear()

    # ---- contacts ---------------------------------------------------------
    # Robot-body contacts are the interface's one definition (World.robot_body_contacts).
    # Friction between two shapes is the product of their coefficients (Chipmunk's rule and
    # Bullet's): food on food is contact_friction squared on both backends.

    # ---- control and stepping ---------------------------------------------
    def _set_robot_commands(self, f, lat, w):
        h = self.robot_headings()
        c, s = np.cos(h), np.sin(h)
        vx = (c * f - s * lat).tolist()
        vy = (s * f + c * lat).tolist()
        if _cp is not None:
            for ctl, body, x, y, wi in zip(self._controls, self._robots, vx, vy, w.tolist()):
                _cp.cpBodySetVelocity(ctl._body, (x, y))
                _cp.cpBodySetAngularVelocity(ctl._body, wi)
                _cp.cpBodySetAngularVelocity(body._body, wi)
        else:
            for ctl, body, x, y, wi in zip(self._controls, self._robots, vx, vy, w.tolist()):
                ctl.velocity = (x, y)
                ctl.angular_velocity = wi
                body.angular_velocity = wi

    def _space_steps(self, h: float, n: int = 1) -> None:
        """``space.step(h)`` ``n`` times. Where nothing waits for pymunk's Python side of a step
        (no body added since the last step, no deferred add or remove, no post-step callback,
        not threaded: every step of these worlds once built), straight into Chipmunk's
        ``cpSpaceStep``, which is all that ``Space.step`` then does, without its per-call work."""
        space = self.space
        if _cp is None or not _DIRECT_STEP or space.threaded or space._bodies_to_check or \
                space._add_later or space._remove_later or space._post_step_callbacks:
            for _ in range(n):
                space.step(h)
            return
        ptr = space._space
        space._locked = True
        try:
            for _ in range(n):
                _cp.cpSpaceStep(ptr, h)
            space._removed_shapes.clear()
        finally:
            space._locked = False

    def step(self):
        h = self.dt / self.config.substeps
        if self._ball is None and not self._airborne:
            self._space_steps(h, self.config.substeps)
        else:
            self._step_vertical(h)
        self.time += self.dt
        self._cache.clear()

    # ---- state --------------------------------------------------------------
    def _read_all_states(self) -> bool:
        """Fill the state cache of robots and bodies from one ``pymunk.batch`` read; False
        where pymunk has no batch module (then each state is read body by body)."""
        if _batch is None:
            return False
        buf = self._batch_buf
        if buf is None:
            buf = self._batch_buf = _batch.Buffer()
        buf.clear()
        _batch.get_space_bodies(self.space, _BATCH_FIELDS, buf)
        ids = bytes(buf.int_buf())
        rows = self._batch_rows.get(ids)
        if rows is None:  # the space's body order: looked up once per order
            where = {int(b): k for k, b in enumerate(np.frombuffer(ids, np.uintp))}
            rows = (np.array([where[b.id] for b in self._robots], int),
                    np.array([where[b.id] for b in self._bodies], int))
            self._batch_rows = {ids: rows}
        rec = np.frombuffer(buf.float_buf(), float).reshape(-1, _BATCH_STRIDE)
        ang, pos, vel = _BATCH_ANG, _BATCH_POS, _BATCH_VEL
        cache = self._cache
        for keys, r in zip(_STATE_KEYS, rows):
            if not len(r):  # no bodies (volleyball): empty arrays, without indexing
                cache[keys[0]], cache[keys[1]], cache[keys[2]] = np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2))
                continue
            part = rec[r]
            cache[keys[0]] = part[:, ang].copy()
            cache[keys[1]] = part[:, pos:pos + 2].copy()
            cache[keys[2]] = part[:, vel:vel + 2].copy()
        return True

    def _state(self, key, bodies):
        out = self._cache.get(key)
        if out is None and self._read_all_states():
            return self._cache[key]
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
        # Placing a robot puts it on the floor.
        self._z[:] = 0.0
        self._vz[:] = 0.0
        self._airborne = False
        self._cache.clear()

    # ---- the vertical axis (the 2.5D model of the module docstring) -----------
    def _robot_heights(self):
        return self._z.copy()

    def _robot_jump(self, mask, speed):
        standing = mask & (self._z <= 0.0) & (self._vz <= 0.0)
        if speed > 0 and standing.any():
            self._vz[standing] = speed
            self._airborne = True

    def _add_ball(self, radius, mass, restitution, position, velocity):
        self._ball = _Ball(radius, mass, restitution, position, velocity)

    def ball_state(self):
        ball = self._the_ball()
        return ball.position.copy(), ball.velocity.copy()

    def _set_ball_state(self, ball, position, velocity) -> None:
        ball.position = position
        ball.velocity = velocity

    def ball_robot_contacts(self):
        contacts = self._the_ball().robot_contacts
        return contacts.copy() if len(contacts) == self.n_robots else np.zeros(self.n_robots, bool)

    def ball_floor_contact(self) -> bool:
        return bool(self._the_ball().floor_contact)

    def _step_vertical(self, h: float) -> None:
        """``step`` when a ball exists or a robot is in the air: planar substeps, heights, ball."""
        g = self._gravity or 0.0
        g_robots = self._robot_gravity or 0.0
        ball = self._ball
        if ball is None:
            for _ in range(self.config.substeps):
                self._space_steps(h)
                self._fly_robots(h, g_robots)
            return
        ball.robot_contacts = np.zeros(self.n_robots, bool)
        ball.floor_contact = False
        walls, robot_speed = self._ball_neighbours(g, g_robots)
        if walls is None and robot_speed is None:
            self._step_free(ball, h, g, g_robots)
            return
        near_robots = robot_speed is not None
        if near_robots:
            pos0 = self.robot_positions()
        for _ in range(self.config.substeps):
            self._space_steps(h)
            z0 = self._z
            if self._airborne:
                self._fly_robots(h, g_robots)
            robots = None
            if near_robots:
                # Robot poses over this substep, interpolated between its ends in _move_ball.
                self._cache.clear()
                pos1, vel1 = self.robot_positions(), self.robot_velocities()
                robots = (pos0, pos1 - pos0, z0, self._z - z0, np.column_stack([vel1, self._vz]))
                pos0 = pos1
            self._move_ball(ball, h, g, walls, robots, robot_speed)

    def _step_free(self, ball: _Ball, h: float, g: float, g_robots: float) -> None:
        """``_step_vertical`` for a ball that flies free of walls and robots all step long
        (``ball_neighbours`` said so): the planar substeps as ever, then the airborne robots'
        flight and the ball's, each in one exact update over the whole step.

        The exact constant-gravity update over dt is the composition of the substeps' (the same
        parabola), so this differs from flying substep by substep only by floating-point
        rounding. A robot lands (z = 0, vz = 0) where the update ends at z <= 0: its height is a
        concave parabola, so it is below the floor at the step's end exactly when it reached the
        floor at some substep's end. A ball that would reach the floor within the step is flown
        substep by substep, as elsewhere, so its bounce (and a bounce too small to leave the
        floor, which rests the ball until the substep's end) is the substeps' to the bit."""
        self._space_steps(h, self.config.substeps)
        dt = self.dt
        if self._airborne:
            self._fly_robots(dt, g_robots)
        p, v, r, e = ball.position, ball.velocity, ball.radius, ball.restitution
        # Concave in time: above the floor at both ends, above it all step (a margin of a
        # nanometre leaves a ball ending at the floor, give or take rounding, to the substeps).
        if p[2] > r and p[2] + v[2] * dt - 0.5 * g * dt * dt > r + 1e-9:
            fly_ball(p, v, dt, g, r, e)
            return
        for _ in range(self.config.substeps):
            if fly_ball(p, v, h, g, r, e):
                ball.floor_contact = True

    def _fly_robots(self, h: float, g: float) -> None:
        z = self._z + self._vz * h - 0.5 * g * h * h
        vz = self._vz - g * h
        landed = z <= 0.0
        z[landed] = 0.0
        vz[landed] = 0.0
        self._z, self._vz = z, vz
        self._airborne = not landed.all()

    def _ball_neighbours(self, g: float, g_robots: float):
        """What the ball may reach during this step (World.ball_neighbours)."""
        ball = self._ball
        return self.ball_neighbours(ball.position, ball.velocity, ball.radius, g, g_robots, self._z, self._vz)

    def _move_ball(self, ball: _Ball, h: float, g: float, walls, robots, robot_speed) -> None:
        """One substep of the ball, in steps short enough that it cannot pass through anything."""
        r, e, p, v = ball.radius, ball.restitution, ball.position, ball.velocity
        m = 1
        if walls is not None or robots is not None:
            speed = math.sqrt(float(v @ v)) + g * h + (robot_speed if robots is not None else 0.0)
            m = min(MAX_BALL_STEPS, max(1, math.ceil(speed * h / r)))
        tau = h / m
        for k in range(m):
            if fly_ball(p, v, tau, g, r, e):
                ball.floor_contact = True
            if walls is not None:
                _bounce_off_boxes(walls, p, v, r, e)
            if robots is not None:
                pos0, dpos, z0, dz, vel = robots
                s = (k + 1) / m
                hits = _bounce_off_robots(pos0 + dpos * s, z0 + dz * s, vel, self.robot_spec, p, v, r, e)
                ball.robot_contacts[hits] = True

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


@dataclass
class _Ball:
    radius: float
    mass: float
    restitution: float
    position: np.ndarray
    velocity: np.ndarray
    robot_contacts: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    """Which robots touched the ball during the last step."""
    floor_contact: bool = False


_NO_HITS = np.zeros(0, int)
"""``_bounce_off_robots``'s answer when the ball touches no robot (read only)."""


def _reflect(v: np.ndarray, n: np.ndarray, e: float) -> None:
    vn = float(v @ n)
    if vn < 0:
        v -= (1.0 + e) * vn * n


def _bounce_off_boxes(walls, p: np.ndarray, v: np.ndarray, r: float, e: float) -> None:
    local, off, above, dist2 = ballistic.box_gaps(walls, p)
    (uv, _, half), top = walls
    b = len(top)
    touching = dist2 < r * r
    if not touching.any():
        return
    for i in np.flatnonzero(touching).tolist():   # the boxes touched: almost always 0 or 1
        u, w = uv[:, i], uv[:, b + i]
        if dist2[i] > 1e-18:
            dist = math.sqrt(dist2[i])
            n = np.array([*(off[i] * u + off[b + i] * w), above[i]]) / dist
            depth = r - dist
        else:  # centre inside: leave by the face of least penetration
            pen = (half[i] - abs(local[i]), half[b + i] - abs(local[b + i]), top[i] - p[2])
            k = int(np.argmin(pen))
            if k == 2:
                n = np.array([0.0, 0.0, 1.0])
            else:
                axis, x = (u, local[i]) if k == 0 else (w, local[b + i])
                n = np.array([*(axis if x >= 0 else -axis), 0.0])
            depth = pen[k] + r
        p += depth * n
        _reflect(v, n, e)


def _bounce_off_robots(pos, z, vel, spec: RobotSpec, p, v, r: float, e: float) -> np.ndarray:
    """Push the ball out of the robots it overlaps and reflect its velocity relative to each
    (robots immovable); returns the robots touched."""
    d, rho, out, dz, dist2 = cylinder_gaps(pos, z, spec.radius, spec.height, p)
    touching = dist2 < r * r
    if not touching.any():
        return _NO_HITS
    hits = np.flatnonzero(touching)
    for i in hits.tolist():   # the robots touched: almost always 0 or 1
        radial = d[i] / rho[i] if rho[i] > 1e-12 else np.array([1.0, 0.0])
        if dist2[i] > 1e-18:
            dist = math.sqrt(dist2[i])
            n = np.array([*(radial * out[i]), dz[i]]) / dist
            depth = r - dist
        else:  # centre inside: leave by the side, the top or the bottom, whichever is nearest
            pen = (spec.radius - rho[i], z[i] + spec.height - p[2], p[2] - z[i])
            k = int(np.argmin(pen))
            n = (np.array([*radial, 0.0]), np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0]))[k]
            depth = pen[k] + r
        p += depth * n
        rel = v - vel[i]
        _reflect(rel, n, e)
        v[:] = rel + vel[i]
    return hits


def _poly_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@hookimpl
def harness_register(registry):
    registry.add_backend(PymunkWorld)
