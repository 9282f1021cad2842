"""The physics-backend interface: what a task may ask of a world.

Tasks never import an engine. They describe a world here — robots (discs with
holonomic or differential drive), static walls, movable bodies of several
shapes with mass and ground friction, removable barriers (doors), sensing zones
— and read it back as numpy arrays. A backend plugin subclasses :class:`World`
and implements the abstract methods; the geometry that does not depend on the
engine (zones, the vectorised ray cast, the top-view drawing) lives here so
every backend shares one definition of it, and so do the checks of what a task
asks (template methods): commands clipped to the robot's limits, gravity
validated, the ball looked up. A backend implements the engine step behind
each (``_set_robot_commands``, ``_set_gravity``, ...), arguments already checked.

Imports run one way (see :mod:`harness.sim`): the hit classes come from
:mod:`harness.sim.hits`, which the camera shares; the camera renderer and the
top-view drawing take a world as an argument and import nothing of this module,
so World calls them directly.

Units: metres, seconds, kilograms, newtons, radians; headings counter-clockwise
from +x. The world lies in the plane; ``bounds`` is (xmin, ymin, xmax, ymax).

Ground friction is modelled as Coulomb friction against the floor: a body
resists being pushed with up to ``ground_friction`` newtons. A robot pushes with
up to ``max_force`` newtons (its traction). So a body with ground friction F
needs more than F / max_force robots pushing together — this is how a task
says "food needs more than three robots".
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numpy as np

from harness.config import option
from harness.sim import ballistic, geometry
from harness.sim.batch import ray_shapes_worlds, sweeps_together
from harness.sim.camera import CameraSpec, render_raycast
from harness.sim.hits import HIT_BARRIER, HIT_BODY, HIT_NONE, HIT_ROBOT, HIT_WALL
from harness.sim.render import draw_top


class UnsupportedFeature(NotImplementedError):
    """A backend was asked for a feature it does not offer (see ``World.features``)."""


# Features a backend may offer (``World.features``); tasks list what they need in
# ``Task.required_features`` and the runner refuses a pair that does not fit.
FEATURES = {
    "planar": "2D rigid-body dynamics in the floor plane (top-down)",
    "3d": "full 3D rigid-body dynamics",
    "vertical": "gravity along z, robot heights and jumps (set_gravity, robot_jump, robot_heights)",
    "ball": "a ballistic 3D ball with floor bounces and robot/wall contacts (add_ball, ball_state, ...)",
    "camera_native": "the engine's own image renderer for robot cameras (besides the ray-cast fast path)",
}

CONTACT_TOLERANCE = 1e-3
"""m: a robot and a body touch when their outlines overlap or are at most this far apart
(:meth:`World.robot_body_contacts`); the same on every backend."""


@dataclass(frozen=True)
class RobotSpec:
    radius: float
    mass: float
    max_speed: float
    """Top linear speed, m/s."""
    max_turn_rate: float
    """Top angular speed, rad/s."""
    max_force: float
    """Traction: the most force the wheels put on the ground, N."""
    drive: str = "holonomic"
    """'holonomic' (moves forward/back/sideways) or 'differential' (no sideways motion)."""
    height: float = 0.3


@dataclass(frozen=True)
class BodySpec:
    shape: str
    """One of geometry.SHAPES: disc, box, triangle, pentagram."""
    size: float
    """Width across, m (see geometry.outline)."""
    mass: float
    ground_friction: float
    """Coulomb friction against the floor, N: the push needed to move it."""
    contact_friction: float = 1.0
    """Friction coefficient between this body and robots."""
    height: float = 0.3


@dataclass
class BackendConfig:
    """Options shared by every backend (``--set backend.KEY=VALUE``)."""

    substeps: int = option(2, "Physics steps per world step (small steps keep contacts stiff).",
                           domain="at_least_one")
    solver_iterations: int = option(10, "Constraint-solver iterations per physics step.",
                                    domain="at_least_one")


@dataclass
class Zone:
    name: str
    center: np.ndarray
    radius: float | None = None
    half_extents: np.ndarray | None = None

    def contains(self, points: np.ndarray) -> np.ndarray:
        d = np.asarray(points, float) - self.center
        if self.radius is not None:
            return np.einsum("nk,nk->n", d, d) <= self.radius ** 2
        return np.all(np.abs(d) <= self.half_extents, axis=-1)

    def ray_interval(self, o: np.ndarray, d: np.ndarray):
        """Where each ray (origins o, unit directions d, (m, 2)) runs over the zone:
        (t_in, t_out), both (m,), t_in > t_out where it misses."""
        f = o - self.center
        if self.radius is not None:
            b = (f * d).sum(1)
            disc = b * b - ((f * f).sum(1) - self.radius ** 2)
            root = np.sqrt(np.maximum(disc, 0.0))
            return np.where(disc >= 0, -b - root, np.inf), np.where(disc >= 0, -b + root, -np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            lo = (-self.half_extents - f) * inv
            hi = (self.half_extents - f) * inv
        near = np.nan_to_num(np.minimum(lo, hi), nan=-np.inf).max(axis=1)
        far = np.nan_to_num(np.maximum(lo, hi), nan=np.inf).min(axis=1)
        return near, far


class World(abc.ABC):
    """One simulated world. Build it with the ``add_*`` methods, then ``step()``.

    Subclasses implement the abstract methods. Robots are added once, in one
    call, so their state lives in arrays indexed 0..n_robots-1; bodies, walls
    and barriers get integer ids in the order they were added.
    """

    name: str = "abstract"
    description: str = ""
    Config = BackendConfig
    features: frozenset[str] = frozenset()
    """Which of FEATURES this backend offers."""

    def __init__(self, bounds, dt: float, config: BackendConfig | None = None):
        self.bounds = tuple(float(b) for b in bounds)
        self.dt = float(dt)
        self.config = config or self.Config()
        self.time = 0.0
        self.robot_spec: RobotSpec | None = None
        self.n_robots = 0
        self.body_specs: list[BodySpec] = []
        self.zones: dict[str, Zone] = {}
        self._walls: list[np.ndarray] = []       # (4, 2, 2) edges per wall
        self._barriers: list[np.ndarray] = []    # (4, 2, 2) edges per barrier
        self._barrier_present: list[bool] = []
        self._body_cache: dict | None = None
        self._seg_cache: dict = {}
        self._wall_frames: list = []
        self.wall_heights: list[float | None] = []
        self._barrier_frames: list = []

    # ---- building -------------------------------------------------------
    def add_robots(self, spec: RobotSpec, positions, headings) -> None:
        if self.n_robots:
            raise RuntimeError("robots are added once, in one call")
        if spec.drive not in ("holonomic", "differential"):
            raise ValueError(f"drive must be 'holonomic' or 'differential', not {spec.drive!r}")
        positions = np.asarray(positions, float).reshape(-1, 2)
        self.robot_spec = spec
        self.n_robots = len(positions)
        self._add_robots(spec, positions, np.asarray(headings, float).reshape(-1))

    def add_wall(self, start, end, thickness: float = 0.1, height: float | None = None) -> int:
        """A static wall. ``height`` (m) matters only to the vertical axis (a ball flies over
        a wall lower than itself, e.g. a net); robots and ground bodies never pass a wall."""
        self.wall_heights.append(height)
        self._walls.append(geometry.rect_edges(start, end, thickness))
        self._wall_frames.append(geometry.box_frame(start, end, thickness))
        self._seg_cache = {}
        self._add_wall(np.asarray(start, float), np.asarray(end, float), thickness)
        return len(self._walls) - 1

    def add_barrier(self, start, end, thickness: float = 0.1) -> int:
        """A removable static wall (a door). Present until ``set_barrier(id, False)``."""
        self._barriers.append(geometry.rect_edges(start, end, thickness))
        self._barrier_frames.append(geometry.box_frame(start, end, thickness))
        self._barrier_present.append(True)
        self._seg_cache = {}
        self._add_barrier(len(self._barriers) - 1, np.asarray(start, float),
                          np.asarray(end, float), thickness)
        return len(self._barriers) - 1

    def set_barrier(self, barrier_id: int, present: bool) -> None:
        if self._barrier_present[barrier_id] == bool(present):
            return
        self._barrier_present[barrier_id] = bool(present)
        self._set_barrier(barrier_id, bool(present))

    def barrier_present(self, barrier_id: int) -> bool:
        return self._barrier_present[barrier_id]

    def add_body(self, spec: BodySpec, position, angle: float = 0.0) -> int:
        if spec.shape not in geometry.SHAPES:
            raise ValueError(f"unknown shape {spec.shape!r}; valid shapes: {', '.join(geometry.SHAPES)}")
        self.body_specs.append(spec)
        self._body_cache = None
        self._add_body(len(self.body_specs) - 1, spec, np.asarray(position, float), float(angle))
        return len(self.body_specs) - 1

    def add_zone(self, name: str, center, radius: float | None = None, half_extents=None) -> Zone:
        """A sensing area on the floor (button, goal, nest); it has no physics."""
        if (radius is None) == (half_extents is None):
            raise ValueError("a zone has either a radius or half_extents")
        z = Zone(name, np.asarray(center, float), radius,
                 None if half_extents is None else np.asarray(half_extents, float))
        self.zones[name] = z
        return z

    def in_zone(self, name: str, points) -> np.ndarray:
        return self.zones[name].contains(points)

    # ---- engine hooks (subclasses) --------------------------------------
    @abc.abstractmethod
    def _add_robots(self, spec: RobotSpec, positions: np.ndarray, headings: np.ndarray) -> None: ...

    @abc.abstractmethod
    def _add_wall(self, start: np.ndarray, end: np.ndarray, thickness: float) -> None: ...

    @abc.abstractmethod
    def _add_barrier(self, barrier_id: int, start: np.ndarray, end: np.ndarray, thickness: float) -> None: ...

    @abc.abstractmethod
    def _set_barrier(self, barrier_id: int, present: bool) -> None: ...

    @abc.abstractmethod
    def _add_body(self, body_id: int, spec: BodySpec, position: np.ndarray, angle: float) -> None: ...

    def set_robot_commands(self, forward, lateral, turn) -> None:
        """Desired velocities in each robot's frame: forward and lateral (m/s), turn (rad/s).

        Arrays of length n_robots; values are clipped to the robot's limits (the
        planar speed to ``max_speed``, keeping its direction; the turn rate to
        ``max_turn_rate``). A differential-drive robot ignores ``lateral``.
        """
        f = np.asarray(forward, float).reshape(-1)
        lat = np.asarray(lateral, float).reshape(-1)
        self._set_robot_commands(*self._clip_commands(f, lat, np.asarray(turn, float).reshape(-1)))

    def _clip_commands(self, f, lat, turn):
        """:meth:`set_robot_commands`'s limits, on arrays of any leading shape."""
        spec = self.robot_spec
        lat = np.zeros_like(f) if spec.drive == "differential" else lat
        speed = np.hypot(f, lat)
        scale = np.where(speed > spec.max_speed, spec.max_speed / np.maximum(speed, 1e-12), 1.0)
        return f * scale, lat * scale, np.minimum(np.maximum(turn, -spec.max_turn_rate), spec.max_turn_rate)

    @abc.abstractmethod
    def _set_robot_commands(self, forward: np.ndarray, lateral: np.ndarray, turn: np.ndarray) -> None:
        """The engine step behind :meth:`set_robot_commands`: the same commands, already
        clipped, as float arrays of length n_robots (``lateral`` zero for differential drive)."""

    @abc.abstractmethod
    def step(self) -> None:
        """Advance the world by ``dt`` seconds (in ``config.substeps`` physics steps)."""

    @abc.abstractmethod
    def robot_positions(self) -> np.ndarray:
        """(n_robots, 2) positions."""

    @abc.abstractmethod
    def robot_headings(self) -> np.ndarray:
        """(n_robots,) headings, radians."""

    @abc.abstractmethod
    def robot_velocities(self) -> np.ndarray:
        """(n_robots, 2) world-frame velocities."""

    @abc.abstractmethod
    def body_positions(self) -> np.ndarray:
        """(n_bodies, 2)."""

    @abc.abstractmethod
    def body_angles(self) -> np.ndarray:
        """(n_bodies,)."""

    @abc.abstractmethod
    def body_velocities(self) -> np.ndarray:
        """(n_bodies, 2)."""

    @abc.abstractmethod
    def set_robot_poses(self, positions, headings=None) -> None:
        """Place robots at once (resets, tests, conformance checks); their velocities become zero."""

    def robot_body_contacts(self) -> np.ndarray:
        """(n_robots, n_bodies) bool: touching at the end of the last step.

        One definition for every backend: a robot touches a body when their planar
        outlines overlap or lie at most ``CONTACT_TOLERANCE`` apart (:meth:`robot_body_gaps`
        ``<= CONTACT_TOLERANCE``). It is computed here from the state the backend reports,
        not from an engine's contact list, whose thresholds differ (Chipmunk reports a pair
        only once the shapes overlap, Bullet from its contact margin on), so a robot exactly
        touching a body counts as contact on every backend.
        """
        return self.robot_body_gaps() <= CONTACT_TOLERANCE

    def robot_body_gaps(self) -> np.ndarray:
        """(n_robots, n_bodies) planar distance from each robot's disc to each body's outline,
        m; negative where they overlap (by how much, along the closest outline point)."""
        n, nb = self.n_robots, len(self.body_specs)
        if not n or not nb:
            return np.zeros((n, nb))
        rp = self.robot_positions()
        r = self.robot_spec.radius
        g = self._bodies_geometry()
        gaps = np.full((n, nb), np.inf)
        bpos = self.body_positions()
        if len(g["disc_ids"]):
            d = np.linalg.norm(rp[:, None, :] - bpos[g["disc_ids"]][None], axis=-1)
            gaps[:, g["disc_ids"]] = d - r - g["disc_r"][None]
        if len(g["edge_body"]):
            edges, eb = self.body_edges(bpos, self.body_angles())
            a, e = edges[:, 0], edges[:, 1] - edges[:, 0]                      # (e, 2)
            rel = rp[:, None, :] - a[None]                                     # (n, e, 2)
            t = np.clip(np.einsum("nek,ek->ne", rel, e) / np.einsum("ek,ek->e", e, e), 0.0, 1.0)
            dist = np.linalg.norm(rel - t[..., None] * e[None], axis=-1)      # (n, e)
            # Inside or not by the even-odd rule (a ray toward +x), so a concave outline
            # (a pentagram) is judged right; a body's edges are contiguous in ``eb``.
            y, y1, y2 = rp[:, None, 1], a[None, :, 1], a[None, :, 1] + e[None, :, 1]
            with np.errstate(divide="ignore", invalid="ignore"):
                cross = ((y1 > y) != (y2 > y)) & (
                    rp[:, None, 0] < a[None, :, 0] + e[None, :, 0] * (y - y1) / (y2 - y1))
            starts = np.flatnonzero(np.r_[True, eb[1:] != eb[:-1]])
            near = np.minimum.reduceat(dist, starts, axis=1)
            inside = np.add.reduceat(cross.astype(int), starts, axis=1) % 2 == 1
            gaps[:, eb[starts]] = np.where(inside, -near, near) - r
        return gaps

    @abc.abstractmethod
    def ray_cast_engine(self, origins, angles, max_range: float, exclude_robot=None):
        """The engine's own ray queries; the reference that :meth:`ray_cast` is tested against.

        Same arguments and results as :meth:`ray_cast`.
        """

    # ---- the vertical axis (feature "vertical" and "ball") ----------------
    def require(self, *features: str) -> None:
        """Raise UnsupportedFeature unless this backend offers every named feature."""
        missing = [f for f in features if f not in self.features]
        if missing:
            have = ", ".join(sorted(self.features)) or "none"
            raise UnsupportedFeature(
                f"backend {self.name!r} does not offer {', '.join(missing)} "
                f"({'; '.join(FEATURES.get(f, f) for f in missing)}); it offers: {have}")

    def set_gravity(self, g: float = 9.81, robots: float | None = None) -> None:
        """Switch on the vertical axis with gravity ``g`` (m/s², pulling toward -z) on the
        ball, and ``robots`` on jumping robots (None: ``g`` too). Two values let a scene float
        its ball while robots jump as on Earth, as game engines do (volleyball's docstring)."""
        self.require("vertical")
        for value in (g, g if robots is None else robots):
            if not value > 0:
                raise ValueError(f"gravity is a positive acceleration toward -z (m/s²), not {value!r}")
        self._gravity = float(g)
        self._robot_gravity = float(g if robots is None else robots)
        self._set_gravity(self._gravity)

    _gravity: float | None = None
    """Set by ``set_gravity``: the ball's g; None while the vertical axis is off."""
    _robot_gravity: float | None = None
    """Set by ``set_gravity``: the g of jumping robots."""
    _ball = None
    """A backend's ball (whatever its ``_add_ball`` stores here); see :meth:`_the_ball`."""

    def robot_heights(self) -> np.ndarray:
        """(n_robots,) height of each robot's base above the floor (0 when standing)."""
        if "vertical" not in self.features or self._gravity is None:
            return np.zeros(self.n_robots)
        return self._robot_heights()

    def robot_jump(self, mask, speed: float) -> None:
        """Robots in boolean ``mask`` that stand on the floor leave it at ``speed`` m/s upward
        (a jump of height speed² / 2g, g the robots' gravity). Airborne robots ignore it."""
        self.require("vertical")
        if self._gravity is None:
            raise RuntimeError(f"backend {self.name!r}: robots cannot jump while gravity is off; "
                               "call set_gravity(g) first")
        mask = np.asarray(mask, bool).reshape(-1)
        if mask.shape != (self.n_robots,):
            raise ValueError(f"robot_jump needs a mask of {self.n_robots} robots, not {mask.shape[0]}")
        if not speed >= 0:
            raise ValueError(f"jump speed must be >= 0 m/s, not {speed!r}")
        self._robot_jump(mask, float(speed))

    def add_ball(self, radius: float, mass: float, restitution: float, position, velocity) -> None:
        """One ball (3D position and velocity); it bounces on the floor, walls and robots."""
        self.require("ball")
        if self._ball is not None:
            raise RuntimeError("a world holds one ball; move it with set_ball_state")
        if not (radius > 0 and mass > 0):
            raise ValueError(f"ball radius and mass must be positive, not {radius!r} and {mass!r}")
        if not 0.0 <= restitution <= 1.0:
            raise ValueError(f"ball restitution must lie in [0, 1], not {restitution!r}")
        self._add_ball(float(radius), float(mass), float(restitution),
                       vec3(position, "position"), vec3(velocity, "velocity"))

    # The engine steps behind the methods above; arguments already checked.
    def _set_gravity(self, g: float) -> None:
        """``self._gravity`` is already ``g``; a backend that reads it as it steps needs no more."""

    def _robot_heights(self) -> np.ndarray:
        raise NotImplementedError

    def _robot_jump(self, mask: np.ndarray, speed: float) -> None:
        raise NotImplementedError

    def _add_ball(self, radius: float, mass: float, restitution: float,
                  position: np.ndarray, velocity: np.ndarray) -> None:
        raise NotImplementedError

    def ball_boxes(self):
        """Walls and present barriers as the ball meets them: (box table, top height of each
        box), None without any. Same boxes, same order as the ray casts; a wall's top is its
        ``height`` (None: unbounded), a present barrier is unbounded."""
        key = ("ball",) + tuple(self._barrier_present)
        if key not in self._seg_cache:
            table, cls, ids = self._box_table()[:3]
            top = np.array([self.wall_heights[i] if c == HIT_WALL and self.wall_heights[i] is not None
                            else np.inf for c, i in zip(cls.tolist(), ids.tolist())], float)
            self._seg_cache[key] = (table, top) if len(top) else None
        return self._seg_cache[key]

    def ball_neighbours(self, position, velocity, radius: float, g: float, g_robots: float,
                        robot_z, robot_vz):
        """What a ball at ``position`` moving at ``velocity`` may reach during the next step:
        (walls or None, robot speed bound or None). ``walls`` is :meth:`ball_boxes` where a
        box lies within the ball's reach over the step; the bound is the fastest a robot
        (planar and vertical, ``robot_z``/``robot_vz`` its base heights and speeds) may move
        relative to the floor, where a robot cylinder lies within reach. (None, None): the
        ball flies free of walls and robots for the whole step (bodies are not checked).

        One vectorised distance test per step: a ball in open air costs one ballistic
        update per substep.
        """
        dt = self.dt
        velocity = np.asarray(velocity, float)
        travel = math.sqrt(float(velocity @ velocity)) * dt + 0.5 * g * dt * dt + 1e-6  # = its norm, to the bit
        walls = self.ball_boxes()
        if walls is not None and ballistic.box_gaps(walls, position)[-1].min() > (radius + travel) ** 2:
            walls = None
        if not self.n_robots:
            return walls, None
        spec = self.robot_spec
        vel = self.robot_velocities()
        robot_speed = (float(np.sqrt(np.einsum("nk,nk->n", vel, vel).max())) + spec.max_speed
                       + float(np.abs(robot_vz).max()) + g_robots * dt)
        gaps = ballistic.cylinder_gaps(self.robot_positions(), robot_z, spec.radius, spec.height, position)[-1]
        if gaps.min() > (radius + travel + robot_speed * dt) ** 2:
            robot_speed = None
        return walls, robot_speed

    def _the_ball(self):
        """The backend's ball (``_ball``), or an error saying why there is none."""
        self.require("ball")
        if self._ball is None:
            raise RuntimeError(f"backend {self.name!r}: this world has no ball; call add_ball first")
        return self._ball

    def ball_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The ball's position (3,) and velocity (3,)."""
        self.require("ball")
        raise NotImplementedError

    def set_ball_state(self, position, velocity) -> None:
        """Move the ball (teleport): a 3D position and velocity."""
        ball = self._the_ball()
        self._set_ball_state(ball, vec3(position, "position"), vec3(velocity, "velocity"))

    def _set_ball_state(self, ball, position: np.ndarray, velocity: np.ndarray) -> None:
        raise NotImplementedError

    def ball_robot_contacts(self) -> np.ndarray:
        """(n_robots,) bool: which robots touched the ball during the last step."""
        self.require("ball")
        raise NotImplementedError

    def ball_floor_contact(self) -> bool:
        """True when the ball touched the floor during the last step."""
        self.require("ball")
        raise NotImplementedError

    # ---- shared, vectorised queries -------------------------------------
    def robot_states(self):
        """Positions, headings and velocities in one call (backends may batch it)."""
        return self.robot_positions(), self.robot_headings(), self.robot_velocities()

    def _bodies_geometry(self):
        """Cached local geometry of the movable bodies: discs and polygon edges."""
        if self._body_cache is None:
            disc_ids, disc_r, edge_local, edge_body = [], [], [], []
            for i, spec in enumerate(self.body_specs):
                v = geometry.outline(spec.shape, spec.size)
                if v is None:
                    disc_ids.append(i)
                    disc_r.append(spec.size / 2)
                else:
                    edge_local.append(np.stack([v, np.roll(v, -1, axis=0)], axis=1))
                    edge_body.extend([i] * len(v))
            self._body_cache = dict(
                body_top=np.array([b.height for b in self.body_specs], float),
                disc_ids=np.array(disc_ids, int), disc_r=np.array(disc_r, float),
                edge_local=np.concatenate(edge_local) if edge_local else np.zeros((0, 2, 2)),
                edge_body=np.array(edge_body, int))
        return self._body_cache

    def body_edges(self, positions=None, angles=None):
        """World-frame edges (e, 2, 2) of polygon bodies and the body id of each."""
        g = self._bodies_geometry()
        if len(g["edge_body"]) == 0:
            return np.zeros((0, 2, 2)), g["edge_body"]
        pos = self.body_positions() if positions is None else positions
        ang = self.body_angles() if angles is None else angles
        eb = g["edge_body"]
        return geometry.transform(g["edge_local"], pos[eb], ang[eb]), eb

    def _box_table(self, present: tuple[bool, ...] | None = None):
        """Walls and present barriers as oriented boxes: (box table, class, id, top height);
        ``present`` overrides which barriers count as present (default: as they are)."""
        key = tuple(self._barrier_present) if present is None else tuple(present)
        cached = self._seg_cache.get(key)
        if cached is None:
            frames, cls, ids, tops = [], [], [], []
            for i, f in enumerate(self._wall_frames):
                frames.append(f), cls.append(HIT_WALL), ids.append(i)
                tops.append(np.inf if self.wall_heights[i] is None else self.wall_heights[i])
            for i, there in enumerate(key):
                if there:
                    frames.append(self._barrier_frames[i]), cls.append(HIT_BARRIER), ids.append(i)
                    tops.append(np.inf)
            if frames:
                table = geometry.box_table(np.array([f[0] for f in frames]),
                                           np.array([f[1] for f in frames]),
                                           np.array([f[2] for f in frames]))
            else:
                table = geometry.box_table(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)))
            cached = (table, np.array(cls, int), np.array(ids, int), np.array(tops, float))
            self._seg_cache[key] = cached
        return cached

    def _circle_table(self):
        """Robots, then disc bodies, as circles: (radii, class, id, top height), cached."""
        g = self._bodies_geometry()
        if "circles" not in g:
            r = self.robot_spec.radius if self.n_robots else 0.0
            h = self.robot_spec.height if self.n_robots else 0.0
            g["circles"] = (np.concatenate([np.full(self.n_robots, r), g["disc_r"]]),
                            np.concatenate([np.full(self.n_robots, HIT_ROBOT),
                                            np.full(len(g["disc_ids"]), HIT_BODY)]).astype(int),
                            np.concatenate([np.arange(self.n_robots), g["disc_ids"]]).astype(int),
                            np.concatenate([np.full(self.n_robots, h), g["body_top"][g["disc_ids"]]]))
        return g["circles"]

    def ray_shapes(self, robot_positions=None):
        """What the ray casts test, as shapes in world coordinates, in ray_hits' group order:
        ``{"boxes": (box table, class, id, top), "edges": (edges (e, 2, 2), class, body id, top),
        "circles": (centers (c, 2), radii, class, id, top)}``; robots are the first circles.
        ``robot_positions`` overrides the robots' positions (default: as they are)."""
        if self.body_specs:
            bpos, bang = self.body_positions(), self.body_angles()
        else:
            bpos = bang = None
        g = self._bodies_geometry()
        if len(g["edge_body"]):
            edges, eb = self.body_edges(bpos, bang)
        else:
            edges, eb = np.zeros((0, 2, 2)), g["edge_body"]
        radii, c_cls, c_ids, c_top = self._circle_table()
        rp = self.robot_positions() if robot_positions is None else robot_positions
        centers = np.concatenate([rp.reshape(-1, 2), bpos[g["disc_ids"]]]) if len(g["disc_ids"]) else rp
        return {"boxes": self._box_table(),
                "edges": (edges, np.full(len(eb), HIT_BODY), eb, g["body_top"][eb]),
                "circles": (np.asarray(centers, float).reshape(-1, 2), radii, c_cls, c_ids, c_top)}

    def ray_hits(self, o: np.ndarray, d: np.ndarray, exclude_robot=None, robot_positions=None):
        """Every ray against every shape group, without reducing: a list of
        ``(t (m, k), hit class (k,), hit id (k,), top height (k,))``, one per group
        (walls and doors, polygon bodies, discs). ``d`` holds unit directions.
        :meth:`ray_cast` keeps the nearest hit; the camera keeps several layers.
        """
        m = len(o)
        rows = np.arange(m)
        shapes = self.ray_shapes(robot_positions)
        groups = []
        table, b_cls, b_ids, b_top = shapes["boxes"]
        if len(b_cls):
            groups.append((geometry.ray_boxes(o, d, table), b_cls, b_ids, b_top))
        edges, e_cls, eb, e_top = shapes["edges"]
        if len(eb):
            t = geometry.ray_segments(o, d, edges[:, 0], edges[:, 1])
            # Outlines run counter-clockwise, so an edge's outward normal is (e_y, -e_x).
            # A ray whose first edge is an exit started inside the body: it reads 0,
            # as an engine's query does.
            j = np.argmin(t, axis=1)
            e = edges[j, 1] - edges[j, 0]
            exiting = ((d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0]) > 0) & np.isfinite(t[rows, j])
            t[rows[exiting], j[exiting]] = 0.0
            groups.append((t, e_cls, eb, e_top))
        centers, radii, c_cls, c_ids, c_top = shapes["circles"]
        if len(radii):
            t = geometry.ray_circles(o, d, centers, radii)
            if exclude_robot is not None and self.n_robots:
                ex = np.asarray(exclude_robot).reshape(-1)
                sel = ex >= 0
                t[rows[sel], ex[sel]] = np.inf
            groups.append((t, c_cls, c_ids, c_top))
        return groups

    def ray_cast(self, origins, angles, max_range: float, exclude_robot=None,
                 robot_positions=None):
        """Cast m rays at once. Returns (distance (m,), hit class (m,), hit index (m,)).

        ``origins`` (m, 2), ``angles`` (m,) world-frame directions. A ray that
        hits nothing within ``max_range`` reads ``max_range``, class HIT_NONE,
        index -1. ``exclude_robot`` (m,) names a robot each ray ignores (its
        own body), -1 for none. Hit index is the robot, body, wall or barrier id.
        A few batched intersection tests (boxes, polygon edges, circles), no loop over rays.
        """
        o = np.asarray(origins, float).reshape(-1, 2)
        ang = np.asarray(angles, float).reshape(-1)
        d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        m = len(o)
        rows = np.arange(m)
        best = np.full(m, float(max_range))
        cls = np.full(m, HIT_NONE)
        idx = np.full(m, -1)
        for t, t_cls, t_ids, _ in self.ray_hits(o, d, exclude_robot, robot_positions):
            j = np.argmin(t, axis=1)
            tj = t[rows, j]
            hit = tj < best
            best = np.where(hit, tj, best)
            cls = np.where(hit, t_cls[j], cls)
            idx = np.where(hit, t_ids[j], idx)
        return best, cls, idx

    @property
    def geometric_ray_cast(self) -> bool:
        """Whether this world casts rays with the shared geometry (:meth:`World.ray_cast`),
        not with an engine's own (pybullet's ``rayTestBatch``): then its rays can be swept
        with other worlds' (:func:`ray_cast_worlds`) or by compiled kernels."""
        return type(self).ray_cast is World.ray_cast

    def same_layout(self, other: World) -> bool:
        """True when ``other`` has this world's robots, bodies, walls and barriers (where they
        are may differ): then :func:`ray_cast_worlds` sweeps both in one set of array calls."""
        return (type(other) is type(self) and other.n_robots == self.n_robots
                and other.robot_spec == self.robot_spec and other.body_specs == self.body_specs
                and len(other._wall_frames) == len(self._wall_frames)
                and len(other._barrier_frames) == len(self._barrier_frames))

    def robot_cameras(self, camera=None, labels: bool = False):
        """Egocentric images of every robot in one call: (n, H, W, 3) uint8.

        ``camera`` is a :class:`harness.sim.camera.CameraSpec` (default 128×128, 90°).
        With ``labels=True`` also returns the (n, H, W) int8 label image (see
        harness.sim.camera.LABELS), from which rewards count food or nest pixels.
        The default is the backend-free ray-cast renderer; backends with the
        feature ``camera_native`` may offer their engine's renderer as an option.
        """
        camera = camera or CameraSpec()
        if camera.renderer == "native":
            self.require("camera_native")  # a backend that offers it overrides this method
        if camera.renderer == "compiled":
            from harness.sim.compiled import render_compiled

            return render_compiled(self, camera, labels)
        return render_raycast(self, camera, labels)

    # ---- drawing ----------------------------------------------------------
    def render_top(self, px_per_m: float = 40.0, colours: dict | None = None) -> np.ndarray:
        """A top view as an (H, W, 3) uint8 image, y up. Zones, walls, bodies, robots."""
        return draw_top(self, px_per_m, colours or {})


