"""The backend conformance suite: what every physics backend must do the same way.

A backend plugin — built in or a third party's — proves itself with one command::

    HARNESS_BACKENDS=mybackend python -m pytest -q "$(python -c 'import harness.sim.conformance as c; print(c.__file__)')"

or, equivalently, ``harness conformance mybackend``. Without HARNESS_BACKENDS
every registered backend (entry points included) is checked; this repository's
own test run does that through ``tests/backends/test_conformance.py``.

Checks: units and frames; a robot driven forward for 1 s moves the expected
distance; differential drive; distance sensors read a wall's distance; the
vectorised ray cast agrees with the engine's own queries; a heavy body needs k
robots; a door blocks until removed; contacts are reported; seeded worlds are
deterministic; cameras see objects where they are, in their colour, low
objects do not hide taller ones behind them, the floor shows the zones in view,
and the native renderer is refused where not offered; for backends with the
features "vertical" and "ball", jumps reach their height once gravity is set, a
dropped or thrown ball lands and bounces where ballistics says, off robots'
tops and sides, over a low net and against walls of unbounded height and
doors. A backend lacking a feature is skipped for that check, by name; one check
makes sure a featureless copy of the backend refuses those calls by name.

The parity part (``test_parity_*``) runs scripted scenarios from each built-in task
on the backend under test and on the reference backend, pymunk, and compares them
within the tolerances each check states: k robots pushing collective_transport's
and key_to_door's food (its displacement, who touches it), nine robots crowding the
button (the count on it), robots and agents driven into walls, borders and the net
(where they stop), a robot pushing another sideways (both end positions), turning
at 3 rad/s (the angle), food pushed off centre (its path and turn), a friction couple
on food (its turn), food pushed into food or a wall, a robot sliding along moving food
(where food and robot end), a robot turning in place pushed by another (where both
end), and volleyball's ball: flights (every step's position
against exact ballistics, the peak, the step the point ends), a drop's bounce
(restitution 0.8 and its apex), rebounds off the net and the walls, off an agent's
top, side and rim (the step of the touch, the rebound velocity). In every one of
these no two bodies overlap by more than ``MAX_OVERLAP`` (5 mm) on either backend.
The contact definition (an overlap or a gap of at most 1 mm) and the copies at the
interface (the caller's ball vectors never move) are checked on every backend.

Every check here is about a backend. Backend-free geometry and camera maths is
tested in the repository's ``tests/`` (``test_geometry.py``, ``test_camera.py``).
"""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import pytest

from harness import plugins
from harness.sim import ballistic, geometry
from harness.sim.camera import FLOOR, FOOD, NEST, PALETTE, SKY, WALL, CameraSpec, pixel_fractions
from harness.sim.camera import ROBOT as ROBOT_LABEL
from harness.sim.hits import HIT_BARRIER, HIT_BODY, HIT_NONE, HIT_ROBOT, HIT_WALL
from harness.sim.physics import BodySpec, RobotSpec, UnsupportedFeature, ray_origins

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


# ---- cameras (the ray-cast fast path) -------------------------------------------------
CAMERA_ROBOT = RobotSpec(radius=0.5, mass=5.0, max_speed=1.0, max_turn_rate=1.0, max_force=50.0, height=1.0)


def camera_world(cls, robots, headings, food=(), zones=()):
    """A 40 × 40 m floor: robots 1 m high, food discs 2 m across and 0.7 m high, disc zones."""
    w = cls((-20, -20, 20, 20), 0.1)
    for name, c, r in zones:
        w.add_zone(name, c, radius=r)
    w.add_robots(CAMERA_ROBOT, robots, headings)
    for p in food:
        w.add_body(BodySpec("disc", 2.0, 50.0, 500.0, height=0.7), p)
    return w


def test_cameras_see_a_coloured_object_where_it_is(backend):
    w = camera_world(backend, [[0, 0], [0, 5]], [0.0, math.pi / 2], food=[[6, 3]])   # ahead-left of robot 0
    rgb, lab = w.robot_cameras(CameraSpec(width=64, height=32), labels=True)
    assert rgb.shape == (2, 32, 64, 3) and rgb.dtype == np.uint8
    cols = np.flatnonzero((lab[0] == FOOD).any(axis=0))
    assert len(cols) and cols.max() < 32                    # in the left half of robot 0's view
    assert not (lab[1] == FOOD).any()                        # robot 1 looks away from it


def test_food_seen_where_it_is(backend):
    # robot 0 looks along +x at food 5 m ahead; robot 1, also facing +x, has it 90° to its left
    w = camera_world(backend, [[0, 0], [5, -5]], [0.0, 0.0], food=[[5, 0]])
    spec = CameraSpec(width=64, height=48, fov_deg=90)
    rgb, lab = w.robot_cameras(spec, labels=True)
    assert rgb.shape == (2, 48, 64, 3) and rgb.dtype == np.uint8 and lab.shape == (2, 48, 64)
    # robot 0: food in the middle columns, below the horizon (food 0.7 m < camera 1 m)
    mid = lab[0, :, 28:36]
    assert (mid == FOOD).any() and not (lab[0, :, :8] == FOOD).any() and not (lab[0, :, -8:] == FOOD).any()
    rows = np.flatnonzero((lab[0] == FOOD).any(axis=1))
    assert rows.min() > 24                           # all of it below the horizon row
    assert tuple(rgb[0, rows[0] + 1, 32]) == tuple(PALETTE[FOOD])
    assert not (lab[1] == FOOD).any()                # outside its 90° field of view
    # turned to face +y, robot 1 has the food dead ahead
    w.set_robot_poses([[0, 0], [5, -5]], [0.0, math.pi / 2])
    lab = w.robot_cameras(spec, labels=True)[1]
    assert (lab[1][:, 28:36] == FOOD).any()


def test_nest_pixels_only_when_nest_in_view(backend):
    zones = [("nest", (6.0, 0.0), 3.0)]
    w = camera_world(backend, [[0, 0], [0, 5]], [0.0, math.pi / 2], zones=zones)
    lab = w.robot_cameras(CameraSpec(width=32, height=32), labels=True)[1]
    nest = pixel_fractions(lab, NEST)
    assert nest[0] > 0.02 and nest[1] == 0.0          # robot 1 looks away from the nest
    assert (lab[0][:16] == SKY).all()                # no walls: the top half is sky
    assert set(np.unique(lab[0][16:])) <= {FLOOR, NEST}


def test_low_food_does_not_hide_the_robot_behind_it(backend):
    w = camera_world(backend, [[0, 0], [9, 0]], [0.0, math.pi], food=[[4, 0]])
    w.add_wall((14, -10), (14, 10), 0.2, height=2.0)
    lab = w.robot_cameras(CameraSpec(width=32, height=64), labels=True)[1][0]
    col = lab[:, 16]
    assert FOOD in col and ROBOT_LABEL in col and WALL in col
    # nearest at the bottom of the column: food lowest, then the robot above it, wall above that
    first = {k: np.flatnonzero(col == k).max() for k in (FOOD, ROBOT_LABEL, WALL)}
    assert first[FOOD] > first[ROBOT_LABEL] > first[WALL]


