"""volleyball on every registered backend with the vertical axis: PettingZoo API, determinism,
the rules (scoring, double hit, touched), rewards, jumps and the net, mirrored observations, IR
sensors, and the scripted heuristic against random. Backends without the features are skipped
by name."""

import math

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from harness import plugins
from harness.config import ConfigError
from tasks.volleyball import AGENT_RADIUS, N_BASE, NET_X, Volleyball, _mirror
from tasks.volleyball import parallel_env
from harness.errors import UsageError

_, REGISTRY = plugins.build(entry_points=False)
BACKENDS = sorted(REGISTRY.backends)
NOOP = np.zeros(4, int)
AGENTS = ["blue_0", "blue_1", "purple_0", "purple_1"]


def make(backend, **cfg):
    cls = REGISTRY.backends[backend]
    missing = sorted(Volleyball.required_features - set(cls.features))
    if missing:
        pytest.skip(f"backend {backend!r} does not offer {', '.join(missing)}")
    return Volleyball(backend=cls, config=cfg)


def stage(env, robots, ball, velocity=(0.0, 0.0, 0.0), headings=None, seed=0):
    """Reset, then put the agents (4, 2) and the ball where a test wants them."""
    env.reset(seed=seed)
    robots = np.asarray(robots, float)
    if headings is None:
        headings = np.where(np.arange(4) < 2, 0.0, math.pi)
    env.world.set_robot_poses(robots, np.asarray(headings, float))
    env.world.set_ball_state(ball, velocity)


def run(env, actions=None, limit=400):
    """Step until the point ends (or ``limit``); the per-step results."""
    out = []
    for _ in range(limit):
        obs, rew, term, trunc, _ = env.step(actions or {a: NOOP for a in env.agents})
        out.append((obs, rew, term, trunc))
        if not env.agents:
            break
    return out


FAR = [[2.0, 2.0], [2.0, 8.0], [18.0, 2.0], [18.0, 8.0]]   # agents out of the ball's way


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n_rays", [0, 20])
def test_parallel_api(backend, n_rays):
    parallel_api_test(make(backend, n_rays=n_rays), num_cycles=200)


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_actions_identical_for_500_steps(backend):
    a, b = make(backend, reward="dense", n_rays=6), make(backend, reward="dense", n_rays=6)
    oa, _ = a.reset(seed=7)
    ob, _ = b.reset(seed=7)
    rng = np.random.default_rng(0)
    episodes = 0
    for _ in range(500):
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
        acts = {agent: rng.integers([3, 3, 3, 2]) for agent in a.agents}
        oa, ra, ta, tra, _ = a.step(acts)
        ob, rb, tb, trb, _ = b.step(acts)
        assert ra == rb and ta == tb and tra == trb
        if not a.agents:
            assert not b.agents
            np.testing.assert_equal(a.episode_summary(), b.episode_summary())   # NaN == NaN
            episodes += 1
            oa, _ = a.reset(seed=100 + episodes)
            ob, _ = b.reset(seed=100 + episodes)
    assert episodes >= 5
    c = make(backend)
    first = c.reset(seed=8)[0]
    assert not all(np.array_equal(first[k], a.reset(seed=7)[0][k]) for k in first)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("ball_x,loser", [(3.0, "blue"), (17.0, "purple")])
