"""What the pybullet backend promises beyond the shared physics tests: its rays are
Bullet's own and agree with the shared numpy geometry, robots and bodies stay on the
floor and upright, differential robots do not slide sideways, traction is the same in
every direction, and each world gives its physics client back."""

import gc
import math
import os

import numpy as np
import pytest

pybullet = pytest.importorskip("pybullet")

from harness.sim import geometry  # noqa: E402
from harness.sim.hits import HIT_BARRIER, HIT_BODY, HIT_NONE, HIT_ROBOT, HIT_WALL  # noqa: E402
from harness.sim.physics import BodySpec, RobotSpec, World, ray_origins  # noqa: E402
from plugins.backends.pybullet_backend import PybulletWorld, _mesh_file as mesh_file  # noqa: E402

R, F = 0.15, 10.0
ROBOT = RobotSpec(radius=R, mass=1.0, max_speed=1.0, max_turn_rate=2.0, max_force=F)
FOOD = dict(size=0.6, mass=5.0, ground_friction=35.0)


def scene(shape, seed=3):
    """Walls (one oblique), a door, 12 robots and 4 bodies of one shape, as in the conformance suite."""
    w = PybulletWorld((0, 0, 10, 5), 0.1)
    rng = np.random.default_rng(seed)
    w.add_wall((0, 0), (10, 0), 0.1)
    w.add_wall((0, 5), (10, 5), 0.1)
    w.add_wall((0, 0), (0, 5), 0.1)
    w.add_wall((7, 0.2), (8, 4.0), 0.2)
    w.add_barrier((5, 2), (5, 3), 0.1)
    w.add_robots(ROBOT, rng.uniform([0.5, 0.5], [4.5, 4.5], (12, 2)), rng.uniform(-3, 3, 12))
    for i in range(4):
        w.add_body(BodySpec(shape, **FOOD), (5.5 + 0.9 * (i % 2), 1 + i), float(rng.uniform(-3, 3)))
    return w, rng


def drive_randomly(w, rng, steps):
    n = w.n_robots
    for _ in range(steps):
        w.set_robot_commands(rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-2, 2, n))
        w.step()


@pytest.mark.parametrize("shape", geometry.SHAPES)
def test_engine_rays_agree_with_the_shared_geometry(shape):
    w, rng = scene(shape)
    seen = set()
    for _ in range(4):
        drive_randomly(w, rng, 5)
        pos, head, _ = w.robot_states()
        o, ang, owner = ray_origins(pos, head, 36, math.pi / 18, R)
        d_bt, c_bt, _ = w.ray_cast(o, ang, 6.0, exclude_robot=owner)      # one rayTestBatch
        d_np, c_np, _ = World.ray_cast(w, o, ang, 6.0, exclude_robot=owner)
        same = c_bt == c_np
        assert same.mean() > 0.98
        # Boxes (walls, doors) are exact; Bullet iterates its casts on other convex shapes
        # (robot spheres, cylinders, hulls) to about a tenth of a millimetre, a centimetre
        # at grazing incidence.
        flat = same & np.isin(c_np, [HIT_WALL, HIT_BARRIER, HIT_NONE])
        np.testing.assert_allclose(d_bt[flat], d_np[flat], atol=1e-9)
        round_ = same & np.isin(c_np, [HIT_ROBOT, HIT_BODY])
        err = np.abs(d_bt - d_np)[round_]
        assert np.median(err) < 1e-3 and np.percentile(err, 95) < 4e-3 and err.max() < 0.02
        # Segments bounded by the shared geometry (used in crowded worlds) give what one
        # whole-range query per ray gives.
        d_seg, c_seg, _ = w.ray_cast_engine(o, ang, 6.0, exclude_robot=owner, bounded=True)
        agree = c_seg == c_bt
        assert agree.mean() > 0.99
        err = np.abs(d_seg - d_bt)[agree]
        assert np.percentile(err, 95) < 2e-3 and err.max() < 0.02
        seen |= set(np.unique(c_bt).tolist())
    assert {HIT_WALL, HIT_ROBOT, HIT_BODY}.issubset(seen)
    w.close()


