"""key_to_door on every registered backend: PettingZoo API, determinism, rules, rewards."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from harness import plugins
from harness.config import ConfigError
from tasks.key_to_door import BUTTON_FIXED, STAY, KeyToDoor
from tasks.key_to_door import parallel_env
from harness.errors import UsageError

_, REGISTRY = plugins.build(entry_points=False)
BACKENDS = sorted(REGISTRY.backends)


def make(backend, variant="full", **cfg):
    return KeyToDoor(backend=REGISTRY.backends[backend], variant=variant, config=cfg)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("variant", list(KeyToDoor.variants))
def test_parallel_api(backend, variant):
    parallel_api_test(make(backend, variant), num_cycles=300)


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_actions_identical_for_1000_steps(backend):
    a, b = make(backend, reward="dense"), make(backend, reward="dense")
    oa, _ = a.reset(seed=7)
    ob, _ = b.reset(seed=7)
    rng = np.random.default_rng(0)
    for t in range(1000):
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
        acts = {agent: int(rng.integers(7)) for agent in a.agents}
        oa, ra, ta, tra, _ = a.step(acts)
        ob, rb, tb, trb, _ = b.step(acts)
        assert ra == rb and ta == tb and tra == trb
    c = make(backend)
    oc, _ = c.reset(seed=8)
    assert not all(np.array_equal(oc[k], a.reset(seed=7)[0][k]) for k in oc)


@pytest.mark.parametrize("backend", BACKENDS)
def test_observations_in_space_and_normalised(backend):
    env = make(backend)
    obs, _ = env.reset(seed=0)
    space = env.observation_space("robot_0")
    assert space.shape == (64,)
    rng = np.random.default_rng(1)
    for _ in range(50):
        obs, *_ = env.step({a: int(rng.integers(7)) for a in env.agents})
        for o in obs.values():
            assert space.contains(o)
    dist = np.stack(list(obs.values()))[:, 4:16]
    assert (dist < 1).any() and (dist <= 1).all()
    plain = make(backend, ray_tags=False)
    assert plain.observation_space("robot_0").shape == (16,)


def _place_on_button(env, k):
    """Put k robots on the button, the rest in the nest; return the first step's results."""
    w = env.world
    pos = w.robot_positions().copy()
    ring = 0.3 * np.stack([np.cos(np.arange(k) * 2 * np.pi / max(k - 1, 1)),
                           np.sin(np.arange(k) * 2 * np.pi / max(k - 1, 1))], axis=1)
    ring[0] = 0
    pos[:k] = np.asarray(BUTTON_FIXED) + ring
    w.set_robot_poses(pos)
    return env.step({a: STAY for a in env.agents})


@pytest.mark.parametrize("backend", BACKENDS)
def test_four_on_button_do_not_open_the_door_five_do(backend):
    env = make(backend, reward="opendoor")
    env.reset(seed=0)
    _, rewards, *_ = _place_on_button(env, 4)
    assert not env.door_open and env.world.barrier_present(env.door)
    assert sum(rewards.values()) == 4           # R_opendoor: one per robot on the button
    env = make(backend, reward="sparse")
    env.reset(seed=0)
    _, rewards, terms, *_ = _place_on_button(env, 5)
    assert env.door_open and not env.world.barrier_present(env.door)
    assert set(rewards.values()) == {2.5}       # R_sparse to every robot when the door opens
    assert not any(terms.values())              # the full task goes on
    assert env.episode_summary()["door_open_step"] == 1


@pytest.mark.parametrize("backend", BACKENDS)
def test_door_opening_variant_ends_when_door_opens(backend):
    env = make(backend, "door_opening")
    env.reset(seed=0)
    _, _, terms, truncs, _ = _place_on_button(env, 5)
    assert all(terms.values()) and not any(truncs.values()) and env.agents == []
    assert env.episode_summary()["success"] == 1.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_transport_variant_starts_open_and_truncates(backend):
    env = make(backend, "transport", max_steps=20)
    env.reset(seed=0)
    assert env.door_open and not env.world.barrier_present(env.door)
    for _ in range(20):
        _, _, terms, truncs, _ = env.step({a: STAY for a in env.agents})
    assert all(truncs.values()) and not any(terms.values())
    assert env.episode_summary()["length"] == 20