def test_nothing_beyond_the_cameras_range_is_seen(backend):
    # food 4 m ahead, a wall 14 m ahead behind it: within 10 m the food alone, within 3 m nothing
    w = camera_world(backend, [[0, 0]], [0.0], food=[[4, 0]])
    w.add_wall((14, -10), (14, 10), 0.2, height=2.0)
    full = w.robot_cameras(CameraSpec(width=32, height=64, max_range=60), labels=True)[1][0]
    assert WALL in full[:, 16] and FOOD in full[:, 16]
    col = w.robot_cameras(CameraSpec(width=32, height=64, max_range=10), labels=True)[1][0][:, 16]
    assert FOOD in col and WALL not in col
    lab = w.robot_cameras(CameraSpec(width=32, height=64, max_range=3), labels=True)[1][0]
    assert not np.isin(lab, (FOOD, WALL)).any()
    # rows just below the horizon look at floor beyond 3 m: sky, as above it; the bottom row is floor
    assert (lab[-1] == FLOOR).all() and (lab[32:36] == SKY).all()


def test_camera_resolution_is_configurable_and_fast_path_batches(backend):
    w = camera_world(backend, [[i, 0] for i in range(-10, 10, 2)], np.zeros(10))
    assert w.robot_cameras(CameraSpec(width=16, height=8)).shape == (10, 8, 16, 3)
    assert w.robot_cameras().shape == (10, 128, 128, 3)


@pytest.mark.parametrize("shape", ["disc", "box", "triangle", "pentagram"])
def test_compiled_renderer_draws_what_raycast_draws(backend, shape):
    # renderer="compiled" (harness.sim.compiled, needs numba): walls (one oblique, one low),
    # a barrier, bodies of every shape, robots inside and beside them, disc and box zones
    pytest.importorskip("numba")
    from harness.sim import compiled

    w, rng = _scene(backend, shape)
    w.add_wall((2, 4.5), (4, 4.5), 0.1, height=0.3)
    w.add_zone("nest", (2.5, 2.5), radius=1.5)
    w.add_zone("goal", (8.5, 1.0), half_extents=(1.0, 0.5))
    w.add_zone("pad", (1.0, 4.0), radius=0.5)
    for spec in (CameraSpec(width=48, height=24), CameraSpec(width=16, height=40, fov_deg=120, max_range=3.0),
                 CameraSpec(width=32, height=32, layers=1, mount_height=0.2)):
        for _ in range(3):
            want = w.robot_cameras(spec, labels=True)
            got = w.robot_cameras(dataclasses.replace(spec, renderer="compiled"), labels=True)
            assert got[0].shape == want[0].shape and got[1].dtype == want[1].dtype
            # the same labels, pixel for pixel (none has differed in any scene tried)
            assert (got[1] == want[1]).all() and (got[0] == want[0]).all()
            assert len(np.unique(want[1])) >= 4
            w.set_robot_poses(rng.uniform([0.5, 0.5], [4.5, 4.5], (12, 2)), rng.uniform(-3, 3, 12))
    # the distance sensors: World.ray_cast's hits, distances to the last digits; from each
    # robot's rim skipping its own disc, and from random points skipping nothing (not from a
    # rim without skipping it: there the sign of a rounding error decides "inside")
    pos, head = w.robot_positions(), w.robot_headings()
    o, ang, owner = ray_origins(pos, head, 24, 2 * math.pi / 24, ROBOT.radius)
    points = rng.uniform([0.2, 0.2], [9.8, 4.8], (200, 2))
    for o, ang, exclude in ((o, ang, owner), (points, rng.uniform(-4, 4, 200), None)):
        want = w.ray_cast(o, ang, 4.0, exclude_robot=exclude, robot_positions=pos)
        got = compiled.ray_cast(w, o, ang, 4.0, exclude_robot=exclude, robot_positions=pos)
        assert (got[1] == want[1]).all() and (got[2] == want[2]).all()
        assert np.abs(got[0] - want[0]).max() < 1e-9 and (want[1] != HIT_NONE).mean() > 0.3


def test_native_renderer_is_refused_clearly_where_not_offered(backend):
    if "camera_native" in backend.features:
        pytest.skip(f"backend {backend.name!r} offers a native renderer")
    w = camera_world(backend, [[0, 0]], [0.0])
    with pytest.raises(UnsupportedFeature, match="camera_native"):
        w.robot_cameras(CameraSpec(renderer="native"))


# ---- the vertical axis (features "vertical" and "ball") ---------------------------------
# The numbers are the thesis's volleyball scene (SPEC.md, task 2): agents 1 m high and
# 20 kg that jump at most 2 m, a ball hit over a 3 m net.
G = 9.81
BALL_R, BALL_MASS, E = 0.2, 0.3, 0.8
AGENT = RobotSpec(radius=0.5, mass=20.0, max_speed=1.5, max_turn_rate=3.0, max_force=200.0, height=1.0)
JUMP_2M = math.sqrt(2 * G * 2.0)
NET = ((10.0, -50.0), (10.0, 60.0))   # wider than the court: nothing flies round it


def vertical_world(cls, *features, dt=0.05, robots=((18.0, 8.0),), walls=()):
    """A 20 × 10 m floor with gravity on, robots at ``robots`` and walls (start, end, height)."""
    _need(cls, *features)
    w = cls((0, 0, 20, 10), dt)
    for start, end, height in walls:
        w.add_wall(start, end, 0.1, height=height)
    w.add_robots(AGENT, np.array(robots, float), np.zeros(len(robots)))
    w.set_gravity(G)
    return w


def fly(w, seconds):
    """Step for ``seconds``; ball positions, velocities, robot-contact and floor-contact flags."""
    ps, vs, robot_hits, floor_hits = [], [], [], []
    for _ in range(int(round(seconds / w.dt))):
        w.step()
        p, v = w.ball_state()
        ps.append(p), vs.append(v)
        robot_hits.append(w.ball_robot_contacts()), floor_hits.append(w.ball_floor_contact())
    return np.array(ps), np.array(vs), np.array(robot_hits), np.array(floor_hits)


def test_robot_jump_peaks_at_two_metres_and_lands(backend):
    w = vertical_world(backend, "vertical", robots=[(3.0, 5.0), (6.0, 5.0), (9.0, 5.0)])
    assert np.all(w.robot_heights() == 0)
    w.robot_jump(np.array([True, False, True]), JUMP_2M)
    heights = []
    for k in range(int(2.0 / w.dt)):
        w.step()
        heights.append(w.robot_heights())
        if k == 3:   # in the air: a second jump is ignored
            w.robot_jump(np.array([True, False, False]), 2 * JUMP_2M)
    heights = np.array(heights)
    assert np.all(np.abs(heights[:, [0, 2]].max(axis=0) - 2.0) < 0.03)
    assert np.all(heights[:, 1] == 0)
    assert np.all(heights[-1] == 0)   # back on the floor after 2 v / g = 1.28 s
    w.robot_jump(np.array([False, True, False]), JUMP_2M)   # standing again: may jump
    w.step()
    assert w.robot_heights()[1] > 0


