"""The parity part of the conformance suite (:mod:`harness.sim.conformance`): scripted
scenarios from each built-in task run on the backend under test and on the reference
backend, pymunk, compared within the tolerances each check states: k robots pushing
collective_transport's and key_to_door's food (its displacement, who touches it), nine
robots crowding the button (the count on it), robots and agents driven into walls, borders
and the net (where they stop), a robot pushing another sideways (both end positions),
turning at 3 rad/s (the angle), food pushed off centre (its path and turn), a friction
couple on food (its turn), food pushed into food or a wall, a robot sliding along moving
food (where food and robot end), a robot turning in place pushed by another (where both
end), and volleyball's ball: flights (every step's position against exact ballistics, the
peak, the step the point ends), a drop's bounce (restitution 0.8 and its apex), rebounds
off the net and the walls, off an agent's top, side and rim (the step of the touch, the
rebound velocity). In every one of these no two bodies overlap by more than
``MAX_OVERLAP`` (5 mm) on either backend. A pytest module, as
:mod:`harness.sim.conformance.checks` (whose ``backend`` fixture it uses).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.sim import ballistic
from harness.sim.conformance.checks import (F, REGISTRY, ROBOT, R, _need,  # noqa: F401
                                           backend)  # the fixture, used by name
from harness.sim.physics import BodySpec, RobotSpec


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
