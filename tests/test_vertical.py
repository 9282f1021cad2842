"""The vertical axis (features "vertical" and "ball"), checked on every backend that offers it.

The numbers are the thesis's volleyball scene (SPEC.md, task 2): agents 1 m high
and 20 kg that jump at most 2 m, a ball hit over a 3 m net. Backends without the
features are skipped by name; one test checks that a featureless backend refuses
them with a sentence naming itself and the feature.
"""

import math

import numpy as np
import pytest

from harness import plugins
from harness.sim.physics import RobotSpec, UnsupportedFeature

_, REGISTRY = plugins.build(entry_points=False)
BACKENDS = sorted(REGISTRY.backends)

G = 9.81
BALL_R, BALL_MASS, E = 0.2, 0.3, 0.8
AGENT = RobotSpec(radius=0.5, mass=20.0, max_speed=1.5, max_turn_rate=3.0, max_force=200.0, height=1.0)
JUMP_2M = math.sqrt(2 * G * 2.0)


def world(backend, *features, dt=0.05, robots=((18.0, 8.0),), walls=()):
    """A 20 x 10 m floor with gravity on, robots at ``robots`` and walls (start, end, height)."""
    cls = REGISTRY.backends[backend]
    missing = [f for f in features if f not in cls.features]
    if missing:
        pytest.skip(f"backend {backend!r} does not offer {', '.join(missing)}")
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


@pytest.mark.parametrize("backend", BACKENDS)
def test_dropped_ball_lands_on_time_and_bounces_to_e_squared(backend):
    w = world(backend, "vertical", "ball")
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


@pytest.mark.parametrize("backend", BACKENDS)
def test_thrown_ball_lands_where_ballistics_say(backend):
    w = world(backend, "vertical", "ball", dt=0.01)
    x0, z0, vx = 2.0, 3.0, 4.0
    w.add_ball(BALL_R, BALL_MASS, E, (x0, 5.0, z0), (vx, 0.0, 0.0))
    ps, vs, _, floor = fly(w, 1.5)
    first = int(np.argmax(floor))
    assert floor[first]
    t = math.sqrt(2 * (z0 - BALL_R) / G)
    assert abs(ps[first, 0] - (x0 + vx * t)) < 0.05
    assert np.allclose(vs[:, 0], vx)   # no drag, no floor friction


@pytest.mark.parametrize("backend", BACKENDS)
def test_robot_jump_peaks_at_two_metres_and_lands(backend):
    w = world(backend, "vertical", robots=[(3.0, 5.0), (6.0, 5.0), (9.0, 5.0)])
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


@pytest.mark.parametrize("backend", BACKENDS)
def test_jump_without_gravity_says_to_set_it(backend):
    cls = REGISTRY.backends[backend]
    if "vertical" not in cls.features:
        pytest.skip(f"backend {backend!r} does not offer vertical")
    w = cls((0, 0, 20, 10), 0.05)
    w.add_robots(AGENT, [[3.0, 5.0]], [0.0])
    assert np.all(w.robot_heights() == 0)
    with pytest.raises(Exception, match="set_gravity"):
        w.robot_jump(np.array([True]), JUMP_2M)


@pytest.mark.parametrize("backend", BACKENDS)
def test_ball_bounces_off_a_standing_robots_top(backend):
    w = world(backend, "vertical", "ball", robots=[(3.0, 5.0), (6.0, 5.0)])
    w.add_ball(BALL_R, BALL_MASS, E, (3.0, 5.0, 3.0), (0.0, 0.0, 0.0))
    ps, vs, hits, floor = fly(w, 1.0)
    first = int(np.argmax(hits.any(axis=1)))
    assert hits[first].tolist() == [True, False]
    assert not floor[: first + 1].any()
    assert vs[first, 2] > 0   # going up again
    assert ps[first:, 2].min() >= AGENT.height + BALL_R - 0.02
    assert ps[first:, 2].max() > AGENT.height + BALL_R + 0.5 * E ** 2 * (3.0 - AGENT.height - BALL_R)


@pytest.mark.parametrize("backend", BACKENDS)
def test_ball_moving_sideways_into_a_robot_comes_back(backend):
    w = world(backend, "vertical", "ball", robots=[(3.0, 5.0), (6.0, 5.0)])
    w.add_ball(BALL_R, BALL_MASS, E, (1.5, 5.0, 0.7), (5.0, 0.0, 0.0))
    ps, vs, hits, _ = fly(w, 0.5)
    first = int(np.argmax(hits.any(axis=1)))
    assert hits[first].tolist() == [True, False]
    assert vs[first, 0] == pytest.approx(-E * 5.0, abs=0.2)
    assert ps[:, 0].max() < 3.0 - AGENT.radius