def test_ball_landing_on_a_side_loses_the_point_for_that_side(backend, ball_x, loser):
    env = make(backend)
    stage(env, FAR, (ball_x, 5.0, 3.0))
    steps = run(env)
    _, rewards, terms, truncs = steps[-1]
    winner = "purple" if loser == "blue" else "blue"
    assert all(terms.values()) and not any(truncs.values()) and env.agents == []
    assert rewards == {a: (-1.0 if a.startswith(loser) else 1.0) for a in AGENTS}
    assert all(sum(r.values()) == 0 for _, r, _, _ in steps[:-1])   # sparse: nothing before
    s = env.episode_summary()
    assert s["winner"] == (1.0 if winner == "blue" else -1.0)
    assert s["success"] == float(winner == "blue") and s["hits"] == 0
    assert s[f"score_{winner}"] == 1.0 and s[f"score_{loser}"] == 0.0
    assert s["return_mean"] == 0.0
    assert env.episode_events()[-1] == {
        "kind": "point", "step": len(steps), "loser": loser, "reason": "landed",
        "x": pytest.approx(ball_x), "y": pytest.approx(5.0)}


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_player_touching_twice_loses_the_point(backend):
    env = make(backend)
    robots = np.array(FAR)
    robots[0] = (5.0, 5.0)
    stage(env, robots, (5.0, 5.0, 3.0))          # straight above blue_0: it bounces on its top
    steps = run(env)
    _, rewards, terms, _ = steps[-1]
    assert all(terms.values()) and env.end_reason == "double_hit"
    assert rewards == {"blue_0": -1.0, "blue_1": -1.0, "purple_0": 1.0, "purple_1": 1.0}
    s = env.episode_summary()
    assert s["winner"] == -1.0 and s["double_hit"] == 1.0 and s["hits"] == 1.0
    assert env.episode_events()[-1]["reason"] == "double_hit"


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_teammates_touch_in_between_is_allowed_and_makes_a_pass(backend):
    env = make(backend)
    robots = np.array(FAR, float)
    column = np.array([5.0, 5.0])
    robots[0] = column
    stage(env, robots, (*column, 3.0))
    # The ball bounces on whoever stands under it; at each top of its flight the agents swap:
    # blue_0, blue_1, blue_0 touch in turn (allowed), then blue_0 stays and touches again.
    order = [1, 0]
    seen = 0
    for _ in range(400):
        env.step({a: NOOP for a in env.agents})
        if not env.agents:
            break
        if env.hits.sum() > seen and env.world.ball_state()[1][2] < 0 and order:
            seen = int(env.hits.sum())
            under = order.pop(0)
            pos = np.array(FAR, float)
            pos[under] = column
            env.world.set_robot_poses(pos, np.array([0.0, 0.0, math.pi, math.pi]))
    assert env.end_reason == "double_hit" and env.winner == -1
    hits = [e for e in env.episode_events() if e["kind"] == "hit"]
    assert [e["agent"] for e in hits] == ["blue_0", "blue_1", "blue_0"]
    assert [e["role"] for e in hits] == ["passer", "catcher", "catcher"]
    s = env.episode_summary()
    assert s["passes"] == 2.0 and s["passes_blue"] == 2.0 and s["hits"] == 3.0


def _hit_over_the_net(env):
    """blue_0 at (7, 5); the ball thrown against its side so that it bounces over the net."""
    robots = np.array(FAR, float)
    robots[0] = (7.0, 5.0)
    stage(env, robots, (8.0, 5.0, 0.6), (-4.0, 0.0, 5.0))


