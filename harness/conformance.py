"""The backend conformance suite: what every physics backend must do the same way.

A backend plugin — built in or a third party's — proves itself with one command::

    HARNESS_BACKENDS=mybackend python -m pytest -q "$(python -c 'import harness.conformance as c; print(c.__file__)')"

or, equivalently, ``harness conformance mybackend``. Without HARNESS_BACKENDS
every registered backend (entry points included) is checked; this repository's
own test run does that through ``tests/backends/test_conformance.py``.

Checks: units and frames; a robot driven forward for 1 s moves the expected
distance; differential drive; distance sensors read a wall's distance; the
vectorised ray cast agrees with the engine's own queries; a heavy body needs k
robots; a door blocks until removed; contacts are reported; seeded worlds are
deterministic; cameras see a coloured object where it is; and, for backends
with the features, jumps reach their height (also with the robots' own
gravity) and a dropped ball bounces and lands where ballistics says. A backend lacking a feature is skipped for that
check, by name.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from harness import geometry, plugins
from harness.camera import FOOD, CameraSpec
from harness.physics import HIT_BARRIER, HIT_BODY, HIT_NONE, HIT_ROBOT, HIT_WALL, BodySpec, RobotSpec, ray_origins

_, REGISTRY = plugins.build()
_SELECTED = [n.strip() for n in os.environ.get("HARNESS_BACKENDS", "").split(",") if n.strip()]
BACKEND_NAMES = _SELECTED or sorted(REGISTRY.backends)

R, F = 0.15, 10.0
ROBOT = RobotSpec(radius=R, mass=1.0, max_speed=1.0, max_turn_rate=2.0, max_force=F)


@pytest.fixture(params=BACKEND_NAMES)
def backend(request):
    """The backend class under test."""
    if request.param not in REGISTRY.backends:
        valid = ", ".join(sorted(REGISTRY.backends)) or "(none)"
        pytest.fail(f"HARNESS_BACKENDS names {request.param!r}; registered backends: {valid}")
    return REGISTRY.backends[request.param]


def _need(cls, *features):
    missing = [f for f in features if f not in cls.features]
    if missing:
        pytest.skip(f"backend {cls.name!r} does not offer {', '.join(missing)}")


def food_spec(shape="disc", needed=4, size=0.6):
    return BodySpec(shape, size, mass=5.0, ground_friction=(needed - 0.5) * F)


def drive(w, seconds, forward=1.0, lateral=0.0, turn=0.0):
    n = w.n_robots
    xs = []
    for _ in range(int(round(seconds / w.dt))):
        w.set_robot_commands(np.full(n, forward), np.full(n, lateral), np.full(n, turn))
        w.step()
        if w.body_specs:
            xs.append(w.body_positions()[0, 0])
    return np.array(xs)


def pushing_world(cls, k, shape="disc"):
    """k robots in two lanes behind a food item at (3, 2.5), all facing +x."""
    w = cls((0, 0, 10, 5), 0.1)
    fx, half = 3.0, 0.3
    if k == 1:
        pos = [[fx - half - R - 0.01, 2.5]]
    else:
        pos = [[fx - half - R - 0.02 - 0.31 * (j // 2), 2.5 + (0.16 if j % 2 else -0.16)] for j in range(k)]
    w.add_robots(ROBOT, pos, np.zeros(k))
    w.add_body(food_spec(shape), (fx, 2.5))
    return w


# ---- motion, units and frames -------------------------------------------------
def test_units_and_frames(backend):
    """Headings are counter-clockwise from +x; forward/lateral are in the robot frame
    (lateral + is the robot's left); turn + is counter-clockwise."""
    w = backend((0, 0, 10, 10), 0.1)
    w.add_robots(ROBOT, [[2, 2], [5, 5], [8, 2]], [math.pi / 2, 0.0, 0.0])
    for _ in range(5):
        w.set_robot_commands([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])
        w.step()
    p, h = w.robot_positions(), w.robot_headings()
    assert p[0, 1] - 2 > 0.4 and abs(p[0, 0] - 2) < 0.01       # facing +y, forward goes +y
    assert p[1, 1] - 5 > 0.4 and abs(p[1, 0] - 5) < 0.01       # facing +x, left goes +y
    assert 0.4 < h[2] < 0.51 and np.allclose(p[2], [8, 2], atol=0.01)
    v = w.robot_velocities()
    assert v[0, 1] > 0.9 and v[1, 1] > 0.9 and w.time == pytest.approx(0.5)


def test_robot_driven_forward_for_one_second(backend):
    w = backend((0, 0, 10, 5), 0.1)
    w.add_robots(ROBOT, [[1.0, 1.0], [1.0, 3.0]], [0.0, math.pi / 2])
    for _ in range(10):
        w.set_robot_commands([1.0, 0.0], [0.0, 0.0], [0.0, 1.0])
        w.step()
    p, h = w.robot_positions(), w.robot_headings()
    # accelerates within ~0.1 s, so about 0.95 m in 1 s at 1 m/s
    assert 0.85 < p[0, 0] - 1.0 < 1.01
    assert abs(p[0, 1] - 1.0) < 0.01
    assert abs(p[1] - [1.0, 3.0]).max() < 0.01
    assert 0.85 < h[1] - math.pi / 2 < 1.01
    w.set_robot_commands([5.0, 0.0], [0.0, 0.0], [0.0, 0.0])   # commands are clipped to the limits
    for _ in range(10):
        w.step()
    assert np.linalg.norm(w.robot_velocities()[0]) <= 1.0 + 1e-3


def test_differential_drive_ignores_lateral(backend):
    spec = RobotSpec(radius=R, mass=1.0, max_speed=1.0, max_turn_rate=2.0, max_force=F, drive="differential")
    w = backend((0, 0, 10, 5), 0.1)
    w.add_robots(spec, [[2.0, 2.0]], [0.0])
    for _ in range(10):
        w.set_robot_commands([0.5], [1.0], [0.0])
        w.step()
    p = w.robot_positions()[0]
    assert 0.4 < p[0] - 2.0 < 0.51 and abs(p[1] - 2.0) < 0.01
    with pytest.raises(ValueError, match="drive"):
        backend((0, 0, 1, 1), 0.1).add_robots(RobotSpec(R, 1.0, 1.0, 1.0, F, drive="legs"), [[0.5, 0.5]], [0.0])


def test_seeded_worlds_are_deterministic(backend):
    def run():
        w, rng = _scene(backend, "triangle")
        for _ in range(100):
            n = w.n_robots
            w.set_robot_commands(rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-2, 2, n))
            w.step()
        return np.concatenate([w.robot_positions().ravel(), w.robot_headings(), w.body_positions().ravel()])
    np.testing.assert_array_equal(run(), run())


