"""The pybullet backend: 3D rigid bodies (Bullet, DIRECT mode, headless) that mean
the same as the planar pymunk backend, so a task keeps its thresholds.

How the interface's physics maps onto Bullet:

- World. Each world owns one ``p.connect(p.DIRECT)`` client; ``close()`` (and
  ``__del__``) disconnects it. Gravity is -9.81 along z. One ``step()`` is
  ``substeps`` calls of ``stepSimulation`` (pybullet's own ``numSubSteps`` would
  scale every motor's force limit by the count); 10 at dt = 0.1 s, 0.01 s as on
  pymunk, keeps a robot meeting a body under 1 mm deep (Bullet's usual 1/60 s
  lets it 8 mm in at 0.6 m/s). Walls and barriers are static boxes 2 m high (the wall height of the interface only matters
  to the ball, which has boxes of its own: below).
- Bodies live in the plane by construction, as robots do (below), and touch no
  floor: each is a multibody whose fixed base carries two light carriages on
  prismatic x and y joints and the body itself on a revolute z joint. Floor
  friction is pymunk's model: velocity motors toward rest on the three joints,
  the x and y motors limited to ``ground_friction`` F together (per axis
  F |u_x|, F |u_y|, u the direction the body slides in, re-aimed every
  ``motor_interval`` substeps, so a sliding body's friction is F against its
  velocity, as Coulomb's and pymunk's pivot joint; a body at rest keeps
  ``TRACTION_FLOOR`` of F across the force that holds it), the yaw motor to the
  torque (2/3) F R (uniform Coulomb friction over a disc, pymunk's gear joint),
  independent of the sliding. A body standing on the floor under gravity got
  neither: Bullet's spinning friction of the floor (1) times the body's lateral
  friction held a turning body with about 1 m times its weight (49 N m for
  key_to_door's food, 7 N m on pymunk) on top of its feet's friction, so food
  pushed off centre never turned (key_to_door's swarm jammed it where pymunk's
  turns it free), and its feet coupled turning to sliding. Bullet multiplies two
  objects' coefficients, so the body carries contact_friction: robot (1.0) -
  body = contact_friction, robot-robot 1, robot-wall 0.5, body-wall 0.5
  contact_friction, body-body contact_friction squared, all as on pymunk.
- A body's shape is its prism (cylinder, box, or convex hulls, a pentagram the
  hulls of its convex pieces) from the floor to its height. Hulls get Bullet's
  1 mm margin outside, so their outlines are inset by it; pybullet takes the
  hulls of a compound only from mesh files, written once per distinct piece to
  a folder of the process's own that is removed at exit. A body's yaw inertia is
  the planar one pymunk uses.
- Friction between two objects is the pyramid (``enableConeFriction`` 0): each
  contact's two friction directions are clamped to mu N each. Everything moves in
  the plane, so at a contact with a horizontal normal one direction is horizontal
  and the other vertical, and the vertical one moves nothing; Bullet's default cone
  clamps the two together, and its vertical row (no joint can move along it) took
  the whole mu N: robots and food slid on one another without friction.
- Robots never touch the floor (collision groups) and live in the plane by
  construction: each is a multibody whose fixed base carries light carriages on
  prismatic x and y joints and the robot's sphere on a revolute z joint. Velocity
  motors on the x and y joints drive it toward the commanded world velocity with
  force limits: motors are constraints, stiff within a physics step as pymunk's
  force-limited pivot joint is, so a blocked robot pushes with its traction and
  robots in a row add their forces. The two motors are clamped separately; the
  limits F (e² + (1 - e²) u²)^½ per axis, with u the unit direction the robot is
  driven in (its velocity error, or at its command the force it applies), give
  the full F = ``max_force`` along u and never more than F (1 + e²)^½ = 1.044 F
  (e = ``TRACTION_FLOOR`` 0.3) in any direction; u is taken again every
  ``motor_interval`` substeps, so the limit turns with the force. A
  differential-drive robot off its command (velocity error over 0.05 m/s) has
  e = 0 instead: F |u_x|, F |u_y|, F along its error, as pymunk's pivot clamps
  its force to a circle of F. With e = 0.3 a collective_transport robot dragged
  along moving food pushed up to 0.3 F across its error (the food went 14 % less
  far in ``test_parity_a_robot_sliding_along_moving_food``, the sliding robot
  ended 0.6 m off) and a robot driving into another 60° off their line of
  centres pushed it along instead of sliding round it. Holonomic robots
  (key_to_door) keep e: with e = 0 they gave way sideways in the heuristic's
  jams (its full-variant episodes, seeds 0-5, grew from 1700 to 3030 steps,
  pymunk's 1710); the sideways pushes of key_to_door's robots agree with e
  (``test_parity_a_robot_pushing_another_sideways``). A differential robot's
  command has no lateral part, so its drive cancels sideways motion. Headings
  follow the commanded turn rate exactly (integrated here); the sphere turns at that rate too (its yaw joint is set to the heading
  and the rate every step, and its moment, ``YAW_INERTIA``, is so large that no
  contact changes it: pymunk's robots have an infinite moment and turn at the
  commanded rate), so a turning robot's rim rubs against what it touches, with
  the friction that comes with it, as on pymunk (a robot turning in place while
  another pushes it gives way as there; with a sphere that did not turn it held).
- Robots are spheres of the robot's radius centred at that height: their section
  at sensor height is exactly the robot's disc, sphere contacts are analytic, and
  rays cost a sixth of what Bullet's cylinders cost (its convex casts iterate).
- Barriers open by moving 10 m below the floor, where nothing collides with them
  and no ray reaches them, and close by moving back (no shape is rebuilt).
- Rays: ``ray_cast`` is one ``rayTestBatch`` for all rays, at the robot radius
  above the floor. A ray ignores its own robot by starting inside or on it
  (Bullet does not report a shape a ray starts in). Bullet walks its broadphase
  along the whole ray, so in a crowded world (more than ``ray_bound_above``
  objects) the shared numpy geometry (``World.ray_cast``) first says where each
  ray's first hit lies, Bullet is asked about the ray up to 2 cm past it, and
  about the rest only where it saw nothing there: a third less time with 36
  robots, and every result is still Bullet's own first hit along the ray.
  ``ray_cast_engine`` casts the same segments one ``rayTest`` at a time, so the
  two agree exactly (the shared tests hold them to 1e-6).
  tests/test_pybullet_backend compares both with the numpy geometry: walls and
  doors (boxes) agree to 1e-9; robots, cylinders and hulls, whose casts Bullet
  iterates, to 0.1 mm typically and 1 cm at grazing incidence.
- Contacts: ``robot_body_contacts`` is the interface's one definition (outlines
  overlapping or at most ``CONTACT_TOLERANCE`` apart, World.robot_body_contacts).
- The vertical axis (features "vertical" and "ball"), in 3D. Bullet's gravity stays
  -9.81 for the bodies' friction; ``set_gravity(g, robots)`` sets the g of the ball
  and of jumping robots (``robots``, default g).
  Robots are built planar (the two joints above: tasks that never set gravity run
  exactly as before); ``set_gravity`` rebuilds them in place, at their position and
  velocity, with a third prismatic z joint whose link carries the robot's mass and
  a cylinder of RobotSpec's radius and height from its base up, which collides with
  the ball only (collision groups). The planar sphere stays on the y carriage at
  floor level, so robots meet robots, walls, bodies and rays in the plane whatever
  their height, as on pymunk (a jumping robot passes over nothing and nothing low
  stops it either). The z joint is a velocity motor (force 1e6 N) whose target is,
  each substep, the exact constant-gravity flight z += vz h - g h²/2, vz -= g h, so
  a jump at speed v peaks at v²/2g whatever dt is; on reaching z <= 0 the joint is
  reset to 0 and held. ``robot_jump`` gives standing robots vz = speed;
  ``robot_heights`` is that z (0 standing).
- The ball is a rigid sphere (mass, radius, restitution e, no friction of any kind,
  no damping) that collides with the robots' cylinders, a floor of its own and a box
  of its own per wall (from the floor to ``wall_heights[i]``, None: 50 m) and per
  door (50 m, moved away with the door); bodies too (they bounce it dead). Walls for
  robots stay 2 m and the robots' spheres never leave the floor, so robots never
  pass a wall however low it is for the ball. Bullet multiplies the two objects'
  restitutions, so the ball's floor, boxes and cylinders have restitution 1 and e
  is the bounce. The ball's gravity is g (none before ``set_gravity``): an upward
  force m (9.81 - g) each substep. A world with a ball turns off Bullet's Baumgarte
  position correction (contactERP 0, global): it would turn the ball's penetration
  in a substep into bounce (e 0.8 would bounce as 0.88 at dt 0.05 s); contacts are
  then kept apart by velocity only. ``ball_robot_contacts``/``ball_floor_contact``
  read the ball's contact points after every substep (touching, or pushed with a
  positive normal force: Bullet's speculative contacts bounce a ball that is still
  a little above the surface) and OR them over the step.
- No "camera_native": Bullet's TinyRenderer draws visual shapes, and this
  backend builds collision shapes only.
- State is read once per step and cached: one ``getJointStates`` per robot
  (position, velocity and motor force), a pose per body, a body's velocity only
  when asked.
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import math
import os
import shutil
import tempfile
from dataclasses import dataclass

import numpy as np

from harness.config import Range, option
from harness.hookspecs import hookimpl
from harness.sim import geometry
from harness.sim.ballistic import cylinder_gaps, fly_ball
from harness.sim.hits import HIT_BARRIER, HIT_BODY, HIT_NONE, HIT_ROBOT, HIT_WALL
from harness.sim.physics import BackendConfig, BodySpec, RobotSpec, World


def _import_pybullet():
    """``import pybullet``, without the "pybullet build time: ..." line that its C code
    prints when the module loads (to stdout in some builds, to stderr in others, such as
    the 3.2.7 wheel), so that ``harness list`` and a JSON leaderboard print only what
    they mean to. Python's ``sys.stdout``/``sys.stderr`` never see that line: file
    descriptors 1 and 2 themselves point at /dev/null during the import, and C's stdio
    buffers are flushed before they are put back (to a pipe, stdout is buffered). An
    import error is an exception, raised once the descriptors are back."""
    import ctypes
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # a descriptor is closed: nothing to keep clean
        import pybullet
        return pybullet
    quiet = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(quiet, 1)
        os.dup2(quiet, 2)
        import pybullet
        try:
            ctypes.CDLL(None).fflush(None)
        except (OSError, AttributeError):  # no C library to ask (not on Linux or macOS)
            pass
    finally:
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(quiet)
    return pybullet


p = _import_pybullet()

G = 9.81
ROBOT_FRICTION = 1.0
WALL_FRICTION = 0.5
WALL_HEIGHT = 2.0
BARRIER_AWAY = -10.0       # z of an opened barrier's centre
HULL_MARGIN = 0.001        # pybullet's collision margin around convex hulls
CONTACT_GAP = 1e-3         # the ball's contact points closer than this count as touching
ROBOT_CONTACT_ERP = 0.8    # share of a robot contact's penetration removed per substep
ROBOT_CONTACT_STIFFNESS = 1e9   # N/m: with the damping that gives ROBOT_CONTACT_ERP, a hard contact
SLIDING = 0.02             # m/s: a body this fast slides, and its floor friction opposes its velocity
CARRIAGE_MASS = 1e-3       # a robot's x carriage, per kg of robot
TRACTION_FLOOR = 0.3       # e: the share of its traction each axis keeps in any drive direction
RAY_SLACK = 0.02           # m past the shared geometry's first hit that Bullet is asked about
_JOINTS = [0, 1]           # a robot's x and y joints
_DRIVE = [0, 1, 2]         # its x, y and yaw joints (the yaw link is the robot's sphere)
_ROBOT_LINK = 2
_Z_JOINT = 3               # a vertical robot's z joint: its link carries the ball-only cylinder
YAW_INERTIA = 1e9          # kg m^2: a robot's moment about z (pymunk's infinite one: contacts never turn it)
_YAW_JOINT = 2
Z_FORCE = 1e6              # N: the z motor's force limit (robots move vertically as commanded)
BALL_WALL_TOP = 50.0       # m: the ball's box of a wall of unbounded height (or a present door)
# Collision groups. A ray hits an object when the object's group is in the ray's
# mask and the object's mask has bit 1 (the ray's own group), so _RAY is in the
# mask of everything rays see and in no object's group.
_RAY, _WALL, _BARRIER, _ROBOT, _BODY = 1, 2, 4, 8, 16
_BODY_JOINTS = [0, 1, 2]   # a body's x and y joints and its yaw joint, whose link is the body
_BODY_LINK = 2
# The ball's own world (module docstring): it collides with these and bodies only.
_BALL, _ROBOT_TOP, _BALL_STATIC = 1 << 28, 1 << 29, 1 << 30
_RAY_MASK = _WALL | _BARRIER | _ROBOT | _BODY


@dataclass
class PybulletConfig(BackendConfig):
    """pybullet options (``--set backend.KEY=VALUE``)."""

    substeps: int = option(10, "Physics steps per world step (10 at dt = 0.1 s: 0.01 s, as on pymunk; at "
                           "Bullet's usual 1/60 s a robot meeting a body at 0.6 m/s runs 8 mm into it).",
                           domain="at_least_one")
    solver_iterations: int = option(20, "Constraint-solver iterations per physics step (fewer let static "
                                    "friction creep).", domain="at_least_one")
    motor_interval: int = option(2, "Substeps between updates of the robots' traction limits (their "
                                 "direction follows the force; 1: every substep, the most exact).",
                                 domain="at_least_one")
    ray_bound_above: int = option(32, "Bound rays by the shared geometry first in worlds of more objects "
                                  "(robots, bodies, walls, doors) than this; -1: never, 0: always.",
                                  domain=Range(-1))


class PybulletWorld(World):
    name = "pybullet"
    description = "3D rigid bodies (Bullet via pybullet, headless); planar bodies and robots on motor-driven joints"
    Config = PybulletConfig
    features = frozenset({"3d", "vertical", "ball"})

    def __init__(self, bounds, dt: float, config: PybulletConfig | None = None):
        super().__init__(bounds, dt, config)
        self._cid = cid = p.connect(p.DIRECT)
        p.setGravity(0, 0, -G, physicsClientId=cid)
        self._substeps = int(self.config.substeps)
        p.setPhysicsEngineParameter(fixedTimeStep=self.dt / self._substeps,
                                    numSolverIterations=int(self.config.solver_iterations),
                                    deterministicOverlappingPairs=1, enableFileCaching=0, enableConeFriction=0,
                                    physicsClientId=cid)
        call = functools.partial
        self._step_sim = call(p.stepSimulation, physicsClientId=cid)
        self._get_joints = call(p.getJointStates, physicsClientId=cid)
        self._get_pose = call(p.getBasePositionAndOrientation, physicsClientId=cid)
        self._get_vel = call(p.getBaseVelocity, physicsClientId=cid)
        self._robot_ids: list[int] = []
        self._body_ids: list[int] = []
        self._barrier_ids: list[int] = []
        self._barrier_poses: list[tuple] = []
        self._shapes: dict[tuple, int] = {}
        self._hit_of_uid: dict[int, tuple[int, int]] = {}
        self._hit_table: tuple[np.ndarray, np.ndarray] | None = None
        self._robot_state: dict | None = None
        self._body_state: dict | None = None
        self._body_limits: list[tuple[float, float]] = []   # (floor friction F, torque) per body
        self._heading = np.zeros(0)
        self._v_cmd = np.zeros((0, 2))
        self._w_cmd = np.zeros(0)
        # The vertical axis: off (None) until set_gravity; robots are rebuilt with a z joint then.
        self._gravity: float | None = None
        self._robot_gravity: float | None = None   # jumping robots' g (set_gravity)
        self._vertical = False
        self._z = np.zeros(0)
        self._vz = np.zeros(0)
        self._robot_of_uid: dict[int, int] = {}
        self._ball: dict | None = None
        self._ball_walls: list[int] = []
        self._ball_barriers: list[int] = []

    # ---- lifetime ---------------------------------------------------------
    def close(self) -> None:
        """Disconnect the physics client; the world is unusable afterwards."""
        if getattr(self, "_cid", None) is not None:
            try:
                p.disconnect(physicsClientId=self._cid)
            except p.error:  # already gone (interpreter shutdown)
                pass
            self._cid = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may be gone already
            pass

    # ---- building -------------------------------------------------------
    def _shape(self, key, make):
        sid = self._shapes.get(key)
        if sid is None:
            sid = self._shapes[key] = make()
        return sid

    def _register(self, uid, hit_class, index):
        self._hit_of_uid[uid] = (hit_class, index)
        self._hit_table = None

    def _add_robots(self, spec: RobotSpec, positions, headings):
        for body in self.body_specs:
            self._check_visible(body, spec)
        self._vertical = self._gravity is not None
        for i, q in enumerate(positions.tolist()):
            self._robot_ids.append(self._build_robot(i, q))
        self._z = np.zeros(self.n_robots)
        self._vz = np.zeros(self.n_robots)
        self._heading = headings.copy()
        self._v_cmd = np.zeros((self.n_robots, 2))
        self._w_cmd = np.zeros(self.n_robots)
        self._robot_state = None
        self._apply_motors()

    def _build_robot(self, i, q, velocity=(0.0, 0.0)):
        """Robot i's multibody at planar position q (module docstring): x and y carriages, and,
        once the vertical axis is on, a z link carrying the cylinder only the ball sees."""
        spec, cid = self.robot_spec, self._cid
        m, r = spec.mass, spec.radius
        shape = self._shape(("robot", r), lambda: p.createCollisionShape(
            p.GEOM_SPHERE, radius=r, physicsClientId=cid))
        n = 4 if self._vertical else 3
        masses, shapes = [CARRIAGE_MASS * m, CARRIAGE_MASS * m, m], [-1, -1, shape]
        types = [p.JOINT_PRISMATIC, p.JOINT_PRISMATIC, p.JOINT_REVOLUTE]
        axes = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
        if self._vertical:
            h = spec.height
            top = self._shape(("robot_top", r, h), lambda: p.createCollisionShape(
                p.GEOM_CYLINDER, radius=r, height=h, collisionFramePosition=[0, 0, h / 2 - r],
                physicsClientId=cid))
            masses[2] = CARRIAGE_MASS * m        # the robot's mass rides on its z link
            masses.append(m)
            shapes.append(top)
            types.append(p.JOINT_PRISMATIC)
            axes.append([0, 0, 1])
        links = dict(linkMasses=masses, linkCollisionShapeIndices=shapes,
                     linkVisualShapeIndices=[-1] * n, linkPositions=[[0, 0, 0]] * n,
                     linkOrientations=[[0, 0, 0, 1]] * n, linkInertialFramePositions=[[0, 0, 0]] * n,
                     linkInertialFrameOrientations=[[0, 0, 0, 1]] * n, linkParentIndices=list(range(n)),
                     linkJointTypes=types, linkJointAxis=axes)
        uid = p.createMultiBody(0, -1, -1, [0.0, 0.0, r], [0, 0, 0, 1], physicsClientId=cid, **links)
        p.changeDynamics(uid, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=cid)
        for link in _DRIVE:
            p.changeDynamics(uid, link, jointDamping=0.0, lateralFriction=ROBOT_FRICTION, restitution=0.0,
                             rollingFriction=0.0, spinningFriction=0.0,
                             physicsClientId=cid)
        # The robot's contacts (robots, walls, doors, bodies) remove ROBOT_CONTACT_ERP of their
        # penetration per substep, so bodies stay under a millimetre apart (Bullet's global
        # ERP 0.2 lets a robot run 7 mm into another). Only the robot's sphere: the floor's
        # contacts with bodies keep 0.2, which holds a pushed body against creeping.
        hk = self.dt / self._substeps * ROBOT_CONTACT_STIFFNESS
        p.changeDynamics(uid, _ROBOT_LINK, contactStiffness=ROBOT_CONTACT_STIFFNESS,
                         contactDamping=hk * (1.0 - ROBOT_CONTACT_ERP) / ROBOT_CONTACT_ERP, physicsClientId=cid)
        p.setCollisionFilterGroupMask(uid, _ROBOT_LINK, _ROBOT, _RAY | _WALL | _BARRIER | _ROBOT | _BODY,
                                      physicsClientId=cid)
        # The sphere turns at the commanded rate (step), so its rim moves against what it touches
        # as a turning robot's does (and pymunk's, whose robots turn at that rate); its moment is
        # so large that no contact changes the rate.
        p.changeDynamics(uid, _ROBOT_LINK, localInertiaDiagonal=[YAW_INERTIA] * 3, physicsClientId=cid)
        p.resetJointStatesMultiDof(uid, _JOINTS, [[q[0]], [q[1]]], targetVelocities=[[velocity[0]], [velocity[1]]],
                                   physicsClientId=cid)
        if self._vertical:
            p.changeDynamics(uid, _Z_JOINT, jointDamping=0.0, lateralFriction=0.0, restitution=1.0,
                             rollingFriction=0.0, spinningFriction=0.0, physicsClientId=cid)
            p.setCollisionFilterGroupMask(uid, _Z_JOINT, _ROBOT_TOP, _BALL, physicsClientId=cid)
            p.setJointMotorControl2(uid, _Z_JOINT, p.VELOCITY_CONTROL, targetVelocity=0.0, force=Z_FORCE,
                                    physicsClientId=cid)
        self._register(uid, HIT_ROBOT, i)
        self._robot_of_uid[uid] = i
        return uid

    def _static_box(self, start, end, thickness, group):
        (cx, cy), axis, half = geometry.box_frame(start, end, thickness)
        shape = self._shape(("box", float(half[0]), float(half[1])), lambda: p.createCollisionShape(
            p.GEOM_BOX, halfExtents=[half[0], half[1], WALL_HEIGHT / 2], physicsClientId=self._cid))
        pose = ([float(cx), float(cy), WALL_HEIGHT / 2],
                p.getQuaternionFromEuler([0, 0, math.atan2(axis[1], axis[0])]))
        uid = p.createMultiBody(0, shape, -1, *pose, physicsClientId=self._cid)
        p.changeDynamics(uid, -1, lateralFriction=WALL_FRICTION, restitution=0.0, physicsClientId=self._cid)
        p.setCollisionFilterGroupMask(uid, -1, group, _RAY | _ROBOT | _BODY, physicsClientId=self._cid)
        return uid, pose

    def _ball_box(self, frame, top):
        """The ball's box of a wall or door: from the floor to ``top``, restitution 1 (the
        ball's own restitution is then the bounce, module docstring)."""
        (cx, cy), axis, half = frame
        cid = self._cid
        shape = self._shape(("ballbox", float(half[0]), float(half[1]), float(top)), lambda: p.createCollisionShape(
            p.GEOM_BOX, halfExtents=[half[0], half[1], top / 2], physicsClientId=cid))
        uid = p.createMultiBody(0, shape, -1, [float(cx), float(cy), top / 2],
                                p.getQuaternionFromEuler([0, 0, math.atan2(axis[1], axis[0])]), physicsClientId=cid)
        p.changeDynamics(uid, -1, lateralFriction=0.0, restitution=1.0, rollingFriction=0.0,
                         spinningFriction=0.0, physicsClientId=cid)
        p.setCollisionFilterGroupMask(uid, -1, _BALL_STATIC, _BALL, physicsClientId=cid)
        return uid

    def _add_ball_wall(self, i):
        top = self.wall_heights[i]
        self._ball_walls.append(self._ball_box(self._wall_frames[i], BALL_WALL_TOP if top is None else float(top)))

    def _add_ball_barrier(self, i):
        self._ball_barriers.append(self._ball_box(self._barrier_frames[i], BALL_WALL_TOP))
        if not self._barrier_present[i]:
            self._move_ball_barrier(i, False)

    def _move_ball_barrier(self, i, present):
        uid = self._ball_barriers[i]
        (x, y, _), orn = self._get_pose(uid)
        z = BALL_WALL_TOP / 2 if present else BARRIER_AWAY - BALL_WALL_TOP
        p.resetBasePositionAndOrientation(uid, [x, y, z], orn, physicsClientId=self._cid)

    def _add_wall(self, start, end, thickness):
        uid, _ = self._static_box(start, end, thickness, _WALL)
        self._register(uid, HIT_WALL, len(self._walls) - 1)
        if self._ball is not None:
            self._add_ball_wall(len(self._walls) - 1)

    def _add_barrier(self, barrier_id, start, end, thickness):
        uid, pose = self._static_box(start, end, thickness, _BARRIER)
        self._barrier_ids.append(uid)
        self._barrier_poses.append(pose)
        self._register(uid, HIT_BARRIER, barrier_id)
        if self._ball is not None:
            self._add_ball_barrier(barrier_id)

    def _set_barrier(self, barrier_id, present):
        (x, y, z), orn = self._barrier_poses[barrier_id]
        p.resetBasePositionAndOrientation(self._barrier_ids[barrier_id], [x, y, z if present else BARRIER_AWAY],
                                          orn, physicsClientId=self._cid)
        if self._ball is not None:
            self._move_ball_barrier(barrier_id, present)

    def _body_shape(self, spec: BodySpec) -> int:
        """The body's prism (module docstring), centred on its link's frame."""
        h = spec.height
        types, kw = [], dict(radii=[], lengths=[], halfExtents=[], fileNames=[], collisionFramePositions=[])

        def child(kind, radius=0.0, length=0.0, half=(0.0, 0.0, 0.0), file="", at=(0.0, 0.0, 0.0)):
            types.append(kind)
            for key, value in zip(kw, (radius, length, list(half), file, list(at))):
                kw[key].append(value)

        r = spec.size / 2
        if spec.shape == "disc":
            child(p.GEOM_CYLINDER, radius=r, length=h)
        elif spec.shape == "box":
            child(p.GEOM_BOX, half=(r, r, h / 2))
        else:
            for piece in geometry.convex_pieces(spec.shape, spec.size):
                # pybullet builds a hull from vertices only as a lone shape; in a compound
                # each hull comes from a mesh file.
                child(p.GEOM_MESH, file=_mesh_file(_obj_prism(
                    _inset(piece, HULL_MARGIN), -h / 2 + HULL_MARGIN, h / 2 - HULL_MARGIN)))
        return p.createCollisionShapeArray(types, physicsClientId=self._cid, **kw)

    @staticmethod
    def _check_visible(body: BodySpec, robot: RobotSpec):
        if body.height <= robot.radius:
            raise ValueError(f"backend 'pybullet' senses at the robot radius ({robot.radius} m) above "
                             f"the floor; a body {body.height} m high would be invisible")

    def _add_body(self, body_id, spec: BodySpec, position, angle):
        if self.n_robots:
            self._check_visible(spec, self.robot_spec)
        cid = self._cid
        shape = self._shape(("body", spec.shape, spec.size, spec.height), lambda: self._body_shape(spec))
        m = spec.mass
        links = dict(linkMasses=[CARRIAGE_MASS * m, CARRIAGE_MASS * m, m], linkCollisionShapeIndices=[-1, -1, shape],
                     linkVisualShapeIndices=[-1] * 3, linkPositions=[[0, 0, 0]] * 3,
                     linkOrientations=[[0, 0, 0, 1]] * 3, linkInertialFramePositions=[[0, 0, 0]] * 3,
                     linkInertialFrameOrientations=[[0, 0, 0, 1]] * 3, linkParentIndices=[0, 1, 2],
                     linkJointTypes=[p.JOINT_PRISMATIC, p.JOINT_PRISMATIC, p.JOINT_REVOLUTE],
                     linkJointAxis=[[1, 0, 0], [0, 1, 0], [0, 0, 1]])
        uid = p.createMultiBody(0, -1, -1, [0.0, 0.0, spec.height / 2], [0, 0, 0, 1], physicsClientId=cid, **links)
        p.changeDynamics(uid, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=cid)
        for link in _BODY_JOINTS:
            p.changeDynamics(uid, link, jointDamping=0.0, physicsClientId=cid)
        # Bullet multiplies two objects' coefficients: robots (1) and walls (0.5) get contact_friction
        # times theirs, another body contact_friction squared, all as on pymunk.
        p.changeDynamics(uid, _BODY_LINK, lateralFriction=spec.contact_friction, restitution=0.0,
                         rollingFriction=0.0, spinningFriction=0.0, localInertiaDiagonal=[1.0, 1.0, _yaw_inertia(spec)],
                         physicsClientId=cid)
        p.setCollisionFilterGroupMask(uid, _BODY_LINK, _BODY, _RAY | _WALL | _BARRIER | _ROBOT | _BODY | _BALL,
                                      physicsClientId=cid)
        p.resetJointStatesMultiDof(uid, _BODY_JOINTS, [[float(position[0])], [float(position[1])], [float(angle)]],
                                   targetVelocities=[[0.0]] * 3, physicsClientId=cid)
        # Floor friction: velocity motors toward rest, limited to the friction force and torque
        # (pymunk's pivot and gear joints; torque of uniform Coulomb friction over a disc, (2/3) F R).
        self._body_limits.append((float(spec.ground_friction), float(spec.ground_friction * spec.size / 3.0)))
        self._body_ids.append(uid)
        self._register(uid, HIT_BODY, body_id)
        self._body_state = None
        self._apply_body_friction()

    # ---- control and stepping ---------------------------------------------
    def _set_robot_commands(self, f, lat, w):
        c, s = np.cos(self._heading), np.sin(self._heading)
        # Held in the world frame until the next command, as pymunk's control bodies.
        self._v_cmd = np.stack([c * f - s * lat, s * f + c * lat], axis=1)
        self._w_cmd = w

    def _apply_motors(self):
        """Set each robot's two velocity motors: targets and force limits (module docstring)."""
        st = self._robot_states_full()
        # u: the velocity error where there is one, else the force the robot applies.
        err = self._v_cmd - st["vel"]
        off = np.hypot(err[:, 0], err[:, 1]) > 0.05
        u = np.where(off[:, None], err, st["force"])
        norm = np.hypot(u[:, 0], u[:, 1])
        u = np.where((norm > 1e-9)[:, None], u / np.maximum(norm, 1e-12)[:, None], math.sqrt(0.5))
        # A differential robot off its command: pymunk's circle, F along the error (module docstring).
        circle = off & (self.robot_spec.drive == "differential")
        floor = np.where(circle, 0.0, TRACTION_FLOOR)[:, None]
        limits = self.robot_spec.max_force * np.sqrt(floor ** 2 + (1 - floor ** 2) * u * u)
        motor, cid, mode = p.setJointMotorControlArray, self._cid, p.VELOCITY_CONTROL
        for uid, (vx, vy), (fx, fy), w in zip(self._robot_ids, self._v_cmd.tolist(), limits.tolist(),
                                              self._w_cmd.tolist()):
            motor(uid, _DRIVE, mode, targetVelocities=[vx, vy, w], forces=[fx, fy, 0.0], physicsClientId=cid)

    def _apply_body_friction(self):
        """Set each body's floor friction: its x and y motors' limits (module docstring) and
        its yaw motor's, all toward rest."""
        if not self._body_ids:
            return
        st = self._body_states_full()
        # u: opposite the velocity of a sliding body (Coulomb: the friction opposes the slip);
        # at rest, the direction of the friction force now, with TRACTION_FLOOR held across it.
        vel, force = st["vel"], st["force"]
        sliding = np.hypot(vel[:, 0], vel[:, 1]) > SLIDING
        u = np.where(sliding[:, None], vel, force)
        norm = np.hypot(u[:, 0], u[:, 1])
        u = np.where((norm > 1e-9)[:, None], u / np.maximum(norm, 1e-12)[:, None], math.sqrt(0.5))
        floor = np.where(sliding, 0.0, TRACTION_FLOOR)[:, None]
        limits = np.sqrt(floor ** 2 + (1 - floor ** 2) * u * u)
        motor, cid, mode = p.setJointMotorControlArray, self._cid, p.VELOCITY_CONTROL
        for uid, lim, (f, torque) in zip(self._body_ids, limits.tolist(), self._body_limits):
            motor(uid, _BODY_JOINTS, mode, targetVelocities=[0.0, 0.0, 0.0],
                  forces=[f * lim[0], f * lim[1], torque], physicsClientId=cid)

    def _drive(self, k: int):
        """Before substep k: every ``motor_interval`` substeps, the motors' limits from the
        robots' state now (module docstring), so the traction's direction follows the force
        as it turns (set once a step, a robot held still against a push at 30° gave way 5x
        further than on pymunk)."""
        if k % self.config.motor_interval == 0:
            if self.n_robots:
                self._robot_state = None
                self._apply_motors()
            if self._body_ids:
                self._body_state = None
                self._apply_body_friction()

    def step(self):
        for uid, h, w in zip(self._robot_ids, self._heading.tolist(), self._w_cmd.tolist()):
            p.resetJointState(uid, _YAW_JOINT, h, w, physicsClientId=self._cid)
        if self._ball is None and not self._airborne().any():
            for k in range(self._substeps):
                self._drive(k)
                self._step_sim()
        else:
            self._step_vertical()
        self._heading = self._heading + self._w_cmd * self.dt
        self.time += self.dt
        self._robot_state = None
        self._body_state = None

    def _airborne(self):
        return (self._z > 0.0) | (self._vz != 0.0)

    def _step_vertical(self):
        """The substeps with robots in the air or a ball (module docstring): z motors follow
        the exact free flight, the ball's gravity is set to g, contacts are ORed."""
        h, cid = self.dt / self._substeps, self._cid
        g = self._robot_gravity or 0.0      # the z motors' free flight; the ball's g is its lift
        ball = self._ball
        floor_hit, robot_hit = False, np.zeros(self.n_robots, bool)
        free = ball is not None and self._ball_flies_free()
        if free:   # the analytic ballistic phase: Bullet's ball is put where the flight ends
            bp, bv = self.ball_state()
            g_ball, r, e = self._gravity or 0.0, ball["radius"], ball["restitution"]
        for k in range(self._substeps):
            self._drive(k)
            air = np.flatnonzero(self._airborne())
            for i in air.tolist():
                z, vz = self._z[i], self._vz[i]
                z1, vz1 = z + vz * h - 0.5 * g * h * h, vz - g * h
                if z1 <= 0.0:            # lands within this substep
                    z1, vz1 = 0.0, 0.0
                p.setJointMotorControl2(self._robot_ids[i], _Z_JOINT, p.VELOCITY_CONTROL,
                                        targetVelocity=(z1 - z) / h, force=Z_FORCE, physicsClientId=cid)
                self._z[i], self._vz[i] = z1, vz1
            if free:
                floor_hit |= fly_ball(bp, bv, h, g_ball, r, e)
            elif ball is not None and ball["lift"]:
                pos = self._get_pose(ball["uid"])[0]
                p.applyExternalForce(ball["uid"], -1, [0.0, 0.0, ball["lift"]], pos, p.WORLD_FRAME,
                                     physicsClientId=cid)
            self._step_sim()
            landed = [i for i in air.tolist() if self._z[i] == 0.0]
            for i in landed:             # on the floor again: held there
                p.resetJointState(self._robot_ids[i], _Z_JOINT, 0.0, 0.0, physicsClientId=cid)
                p.setJointMotorControl2(self._robot_ids[i], _Z_JOINT, p.VELOCITY_CONTROL, targetVelocity=0.0,
                                        force=Z_FORCE, physicsClientId=cid)
            if ball is not None and not free:
                for c in p.getContactPoints(bodyA=ball["uid"], physicsClientId=cid):
                    if c[8] >= CONTACT_GAP and c[9] <= 0.0:   # neither touching nor pushed
                        continue
                    if c[2] == ball["floor"]:
                        floor_hit = True
                    else:
                        i = self._robot_of_uid.get(c[2])
                        if i is not None and c[4] == _Z_JOINT:
                            robot_hit[i] = True
        if free:
            self._set_ball_state(ball, bp, bv)
        if ball is not None:
            ball["floor_contact"], ball["robot_contacts"] = floor_hit, robot_hit

    def _ball_flies_free(self) -> bool:
        """Whether the ball can reach nothing but the floor during this step: no wall or
        door (World.ball_neighbours), no robot cylinder, no body (bounded by the upright
        cylinder round its outline, moving at most at its present speed plus 1 m/s)."""
        ball = self._ball
        pos, vel = self.ball_state()
        g = self._gravity or 0.0
        walls, robots = self.ball_neighbours(pos, vel, ball["radius"], g, self._robot_gravity or 0.0,
                                             self._z, self._vz)
        if walls is not None or robots is not None:
            return False
        if self._body_ids:
            reach = ball["radius"] + (float(np.linalg.norm(vel)) + g * self.dt) * self.dt + 1e-6
            speed = float(np.abs(self.body_velocities()).max()) + 1.0
            gaps = cylinder_gaps(self.body_positions(), np.zeros(len(self._body_ids)), self._body_reach(),
                                 np.array([b.height for b in self.body_specs]), pos)[-1]
            if gaps.min() <= (reach + speed * self.dt) ** 2:
                return False
        return True

    def _body_reach(self) -> np.ndarray:
        """(n_bodies,) radius of the circle round each body's outline."""
        out = []
        for spec in self.body_specs:
            v = geometry.outline(spec.shape, spec.size)
            out.append(spec.size / 2 if v is None else float(np.linalg.norm(v, axis=1).max()))
        return np.array(out)

    # ---- the vertical axis ---------------------------------------------------
    def _set_gravity(self, g: float) -> None:
        if self._ball is not None:
            self._ball["lift"] = self._ball["mass"] * (G - self._gravity)
        if not self._vertical and self.n_robots:
            # Rebuild the robots with their z joints where they are, moving as they move.
            st = self._robot_states_full()
            self._vertical = True
            for i, uid in enumerate(self._robot_ids):
                p.removeBody(uid, physicsClientId=self._cid)
                del self._hit_of_uid[uid], self._robot_of_uid[uid]
                self._hit_table = None
                self._robot_ids[i] = self._build_robot(i, st["pos"][i].tolist(), st["vel"][i].tolist())
            self._robot_state = None
            self._apply_motors()
        self._vertical = True

    def _robot_heights(self):
        return self._z.copy()

    def _robot_jump(self, mask, speed):
        standing = mask & ~self._airborne()
        self._vz[standing] = speed

    def _add_ball(self, radius, mass, restitution, position, velocity):
        cid = self._cid
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=float(radius), physicsClientId=cid)
        uid = p.createMultiBody(mass, shape, -1, position.tolist(),
                                useMaximalCoordinates=True, physicsClientId=cid)
        p.changeDynamics(uid, -1, restitution=float(restitution), lateralFriction=0.0, rollingFriction=0.0,
                         spinningFriction=0.0, linearDamping=0.0, angularDamping=0.0,
                         activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING, physicsClientId=cid)
        p.setCollisionFilterGroupMask(uid, -1, _BALL, _ROBOT_TOP | _BALL_STATIC | _BODY, physicsClientId=cid)
        p.resetBaseVelocity(uid, velocity.tolist(), [0, 0, 0], physicsClientId=cid)
        # The ball's floor: restitution 1, so the ball's own restitution is the bounce.
        x0, y0, x1, y1 = self.bounds
        half = [(x1 - x0) / 2 + 50.0, (y1 - y0) / 2 + 50.0, 0.5]
        fshape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        floor = p.createMultiBody(0, fshape, -1, [(x0 + x1) / 2, (y0 + y1) / 2, -0.5], physicsClientId=cid)
        p.changeDynamics(floor, -1, lateralFriction=0.0, restitution=1.0, rollingFriction=0.0,
                         spinningFriction=0.0, physicsClientId=cid)
        p.setCollisionFilterGroupMask(floor, -1, _BALL_STATIC, _BALL, physicsClientId=cid)
        # No Baumgarte position correction: it would turn the ball's penetration into bounce.
        # (Robots' own contacts keep theirs: their contact stiffness, _build_robot.)
        p.setPhysicsEngineParameter(contactERP=0.0, physicsClientId=cid)
        g = 0.0 if self._gravity is None else self._gravity
        self._ball = dict(uid=uid, floor=floor, mass=float(mass), radius=float(radius), restitution=float(restitution),
                          lift=float(mass) * (G - g), floor_contact=False,
                          robot_contacts=np.zeros(self.n_robots, bool))
        for i in range(len(self._walls)):
            self._add_ball_wall(i)
        for i in range(len(self._barriers)):
            self._add_ball_barrier(i)

    def ball_state(self):
        uid = self._the_ball()["uid"]
        pos = np.array(self._get_pose(uid)[0], float)
        vel = np.array(self._get_vel(uid)[0], float)
        return pos, vel

    def _set_ball_state(self, ball, position, velocity) -> None:
        uid = ball["uid"]
        p.resetBasePositionAndOrientation(uid, position.tolist(), [0, 0, 0, 1], physicsClientId=self._cid)
        p.resetBaseVelocity(uid, velocity.tolist(), [0, 0, 0], physicsClientId=self._cid)

    def ball_robot_contacts(self):
        contacts = self._the_ball()["robot_contacts"]
        if len(contacts) != self.n_robots:
            return np.zeros(self.n_robots, bool)
        return contacts.copy()

    def ball_floor_contact(self) -> bool:
        return bool(self._the_ball()["floor_contact"])

    # ---- state --------------------------------------------------------------
    def _robot_states_full(self):
        """Positions, velocities and motor forces of all robots: one call per robot."""
        st = self._robot_state
        if st is None:
            get = self._get_joints
            j = np.array([[s[:2] + (s[3],) for s in get(uid, _JOINTS)] for uid in self._robot_ids],
                         float).reshape(-1, 2, 3)
            st = self._robot_state = dict(pos=j[:, :, 0], vel=j[:, :, 1], force=j[:, :, 2])
        return st

    def robot_positions(self):
        return self._robot_states_full()["pos"]

    def robot_headings(self):
        return self._heading

    def robot_velocities(self):
        return self._robot_states_full()["vel"]

    def robot_elevations(self):
        """(n_robots,) height of each robot's centre above the floor (the robot radius, always)."""
        return np.array([p.getLinkState(uid, _ROBOT_LINK, physicsClientId=self._cid)[0][2]
                         for uid in self._robot_ids], float) + self.robot_heights()

    def _body_states_full(self):
        """Positions, yaws, velocities and friction forces of all bodies: one call per body."""
        st = self._body_state
        if st is None:
            get = self._get_joints
            j = np.array([[s[:2] + (s[3],) for s in get(uid, _BODY_JOINTS)] for uid in self._body_ids],
                         float).reshape(-1, 3, 3)
            st = self._body_state = dict(pos=j[:, :2, 0], ang=j[:, 2, 0], vel=j[:, :2, 1], force=j[:, :2, 2])
        return st

    def body_positions(self):
        return self._body_states_full()["pos"]

    def body_angles(self):
        return self._body_states_full()["ang"]

    def body_elevations(self):
        """(n_bodies,) height of each body's centre above the floor (half its height: bodies stay
        on the floor by construction)."""
        return np.array([b.height / 2 for b in self.body_specs], float)

    def body_tilts(self):
        """(n_bodies,) angle between each body's axis and the vertical, radians (0: bodies turn
        about the vertical only)."""
        return np.zeros(len(self._body_ids))

    def body_velocities(self):
        return self._body_states_full()["vel"]

    def set_robot_poses(self, positions, headings=None):
        positions = np.asarray(positions, float).reshape(-1, 2)
        if headings is not None:
            self._heading = np.asarray(headings, float).reshape(-1).copy()
        for uid, q in zip(self._robot_ids, positions.tolist()):
            p.resetJointStatesMultiDof(uid, _JOINTS, [[q[0]], [q[1]]], targetVelocities=[[0.0], [0.0]],
                                       physicsClientId=self._cid)
            if self._vertical:       # placing a robot puts it on the floor
                p.resetJointState(uid, _Z_JOINT, 0.0, 0.0, physicsClientId=self._cid)
                p.setJointMotorControl2(uid, _Z_JOINT, p.VELOCITY_CONTROL, targetVelocity=0.0, force=Z_FORCE,
                                        physicsClientId=self._cid)
        self._z[:] = 0.0
        self._vz[:] = 0.0
        self._robot_state = None

    # ---- rays -------------------------------------------------------------------
    def _hits(self):
        """Lookup arrays from pybullet body id + 1 (so -1, nothing, is 0) to hit class and index."""
        if self._hit_table is None:
            size = max(self._hit_of_uid, default=-1) + 2
            cls, idx = np.full(size, HIT_NONE), np.full(size, -1)
            for uid, (c, i) in self._hit_of_uid.items():
                cls[uid + 1], idx[uid + 1] = c, i
            self._hit_table = (cls, idx)
        return self._hit_table

    def _cast(self, cast, origins, angles, max_range, exclude_robot, bounded=None):
        """Cast rays in segments with ``cast(starts, ends)`` (a Bullet query) and keep each
        ray's first hit (module docstring)."""
        o = np.asarray(origins, float).reshape(-1, 2)
        ang = np.asarray(angles, float).reshape(-1)
        m, max_range = len(o), float(max_range)
        d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        z = self.robot_spec.radius if self.n_robots else 0.1
        dist, cls, idx = np.full(m, max_range), np.full(m, HIT_NONE), np.full(m, -1)
        ex = np.full(m, -1)
        if exclude_robot is not None and self.n_robots:
            ex = np.asarray(exclude_robot).reshape(-1)
        t0 = np.zeros(m)
        if bounded is None:
            above = int(self.config.ray_bound_above)
            bounded = above >= 0 and len(self._hit_of_uid) > above
        if bounded:
            t1 = np.minimum(World.ray_cast(self, o, ang, max_range, exclude_robot)[0] + RAY_SLACK, max_range)
        else:
            t1 = np.full(m, max_range)
        cls_of, idx_of = self._hits()
        todo = np.arange(m)
        while len(todo):
            ends = np.empty((2, len(todo), 3))
            ends[0, :, :2] = o[todo] + t0[todo, None] * d[todo]
            ends[1, :, :2] = o[todo] + t1[todo, None] * d[todo]
            ends[:, :, 2] = z
            uid, _, frac, _, _ = zip(*cast(*ends.tolist()))
            uid, frac = np.array(uid), np.array(frac)
            c, i = cls_of[uid + 1], idx_of[uid + 1]
            t_hit = t0[todo] + frac * (t1[todo] - t0[todo])
            # A ray that runs into its own robot (it started outside it) goes on from
            # where it leaves the robot's disc.
            own = (c == HIT_ROBOT) & (i == ex[todo])
            hit = (uid >= 0) & ~own
            dist[todo[hit]], cls[todo[hit]], idx[todo[hit]] = t_hit[hit], c[hit], i[hit]
            if own.any():
                k = todo[own]
                rel = o[k] - self.robot_positions()[ex[k]]
                b = np.einsum("ik,ik->i", rel, d[k])
                cc = np.einsum("ik,ik->i", rel, rel) - self.robot_spec.radius ** 2
                t0[k] = np.maximum(-b + np.sqrt(np.maximum(b * b - cc, 0.0)), t_hit[own]) + 1e-9
                t1[k] = max_range
            more = (uid < 0) & (t1[todo] < max_range)
            t0[todo[more]], t1[todo[more]] = t1[todo[more]], max_range
            todo = todo[own | more]
            todo = todo[t0[todo] < max_range]
        return dist, cls, idx

    def ray_cast(self, origins, angles, max_range: float, exclude_robot=None, robot_positions=None):
        """One ``rayTestBatch`` for all rays (a second one for the few that need the rest of
        their range); arguments and results as :meth:`World.ray_cast`. ``robot_positions``
        is not needed: the engine knows where its robots are."""
        cid = self._cid

        def cast(start, end):
            return p.rayTestBatch(start, end, collisionFilterMask=_RAY_MASK, physicsClientId=cid)

        return self._cast(cast, origins, angles, max_range, exclude_robot)

    def ray_cast_engine(self, origins, angles, max_range, exclude_robot=None, bounded=None):
        """The same segments, one ``rayTest`` each. ``bounded`` True or False overrides
        ``config.ray_bound_above``: False asks Bullet about every ray's whole range at once."""
        cid = self._cid

        def cast(start, end):
            return [p.rayTest(a, b, collisionFilterMask=_RAY_MASK, physicsClientId=cid)[0]
                    for a, b in zip(start, end)]

        return self._cast(cast, origins, angles, max_range, exclude_robot, bounded)