def test_a_ray_passing_through_its_own_robot_ignores_it():
    w = PybulletWorld((0, 0, 10, 5), 0.1)
    w.add_wall((6, 0), (6, 5), 0.1)
    w.add_robots(ROBOT, [[2.0, 2.5], [4.0, 2.5]], [0.0, 0.0])
    # From behind robot 0, through it: it sees robot 1 (whose near side is at 3.85 m).
    d, cls, idx = w.ray_cast([[1.0, 2.5]], [0.0], 5.0, exclude_robot=[0])
    assert cls[0] == HIT_ROBOT and idx[0] == 1 and abs(d[0] - 2.85) < 1e-9
    d, cls, idx = w.ray_cast([[1.0, 2.5]], [0.0], 5.0, exclude_robot=[1])
    assert cls[0] == HIT_ROBOT and idx[0] == 0 and abs(d[0] - 0.85) < 1e-9
    w.close()


def test_robots_and_bodies_stay_on_the_floor_and_upright():
    w, rng = scene("triangle")
    drive_randomly(w, rng, 100)          # 10 s of pushing each other, the walls and the food
    assert np.abs(w.robot_elevations() - R).max() < 0.01
    assert np.abs(w.body_elevations() - 0.15).max() < 0.01
    assert w.body_tilts().max() < 0.05
    w.close()


