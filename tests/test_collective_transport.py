"""collective_transport on every registered backend: PettingZoo API, determinism, the
observation contract, physics thresholds, camera rewards, faults, heuristic."""

import math

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from harness import plugins
from harness.sim.camera import FOOD, NEST, pixel_fractions
from harness.config import ConfigError
from harness.sim.hits import HIT_WALL
from harness.errors import UsageError
from tasks.collective_transport import (FORWARD, NEST_CENTER, ROTATE_LEFT, STAY,
                                        CollectiveTransport, parallel_env)

_, REGISTRY = plugins.build(entry_points=False)
BACKENDS = sorted(REGISTRY.backends)
SMALL = {"n_robots": 6, "camera_width": 8, "camera_height": 8}   # fast where images do not matter
REACH = 3.0   # food radius + robot radius: centre distance of a robot touching a food item


def make(backend, variant="standard", **cfg):
    return CollectiveTransport(backend=REGISTRY.backends[backend], variant=variant, config=cfg)


def _facing(p, target):
    return math.atan2(target[1] - p[1], target[0] - p[0])


def _park_rest(pos, first):
    """Robots from index ``first`` on go to a row in the arena's south-west corner, out of the way."""
    pos = pos.copy()
    k = np.arange(len(pos) - first)
    pos[first:] = np.stack([-23.0 + 1.3 * k, np.full(len(k), -23.0)], axis=1)
    return pos


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("variant", list(CollectiveTransport.variants))
def test_parallel_api(backend, variant):
    parallel_api_test(make(backend, variant, **SMALL), num_cycles=300)


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_actions_identical_for_300_steps(backend):
    cfg = dict(n_robots=8, camera_width=12, camera_height=12)
    a, b = make(backend, **cfg), make(backend, **cfg)
    oa, _ = a.reset(seed=7)
    ob, _ = b.reset(seed=7)
    rng = np.random.default_rng(0)
    for _ in range(300):
        for k in oa:
            np.testing.assert_array_equal(oa[k]["image"], ob[k]["image"])
            np.testing.assert_array_equal(oa[k]["sensors"], ob[k]["sensors"])
        acts = {agent: int(rng.integers(3)) for agent in a.agents}
        oa, ra, ta, tra, _ = a.step(acts)
        ob, rb, tb, trb, _ = b.step(acts)
        assert ra == rb and ta == tb and tra == trb
    c = make(backend, **cfg)
    oc, _ = c.reset(seed=8)
    first = a.reset(seed=7)[0]
    assert not all(np.array_equal(oc[k]["sensors"], first[k]["sensors"]) for k in oc)


@pytest.mark.parametrize("backend", BACKENDS)
def test_observation_contract_and_frame_stack(backend):
    env = make(backend, n_robots=6)
    space = env.observation_space("robot_0")
    assert set(space.spaces) == {"image", "sensors"}
    assert space["image"].shape == (12, 32, 32) and space["image"].dtype == np.uint8
    assert space["sensors"].shape == (10,) and space["sensors"].dtype == np.float32
    assert env.action_space("robot_0").n == 3
    obs, _ = env.reset(seed=0)
    img = obs["robot_0"]["image"]
    for k in (1, 2, 3):                            # the stack starts as four copies of frame 0
        np.testing.assert_array_equal(img[3 * k:3 * k + 3], img[:3])
    head = env.world.robot_headings()
    s = np.stack([obs[a]["sensors"] for a in env.agents])
    np.testing.assert_allclose(s[:, 8], (np.sin(head) + 1) / 2, atol=1e-6)
    np.testing.assert_allclose(s[:, 9], (np.cos(head) + 1) / 2, atol=1e-6)
    before = {a: o["image"].copy() for a, o in obs.items()}
    obs2, *_ = env.step({a: ROTATE_LEFT for a in env.agents})
    for a in env.agents:
        np.testing.assert_array_equal(obs2[a]["image"][:9], before[a][3:])   # oldest first
        np.testing.assert_array_equal(obs[a]["image"], before[a])            # old obs untouched
        assert space.contains(obs2[a])
    assert not all(np.array_equal(obs2[a]["image"][9:], before[a][9:]) for a in env.agents)
    # infrared: a robot 0.3 m from a wall, facing it, reads 0.3 straight ahead; nothing behind
    pos = _park_rest(env.world.robot_positions(), 1)
    pos[0] = (0.0, 25.0 - 0.5 - 0.3)
    env.world.set_robot_poses(pos, np.full(len(pos), math.pi / 2))
    sensors = env.step({a: ROTATE_LEFT for a in env.agents})[0]["robot_0"]["sensors"]
    assert sensors[0] == pytest.approx(0.3, abs=0.03) and sensors[4] == 1.0
    assert make(backend, camera_width=128, camera_height=128, stay_action=True).observation_space(
        "robot_0")["image"].shape == (12, 128, 128)