NET = ((10.0, -50.0), (10.0, 60.0))   # wider than the court: nothing flies round it


def _throw_at_net(backend, z0, height, vx=6.0):
    w = world(backend, "vertical", "ball", walls=[(*NET, height)])
    w.add_ball(BALL_R, BALL_MASS, E, (8.0, 5.0, z0), (vx, 0.0, 0.0))
    ps, vs, _, _ = fly(w, 0.8)
    return ps, vs


@pytest.mark.parametrize("backend", BACKENDS)
def test_net_stops_a_low_ball_and_lets_a_high_one_over(backend):
    ps, vs = _throw_at_net(backend, 2.0, 3.0)   # ~1.6 m high at the net
    assert ps[:, 0].max() < 10.0 - 0.05 - BALL_R + 0.02
    assert vs[-1, 0] == pytest.approx(-E * 6.0, abs=0.2)
    ps, vs = _throw_at_net(backend, 5.0, 3.0)   # ~4.6 m high: its bottom clears 3 m
    assert ps[-1, 0] > 10.5
    assert vs[-1, 0] == pytest.approx(6.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_walls_of_unbounded_height_always_stop_the_ball(backend):
    for z0 in (2.0, 5.0, 20.0):
        ps, vs = _throw_at_net(backend, z0, None)
        assert ps[:, 0].max() < 10.0 - 0.05 - BALL_R + 0.02
        assert vs[-1, 0] < 0


@pytest.mark.parametrize("backend", BACKENDS)
def test_ball_bounces_up_off_the_top_of_the_net_and_passes_an_open_door(backend):
    w = world(backend, "vertical", "ball", walls=[(*NET, 3.0)])
    w.add_ball(BALL_R, BALL_MASS, E, (10.0, 5.0, 5.0), (0.0, 0.0, 0.0))
    ps, vs, _, floor = fly(w, 0.8)
    assert ps[:, 2].min() > 3.0 + BALL_R - 0.02 and vs[-1, 2] > 0 and not floor.any()
    # A door is a wall of unbounded height while it is there, and nothing once opened.
    w = world(backend, "vertical", "ball")
    door = w.add_barrier(*NET)
    w.add_ball(BALL_R, BALL_MASS, E, (8.0, 5.0, 6.0), (6.0, 0.0, 0.0))
    ps, _, _, _ = fly(w, 0.8)
    assert ps[:, 0].max() < 10.0 - BALL_R
    w.set_barrier(door, False)
    w.set_ball_state((8.0, 5.0, 6.0), (6.0, 0.0, 0.0))
    ps, _, _, _ = fly(w, 0.8)
    assert ps[-1, 0] > 10.5


@pytest.mark.parametrize("backend", BACKENDS)
def test_ball_state_is_a_copy_and_set_ball_state_teleports(backend):
    w = world(backend, "vertical", "ball")
    w.add_ball(BALL_R, BALL_MASS, E, (5.0, 5.0, 2.0), (1.0, 0.0, 0.0))
    p, v = w.ball_state()
    p[:] = 0.0
    v[:] = 0.0
    assert w.ball_state()[0].tolist() == [5.0, 5.0, 2.0]
    assert w.ball_state()[1].tolist() == [1.0, 0.0, 0.0]
    w.set_ball_state((7.0, 3.0, 1.5), (0.0, 2.0, 0.0))
    p, v = w.ball_state()
    assert p.tolist() == [7.0, 3.0, 1.5] and v.tolist() == [0.0, 2.0, 0.0]


@pytest.mark.parametrize("backend", BACKENDS)
def test_backend_without_the_features_refuses_by_name(backend):
    base = REGISTRY.backends[backend]
    flat = type("FlatWorld", (base,), {"name": f"flat-{backend}", "features": frozenset()})
    w = flat((0, 0, 20, 10), 0.05)
    w.add_robots(AGENT, [[3.0, 5.0]], [0.0])
    assert np.all(w.robot_heights() == 0)
    for call, feature in ((lambda: w.set_gravity(G), "vertical"),
                          (lambda: w.robot_jump(np.array([True]), 1.0), "vertical"),
                          (lambda: w.add_ball(BALL_R, BALL_MASS, E, (1, 1, 1), (0, 0, 0)), "ball"),
                          (w.ball_state, "ball"), (w.ball_robot_contacts, "ball")):
        with pytest.raises(UnsupportedFeature, match=rf"flat-{backend}.*{feature}"):
            call()
