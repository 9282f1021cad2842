"""The physics rules key_to_door relies on, checked on the real backends.

Parametrised over every registered backend, so a new backend is held to the
same rules (the conformance suite in tests/backends/ goes further).
"""

import math

import numpy as np
import pytest

from harness import geometry, plugins
from harness.physics import HIT_BARRIER, HIT_BODY, HIT_NONE, HIT_ROBOT, HIT_WALL, BodySpec, RobotSpec, ray_origins

_, REGISTRY = plugins.build(entry_points=False)
BACKENDS = sorted(REGISTRY.backends)

R, F = 0.15, 10.0
ROBOT = RobotSpec(radius=R, mass=1.0, max_speed=1.0, max_turn_rate=2.0, max_force=F)


def food_spec(shape="disc", needed=4):
    return BodySpec(shape, 0.6, mass=5.0, ground_friction=(needed - 0.5) * F)


def pushing_world(backend, k, shape="disc"):
    """k robots in two lanes behind a food item at (3, 2.5), all facing +x."""
    w = REGISTRY.backends[backend]((0, 0, 10, 5), 0.1)
    fx, half = 3.0, 0.3
    if k == 1:
        pos = [[fx - half - R - 0.01, 2.5]]
    else:
        pos = [[fx - half - R - 0.02 - 0.31 * (j // 2), 2.5 + (0.16 if j % 2 else -0.16)] for j in range(k)]
    w.add_robots(ROBOT, pos, np.zeros(k))
    w.add_body(food_spec(shape), (fx, 2.5))
    return w


def drive(w, seconds, forward=1.0):
    n = w.n_robots
    xs = []
    for _ in range(int(round(seconds / w.dt))):
        w.set_robot_commands(np.full(n, forward), np.zeros(n), np.zeros(n))
        w.step()
        xs.append(w.body_positions()[0, 0])
    return np.array(xs)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("shape", geometry.SHAPES)
def test_one_robot_cannot_move_food_four_can(backend, shape):
    one = drive(pushing_world(backend, 1, shape), 5.0)
    assert abs(one[-1] - 3.0) < 0.02
    three = drive(pushing_world(backend, 3, shape), 10.0)
    # Three robots only settle the contact (a few cm at impact); then nothing moves.
    assert abs(three[-1] - three[20]) < 0.01
    four = drive(pushing_world(backend, 4, shape), 5.0)
    assert four[-1] - 3.0 > 2.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_free_robot_speed_and_turn(backend):
    w = REGISTRY.backends[backend]((0, 0, 10, 5), 0.1)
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


@pytest.mark.parametrize("backend", BACKENDS)
def test_barrier_blocks_robots_and_food_until_removed(backend):
    w = REGISTRY.backends[backend]((0, 0, 10, 5), 0.1)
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


@pytest.mark.parametrize("backend", BACKENDS)
def test_contacts_reported(backend):
    w = pushing_world(backend, 1)
    drive(w, 0.5)
    c = w.robot_body_contacts()
    assert c.shape == (1, 1) and c[0, 0]
    w2 = REGISTRY.backends[backend]((0, 0, 10, 5), 0.1)
    w2.add_robots(ROBOT, [[1.0, 1.0]], [0.0])
    w2.add_body(food_spec(), (5.0, 2.5))
    drive(w2, 0.5)
    assert not w2.robot_body_contacts().any()


def _scene(backend, shape):
    w = REGISTRY.backends[backend]((0, 0, 10, 5), 0.1)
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


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("shape", geometry.SHAPES)
def test_vectorised_rays_match_engine(backend, shape):
    w, rng = _scene(backend, shape)
    classes = set()
    for step in range(40):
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


@pytest.mark.parametrize("backend", BACKENDS)
def test_ray_reads_wall_distance_and_sees_opened_door(backend):
    w = REGISTRY.backends[backend]((0, 0, 10, 5), 0.1)
    w.add_wall((6, 0), (6, 5), 0.1)
    door = w.add_barrier((3, 2), (3, 3), 0.1)
    w.add_robots(ROBOT, [[1.0, 2.5]], [0.0])
    o, ang, owner = ray_origins(w.robot_positions(), w.robot_headings(), 4, math.pi / 2, R)
    d, cls, idx = w.ray_cast(o, ang, 4.0, exclude_robot=owner)
    assert cls[0] == HIT_BARRIER and abs(d[0] - (3 - 0.05 - 1.15)) < 1e-9
    assert cls[2] == HIT_NONE and d[2] == 4.0
    w.set_barrier(door, False)
    d, cls, idx = w.ray_cast(o, ang, 6.0, exclude_robot=owner)
    assert cls[0] == HIT_WALL and abs(d[0] - (6 - 0.05 - 1.15)) < 1e-9


def test_geometry_shapes():
    for shape in geometry.SHAPES:
        a = geometry.area(shape, 1.0)
        assert 0 < a <= 1.0 + 1e-9
        pieces = geometry.convex_pieces(shape, 1.0)
        if shape != "disc":
            shoelace = lambda v: 0.5 * abs(np.dot(v[:, 0], np.roll(v[:, 1], -1))  # noqa: E731
                                           - np.dot(v[:, 1], np.roll(v[:, 0], -1)))
            total = sum(shoelace(p) for p in pieces)
            assert abs(total - a) < 1e-9


@pytest.mark.parametrize("backend", BACKENDS)
def test_differential_drive_ignores_lateral(backend):
    spec = RobotSpec(radius=R, mass=1.0, max_speed=1.0, max_turn_rate=2.0, max_force=F, drive="differential")
    w = REGISTRY.backends[backend]((0, 0, 10, 5), 0.1)
    w.add_robots(spec, [[2.0, 2.0]], [0.0])
    for _ in range(10):
        w.set_robot_commands([0.5], [1.0], [0.0])
        w.step()
    p = w.robot_positions()[0]
    assert 0.4 < p[0] - 2.0 < 0.51 and abs(p[1] - 2.0) < 0.01
    with pytest.raises(ValueError, match="drive"):
        REGISTRY.backends[backend]((0, 0, 1, 1), 0.1).add_robots(
            RobotSpec(R, 1.0, 1.0, 1.0, F, drive="legs"), [[0.5, 0.5]], [0.0])