def test_jump_without_gravity_says_to_set_it(backend):
    _need(backend, "vertical")
    w = backend((0, 0, 20, 10), 0.05)
    w.add_robots(AGENT, [[3.0, 5.0]], [0.0])
    assert np.all(w.robot_heights() == 0)
    with pytest.raises(Exception, match="set_gravity"):
        w.robot_jump(np.array([True]), JUMP_2M)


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


def test_dropped_ball_lands_on_time_and_bounces_to_e_squared(backend):
    w = vertical_world(backend, "vertical", "ball")
    h0 = 4.0
    w.add_ball(BALL_R, BALL_MASS, E, (5.0, 5.0, h0), (0.0, 0.0, 0.0))
    ps, vs, _, floor = fly(w, 3.0)
    first = int(np.argmax(floor))
    assert floor[first]
    assert abs((first + 1) * w.dt - math.sqrt(2 * (h0 - BALL_R) / G)) <= w.dt
    second = first + 1 + int(np.argmax(floor[first + 1:]))
    peak = ps[first:second, 2].max()
    # The centre falls h0 - r before touching, so it climbs e² (h0 - r) back above r.
    assert abs(peak - (BALL_R + E ** 2 * (h0 - BALL_R))) < 0.05
    assert np.allclose(ps[:, :2], [5.0, 5.0])


def test_thrown_ball_lands_where_ballistics_say(backend):
    w = vertical_world(backend, "vertical", "ball", dt=0.01)
    x0, z0, vx = 2.0, 3.0, 4.0
    w.add_ball(BALL_R, BALL_MASS, E, (x0, 5.0, z0), (vx, 0.0, 0.0))
    ps, vs, _, floor = fly(w, 1.5)
    first = int(np.argmax(floor))
    assert floor[first]
    t = math.sqrt(2 * (z0 - BALL_R) / G)
    assert abs(ps[first, 0] - (x0 + vx * t)) < 0.05
    assert np.allclose(vs[:, 0], vx)   # no drag, no floor friction


def test_ball_bounces_off_a_standing_robots_top(backend):
    w = vertical_world(backend, "vertical", "ball", robots=[(3.0, 5.0), (6.0, 5.0)])
    w.add_ball(BALL_R, BALL_MASS, E, (3.0, 5.0, 3.0), (0.0, 0.0, 0.0))
    ps, vs, hits, floor = fly(w, 1.0)
    first = int(np.argmax(hits.any(axis=1)))
    assert hits[first].tolist() == [True, False]
    assert not floor[: first + 1].any()
    assert vs[first, 2] > 0   # going up again
    assert ps[first:, 2].min() >= AGENT.height + BALL_R - 0.02
    assert ps[first:, 2].max() > AGENT.height + BALL_R + 0.5 * E ** 2 * (3.0 - AGENT.height - BALL_R)


def test_ball_moving_sideways_into_a_robot_comes_back(backend):
    w = vertical_world(backend, "vertical", "ball", robots=[(3.0, 5.0), (6.0, 5.0)])
    w.add_ball(BALL_R, BALL_MASS, E, (1.5, 5.0, 0.7), (5.0, 0.0, 0.0))
    ps, vs, hits, _ = fly(w, 0.5)
    first = int(np.argmax(hits.any(axis=1)))
    assert hits[first].tolist() == [True, False]
    assert vs[first, 0] == pytest.approx(-E * 5.0, abs=0.2)
    assert ps[:, 0].max() < 3.0 - AGENT.radius


def _throw_at_net(cls, z0, height, vx=6.0):
    w = vertical_world(cls, "vertical", "ball", walls=[(*NET, height)])
    w.add_ball(BALL_R, BALL_MASS, E, (8.0, 5.0, z0), (vx, 0.0, 0.0))
    ps, vs, _, _ = fly(w, 0.8)
    return ps, vs


def test_net_stops_a_low_ball_and_lets_a_high_one_over(backend):
    ps, vs = _throw_at_net(backend, 2.0, 3.0)   # ~1.6 m high at the net
    assert ps[:, 0].max() < 10.0 - 0.05 - BALL_R + 0.02
    assert vs[-1, 0] == pytest.approx(-E * 6.0, abs=0.2)
    ps, vs = _throw_at_net(backend, 5.0, 3.0)   # ~4.6 m high: its bottom clears 3 m
    assert ps[-1, 0] > 10.5
    assert vs[-1, 0] == pytest.approx(6.0)


def test_walls_of_unbounded_height_always_stop_the_ball(backend):
    for z0 in (2.0, 5.0, 20.0):
        ps, vs = _throw_at_net(backend, z0, None)
        assert ps[:, 0].max() < 10.0 - 0.05 - BALL_R + 0.02
        assert vs[-1, 0] < 0


def test_ball_bounces_up_off_the_top_of_the_net_and_passes_an_open_door(backend):
    w = vertical_world(backend, "vertical", "ball", walls=[(*NET, 3.0)])
    w.add_ball(BALL_R, BALL_MASS, E, (10.0, 5.0, 5.0), (0.0, 0.0, 0.0))
    ps, vs, _, floor = fly(w, 0.8)
    assert ps[:, 2].min() > 3.0 + BALL_R - 0.02 and vs[-1, 2] > 0 and not floor.any()
    # A door is a wall of unbounded height while it is there, and nothing once opened.
    w = vertical_world(backend, "vertical", "ball")
    door = w.add_barrier(*NET)
    w.add_ball(BALL_R, BALL_MASS, E, (8.0, 5.0, 6.0), (6.0, 0.0, 0.0))
    ps, _, _, _ = fly(w, 0.8)
    assert ps[:, 0].max() < 10.0 - BALL_R
    w.set_barrier(door, False)
    w.set_ball_state((8.0, 5.0, 6.0), (6.0, 0.0, 0.0))
    ps, _, _, _ = fly(w, 0.8)
    assert ps[-1, 0] > 10.5


def test_ball_state_is_a_copy_and_set_ball_state_teleports(backend):
    w = vertical_world(backend, "vertical", "ball")
    w.add_ball(BALL_R, BALL_MASS, E, (5.0, 5.0, 2.0), (1.0, 0.0, 0.0))
    p, v = w.ball_state()
    p[:] = 0.0
    v[:] = 0.0
    assert w.ball_state()[0].tolist() == [5.0, 5.0, 2.0]
    assert w.ball_state()[1].tolist() == [1.0, 0.0, 0.0]
    w.set_ball_state((7.0, 3.0, 1.5), (0.0, 2.0, 0.0))
    p, v = w.ball_state()
    assert p.tolist() == [7.0, 3.0, 1.5] and v.tolist() == [0.0, 2.0, 0.0]