def _push_food(env, n_pushers, steps=40):
    """Put n robots in a row behind food 0 (relative to the nest), all facing the nest, the
    rest parked far away; drive the row forward. Returns how far the food went toward the
    nest after the first 10 steps (contacts settle by a centimetre or two at first) and each
    step's rewards."""
    w = env.world
    f = w.body_positions()[0].copy()
    d = (NEST_CENTER - f) / np.linalg.norm(NEST_CENTER - f)
    perp = np.array([-d[1], d[0]])
    pos = _park_rest(w.robot_positions(), n_pushers)
    lateral = (np.arange(n_pushers) - (n_pushers - 1) / 2) * 1.05
    for j, y in enumerate(lateral):
        # on the food's rim, just touching, at lateral offset y
        pos[j] = f - d * (math.sqrt(REACH ** 2 - y ** 2) + 0.02) + perp * y
    w.set_robot_poses(pos, np.full(len(pos), math.atan2(d[1], d[0])))
    history = []
    for t in range(steps):
        if t == 10:
            f = w.body_positions()[0].copy()
        acts = {a: (FORWARD if i < n_pushers else STAY) for i, a in enumerate(env.agents)}
        history.append(env.step(acts)[1])
    return (w.body_positions()[0] - f) @ d, history


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("needed", [None, 3])      # None: the default, 2
def test_one_robot_cannot_move_food_enough_can(backend, needed):
    cfg = {} if needed is None else {"food_robots_needed": needed}
    moved = {}
    k = make(backend, **cfg).cfg.food_robots_needed
    for n in range(1, k + 1):    # friction is k - 0.5 robots' traction
        env = make(backend, reward="distance", stay_action=True, n_robots=8, **cfg)
        env.reset(seed=0)
        moved[n], history = _push_food(env, n)
        pushers = [f"robot_{i}" for i in range(n)]
        # the step a robot comes into contact pays 0.2 (touch_reward=contact), no step after it
        for a in pushers:
            touch = [h[a] + 0.1 - 2.0 * (h[a] > 1.0) for h in history]
            assert max(touch) == pytest.approx(0.2) and sum(touch) == pytest.approx(0.2), touch
        if n == k:
            # pushing food toward the nest: -0.1 + 2 (push) per pusher
            assert [history[-1][a] for a in pushers] == pytest.approx([1.9] * n)
        else:
            # touching food that does not move: the step cost only
            assert [history[-1][a] for a in pushers] == pytest.approx([-0.1] * n)
    assert all(moved[n] < 0.01 for n in range(1, k)), moved
    assert moved[k] > 1.0, moved