def test_pushed_body_stays_flat_while_sliding():
    w = PybulletWorld((0, 0, 10, 5), 0.1)
    pos = [[2.53 - 0.31 * (j // 2), 2.5 + (0.16 if j % 2 else -0.16)] for j in range(6)]
    w.add_robots(ROBOT, pos, np.zeros(6))
    w.add_body(BodySpec("disc", **FOOD), (3.0, 2.5))
    lowest = np.inf
    for _ in range(30):
        w.set_robot_commands(np.ones(6), np.zeros(6), np.zeros(6))
        w.step()
        lowest = min(lowest, w.body_elevations()[0])
    assert w.body_positions()[0, 0] > 4.5 and lowest > 0.145
    w.close()


def test_differential_drive_ignores_lateral_commands():
    w = PybulletWorld((0, 0, 10, 5), 0.1)
    diff = RobotSpec(radius=R, mass=1.0, max_speed=1.0, max_turn_rate=2.0, max_force=F, drive="differential")
    w.add_robots(diff, [[2.0, 1.0], [2.0, 3.0]], [0.0, math.pi / 4])
    for _ in range(10):
        w.set_robot_commands([0.0, 0.6], [1.0, 0.8], [0.0, 0.0])
        w.step()
    p = w.robot_positions()
    assert np.abs(p[0] - [2.0, 1.0]).max() < 1e-6                 # sideways only: no motion
    along = (p[1] - [2.0, 3.0]) / np.linalg.norm(p[1] - [2.0, 3.0])
    assert np.allclose(along, [math.cos(math.pi / 4), math.sin(math.pi / 4)], atol=1e-3)
    assert 0.5 < np.linalg.norm(p[1] - [2.0, 3.0]) < 0.61           # 0.6 m/s for 1 s
    w.close()


@pytest.mark.parametrize("angle", [0.0, math.pi / 4, 2.0])
def test_traction_thresholds_hold_in_every_direction(angle):
    """Three robots in a row cannot move 35 N of friction, four can, whatever the direction."""
    d = np.array([math.cos(angle), math.sin(angle)])
    moved = []
    for k in (3, 4):
        w = PybulletWorld((0, 0, 10, 10), 0.1)
        food = np.array([5.0, 5.0])
        w.add_robots(ROBOT, [food - d * (0.3 + R + 0.01 + 2 * R * j) for j in range(k)], np.full(k, angle))
        w.add_body(BodySpec("disc", **FOOD), food)
        for _ in range(40):
            w.set_robot_commands(np.ones(k), np.zeros(k), np.zeros(k))
            w.step()
        moved.append(float(np.linalg.norm(w.body_positions()[0] - food)))
        w.close()
    assert moved[0] < 0.05 and moved[1] > 1.0


def test_worlds_give_their_clients_back():
    folder = os.path.dirname(mesh_file("v 0 0 0\n"))
    ids, files = [], None
    for i in range(50):
        w = PybulletWorld((0, 0, 10, 5), 0.1)
        w.add_robots(ROBOT, [[1.0, 1.0]], [0.0])
        w.add_body(BodySpec("pentagram", **FOOD), (3.0, 2.5))   # hulls through a mesh file
        w.step()
        ids.append(w._cid)
        files = files or set(os.listdir(folder))
        if i % 2:
            w.close()
            w.close()                    # closing twice is harmless
        del w                            # the others are given back by __del__
    gc.collect()
    assert not any(pybullet.isConnected(physicsClientId=c) for c in ids)
    # All worlds share one folder of mesh files, one file per distinct piece.
    assert set(os.listdir(folder)) == files


# ---- the vertical axis (features "vertical" and "ball") -------------------------------
AGENT = RobotSpec(radius=0.5, mass=20.0, max_speed=1.5, max_turn_rate=3.0, max_force=200.0, height=1.0)


def _n_joints(w):
    return [pybullet.getNumJoints(uid, physicsClientId=w._cid) for uid in w._robot_ids]


def test_robots_get_their_z_joint_only_with_gravity_and_keep_their_place():
    w = PybulletWorld((0, 0, 20, 10), 0.05)
    w.add_wall((10, 0), (10, 10), 0.1, height=0.3)
    w.add_robots(AGENT, [[3.0, 5.0], [6.0, 5.0]], [0.0, 0.0])
    assert _n_joints(w) == [3, 3]                  # x, y, yaw: the planar robot of the tasks without gravity
    w.set_robot_commands([1.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    for _ in range(5):
        w.step()
    pos, vel = w.robot_positions().copy(), w.robot_velocities().copy()
    w.set_gravity(9.81)
    assert _n_joints(w) == [4, 4]
    assert np.allclose(w.robot_positions(), pos) and np.allclose(w.robot_velocities(), vel)
    # Rays still see the rebuilt robots, at their index.
    _, cls, idx = w.ray_cast([[1.0, 5.0]], [0.0], 10.0)
    assert cls[0] == HIT_ROBOT and idx[0] == 0
    assert np.all(w.robot_heights() == 0) and np.allclose(w.robot_elevations(), AGENT.radius)


def test_a_jumping_robot_does_not_pass_a_low_wall():
    w = PybulletWorld((0, 0, 20, 10), 0.05)
    w.add_wall((10, 0), (10, 10), 0.1, height=0.3)    # lower than the robot: the ball would pass
    w.add_robots(AGENT, [[9.0, 5.0]], [0.0])
    w.set_gravity(9.81)
    w.robot_jump(np.array([True]), math.sqrt(2 * 9.81 * 2.0))
    xs = []
    for _ in range(40):
        w.set_robot_commands([1.5], [0.0], [0.0])
        w.step()
        xs.append(w.robot_positions()[0, 0])
    assert max(xs) < 10.0 - 0.05 - AGENT.radius + 0.02
    assert w.robot_heights()[0] == 0.0


def test_ball_contacts_are_seen_in_any_substep_and_robots_are_cylinders_for_the_ball():
    w = PybulletWorld((0, 0, 20, 10), 0.1)
    w.add_robots(AGENT, [[5.0, 5.0]], [0.0])
    w.set_gravity(9.81)
    # The ball sees the robot as its 1 m cylinder (not its planar sphere): dropped 0.45 m off
    # the axis it lands on the flat top, where a sphere of radius 0.5 would be only 0.72 m high.
    w.add_ball(0.2, 0.3, 0.8, (5.45, 5.0, 2.0), (0.0, 0.0, 0.0))
    hits = []
    for _ in range(8):
        w.step()
        hits.append(w.ball_robot_contacts()[0])
    assert any(hits)
    assert w.ball_state()[0][2] >= AGENT.height + 0.2 - 0.02