def test_backend_without_the_features_refuses_by_name(backend):
    """The refusals a backend inherits from World: a featureless copy of it names itself
    and the missing feature."""
    flat = type("FlatWorld", (backend,), {"name": f"flat-{backend.name}", "features": frozenset()})
    w = flat((0, 0, 20, 10), 0.05)
    w.add_robots(AGENT, [[3.0, 5.0]], [0.0])
    assert np.all(w.robot_heights() == 0)
    for call, feature in ((lambda: w.set_gravity(G), "vertical"),
                          (lambda: w.robot_jump(np.array([True]), 1.0), "vertical"),
                          (lambda: w.add_ball(BALL_R, BALL_MASS, E, (1, 1, 1), (0, 0, 0)), "ball"),
                          (w.ball_state, "ball"), (w.ball_robot_contacts, "ball")):
        with pytest.raises(UnsupportedFeature, match=rf"flat-{backend.name}.*{feature}"):
            call()


# ---- parity with the reference backend ------------------------------------------------
# Scripted scenarios from each built-in task, run on the backend under test and on the
# reference backend (pymunk), and compared within the tolerances stated in each check.
# The numbers are the tasks' defaults: collective_transport's robots (1 m across, 10 kg,
# 50 N, 1 m/s) and food (5 m, 50 kg, two robots needed); key_to_door's (0.3 m, 1 kg, 10 N,
# 1 m/s; food 0.6 m, four robots needed; a button of radius 0.5 m); volleyball's agents
# (1 m, 20 kg, 200 N, 1.5 m/s, 3 rad/s), ball (0.25 m, 0.27 kg, e = 0.8, g = 2.45 on the
# ball and 9.81 on jumps), net 3 m high. On every backend, no two bodies overlap by more
# than MAX_OVERLAP at the end of any step of any scenario.
REFERENCE = "pymunk"
MAX_OVERLAP = 5e-3
"""m: the deepest two bodies (robots, bodies, walls) may overlap in any scenario."""
CT_ROBOT = RobotSpec(radius=0.5, mass=10.0, max_speed=1.0, max_turn_rate=1.5, max_force=50.0,
                     drive="differential", height=1.0)
CT_FOOD = BodySpec("disc", 5.0, mass=50.0, ground_friction=1.5 * 50.0, height=0.7)
KD_FOOD = BodySpec("disc", 0.6, mass=5.0, ground_friction=3.5 * F)
VB_AGENT = RobotSpec(radius=0.5, mass=20.0, max_speed=1.5, max_turn_rate=3.0, max_force=200.0, height=1.0)
VB_G, VB_G_AGENTS, VB_R, VB_M, VB_E = 2.45, 9.81, 0.25, 0.27, 0.8


@pytest.fixture
def reference():
    """The reference backend class (pymunk), or a skip where it is not installed."""
    if REFERENCE not in REGISTRY.backends:
        pytest.skip(f"the reference backend {REFERENCE!r} is not registered")
    return REGISTRY.backends[REFERENCE]


def overlaps(w) -> float:
    """The deepest overlap, m, between any two robots, a robot and a body, or a robot and a
    wall or present door, in world ``w`` now (0 where nothing overlaps)."""
    worst = 0.0
    n = w.n_robots
    if n:
        p, r = w.robot_positions(), w.robot_spec.radius
        if n > 1:
            d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(n) * 1e9
            worst = max(worst, 2 * r - float(d.min()))
        if w.body_specs:
            worst = max(worst, -float(w.robot_body_gaps().min()))
        walls = w.ball_boxes()
        if walls is not None:
            for q in p:   # a point at floor level against each box's footprint
                dist = float(np.sqrt(ballistic.box_gaps(walls, np.array([q[0], q[1], 0.0]))[-1].min()))
                worst = max(worst, r - dist)
    return max(worst, 0.0)


def run_scenario(w, commands, steps, record):
    """Step ``w`` ``steps`` times with ``commands(w, k)`` -> (forward, lateral, turn) (or None:
    nothing sent); returns the list of ``record(w)`` after each step and the deepest overlap."""
    out, worst = [], 0.0
    for k in range(steps):
        cmd = commands(w, k)
        if cmd is not None:
            w.set_robot_commands(*cmd)
        w.step()
        out.append(record(w))
        worst = max(worst, overlaps(w))
    return out, worst


