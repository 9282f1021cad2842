"""pymunk's free-flight step (PymunkWorld._step_free): a ball free of walls and robots, and
airborne robots, flown in one exact update per step instead of one per substep, give the
substeps' numbers up to floating-point rounding, and the same discrete events."""

from __future__ import annotations

import numpy as np
import pytest

from harness.sim.physics import RobotSpec
from plugins.backends.pymunk_backend import PymunkWorld

SPEC = RobotSpec(radius=0.5, mass=20.0, max_speed=1.5, max_turn_rate=3.0, max_force=200.0,
                 drive="holonomic", height=1.0)


def _world(ball_xy, ball_z, ball_v):
    w = PymunkWorld((0.0, 0.0, 40.0, 20.0), 0.1)
    w.add_wall((0.0, -0.1), (40.0, -0.1), 0.2, height=1.0)
    w.add_robots(SPEC, np.array([[3.0, 3.0], [6.0, 3.0]]), np.zeros(2))
    w.set_gravity(2.45, robots=9.81)
    w.add_ball(0.25, 0.27, 0.8, (*ball_xy, ball_z), ball_v)
    return w


def _substep_everywhere(w):
    """The same world stepping as before the free-flight path: every step through the
    substep loop (a robot bound of 0 m/s: the contact tests run and find nothing)."""
    original = w._ball_neighbours

    def neighbours(g, g_robots):
        walls, speed = original(g, g_robots)
        return walls, (0.0 if speed is None else speed)
    w._ball_neighbours = neighbours
    return w


@pytest.mark.parametrize("ball_v", [(0.0, 0.0, 0.0), (1.3, -0.4, 4.0)])
def test_free_flight_in_one_update_is_the_substeps_flight_up_to_rounding(ball_v):
    fast = _world((25.0, 12.0), 7.0, ball_v)
    slow = _substep_everywhere(_world((25.0, 12.0), 7.0, ball_v))
    free_steps = 0
    counted = fast._step_free

    def count(*args):
        nonlocal free_steps
        free_steps += 1
        counted(*args)
    fast._step_free = count
    bounces = 0
    for t in range(120):   # drops, bounces on the floor (at the exact time) and flies on
        for w in (fast, slow):
            w.set_robot_commands(np.array([1.0, -1.0]), np.zeros(2), np.zeros(2))
            if t % 15 == 0:
                w.robot_jump(np.array([True, t % 30 == 0]), 6.26)
            w.step()
        (p1, v1), (p2, v2) = fast.ball_state(), slow.ball_state()
        assert np.abs(p1 - p2).max() <= 1e-9 and np.abs(v1 - v2).max() <= 1e-9
        assert np.abs(fast.robot_heights() - slow.robot_heights()).max() <= 1e-12
        assert np.array_equal(fast.robot_heights() == 0.0, slow.robot_heights() == 0.0)  # landings
        assert fast.ball_floor_contact() == slow.ball_floor_contact()
        assert np.array_equal(fast.robot_positions(), slow.robot_positions())  # planar: untouched
        bounces += fast.ball_floor_contact()
    assert bounces >= 2 and free_steps >= 60   # both paths were exercised


def test_substeps_straight_into_chipmunk_are_space_step_to_the_bit(monkeypatch):
    import plugins.backends.pymunk_backend as backend

    def run():
        w = PymunkWorld((0.0, 0.0, 10.0, 10.0), 0.1)
        w.add_wall((0.0, 5.0), (10.0, 5.0), 0.2)
        w.add_robots(SPEC, np.array([[4.0, 3.0], [5.2, 3.0], [5.0, 4.2]]), np.zeros(3))
        out = []
        for t in range(40):   # robots pushing each other into the wall
            w.set_robot_commands(np.array([1.5, -1.5, 0.0]), np.array([1.0, 1.0, 1.5]), np.full(3, 0.5))
            w.step()
            out.append(np.concatenate([w.robot_positions().ravel(), w.robot_velocities().ravel(),
                                       w.robot_headings()]))
        return np.array(out)

    assert backend._DIRECT_STEP
    direct = run()
    monkeypatch.setattr(backend, "_DIRECT_STEP", False)
    assert np.array_equal(direct, run())
    assert np.ptp(direct[:, 1]) > 0.5   # they moved (into the wall and one another)