def vec3(value, what: str) -> np.ndarray:
    """A 3-vector (a ball's position or velocity), or a ValueError naming ``what``.

    Always a fresh array: a backend may keep it as its own state, and the caller's
    array must never move with the world."""
    a = np.array(value, dtype=float, copy=True).reshape(-1)
    if a.shape != (3,):
        raise ValueError(f"ball {what} must have 3 components (x, y, z), not {a.shape[0]}")
    return a


def ray_origins(positions: np.ndarray, headings: np.ndarray, n_rays: int, spread: float, radius: float):
    """Origins on each robot's rim and world angles for n_rays per robot, ``spread`` apart,
    the first straight ahead. Returns origins (n*k, 2), angles (n*k,), owner (n*k,)."""
    n = len(positions)
    rel = np.arange(n_rays) * spread
    ang = (headings[:, None] + rel[None, :]).reshape(-1)
    owner = np.repeat(np.arange(n), n_rays)
    o = positions[owner] + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return o, ang, owner


def ray_cast_worlds(worlds, origins, angles, max_range: float, exclude_robot=None,
                    robot_positions=None):
    """:meth:`World.ray_cast` for N worlds at once: one sensor sweep over all of them.

    ``origins`` (N, m, 2) and ``angles`` (N, m), m rays per world; ``exclude_robot``
    (m,), the same in every world (each robot's own rays skip its own disc);
    ``robot_positions`` (N, n, 2) or None. Returns distance, hit class and hit index,
    each (N, m), world ``i``'s rows exactly what ``worlds[i].ray_cast`` gives: every
    intersection test runs over a leading world axis (batched matrix products), with
    the barriers a world has removed masked out rather than dropped. Worlds that do not
    sweep together (:func:`sweeps_together`: different layouts, or a backend with its own
    ray cast, as pybullet's engine queries) are cast one world at a time.
    """
    first = worlds[0]
    o = np.asarray(origins, float).reshape(len(worlds), -1, 2)
    ang = np.asarray(angles, float).reshape(len(worlds), -1)
    if not sweeps_together(worlds):  # one world: its own, leaner
        rp = [None] * len(worlds) if robot_positions is None else robot_positions
        out = [w.ray_cast(o[i], ang[i], max_range, exclude_robot, rp[i]) for i, w in enumerate(worlds)]
        return tuple(np.stack(x) for x in zip(*out))
    n_w, m = ang.shape
    d = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    rows = np.arange(m)
    w_at, r_at = np.arange(n_w)[:, None], rows[None, :]    # (world, ray) index grids
    best = np.full((n_w, m), float(max_range))
    cls = np.full((n_w, m), HIT_NONE)
    idx = np.full((n_w, m), -1)

    def keep(t, t_cls, t_ids):
        nonlocal best, cls, idx
        j = np.argmin(t, axis=-1)
        tj = t[w_at, r_at, j]
        hit = tj < best
        best = np.where(hit, tj, best)
        cls = np.where(hit, t_cls[j], cls)
        idx = np.where(hit, t_ids[j], idx)

    shapes = ray_shapes_worlds(worlds, robot_positions)
    # Walls and every barrier (the same boxes in every world of one layout), removed ones
    # masked: a box that is not there is never the nearest.
    stacked, b_cls, b_ids, absent = shapes["boxes"]
    if len(b_cls):
        t = geometry.ray_boxes(o, d, stacked)
        if absent.any():
            t = np.where(absent[:, None, :], np.inf, t)
        keep(t, b_cls, b_ids)
    edges, e_cls, eb = shapes["edges"]
    if len(eb):
        t = geometry.ray_segments(o, d, edges[:, :, 0], edges[:, :, 1])
        j = np.argmin(t, axis=-1)
        e = edges[w_at, j]                                              # (N, m, 2, 2)
        e = e[..., 1, :] - e[..., 0, :]
        tj = t[w_at, r_at, j]
        exiting = ((d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]) > 0) & np.isfinite(tj)
        w_i, r_i = np.nonzero(exiting)
        t[w_i, r_i, j[w_i, r_i]] = 0.0
        keep(t, e_cls, eb)
    centers, radii, c_cls, c_ids = shapes["circles"]
    if len(radii):
        t = geometry.ray_circles(o, d, centers, radii)
        if exclude_robot is not None and first.n_robots:
            ex = np.asarray(exclude_robot).reshape(-1)
            sel = ex >= 0
            t[:, rows[sel], ex[sel]] = np.inf
        keep(t, c_cls, c_ids)
    return best, cls, idx