@pytest.mark.parametrize("backend", BACKENDS)
def test_transport_reward_rewards_pushing_toward_goal(backend):
    env = make(backend, "transport", reward="transport", n_food=1)
    env.reset(seed=0)
    w = env.world
    f = w.body_positions()[0]
    goal = np.array([8.75, 3.0])
    d = (goal - f) / np.linalg.norm(goal - f)
    perp = np.array([-d[1], d[0]])
    pos = w.robot_positions().copy()
    for j in range(4):
        pos[j] = f - d * (0.3 + 0.16 + 0.31 * (j // 2)) + perp * (0.16 if j % 2 else -0.16)
    heading = np.arctan2(d[1], d[0])
    w.set_robot_poses(pos, np.full(len(pos), heading))
    total = 0.0
    from tasks.key_to_door import FORWARD
    for _ in range(15):
        acts = {a: (FORWARD if i < 4 else STAY) for i, a in enumerate(env.agents)}
        _, rewards, *_ = env.step(acts)
        total += sum(rewards.values())
    assert total > 0.5
    assert all(r == 0 for a, r in rewards.items() if int(a.split("_")[1]) >= 4)


def test_transport_direction_door_detours_only_the_items_whose_straight_line_meets_the_wall():
    from tasks.key_to_door import KeyToDoor, KeyToDoorConfig
    # one item the straight line takes through the doorway, one it takes into the wall below
    # the door, one beside the wall below the door, one already in the goal area
    food = np.array([[[4.0, 3.0], [5.0, 0.8], [6.6, 1.0], [8.0, 2.0]]])
    straight = KeyToDoor._transport_direction(KeyToDoorConfig(), food)
    door = KeyToDoor._transport_direction(KeyToDoorConfig(transport_direction="door"), food)
    assert np.allclose(np.linalg.norm(door, axis=-1), 1.0)
    goal = np.array([8.75, 3.0])
    assert np.allclose(straight[0, 1], (goal - food[0, 1]) / np.linalg.norm(goal - food[0, 1]))
    for k in (0, 3):   # clear of the jambs, or past the wall: the straight line
        assert np.allclose(door[0, k], straight[0, k])
    # into the wall: toward the lowest point of the doorway the item clears, (7, 2.55)
    want = np.array([7.0, 2.55]) - food[0, 1]
    assert np.allclose(door[0, 1], want / np.linalg.norm(want))
    assert door[0, 2, 1] > 0.9 and straight[0, 2, 1] < 0.8   # beside the wall: up along it


def test_sparse_bonus_adds_r_sparse_to_the_dense_rewards_only_when_set():
    from tasks.key_to_door import KeyToDoor, KeyToDoorConfig
    sparse = np.array([2.5, 0.0])                     # copy 0: an item reached the goal
    on_button = np.zeros((2, 3))
    touching = np.zeros((2, 3, 1))
    touching[:, 0, 0] = 1                             # robot 0 touches the item
    food_pos = np.array([[[4.0, 3.0]], [[4.0, 3.0]]])
    food_vel = np.array([[[0.5, 0.0]], [[0.5, 0.0]]])
    plain = KeyToDoor._reward(KeyToDoorConfig(reward="transport"), sparse, on_button, touching,
                              food_pos, food_vel)
    bonus = KeyToDoor._reward(KeyToDoorConfig(reward="transport", sparse_bonus=True), sparse,
                              on_button, touching, food_pos, food_vel)
    assert plain[0, 0] > 0 and plain[0, 1] == 0
    assert np.allclose(bonus - plain, [[2.5] * 3, [0.0] * 3])
    alone = KeyToDoor._reward(KeyToDoorConfig(reward="sparse", sparse_bonus=True), sparse,
                              on_button, touching, food_pos, food_vel)
    assert np.allclose(alone, [[2.5] * 3, [0.0] * 3])   # R_sparse is not paid twice


@pytest.mark.parametrize("backend", BACKENDS)
def test_heuristic_completes_full_task(backend):
    # The scripted swarm succeeds in about two thirds of episodes
    # (docs/notes/2026-12-key-to-door.md);
    # two of these three must be complete successes, and every door must open.
    wins = 0
    for seed in (3, 7, 11):
        env = make(backend)
        heuristic = env.heuristic(env)
        obs, _ = env.reset(seed=seed)
        while env.agents:
            obs, *_ = env.step(heuristic.act(env, obs))
        s = env.episode_summary()
        assert s["door_open"] == 1.0 and s["door_open_step"] < 200
        wins += s["success"] == 1.0 and s["length"] < 4000
    assert wins >= 2


def test_render_top_view():
    env = KeyToDoor(backend=REGISTRY.backends[BACKENDS[0]], render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.shape == (200, 400, 3)
    # the button (red) is drawn where it is: (5.5, 1.5) m -> column 220, row 140
    assert tuple(img[140, 220]) == (230, 80, 80)


def test_bad_options_are_clear():
    with pytest.raises(UsageError, match="valid variants: full, door_opening, transport"):
        parallel_env(variant="nope")
    with pytest.raises(ConfigError, match="task.reward"):
        parallel_env(config={"reward": "shiny"})
    with pytest.raises(ConfigError, match="n_robotz"):
        parallel_env(config={"n_robotz": 3})


@pytest.mark.parametrize("n_robots,n_food,shape", [(4, 2, "box"), (18, 4, "triangle"), (36, 6, "pentagram")])
def test_scalability_and_flexibility_settings(n_robots, n_food, shape):
    env = KeyToDoor(backend=REGISTRY.backends[BACKENDS[0]],
                    config={"n_robots": n_robots, "n_food": n_food, "food_shape": shape, "button": "random"})
    obs, _ = env.reset(seed=1)
    assert len(obs) == n_robots and len(env.world.body_specs) == n_food
    env.step({a: 0 for a in env.agents})


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("shape", ["disc", "box"])
def test_copies_stepped_together_match_each_stepped_alone(backend, shape):
    """step_copies (one sensor sweep for all copies) gives each copy exactly what its own
    step gives, a copy with its door open among copies with theirs shut included."""
    together = [make(backend, reward="dense", food_shape=shape) for _ in range(3)]
    alone = [make(backend, reward="dense", food_shape=shape) for _ in range(3)]
    for i in range(3):
        together[i].reset(seed=i)
        alone[i].reset(seed=i)
    for env in (together[1], alone[1]):
        env.world.set_barrier(env.door, False)
    rng = np.random.default_rng(0)
    for _ in range(60):
        actions = [{a: int(rng.integers(7)) for a in env.agents} for env in alone]
        batched = KeyToDoor.step_copies(together, actions)
        for env, act, got in zip(alone, actions, batched):
            want = env.step(act)
            for k in want[0]:
                np.testing.assert_array_equal(got[0][k], want[0][k])
            assert got[1:] == want[1:]


def test_sensor_sweep_over_worlds_matches_each_world():
    """ray_cast_worlds is World.ray_cast for several worlds at once, bit for bit."""
    from harness.sim.physics import ray_cast_worlds, ray_origins

    envs = [make("pymunk", food_shape="pentagram") for _ in range(4)]
    rng = np.random.default_rng(3)
    for i, env in enumerate(envs):
        env.reset(seed=i)
        for _ in range(30):
            env.step({a: int(rng.integers(7)) for a in env.agents})
    envs[2].world.set_barrier(envs[2].door, False)
    worlds = [e.world for e in envs]
    pos = np.stack([w.robot_positions() for w in worlds])
    head = np.stack([w.robot_headings() for w in worlds])
    o, ang, owner = ray_origins(pos.reshape(-1, 2), head.reshape(-1), 12, np.pi / 6, 0.15)
    m = 9 * 12
    got = ray_cast_worlds(worlds, o.reshape(4, m, 2), ang.reshape(4, m), 4.0,
                          exclude_robot=owner[:m], robot_positions=pos)
    for i, w in enumerate(worlds):
        want = w.ray_cast(o[i * m:(i + 1) * m], ang[i * m:(i + 1) * m], 4.0, exclude_robot=owner[:m])
        for a, b in zip(got, want):
            np.testing.assert_array_equal(a[i], b)
    assert (got[1][2] != got[1][0]).any()  # the open door changes what some rays see


def test_vec_env_array_path_matches_the_dict_path():
    """SharedPolicyVecEnv steps key_to_door's copies through step_arrays; the per-agent dict
    path it replaces gives the same observations, rewards, dones and infos, resets included."""
    from plugins.sb3.vec import SharedPolicyVecEnv

    def make_env(seed):
        env = make("pymunk", reward="dense", max_steps=25)
        env.reset(seed=seed)
        return env

    fast, slow = SharedPolicyVecEnv(make_env, n_envs=3, seed=4), SharedPolicyVecEnv(make_env, n_envs=3, seed=4)
    assert fast._step_arrays is not None
    slow._step_arrays = None
    np.testing.assert_array_equal(fast.reset(), slow.reset())
    rng = np.random.default_rng(2)
    for _ in range(60):
        actions = rng.integers(0, 7, fast.num_envs)
        a, b = fast.step(actions), slow.step(actions)
        for x, y in zip(a[:3], b[:3]):
            np.testing.assert_array_equal(x, y)
        for ia, ib in zip(a[3], b[3]):
            assert ia.keys() == ib.keys()
            for k in ia:
                if k == "terminal_observation":
                    np.testing.assert_array_equal(ia[k], ib[k])
                else:
                    assert ia[k] == ib[k]
    assert fast.episode_counts == slow.episode_counts == [3, 3, 3]


def test_eight_food_items_are_placed_on_every_seed_of_the_flexibility_protocol():
    """Random sequential placement of 8 items of 0.6 m can get stuck before the last one
    fits (seed 10000 + k of the flexibility protocol's n_food=8 did); a stuck layout is
    drawn again, and every item is clear of the others, the button and the nest."""
    from tasks.key_to_door import BUTTON_RADIUS, NEST_CENTER, NEST_RADIUS

    env = make("pymunk", n_food=8)
    for seed in range(10000, 10100):
        env.reset(seed=seed)
        food = env.world.body_positions()
        assert len(food) == 8
        gaps = np.linalg.norm(food[:, None] - food[None], axis=-1) + np.eye(8) * 9
        assert gaps.min() > 0.6 + 0.3 - 1e-3
        assert (np.linalg.norm(food - np.asarray(BUTTON_FIXED), axis=1) >= BUTTON_RADIUS + 0.6).all()
        assert (np.linalg.norm(food - np.asarray(NEST_CENTER), axis=1) >= NEST_RADIUS + 0.5).all()
    env.close()


def test_food_that_cannot_fit_is_refused_with_a_sentence():
    env = make("pymunk", n_food=40)
    with pytest.raises(ValueError, match="cannot place 40 food items"):
        env.reset(seed=0)