@pytest.mark.parametrize("backend", BACKENDS)
def test_progress_push_reward_pays_new_ground_only(backend):
    env = make(backend, reward="distance", stay_action=True, n_robots=8, push_reward="progress")
    env.reset(seed=0)
    moved, history = _push_food(env, 2)
    pushers = ["robot_0", "robot_1"]
    assert moved > 1.0
    assert [history[-1][a] for a in pushers] == pytest.approx([1.9, 1.9])   # new ground: paid
    d0 = env.food_nest_distances()[0]
    assert env._closest[0] == pytest.approx(d0)
    env._closest[0] = d0 - 0.3          # as if the item had been 0.3 m nearer earlier on
    acts = {a: (FORWARD if a in pushers else STAY) for a in env.agents}
    paid = [env.step(acts)[1]["robot_0"] for _ in range(25)]
    assert env.food_nest_distances()[0] < d0 - 0.6
    # ground covered before pays the step cost only, until the item passes its nearest approach
    assert paid[:3] == pytest.approx([-0.1] * 3) and paid[-1] == pytest.approx(1.9), paid
    assert env._closest[0] == pytest.approx(env.food_nest_distances()[0])


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("touch_reward", ["contact", "step", "first"])
def test_distance_reward_step_cost_and_touch(backend, touch_reward):
    env = make(backend, reward="distance", stay_action=True, n_robots=6, camera_width=8, camera_height=8,
               touch_reward=touch_reward)
    env.reset(seed=0)
    _, rewards, *_ = env.step({a: STAY for a in env.agents})
    assert set(rewards.values()) == {-0.1}                  # in the nest, touching nothing
    w = env.world
    f = w.body_positions()[0]
    u = (NEST_CENTER - f) / np.linalg.norm(NEST_CENTER - f)
    pos = _park_rest(w.robot_positions(), 1)
    pos[0] = f + u * (REACH - 0.0005)                       # on the nest side: touching (0.5 mm deep), not pushing
    w.set_robot_poses(pos, np.full(len(pos), math.atan2(-u[1], -u[0])))
    paid = []
    for _ in range(3):
        _, rewards, *_ = env.step({a: STAY for a in env.agents})
        paid.append(rewards["robot_0"])
        assert all(rewards[a] == pytest.approx(-0.1) for a in env.agents[1:])
    # contact and first: 0.2 on the step the touch begins only; step: 0.2 on every step touching
    assert paid == pytest.approx([0.1] * 3 if touch_reward == "step" else [0.1, -0.1, -0.1])
    # the robot leaves the food and comes back: contact pays the new contact, first does not
    away = pos.copy()
    away[0] = f + u * (REACH + 0.5)
    w.set_robot_poses(away, np.full(len(pos), math.atan2(-u[1], -u[0])))
    _, rewards, *_ = env.step({a: STAY for a in env.agents})
    assert rewards["robot_0"] == pytest.approx(-0.1)
    w.set_robot_poses(pos, np.full(len(pos), math.atan2(-u[1], -u[0])))
    _, rewards, *_ = env.step({a: STAY for a in env.agents})
    assert rewards["robot_0"] == pytest.approx(-0.1 if touch_reward == "first" else 0.1)
    env.reset(seed=0)                                       # a new episode pays the first touch again
    assert not env._touched.any()


@pytest.mark.parametrize("backend", BACKENDS)
def test_camera_food_and_nest_pixels_and_image_reward(backend):
    env = make(backend, reward="image", stay_action=True, n_robots=4)
    env.reset(seed=0)
    w = env.world
    f = w.body_positions()[0]
    u = (f - NEST_CENTER) / np.linalg.norm(f - NEST_CENTER)
    perp = np.array([-u[1], u[0]])
    pos = w.robot_positions().copy()
    pos[0] = f + u * (REACH + 0.02)                 # behind the food, facing it (and the nest)
    pos[1] = f + u * 8.0                            # further out, facing away from food and nest
    pos[2] = f - u * 9.0 - perp * 3.0               # 9 m short of the food, facing outward:
    pos[3] = NEST_CENTER                            # the food lies ahead-left; in the nest
    heads = [_facing(pos[0], f), _facing(f, pos[1]), math.atan2(u[1], u[0]), _facing(pos[3], (0.0, -10.0))]
    w.set_robot_poses(pos, np.array(heads))
    obs, rewards, *_ = env.step({a: STAY for a in env.agents})
    lab = env._labels
    food, nest = pixel_fractions(lab, FOOD), pixel_fractions(lab, NEST)
    assert food[0] > 0.45 and rewards["robot_0"] in (1.5, 2.5)
    assert food[1] == 0.0 and rewards["robot_1"] == 0.0
    cols = np.flatnonzero((lab[2] == FOOD).any(axis=0))
    assert len(cols) and cols.max() < 16 and food[2] < 0.45 and rewards["robot_2"] == 0.0
    assert nest[3] > 0.3                            # the floor it looks at is the nest's
    # the images show the labels' colours: food pixels are food-coloured
    rgb = obs["robot_0"]["image"][9:].transpose(1, 2, 0)
    assert (rgb[lab[0] == FOOD] == (240, 170, 20)).all()
    # nest_view=fov: behind a food and facing the nest, the larger reward applies
    env = make(backend, reward="image", stay_action=True, n_robots=4, nest_view="fov")
    env.reset(seed=0)
    env.world.set_robot_poses(pos, np.array(heads))
    _, rewards, *_ = env.step({a: STAY for a in env.agents})
    assert rewards["robot_0"] == 2.5 and rewards["robot_3"] == 0.0