# ---- bodies, doors, contacts ----------------------------------------------------
@pytest.mark.parametrize("shape", geometry.SHAPES)
def test_heavy_body_needs_k_robots(backend, shape):
    one = drive(pushing_world(backend, 1, shape), 5.0)
    assert abs(one[-1] - 3.0) < 0.02
    three = drive(pushing_world(backend, 3, shape), 10.0)
    # Three robots only settle the contact (a few cm at impact); then nothing moves.
    assert abs(three[-1] - three[20]) < 0.01
    four = drive(pushing_world(backend, 4, shape), 5.0)
    assert four[-1] - 3.0 > 2.0


def test_door_blocks_robots_and_food_until_removed(backend):
    w = backend((0, 0, 10, 5), 0.1)
    pos = [[2.0 - 0.31 * (j // 2), 2.5 + (0.16 if j % 2 else -0.16)] for j in range(6)]
    w.add_robots(ROBOT, pos, np.zeros(6))
    w.add_body(food_spec(), (2.5, 2.5))
    door = w.add_barrier((3.5, 1.5), (3.5, 3.5), 0.1)
    drive(w, 5.0)
    assert w.body_positions()[0, 0] < 3.5 - 0.3 + 0.01      # held by the closed door
    assert w.robot_positions()[:, 0].max() < 3.5
    w.set_barrier(door, False)
    assert not w.barrier_present(door)
    drive(w, 4.0)
    assert w.body_positions()[0, 0] > 4.0                   # through the open doorway


def test_contacts_are_reported(backend):
    w = pushing_world(backend, 1)
    drive(w, 0.5)
    c = w.robot_body_contacts()
    assert c.shape == (1, 1) and c[0, 0]
    w2 = backend((0, 0, 10, 5), 0.1)
    w2.add_robots(ROBOT, [[1.0, 1.0]], [0.0])
    w2.add_body(food_spec(), (5.0, 2.5))
    drive(w2, 0.5)
    assert not w2.robot_body_contacts().any()


# ---- sensing ----------------------------------------------------------------------
def _scene(cls, shape):
    w = cls((0, 0, 10, 5), 0.1)
    rng = np.random.default_rng(3)
    w.add_wall((0, 0), (10, 0), 0.1)
    w.add_wall((0, 5), (10, 5), 0.1)
    w.add_wall((0, 0), (0, 5), 0.1)
    w.add_wall((7, 0.2), (8, 4.0), 0.2)   # an oblique wall
    w.add_barrier((5, 2), (5, 3), 0.1)
    w.add_robots(ROBOT, rng.uniform([0.5, 0.5], [4.5, 4.5], (12, 2)), rng.uniform(-3, 3, 12))
    for i in range(4):
        w.add_body(BodySpec(shape, 0.6, 5.0, 35.0), (5.5 + 0.9 * (i % 2), 1 + i), float(rng.uniform(-3, 3)))
    return w, rng


def test_distance_sensors_read_a_walls_distance(backend):
    w = backend((0, 0, 10, 5), 0.1)
    w.add_wall((6, 0), (6, 5), 0.1)
    door = w.add_barrier((3, 2), (3, 3), 0.1)
    w.add_robots(ROBOT, [[1.0, 2.5]], [0.0])
    o, ang, owner = ray_origins(w.robot_positions(), w.robot_headings(), 4, math.pi / 2, R)
    d, cls, idx = w.ray_cast(o, ang, 4.0, exclude_robot=owner)
    assert cls[0] == HIT_BARRIER and abs(d[0] - (3 - 0.05 - 1.15)) < 1e-3
    assert cls[2] == HIT_NONE and d[2] == 4.0
    w.set_barrier(door, False)
    d, cls, idx = w.ray_cast(o, ang, 6.0, exclude_robot=owner)
    assert cls[0] == HIT_WALL and abs(d[0] - (6 - 0.05 - 1.15)) < 1e-3


@pytest.mark.parametrize("shape", geometry.SHAPES)
def test_fast_ray_cast_agrees_with_engine_queries(backend, shape):
    w, rng = _scene(backend, shape)
    classes = set()
    for _ in range(40):
        n = w.n_robots
        w.set_robot_commands(rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-2, 2, n))
        w.step()
        pos, head, _ = w.robot_states()
        o, ang, owner = ray_origins(pos, head, 36, math.pi / 18, R)
        fast = w.ray_cast(o, ang, 6.0, exclude_robot=owner)
        ref = w.ray_cast_engine(o, ang, 6.0, exclude_robot=owner)
        np.testing.assert_allclose(fast[0], ref[0], atol=1e-6)
        agree = fast[1] == ref[1]
        assert agree.mean() > 0.999, np.flatnonzero(~agree)
        classes |= set(np.unique(fast[1]).tolist())
    assert {HIT_WALL, HIT_ROBOT, HIT_BODY}.issubset(classes)


def test_cameras_see_a_coloured_object_where_it_is(backend):
    spec = RobotSpec(radius=0.5, mass=5.0, max_speed=1.0, max_turn_rate=1.0, max_force=50.0, height=1.0)
    w = backend((-20, -20, 20, 20), 0.1)
    w.add_robots(spec, [[0, 0], [0, 5]], [0.0, math.pi / 2])
    w.add_body(BodySpec("disc", 2.0, 50.0, 500.0, height=0.7), (6, 3))   # ahead-left of robot 0
    rgb, lab = w.robot_cameras(CameraSpec(width=64, height=32), labels=True)
    assert rgb.shape == (2, 32, 64, 3) and rgb.dtype == np.uint8
    cols = np.flatnonzero((lab[0] == FOOD).any(axis=0))
    assert len(cols) and cols.max() < 32                    # in the left half of robot 0's view
    assert not (lab[1] == FOOD).any()                        # robot 1 looks away from it


# ---- the vertical axis --------------------------------------------------------------
def test_jump_reaches_its_height_and_lands(backend):
    _need(backend, "vertical")
    w = backend((0, 0, 20, 10), 0.05)
    w.add_robots(RobotSpec(0.5, 20.0, 1.5, 3.0, 200.0, height=1.0), [[5, 5], [8, 5]], [0.0, 0.0])
    w.set_gravity(9.81)
    w.robot_jump(np.array([True, False]), math.sqrt(2 * 9.81 * 2.0))
    peak = 0.0
    for _ in range(60):
        w.set_robot_commands([0, 0], [0, 0], [0, 0])
        w.step()
        peak = max(peak, w.robot_heights()[0])
        assert w.robot_heights()[1] == 0.0
    assert abs(peak - 2.0) < 0.05 and w.robot_heights()[0] == 0.0


def test_robots_jump_with_their_own_gravity(backend):
    # set_gravity(g, robots=...): the ball falls with g, a jumping robot with its own (volleyball).
    _need(backend, "vertical", "ball")
    g, g_robots, h = 2.45, 9.81, 4.0
    w = backend((0, 0, 20, 10), 0.05)
    w.add_robots(RobotSpec(0.5, 20.0, 1.5, 3.0, 200.0, height=1.0), [[5, 5]], [0.0])
    w.set_gravity(g, robots=g_robots)
    w.add_ball(0.2, 0.3, 0.8, (15.0, 5.0, h), (0.0, 0.0, 0.0))
    w.robot_jump(np.array([True]), math.sqrt(2 * g_robots * 2.0))
    peak, landed, ball_landed = 0.0, None, None
    for k in range(60):
        w.set_robot_commands([0], [0], [0])
        w.step()
        peak = max(peak, w.robot_heights()[0])
        if landed is None and peak > 0 and w.robot_heights()[0] == 0.0:
            landed = (k + 1) * w.dt
        if ball_landed is None and w.ball_floor_contact():
            ball_landed = (k + 1) * w.dt
    assert abs(peak - 2.0) < 0.05
    assert abs(landed - 2 * math.sqrt(2 * 2.0 / g_robots)) <= w.dt + 1e-9
    assert abs(ball_landed - math.sqrt(2 * (h - 0.2) / g)) <= w.dt + 1e-9


def test_dropped_ball_bounces_and_lands_where_ballistics_says(backend):
    _need(backend, "vertical", "ball")
    g, r, e, h, vx = 9.81, 0.2, 0.8, 4.0, 3.0
    w = backend((0, 0, 20, 10), 0.01)
    w.add_robots(ROBOT, [[18, 8]], [0.0])
    w.set_gravity(g)
    w.add_ball(r, 0.3, e, (2.0, 5.0, h), (vx, 0.0, 0.0))
    t_land = math.sqrt(2 * (h - r) / g)
    landed_at, peak_after = None, 0.0
    for k in range(300):
        w.set_robot_commands([0], [0], [0])
        w.step()
        pos, vel = w.ball_state()
        if landed_at is None and w.ball_floor_contact():
            landed_at = (k + 1) * w.dt, pos.copy()
        elif landed_at is not None:
            peak_after = max(peak_after, pos[2])
    assert landed_at is not None
    t, p = landed_at
    assert abs(t - t_land) <= 0.011
    assert abs(p[0] - (2.0 + vx * t_land)) < 0.05           # lands where ballistics says
    assert abs(peak_after - (r + e * e * (h - r))) < 0.05    # bounces to e² of its fall