def set_robot_commands_worlds(worlds, forward, lateral, turn) -> None:
    """:meth:`World.set_robot_commands` for N worlds of one layout: ``forward``, ``lateral``
    and ``turn`` are (N, n_robots); the limits are applied once for all of them."""
    first = worlds[0]
    if not all(first.same_layout(w) for w in worlds[1:]):
        for i, w in enumerate(worlds):
            w.set_robot_commands(forward[i], lateral[i], turn[i])
        return
    f, lat, w_turn = first._clip_commands(np.asarray(forward, float), np.asarray(lateral, float),
                                          np.asarray(turn, float))
    for i, w in enumerate(worlds):
        w._set_robot_commands(f[i], lat[i], w_turn[i])


def in_zone_worlds(worlds, name: str, points) -> np.ndarray:
    """:meth:`World.in_zone` for N worlds at once: ``points`` (N, k, 2) -> (N, k) bool; zone
    ``name`` of each world (the same kind, round or rectangular; centres may differ)."""
    zones = [w.zones[name] for w in worlds]
    round_ = zones[0].radius is not None
    if len(zones) == 1 or any((z.radius is not None) != round_ for z in zones):
        return np.array([z.contains(p) for z, p in zip(zones, points)])
    d = np.asarray(points, float) - np.array([z.center for z in zones])[:, None, :]
    if round_:
        r2 = np.array([z.radius ** 2 for z in zones])[:, None]
        return np.einsum("...k,...k->...", d, d) <= r2
    return np.all(np.abs(d) <= np.array([z.half_extents for z in zones])[:, None, :], axis=-1)