def push_food(cls, k, robot=CT_ROBOT, food=CT_FOOD, seconds=10.0):
    """collective_transport / key_to_door: k robots in a column of pairs behind a food item,
    all driving +x. Returns the food's x displacement per step and the deepest overlap."""
    w = cls((0, 0, 40, 20), 0.1)
    r, half = robot.radius, food.size / 2
    fx, fy = 10.0, 10.0
    pos = [[fx - half - r - 0.02 - (2 * r + 0.02) * (j // 2),
            fy + (0 if k == 1 else (r + 0.01) * (1 if j % 2 else -1))] for j in range(k)]
    w.add_robots(robot, pos, np.zeros(k))
    w.add_body(food, (fx, fy))
    go = (np.ones(k) * robot.max_speed, np.zeros(k), np.zeros(k))
    xs, worst = run_scenario(w, lambda w, i: go, int(round(seconds / w.dt)),
                             lambda w: float(w.body_positions()[0, 0] - fx))
    contacts = w.robot_body_contacts()[:, 0].copy()
    return np.array(xs), worst, contacts


def crowd_button(cls, n=9, seconds=8.0):
    """key_to_door: n robots on a ring of 2 m radius drive at full speed toward a button of
    radius 0.5 m at the ring's centre. Returns robots on the button per step, the deepest
    overlap and the final mean distance to the centre."""
    w = cls((0, 0, 10, 10), 0.1)
    w.add_wall((0.5, 0.5), (9.5, 0.5), 0.1)
    c = np.array([5.0, 5.0])
    a = 2 * np.pi * np.arange(n) / n
    w.add_robots(ROBOT, c + 2.0 * np.stack([np.cos(a), np.sin(a)], 1), a + np.pi)
    w.add_zone("button", c, radius=0.5)

    def toward(w, k):
        d = c - w.robot_positions()
        dist = np.linalg.norm(d, axis=1)
        rel = np.arctan2(d[:, 1], d[:, 0]) - w.robot_headings()
        speed = np.minimum(1.0, dist)                # slow down near the centre
        return speed * np.cos(rel), speed * np.sin(rel), np.zeros(n)

    counts, worst = run_scenario(w, toward, int(round(seconds / w.dt)),
                                 lambda w: int(w.in_zone("button", w.robot_positions()).sum()))
    return np.array(counts), worst, float(np.linalg.norm(w.robot_positions() - c, axis=1).mean())


def into_wall(cls, robot, speed, height=None, seconds=3.0):
    """A robot driven at ``speed`` square into a wall (``height`` None: unbounded, 3 m: the
    volleyball net) 1 m ahead. Returns its final x gap to the wall face and the deepest overlap."""
    _need(cls, "vertical") if height is not None else None
    w = cls((0, 0, 20, 10), 0.1)
    w.add_wall((10.0, -1.0), (10.0, 11.0), 0.1, height=height)
    x0 = 10.0 - 0.05 - robot.radius - 1.0
    w.add_robots(robot, [[x0, 3.0], [x0, 7.0]], [0.0, 0.3])
    go = (np.full(2, speed), np.zeros(2), np.zeros(2))
    _, worst = run_scenario(w, lambda w, k: go, int(round(seconds / w.dt)), lambda w: None)
    return float(10.0 - 0.05 - robot.radius - w.robot_positions()[0, 0]), worst


def turning(cls, rate=3.0, steps=20):
    """A volleyball agent turning at ``rate`` for ``steps`` steps: the angle turned (unwrapped)."""
    w = cls((0, 0, 20, 10), 0.1)
    w.add_robots(VB_AGENT, [[5.0, 5.0]], [0.0])
    heads, _ = run_scenario(w, lambda w, k: ([0.0], [0.0], [rate]), steps, lambda w: float(w.robot_headings()[0]))
    return float(np.unwrap(np.r_[0.0, heads])[-1])


def ball_flight(cls, position, velocity, seconds=6.0, robots=((18.0, 9.0),), walls=()):
    """volleyball: the ball from ``position`` at ``velocity`` under the task's gravity, agents
    standing at ``robots``. Returns positions and velocities per step, floor and robot
    contact flags per step."""
    _need(cls, "vertical", "ball")
    w = cls((0, 0, 20, 10), 0.1)
    for start, end, height in walls:
        w.add_wall(start, end, 0.1, height=height)
    w.add_robots(VB_AGENT, np.array(robots, float), np.zeros(len(robots)))
    w.set_gravity(VB_G, robots=VB_G_AGENTS)
    w.add_ball(VB_R, VB_M, VB_E, position, velocity)
    rows, _ = run_scenario(w, lambda w, k: None, int(round(seconds / w.dt)),
                           lambda w: (*w.ball_state(), w.ball_floor_contact(), w.ball_robot_contacts().any()))
    ps, vs, floor, hit = zip(*rows)
    return np.array(ps), np.array(vs), np.array(floor), np.array(hit)


def _ballistic(p0, v0, t, g=VB_G):
    """The exact flight (no floor) at times t."""
    t = np.asarray(t, float)[:, None]
    return np.asarray(p0, float) + np.asarray(v0, float) * t - 0.5 * g * t * t * np.array([0.0, 0.0, 1.0])


@pytest.mark.parametrize("k", [1, 2, 3, 6])
def test_parity_collective_transport_push(backend, reference, k):
    """k robots push a 5 m food item (two needed): it stays put for one, and for two or more
    it moves as on the reference: within 5 % + 5 cm after 10 s; contacts agree; no overlap."""
    xs, worst, contacts = push_food(backend, k)
    ref, ref_worst, ref_contacts = push_food(reference, k)
    assert worst <= MAX_OVERLAP and ref_worst <= MAX_OVERLAP, (worst, ref_worst)
    if k == 1:
        assert abs(xs[-1]) < 0.05 and abs(ref[-1]) < 0.05
    else:
        assert ref[-1] > 3.0
        assert abs(xs[-1] - ref[-1]) <= 0.05 * ref[-1] + 0.05, (xs[-1], ref[-1])
    assert contacts[: min(k, 2)].all() and (contacts == ref_contacts).all()


@pytest.mark.parametrize("k", [3, 4, 6])
def test_parity_key_to_door_push(backend, reference, k):
    """key_to_door food (four robots needed): three only settle the contact, four and six move
    it as on the reference (within 5 % + 5 cm after 10 s)."""
    robot = RobotSpec(radius=R, mass=1.0, max_speed=1.0, max_turn_rate=2.0, max_force=F, height=2 * R)
    xs, worst, _ = push_food(backend, k, robot, KD_FOOD)
    ref, ref_worst, _ = push_food(reference, k, robot, KD_FOOD)
    assert worst <= MAX_OVERLAP and ref_worst <= MAX_OVERLAP, (worst, ref_worst)
    if k < 4:
        assert abs(xs[-1] - xs[20]) < 0.01 and abs(ref[-1] - ref[20]) < 0.01
        assert abs(xs[-1] - ref[-1]) < 0.05
    else:
        assert ref[-1] > 3.0
        assert abs(xs[-1] - ref[-1]) <= 0.05 * ref[-1] + 0.05, (xs[-1], ref[-1])


def test_parity_crowding_the_button(backend, reference):
    """Nine robots crowd a button: the count on it agrees with the reference within one robot
    at every step after 3 s, the crowd settles as tight (mean distance within 3 cm), and no
    two robots overlap by more than MAX_OVERLAP on either backend."""
    counts, worst, spread = crowd_button(backend)
    ref, ref_worst, ref_spread = crowd_button(reference)
    assert worst <= MAX_OVERLAP and ref_worst <= MAX_OVERLAP, (worst, ref_worst)
    assert ref[-1] >= 5
    assert np.abs(counts[30:] - ref[30:]).max() <= 1, (counts, ref)
    assert abs(spread - ref_spread) < 0.03


@pytest.mark.parametrize("case", ["kd_wall", "ct_wall", "vb_net", "vb_border"])
def test_parity_collisions_with_walls_and_the_net(backend, reference, case):
    """A robot driven into a wall (key_to_door, collective_transport) or an agent into the net
    or a border (volleyball) stops at its face: within 2 mm of touching, as on the reference."""
    robot, speed, height = {"kd_wall": (ROBOT, 1.0, None), "ct_wall": (CT_ROBOT, 1.0, 1.0),
                            "vb_net": (VB_AGENT, 1.5, 3.0), "vb_border": (VB_AGENT, 1.5, 1.0)}[case]
    if height is not None and "vertical" not in backend.features:
        height = None
    gap, worst = into_wall(backend, robot, speed, height)
    ref_gap, ref_worst = into_wall(reference, robot, speed, height)
    assert worst <= MAX_OVERLAP and ref_worst <= MAX_OVERLAP, (worst, ref_worst)
    assert abs(gap) <= 2e-3 and abs(ref_gap) <= 2e-3, (gap, ref_gap)


def test_parity_turning_reaches_the_commanded_rate(backend, reference):
    """20 steps at 3 rad/s turn 6 rad on both (within 1 mrad): the turn rate is reached at once."""
    assert turning(backend) == pytest.approx(6.0, abs=1e-3)
    assert turning(reference) == pytest.approx(6.0, abs=1e-3)


def test_parity_ball_flight_peak_and_landing_step(backend, reference):
    """A serve-like flight far from everything: every step's position within 1 mm of exact
    ballistics on both backends, the peak within 1 mm of theory, and the point ends (first
    floor contact) on the same step as on the reference and as theory says."""
    p0, v0 = (3.0, 5.0, 1.5), (2.0, 0.0, 5.0)
    ps, vs, floor, _ = ball_flight(backend, p0, v0, seconds=5.0)
    ref, _, ref_floor, _ = ball_flight(reference, p0, v0, seconds=5.0)
    t_land = (v0[2] + math.sqrt(v0[2] ** 2 + 2 * VB_G * (p0[2] - VB_R))) / VB_G
    first = int(np.argmax(floor))
    assert floor[first] and first == int(np.argmax(ref_floor)) == math.ceil(t_land / 0.1 - 1e-9) - 1
    t = 0.1 * np.arange(1, first + 1)
    exact = _ballistic(p0, v0, t)
    assert np.abs(ps[:first] - exact).max() < 1e-3 and np.abs(ref[:first] - exact).max() < 1e-3
    assert abs(ps[:first, 2].max() - ref[:first, 2].max()) < 1e-3


def test_parity_ball_drop_bounces_with_the_set_restitution(backend, reference):
    """A 3 m drop: the first floor contact on the same step on both, the bounce's vertical
    speed -0.8 times the impact speed (within 0.5 %) and its apex at r + e² (h - r) (1 cm)."""
    h = 3.0
    ps, vs, floor, _ = ball_flight(backend, (5.0, 5.0, h), (0.0, 0.0, 0.0), seconds=4.0)
    ref, ref_vs, ref_floor, _ = ball_flight(reference, (5.0, 5.0, h), (0.0, 0.0, 0.0), seconds=4.0)
    first = int(np.argmax(floor))
    assert first == int(np.argmax(ref_floor))
    v_impact = math.sqrt(2 * VB_G * (h - VB_R))
    t_up = 0.1 * (first + 1) - math.sqrt(2 * (h - VB_R) / VB_G)     # time since the bounce
    assert vs[first, 2] + VB_G * t_up == pytest.approx(VB_E * v_impact, rel=5e-3)
    second = first + 1 + int(np.argmax(floor[first + 1:]))
    apex = VB_R + VB_E ** 2 * (h - VB_R)
    assert abs(ps[first:second, 2].max() - apex) < 0.01 and abs(ref[first:second, 2].max() - apex) < 0.01


def test_parity_ball_off_the_net_and_the_walls(backend, reference):
    """A low ball into the net and a ball against a border come back as on the reference:
    the rebound speed within 5 %, the step it turns within one."""
    walls = [((10.0, -1.0), (10.0, 11.0), 3.0), ((20.05, -1.0), (20.05, 11.0), None)]
    for p0, v0 in (((8.0, 5.0, 2.0), (4.0, 0.0, 0.5)), ((17.0, 5.0, 2.0), (-4.0, 0.0, 0.5))):
        p0 = (p0[0] if v0[0] > 0 else 18.0, *p0[1:])
        v0 = v0 if p0[0] < 10 else (abs(v0[0]), *v0[1:])
        ps, vs, _, _ = ball_flight(backend, p0, v0, seconds=1.5, walls=walls, robots=((2.0, 1.0),))
        ref, ref_vs, _, _ = ball_flight(reference, p0, v0, seconds=1.5, walls=walls, robots=((2.0, 1.0),))
        turn, ref_turn = int(np.argmax(vs[:, 0] < 0)), int(np.argmax(ref_vs[:, 0] < 0))
        assert vs[turn, 0] < 0 and abs(turn - ref_turn) <= 1
        assert vs[-1, 0] == pytest.approx(ref_vs[-1, 0], rel=0.05)


def test_parity_ball_off_an_agent(backend, reference):
    """The ball dropped onto a standing agent's top and thrown at its side: the first touch on
    the same step as the reference (within one) and the rebound velocity within 10 % (a 3D
    sphere on Bullet against the 2.5D model: the bound the parity table relies on)."""
    for p0, v0 in (((5.0, 5.0, 3.0), (0.0, 0.0, 0.0)), ((3.0, 5.0, 0.6), (3.0, 0.0, 1.0))):
        ps, vs, _, hit = ball_flight(backend, p0, v0, seconds=1.5, robots=((5.0, 5.0),))
        ref, ref_vs, _, ref_hit = ball_flight(reference, p0, v0, seconds=1.5, robots=((5.0, 5.0),))
        first, ref_first = int(np.argmax(hit)), int(np.argmax(ref_hit))
        assert hit[first] and ref_hit[ref_first] and abs(first - ref_first) <= 1
        after = min(first, ref_first) + 2
        assert np.linalg.norm(vs[after] - ref_vs[after]) <= 0.1 * np.linalg.norm(ref_vs[after]) + 0.05


def sideways_push(cls, angle_deg, seconds=2.0):
    """key_to_door robots: B, touching A from behind (A holds still with its traction), drives
    at ``angle_deg`` off the line of centres. Returns A's and B's displacements (2,) each."""
    w = cls((0, 0, 20, 10), 0.1)
    w.add_robots(ROBOT, [[5.0, 5.0], [5.0 - 2 * R, 5.0]], [0.0, 0.0])
    a = math.radians(angle_deg)
    run_scenario(w, lambda w, k: ([0.0, math.cos(a)], [0.0, math.sin(a)], [0.0, 0.0]),
                 int(round(seconds / w.dt)), lambda w: None)
    p = w.robot_positions()
    return p[0] - [5.0, 5.0], p[1] - [5.0 - 2 * R, 5.0]


@pytest.mark.parametrize("angle", [55, 70])
def test_parity_a_robot_pushing_another_sideways(backend, reference, angle):
    """Crowding (the button): a robot drives into a robot that holds still, 55° or 70° off
    their line of centres, more than friction 1 holds (45°): it slides round the other.
    Both robots end within 5 cm of where they end on the reference. (Closer to the line of
    centres two equal tractions tie, and which robot gives way is the engine's rounding:
    on Bullet, whose traction limits are per axis, the held robot creeps at 5 cm/s; that
    case is not compared.)"""
    a, b = sideways_push(backend, angle)
    ra, rb = sideways_push(reference, angle)
    assert np.linalg.norm(a - ra) < 0.05 and np.linalg.norm(b - rb) < 0.05, (a, ra, b, rb)


@pytest.mark.parametrize("jump", [False, True])
def test_parity_ball_off_an_agents_rim(backend, reference, jump):
    """The heuristic's hit: the ball falls on a standing or jumping agent's top, from its
    centre out past its rim. The rebound velocity agrees with the reference within 0.35 m/s
    up to 0.15 m past the rim (a 3D cylinder in Bullet against the 2.5D model's closest-point
    normal; further out, grazing contacts part): the bound behind volleyball's parity row."""
    def rebound(cls, off):
        _need(cls, "vertical", "ball")
        w = cls((0, 0, 20, 10), 0.1)
        w.add_robots(VB_AGENT, [[5.0, 5.0]], [0.0])
        w.set_gravity(VB_G, robots=VB_G_AGENTS)
        w.add_ball(VB_R, VB_M, VB_E, (5.0 + off, 5.0, 3.6 if jump else 2.2), (0.0, 0.0, -3.0))
        if jump:
            w.robot_jump(np.array([True]), math.sqrt(2 * VB_G_AGENTS * 2.0))
        first = None
        for k in range(25):
            w.step()
            if first is None and w.ball_robot_contacts().any():
                first = k
            if first is not None and k == first + 2:
                return first, w.ball_state()[1]
        raise AssertionError(f"{cls.name}: the ball never touched the agent (offset {off} m)")
    for off in (0.0, 0.3, 0.55, 0.65):
        (k, v), (rk, rv) = rebound(backend, off), rebound(reference, off)
        assert abs(k - rk) <= 1 and np.linalg.norm(v - rv) <= 0.35, (off, k, v, rk, rv)


def push_off_centre(cls, k, at_deg, seconds=5.0):
    """key_to_door: k robots in a column drive +x into a food item, the first touching it
    ``at_deg`` round from straight behind. Returns the food's displacement (2,), its turn,
    robots touching it per step and the deepest overlap."""
    robot = RobotSpec(radius=R, mass=1.0, max_speed=1.0, max_turn_rate=2.0, max_force=F, height=2 * R)
    w = cls((0, 0, 30, 20), 0.1)
    c, reach = np.array([10.0, 10.0]), KD_FOOD.size / 2 + R + 0.002
    a = math.radians(at_deg)
    first = c + reach * np.array([-math.cos(a), math.sin(a)])
    w.add_robots(robot, [first - [(2 * R + 0.002) * j, 0.0] for j in range(k)], np.zeros(k))
    w.add_body(KD_FOOD, c)
    go = (np.ones(k), np.zeros(k), np.zeros(k))
    touching, worst = run_scenario(w, lambda w, i: go, int(round(seconds / w.dt)),
                                   lambda w: int(w.robot_body_contacts()[:, 0].sum()))
    return w.body_positions()[0] - c, float(w.body_angles()[0]), np.array(touching), worst


def couple_on_food(cls, inward_deg=45.0, seconds=2.0):
    """collective_transport: two robots on opposite sides of a food item drive opposite ways
    along its rim, pressing in at ``inward_deg``: a couple that only friction passes on.
    Returns the food's turn and displacement and the deepest overlap."""
    w = cls((0, 0, 40, 40), 0.1)
    c, reach = np.array([20.0, 20.0]), CT_FOOD.size / 2 + CT_ROBOT.radius + 0.005
    a = math.radians(inward_deg)
    w.add_robots(CT_ROBOT, [c + [0.0, reach], c - [0.0, reach]], [-a, math.pi - a])
    w.add_body(CT_FOOD, c)
    go = (np.ones(2), np.zeros(2), np.zeros(2))
    _, worst = run_scenario(w, lambda w, i: go, int(round(seconds / w.dt)), lambda w: None)
    return float(w.body_angles()[0]), w.body_positions()[0] - c, worst


def food_into_obstacle(cls, obstacle, offset, seconds=5.0):
    """key_to_door: six robots in a column drive a food item +x into a second food item
    (``obstacle`` "food", its centre ``offset`` m off the line) or into a wall at 45° across
    the way (``obstacle`` "wall"). Returns the pushed food's and the other food's
    displacements, the pushed one's turn and the deepest overlap."""
    robot = RobotSpec(radius=R, mass=1.0, max_speed=1.0, max_turn_rate=2.0, max_force=F, height=2 * R)
    w = cls((0, 0, 30, 20), 0.1)
    c = np.array([10.0, 10.0])
    half = KD_FOOD.size / 2
    if obstacle == "wall":
        w.add_wall((c[0] + 0.6, c[1] - 2.0), (c[0] + 4.6, c[1] + 2.0), 0.1)
    k = 6
    w.add_robots(robot, [c - [half + R + 0.002 + (2 * R + 0.002) * j, 0.0] for j in range(k)], np.zeros(k))
    w.add_body(KD_FOOD, c)
    other = c + [KD_FOOD.size + 0.6, offset]
    if obstacle == "food":
        w.add_body(KD_FOOD, other)
    go = (np.ones(k), np.zeros(k), np.zeros(k))
    _, worst = run_scenario(w, lambda w, i: go, int(round(seconds / w.dt)), lambda w: None)
    p = w.body_positions()
    moved_other = p[1] - other if obstacle == "food" else np.zeros(2)
    return p[0] - c, moved_other, float(w.body_angles()[0]), worst


def robot_along_moving_food(cls, at_deg, toward_deg, seconds=8.0):
    """collective_transport's crowd: two robots push a food item +x from behind; a third,
    touching it ``at_deg`` round from straight behind, drives at ``toward_deg`` into it
    from the push's direction, so it presses on the moving food off centre and slides
    along it. Returns the food's displacement, the third robot's, the steps it touches the
    food and the deepest overlap."""
    w = cls((0, 0, 60, 30), 0.1)
    r = CT_ROBOT.radius
    c, reach = np.array([15.0, 15.0]), CT_FOOD.size / 2 + r + 0.01
    a = math.radians(at_deg)
    side = c + reach * np.array([-math.cos(a), math.sin(a)])
    w.add_robots(CT_ROBOT, [c + [-reach, r + 0.01], c + [-reach, -r - 0.01], side],
                 [0.0, 0.0, -math.radians(toward_deg)])
    w.add_body(CT_FOOD, c)
    go = (np.ones(3), np.zeros(3), np.zeros(3))
    touching, worst = run_scenario(w, lambda w, i: go, int(round(seconds / w.dt)),
                                   lambda w: bool(w.robot_body_contacts()[2, 0]))
    return w.body_positions()[0] - c, w.robot_positions()[2] - side, int(np.sum(touching)), worst


@pytest.mark.parametrize("k, at", [(6, 20), (6, 40), (4, 40)])
def test_parity_food_pushed_off_centre(backend, reference, k, at):
    """key_to_door's swarm pushing food off centre (a column of k robots, the first touching
    it ``at``° round from behind). At 20° the food goes straight (within 5 % + 5 cm, turned
    under 0.05 rad); at 40° the friction torque turns it by more than its floor friction's
    (2/3) F R, it rolls away from under the column and stops (under 1.5 m, turned 0.4 rad or
    more, within 0.35 rad of the reference). Before bodies had pymunk's floor friction on
    pybullet (its floor's spinning friction held a turning body with about 1 m times its
    weight) food there never turned and went 4.8 m."""
    d, turn, touching, worst = push_off_centre(backend, k, at)
    ref, ref_turn, ref_touching, ref_worst = push_off_centre(reference, k, at)
    assert worst <= MAX_OVERLAP and ref_worst <= MAX_OVERLAP, (worst, ref_worst)
    if at <= 20:
        assert ref[0] > 3.0 and abs(d[0] - ref[0]) <= 0.05 * ref[0] + 0.05, (d, ref)
        assert abs(turn) < 0.05 and abs(ref_turn) < 0.05, (turn, ref_turn)
    else:
        assert abs(d[0]) < 1.5 and abs(ref[0]) < 1.5, (d, ref)
        assert abs(turn) >= 0.4 and abs(ref_turn) >= 0.4 and abs(turn - ref_turn) <= 0.35, (turn, ref_turn)


@pytest.mark.parametrize("inward", [30, 45])
def test_parity_friction_couple_turns_food(backend, reference, inward):
    """Friction of food on the floor while it turns: two robots on opposite sides of a
    collective_transport food item drive opposite ways pressing in at ``inward``°, a couple
    that only robot-food friction passes on. The food turns as on the reference (within 0.1
    rad after 2 s; the reference turns more than 0.2) and does not move (under 1 cm)."""
    turn, d, worst = couple_on_food(backend, inward)
    ref_turn, ref_d, ref_worst = couple_on_food(reference, inward)
    assert worst <= MAX_OVERLAP and ref_worst <= MAX_OVERLAP, (worst, ref_worst)
    assert abs(ref_turn) > 0.2 and abs(turn - ref_turn) <= 0.1, (turn, ref_turn)
    assert np.abs(d).max() < 0.01 and np.abs(ref_d).max() < 0.01, (d, ref_d)


@pytest.mark.parametrize("obstacle, offset", [("food", 0.0), ("food", 0.4), ("wall", 0.0)])
def test_parity_food_pushed_into_food_or_a_wall(backend, reference, obstacle, offset):
    """key_to_door's jams: six robots push a food item into a second one (centred or 0.4 m
    off the line; food-food friction is contact_friction squared on both) or into a wall
    at 45°, along which it slides. Both items end within 5 cm + 5 % of where they end on
    the reference, the pushed one turned within 0.03 rad of it."""
    d, other, turn, worst = food_into_obstacle(backend, obstacle, offset)
    ref, ref_other, ref_turn, ref_worst = food_into_obstacle(reference, obstacle, offset)
    assert worst <= MAX_OVERLAP and ref_worst <= MAX_OVERLAP, (worst, ref_worst)
    assert np.linalg.norm(d - ref) <= 0.05 * np.linalg.norm(ref) + 0.05, (d, ref)
    assert np.linalg.norm(other - ref_other) <= 0.05 * np.linalg.norm(ref_other) + 0.05, (other, ref_other)
    assert abs(turn - ref_turn) <= 0.03, (turn, ref_turn)


@pytest.mark.parametrize("at, toward", [(70, 30), (60, 45), (80, 80)])
def test_parity_a_robot_sliding_along_moving_food(backend, reference, at, toward):
    """collective_transport's crowd round the food: a robot pressing on moving food off
    centre (heading ``toward``° below the push, 80°: at the food's centre) is dragged along
    it and slides. The food ends within 2 % + 5 cm of the reference's displacement, the
    sliding robot within 10 cm of where it ends there, touching on as many steps (within 5).
    (While a differential robot's drive kept 0.3 F across its velocity error on pybullet,
    the food went 14 % less far at 80°/80° and the sliding robot ended 0.6 m off.)"""
    d, robot, touching, worst = robot_along_moving_food(backend, at, toward)
    ref, ref_robot, ref_touching, ref_worst = robot_along_moving_food(reference, at, toward)
    assert worst <= MAX_OVERLAP and ref_worst <= MAX_OVERLAP, (worst, ref_worst)
    assert ref[0] > 3.0 and np.linalg.norm(d - ref) <= 0.02 * np.linalg.norm(ref) + 0.05, (d, ref)
    assert np.linalg.norm(robot - ref_robot) <= 0.1, (robot, ref_robot)
    assert abs(touching - ref_touching) <= 5, (touching, ref_touching)


def push_a_turning_robot(cls, angle_deg, turn, seconds=1.5):
    """collective_transport robots: B, touching A, drives at it ``angle_deg`` off their line
    of centres while A holds its place (forward 0) turning at ``turn`` rad/s. Returns A's and
    B's displacements and the deepest overlap."""
    w = cls((0, 0, 20, 10), 0.1)
    r = CT_ROBOT.radius
    a = math.radians(angle_deg)
    pa = np.array([5.0, 5.0])
    pb = pa - (2 * r + 0.001) * np.array([math.cos(a), math.sin(a)])
    w.add_robots(CT_ROBOT, [pa, pb], [0.3, 0.0])
    cmd = (np.array([0.0, 1.0]), np.zeros(2), np.array([turn, 0.0]))
    _, worst = run_scenario(w, lambda w, k: cmd, int(round(seconds / w.dt)), lambda w: None)
    p = w.robot_positions()
    return p[0] - pa, p[1] - pb, worst


@pytest.mark.parametrize("angle, turn", [(0, -1.5), (20, -1.5), (32, -1.5), (60, 0.0)])
def test_parity_a_turning_robot_pushed_by_another(backend, reference, angle, turn):
    """collective_transport's nest and crowd: a robot turning in place while another drives
    into it. A turning robot's rim moves at its turn rate times its radius and rubs on what
    it touches (pymunk's robots turn at the commanded rate, with an infinite moment), so it
    gives way where a robot that only held its place would not, and at 60° off the line of
    centres the pusher slides round it. Both end within 5 cm of where they end on the
    reference. (With robots whose sphere did not turn, pybullet's turning robot held.)"""
    a, b, worst = push_a_turning_robot(backend, angle, turn)
    ra, rb, ref_worst = push_a_turning_robot(reference, angle, turn)
    assert worst <= MAX_OVERLAP and ref_worst <= MAX_OVERLAP, (worst, ref_worst)
    assert np.linalg.norm(a - ra) <= 0.05 and np.linalg.norm(b - rb) <= 0.05, (a, ra, b, rb)


def test_the_callers_ball_vectors_never_move(backend):
    """add_ball and set_ball_state copy their arguments: the caller's arrays stay as they were
    while the ball flies (the interface copies at its boundary, harness.sim.physics.vec3)."""
    w = vertical_world(backend, "vertical", "ball")
    p0, v0 = np.array([5.0, 5.0, 2.0]), np.array([1.0, 0.0, 3.0])
    w.add_ball(BALL_R, BALL_MASS, E, p0, v0)
    fly(w, 0.5)
    assert p0.tolist() == [5.0, 5.0, 2.0] and v0.tolist() == [1.0, 0.0, 3.0]
    p1, v1 = np.array([7.0, 3.0, 1.5]), np.array([0.0, 2.0, 0.0])
    w.set_ball_state(p1, v1)
    fly(w, 0.5)
    assert p1.tolist() == [7.0, 3.0, 1.5] and v1.tolist() == [0.0, 2.0, 0.0]
    assert w.ball_state()[0].tolist() != p1.tolist()


@pytest.mark.parametrize("shape", geometry.SHAPES)
def test_contact_is_an_overlap_or_a_gap_within_the_tolerance(backend, shape):
    """One contact definition on every backend (harness.sim.physics.CONTACT_TOLERANCE, 1 mm):
    a robot placed exactly touching a body, or 0.5 mm from it, touches it; 3 mm away it
    does not."""
    from harness.sim.physics import CONTACT_TOLERANCE
    for gap, touching in ((0.0, True), (0.5e-3, True), (3e-3, False)):
        w = backend((0, 0, 10, 5), 0.1)
        v = geometry.outline(shape, 0.6)
        # Straight left of the outline's leftmost point (the body's centre is at (3, 2.5)).
        left = 0.3 if v is None else float(-v[:, 0].min())
        y = 2.5 if v is None else 2.5 + float(v[np.argmin(v[:, 0]), 1])
        w.add_robots(ROBOT, [[3.0 - left - R - gap, y]], [0.0])
        w.add_body(food_spec(shape), (3.0, 2.5))
        g = w.robot_body_gaps()[0, 0]
        assert g == pytest.approx(gap, abs=1e-9), (shape, gap, g)
        assert bool(w.robot_body_contacts()[0, 0]) is touching
        assert bool(g <= CONTACT_TOLERANCE) is touching
