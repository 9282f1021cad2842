"""The backend checks of the conformance suite (:mod:`harness.sim.conformance`): what every
physics backend must do, on its own. The cross-backend comparisons are in
:mod:`harness.sim.conformance.parity`. A pytest module: run it through
``harness conformance NAME`` (or :func:`harness.sim.conformance.run`).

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
makes sure a featureless copy of the backend refuses those calls by name. The
contact definition (an overlap or a gap of at most 1 mm) and the copies at the
interface (the caller's ball vectors never move) are checked on every backend.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from harness import plugins
from harness.sim import geometry
from harness.sim.conformance import selected_backends
from harness.sim.camera import FLOOR, FOOD, NEST, PALETTE, SKY, WALL, CameraSpec, pixel_fractions
from harness.sim.camera import ROBOT as ROBOT_LABEL
from harness.sim.hits import HIT_BARRIER, HIT_BODY, HIT_NONE, HIT_ROBOT, HIT_WALL
from harness.sim.physics import BodySpec, RobotSpec, UnsupportedFeature, ray_origins

_, REGISTRY = plugins.build()
BACKEND_NAMES = selected_backends(REGISTRY)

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