def test_where_the_image_reward_pays_2_5():
    """The task's docstring ("The same geometry"), from scripts/image_reward_poses.py: read
    literally, the 2.5 row pays from some sides round an item on the ring and from none once the
    item is in the nest; under nest_view=fov from every side of an item in the nest."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "scripts" / "image_reward_poses.py"
    spec = importlib.util.spec_from_file_location("image_reward_poses", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    ring, nest = module.shares("pixels", distances=(15.0, 0.0))
    # from the sides (0 = straight beyond the item, away from the nest), not from beyond it
    assert 0.1 < ring["2.5"] < 0.5 and min(map(abs, ring["sides_2.5"])) > 20 and ring["0"] == 0.0
    assert nest["2.5"] == 0.0 and nest["1.5"] == 1.0
    ring, nest = module.shares("fov", distances=(15.0, 0.0))
    assert ring["2.5"] < 1.0 and min(map(abs, ring["sides_2.5"])) <= 5 and nest["2.5"] == 1.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_failed_robots_stop_at_fail_at(backend):
    env = make(backend, failed_robots=2, fail_at=5, **SMALL)
    env.reset(seed=3)
    w = env.world
    for _ in range(5):
        h0 = w.robot_headings().copy()
        obs, *_ = env.step({a: ROTATE_LEFT for a in env.agents})
        assert (np.abs(w.robot_headings() - h0) > 0.05).all()      # all turn before fail_at
    assert env.episode_summary()["failed_robots"] == 0
    h0 = w.robot_headings().copy()
    for _ in range(10):
        obs, rewards, *_ = env.step({a: ROTATE_LEFT for a in env.agents})
    turned = np.abs(w.robot_headings() - h0)
    assert env.failed.sum() == 2
    # the others turn 1.5 rad in 10 steps; the failed ones only coast to a stop
    assert (turned[~env.failed] > 1.0).all() and (turned[env.failed] < 0.1).all(), turned
    assert len(obs) == len(rewards) == 6                            # failed robots keep their agents
    assert env.episode_summary()["failed_robots"] == 2
    chosen = env.failed.copy()
    env.reset(seed=3)
    assert not env.failed.any()
    for _ in range(6):
        env.step({})
    np.testing.assert_array_equal(env.failed, chosen)               # the seed picks the same robots


@pytest.mark.parametrize("backend", BACKENDS)
def test_heuristic_brings_food_toward_the_nest(backend):
    # A shortened episode: the swarm needs ~220 steps to get behind the food, then pushes
    # it ~10 m in ~200 (whole episodes: see the task's docstring).
    env = make(backend, max_steps=450, camera_width=8, camera_height=8)
    heuristic = env.heuristic(env)
    obs, _ = env.reset(seed=1)
    start = env.episode_summary()["food_nest_distance"]
    while env.agents:
        obs, *_ = env.step(heuristic.act(env, obs))
    s = env.episode_summary()
    assert start > 13 and s["food_nest_distance"] < 0.4 * start, (start, s)
    assert s["food_in_nest"] >= 3


def test_heuristic_holds_the_food_once_all_is_in():
    # Played on past success (end_on_success=false, chapter 3's 2,000-step episodes) the
    # heuristic holds still: no item moves farther out than where it left it.
    # (pybullet, seed 2: all in at step 416; the heuristic that went on pushing had two
    # items out again by 524 and left them 10.3 m out)
    env = make("pybullet", max_steps=2000, end_on_success=False, camera_width=8, camera_height=8)
    heuristic = env.heuristic(env)
    obs, _ = env.reset(seed=2)
    while env.agents and not env.food_in_nest().all():
        obs, *_ = env.step(heuristic.act(env, obs))
    assert env.agents and env.food_in_nest().all(), env.steps
    left = env.food_nest_distances().copy()
    for _ in range(200):
        obs, *_ = env.step(heuristic.act(env, obs))
    assert env.food_in_nest().all() and (env.food_nest_distances() < left + 0.05).all()


@pytest.mark.parametrize("backend", BACKENDS)
def test_obstacles_lie_between_food_and_nest_except_food_3(backend):
    env = make(backend, "obstacles", **SMALL)
    env.reset(seed=2)
    w = env.world
    assert len(w.wall_heights) == 4 + 3
    f = w.body_positions()
    to_nest = NEST_CENTER - f
    dist = np.linalg.norm(to_nest, axis=1)
    u = to_nest / dist[:, None]
    # rays from each food's rim toward the nest, as far as the nest's edge
    reach = dist - 2.5 - 5.0
    hit_dist, cls, _ = w.ray_cast(f + u * 2.55, np.arctan2(u[:, 1], u[:, 0]), float(reach.max()))
    blocked = (cls == HIT_WALL) & (hit_dist < reach)
    assert blocked.tolist() == [True, True, False, True]     # thesis Food 3 is index 2


@pytest.mark.parametrize("backend", BACKENDS)
def test_success_terminates(backend):
    env = make(backend, in_nest_distance=20.0, **SMALL)      # every food counts as in already
    env.reset(seed=0)
    _, _, terms, truncs, _ = env.step({a: FORWARD for a in env.agents})
    assert all(terms.values()) and not any(truncs.values()) and env.agents == []
    s = env.episode_summary()
    assert s["success"] == 1.0 and s["length"] == 1 and s["food_in_nest"] == 4
    env = make(backend, max_steps=3, **SMALL)
    env.reset(seed=0)
    for _ in range(3):
        _, _, terms, truncs, _ = env.step({a: FORWARD for a in env.agents})
    assert all(truncs.values()) and not any(terms.values())
    s = env.episode_summary()
    assert s["success"] == 0.0 and 13 < s["food_nest_distance"] < 17
    assert s["food_nest_distance"] == pytest.approx(np.mean([s[f"food_nest_distance_{k}"] for k in range(4)]))
    env.close()
    assert env.episode_summary() == s                        # the summary outlives the world


def test_render_top_view():
    env = CollectiveTransport(backend=REGISTRY.backends[BACKENDS[0]], render_mode="rgb_array", config=SMALL)
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.shape == (600, 600, 3)


def test_bad_options_are_clear():
    with pytest.raises(UsageError, match="valid variants: standard, obstacles"):
        parallel_env(variant="nope")
    with pytest.raises(ConfigError, match="task.reward"):
        parallel_env(config={"reward": "shiny"})
    with pytest.raises(ConfigError, match="n_robotz"):
        parallel_env(config={"n_robotz": 3})
    with pytest.raises(ValueError, match="n_robots must lie in 1..50"):
        parallel_env(config={"n_robots": 60})
    with pytest.raises(ValueError, match="failed_robots"):
        parallel_env(config={"n_robots": 6, "failed_robots": 7})
    with pytest.raises(ValueError, match="food_ring_radius"):
        parallel_env(config={"food_ring_radius": 6.0})
    with pytest.raises(ConfigError, match="task.nest_view"):
        parallel_env(config={"nest_view": "psychic"})


@pytest.mark.parametrize("n_robots", [6, 12, 24, 48])
def test_scalability_settings(n_robots):
    env = CollectiveTransport(backend=REGISTRY.backends[BACKENDS[0]],
                              config={"n_robots": n_robots, "camera_width": 8, "camera_height": 8})
    obs, _ = env.reset(seed=1)
    pos = env.world.robot_positions()
    assert len(obs) == n_robots and env.world.in_zone("nest", pos).all()
    gaps = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(n_robots) * 9
    assert gaps.min() > 1.0                                  # no two robots overlap
    env.step({a: FORWARD for a in env.agents})