@pytest.mark.parametrize("backend", BACKENDS)
def test_touched_is_set_by_a_touch_and_reset_when_the_ball_crosses_the_net(backend):
    env = make(backend)
    _hit_over_the_net(env)
    touched, ball_x = [], []
    while env.agents:
        obs, *_ = env.step({a: NOOP for a in env.agents})
        touched.append([obs[a][10] for a in AGENTS])
        ball_x.append(env.world.ball_state()[0][0])
    touched, ball_x = np.array(touched), np.array(ball_x)
    touch = int(np.argmax(touched[:, 0] == 1))
    cross = int(np.argmax(ball_x > NET_X))
    assert 0 <= touch < cross
    assert (touched[touch:cross, 0] == 1).all() and (touched[:, 1:] == 0).all()
    assert (touched[cross:] == 0).all()
    assert env.winner == 1 and env.episode_summary()["attacks_blue_0"] == 1.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_dense_reward_on_a_hit_over_the_net(backend):
    env = make(backend, reward="dense")
    _hit_over_the_net(env)
    steps = run(env)
    crossed = [t for t, (_, r, _, _) in enumerate(steps) if any(r.values())]
    assert len(crossed) == 1
    t = crossed[0]
    assert steps[t][1] == {"blue_0": 1.0, "blue_1": 1.0, "purple_0": 0.0, "purple_1": 0.0}
    assert all(steps[-1][2].values()) and env.winner == 1     # it then lands on purple's side
    assert env.episode_summary()["return_mean"] == 0.5
    hits = [e for e in env.episode_events() if e["kind"] == "hit"]
    assert len(hits) == 1 and hits[0]["attack"] and hits[0]["agent"] == "blue_0"


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_highest_jump_stays_below_the_net_and_no_agent_passes_it(backend):
    env = make(backend)
    robots = np.array([[8.0, 3.0], [3.0, 7.0], [12.0, 7.0], [17.0, 3.0]])
    stage(env, robots, (3.0, 2.0, 6.0), (0.0, 0.0, 10.0))   # far from everyone, long in the air
    forward_and_jump = np.array([1, 0, 0, 1])
    heights, xs = [], []
    for _ in range(60):
        env.step({a: forward_and_jump if a in ("blue_0", "purple_0") else NOOP for a in env.agents})
        heights.append(env.world.robot_heights())
        xs.append(env.world.robot_positions()[:, 0])
    assert env.agents, "the ball must still be in the air"
    heights, xs = np.array(heights), np.array(xs)
    assert 1.9 < heights[:, [0, 2]].max() <= 2.0 + 1e-6 < 3.0
    assert xs[:, 0].max() < NET_X - AGENT_RADIUS and xs[:, 2].min() > NET_X + AGENT_RADIUS
    assert xs[-1, 0] > NET_X - AGENT_RADIUS - 0.2         # they did reach the net
    with pytest.raises(ValueError, match="jump over the net"):
        make(backend, jump_height=3.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_mirrored_situation_gives_the_mirrored_agent_the_same_observation(backend):
    rng = np.random.default_rng(3)
    blue = np.column_stack([rng.uniform(1, 9, 2), rng.uniform(1, 9, 2)])
    purple = np.column_stack([rng.uniform(11, 19, 2), rng.uniform(1, 9, 2)])
    heads = rng.uniform(-math.pi, math.pi, 4)
    ball, vel = np.array([6.0, 4.0, 1.5]), np.array([1.0, -0.5, 2.0])
    a, b = make(backend, n_rays=20), make(backend, n_rays=20)
    stage(a, np.concatenate([blue, purple]), ball, vel, heads)
    stage(b, np.concatenate([_mirror(purple), _mirror(blue)]),
          (20.0 - ball[0], 10.0 - ball[1], ball[2]), (-vel[0], -vel[1], vel[2]),
          np.concatenate([heads[2:], heads[:2]]) + math.pi)
    jump = np.array([1, 2, 1, 1])
    acts = {"blue_0": jump, "blue_1": NOOP, "purple_0": NOOP, "purple_1": jump}
    mirrored = {"purple_0": jump, "purple_1": NOOP, "blue_0": NOOP, "blue_1": jump}
    for _ in range(3):
        oa, *_ = a.step(acts)
        ob, *_ = b.step(mirrored)
        for x, y in zip(AGENTS, ["purple_0", "purple_1", "blue_0", "blue_1"]):
            np.testing.assert_allclose(oa[x], ob[y], atol=1e-5)
    assert np.abs(oa["blue_0"]).max() > 0


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n_rays", [0, 6, 20, 100])
def test_ir_variants_shapes_and_what_the_rays_see(backend, n_rays):
    env = make(backend, n_rays=n_rays)
    obs, _ = env.reset(seed=0)
    size = N_BASE + n_rays * 6
    assert env.observation_space("blue_0").shape == (size,)
    assert all(o.shape == (size,) and env.observation_space(a).contains(o) for a, o in obs.items())
    layout = env.entity_layout()
    assert layout[0] == ("base", 0, N_BASE) and len(layout) == 1 + n_rays
    assert all(kind == "ray" and stop - start == 6 for kind, start, stop in layout[1:])
    assert [stop for _, _, stop in layout[:-1]] == [start for _, start, _ in layout[1:]]
    assert layout[-1][2] == size
    if not n_rays:
        return
    # Face blue_0 to the net with the ball low in front of it, blue_1 behind it.
    robots = np.array([[6.0, 5.0], [4.5, 5.0], [15.0, 2.0], [15.0, 8.0]])
    stage(env, robots, (7.0, 5.0, 0.6), headings=[0.0, 0.0, math.pi, math.pi])
    obs, *_ = env.step({a: NOOP for a in env.agents})
    rays = {a: obs[a][N_BASE:].reshape(n_rays, 6) for a in AGENTS}
    for r in rays.values():
        assert (r[:, 0] >= 0).all() and (r[:, 0] <= 1).all()
        assert set(r[:, 1:].sum(axis=1)) <= {0.0, 1.0}
    middle = rays["blue_0"][n_rays // 2] if n_rays % 2 else rays["blue_0"][n_rays // 2 - 1]
    assert middle[5] == 1.0                                   # the ball, straight ahead
    assert rays["blue_0"][:, 5].sum() >= 1
    assert rays["blue_1"][:, 3].sum() >= 1                     # it sees its teammate ahead
    assert rays["purple_0"][:, 1].sum() >= 1 or rays["purple_0"][:, 4].sum() >= 1
    # The same ball high in the air is out of the sensors' plane.
    env.world.set_ball_state((8.0, 5.0, 6.0), (0.0, 0.0, 0.0))
    obs, *_ = env.step({a: NOOP for a in env.agents})
    assert obs["blue_0"][N_BASE:].reshape(n_rays, 6)[:, 5].sum() == 0


def test_time_limit_is_a_draw():
    env = Volleyball(backend=REGISTRY.backends["pymunk"], config={"max_steps": 5})
    env.reset(seed=0)
    steps = run(env)
    assert len(steps) == 5 and all(steps[-1][3].values()) and not any(steps[-1][2].values())
    s = env.episode_summary()
    assert s["winner"] == 0.0 and s["success"] == 0.0 and s["length"] == 5
    assert math.isnan(s["lost_point_distance"])


@pytest.mark.parametrize("backend", BACKENDS)
def test_heuristic_beats_random(backend):
    # 10 points a side; over 50 a side it wins 47 as blue and 47 as purple (pymunk; see the docstring).
    env = make(backend)
    heuristic = env.heuristic(env)
    rng = np.random.default_rng(0)
    wins = {}
    for team, sign in (("blue", 1), ("purple", -1)):
        wins[team] = 0
        for seed in range(10):
            obs, _ = env.reset(seed=seed)
            while env.agents:
                h = heuristic.act(env, obs)
                obs, *_ = env.step({a: h[a] if a.startswith(team) else rng.integers([3, 3, 3, 2])
                                    for a in env.agents})
            wins[team] += env.winner == sign
    assert wins["blue"] + wins["purple"] >= 16, wins
    assert min(wins.values()) >= 7, wins


def test_heuristic_plays_rallies_against_itself():
    env = Volleyball(backend=REGISTRY.backends["pymunk"], config={"max_steps": 150})
    heuristic = env.heuristic(env)
    hits, attacks, apart = 0, 0, []
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        while env.agents:
            obs, *_ = env.step(heuristic.act(env, obs))
        s = env.episode_summary()
        hits += s["hits"]
        attacks += sum(s[f"attacks_{a}"] for a in AGENTS)
        apart.append(s["receive_teammate_distance"])
    assert hits >= 8 and attacks >= 6
    assert np.mean(apart) > 2.0                 # the teammate keeps its distance


def test_render_draws_the_court():
    env = Volleyball(backend=REGISTRY.backends["pymunk"], render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.shape == (200, 400, 3)


def test_bad_options_and_backends_are_clear():
    with pytest.raises(UsageError, match="valid variants: point"):
        parallel_env(variant="nope")
    with pytest.raises(ConfigError, match="task.reward"):
        parallel_env(config={"reward": "shiny"})
    with pytest.raises(ConfigError, match="n_rayz"):
        parallel_env(config={"n_rayz": 6})
    base = REGISTRY.backends["pymunk"]
    flat = type("FlatWorld", (base,), {"name": "flat", "features": frozenset({"planar"})})
    with pytest.raises(UsageError, match="flat.*(ball|vertical)|(ball|vertical).*flat"):
        parallel_env(backend=flat)
    assert Volleyball.competitive and Volleyball(backend=base).teams() == {
        "blue": ["blue_0", "blue_1"], "purple": ["purple_0", "purple_1"]}


def test_ball_direction_is_a_unit_vector_by_default_and_the_old_scale_on_request():
    unit, scaled = make("pymunk"), make("pymunk", ball_direction="scaled")
    a, _ = unit.reset(seed=4)
    b, _ = scaled.reset(seed=4)
    pos, head, _ = unit.world.robot_states()
    bp, _ = unit.world.ball_state()
    z = unit.world.robot_heights()
    for i, agent in enumerate(AGENTS):
        assert np.array_equal(a[agent][:7], b[agent][:7]) and a[agent][10] == b[agent][10]
        rel = np.array([*(bp[:2] - pos[i]), bp[2] - z[i] - 0.5])
        assert np.isclose(np.linalg.norm(b[agent][7:10]), np.linalg.norm(rel) / 20.0, atol=1e-5)
        assert np.isclose(np.linalg.norm(a[agent][7:10]), 1.0, atol=1e-5)
        assert np.allclose(a[agent][7:10], b[agent][7:10] / np.linalg.norm(b[agent][7:10]), atol=1e-5)
        assert np.isclose(a[agent][9], rel[2] / np.linalg.norm(rel), atol=1e-5)   # up is up


def test_a_run_recorded_before_ball_direction_keeps_the_scaled_view():
    from harness.run.spec import RunSpec, resolve

    fresh = resolve(RunSpec(task="volleyball", algo="random"), REGISTRY)
    assert fresh.task_config.ball_direction == "unit"
    config = fresh.to_config()
    assert resolve(RunSpec.from_config(config), REGISTRY).task_config.ball_direction == "unit"
    del config["sections"]["task"]["ball_direction"]   # as recorded before the option
    assert resolve(RunSpec.from_config(config), REGISTRY).task_config.ball_direction == "scaled"


def test_ir_sensors_only_append_to_the_observation():
    """Volleyball.appended_observation_options: with IR rays the first N_BASE values are the
    ones the task observes without them, step by step (what lets an expert without sensors
    act where a Sim. 2 learner records its demonstrations)."""
    assert set(Volleyball.appended_observation_options) == {"n_rays", "ray_arc", "ray_range"}
    backend = BACKENDS[0]
    plain, rays = make(backend), make(backend, n_rays=6, ray_arc=90.0)
    a, _ = plain.reset(seed=3)
    b, _ = rays.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(60):
        assert all(b[k].shape == (N_BASE + 36,) and np.array_equal(a[k], b[k][:N_BASE]) for k in a)
        acts = {k: rng.integers(0, [3, 3, 3, 2]) for k in plain.agents}
        a, *_ = plain.step(acts)
        b, *_ = rays.step(acts)
        if not plain.agents:
            break
    assert not np.array_equal(b["blue_0"][N_BASE:], np.ones(36))   # the rays see something