def _inset(v: np.ndarray, d: float) -> np.ndarray:
    """A convex counter-clockwise polygon with every edge moved inward by d."""
    e = np.roll(v, -1, axis=0) - v
    n = np.stack([-e[:, 1], e[:, 0]], axis=1) / np.linalg.norm(e, axis=1, keepdims=True)  # inward
    n_prev = np.roll(n, 1, axis=0)
    return v + d * (n + n_prev) / (1.0 + np.einsum("ik,ik->i", n, n_prev))[:, None]


_MESH_DIR: list[str] = []


def _mesh_file(text: str) -> str:
    """A mesh file with this content in the process's own temporary folder (removed at
    exit). pybullet reads it again for every body built from the shape, so it stays."""
    if not _MESH_DIR:
        _MESH_DIR.append(tempfile.mkdtemp(prefix="harness_pybullet_"))
        atexit.register(shutil.rmtree, _MESH_DIR[0], True)
    path = os.path.join(_MESH_DIR[0], hashlib.sha1(text.encode()).hexdigest() + ".obj")
    if not os.path.exists(path):
        with open(path, "w") as f:
            f.write(text)
    return path


def _obj_prism(v: np.ndarray, z0: float, z1: float) -> str:
    """Wavefront OBJ text of the closed prism over polygon v from z0 to z1."""
    n = len(v)
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for z in (z0, z1) for x, y in v]
    lines.append("f " + " ".join(str(1 + i) for i in reversed(range(n))))
    lines.append("f " + " ".join(str(1 + n + i) for i in range(n)))
    lines += [f"f {1 + i} {1 + (i + 1) % n} {1 + n + (i + 1) % n} {1 + n + i}" for i in range(n)]
    return "\n".join(lines) + "\n"


def _yaw_inertia(spec: BodySpec) -> float:
    """Moment of inertia about z as pymunk computes it (mass spread by area over the pieces)."""
    pieces = geometry.convex_pieces(spec.shape, spec.size)
    if not pieces:
        return 0.5 * spec.mass * (spec.size / 2) ** 2
    total = geometry.area(spec.shape, spec.size)
    moment = 0.0
    for v in pieces:
        a, b = np.roll(v, -1, axis=0), v
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        dots = (b * b).sum(1) + (b * a).sum(1) + (a * a).sum(1)
        moment += spec.mass * abs(cross.sum()) / 2 / total * (cross * dots).sum() / (6.0 * cross.sum())
    return float(moment)


@hookimpl
def harness_register(registry):
    registry.add_backend(PybulletWorld)
