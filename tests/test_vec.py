"""SharedPolicyVecEnv (plugins/sb3/vec.py) on a tiny self-contained task (no physics, no registry).

The toy task lives in tests/toy_task.py with the others.
"""

from __future__ import annotations


import numpy as np
import pytest
from gymnasium import spaces

from plugins.sb3.vec import SharedPolicyVecEnv
from toy_task import RIGHT, STAY, GoToGoal, make_factory, toward_goal

def test_shapes_and_dtypes():
    venv = SharedPolicyVecEnv(make_factory(), n_envs=2, seed=0)
    assert venv.num_envs == 6 and venv.n_agents == 3
    assert venv.observation_space.shape == (2,) and venv.observation_space.dtype == np.float32
    assert venv.action_space == spaces.Discrete(3)
    obs = venv.reset()
    assert obs.shape == (6, 2) and obs.dtype == np.float32
    obs2, rewards, dones, infos = venv.step(np.full(6, STAY))
    assert obs2.shape == (6, 2) and obs2.dtype == np.float32
    assert rewards.shape == (6,) and rewards.dtype == np.float32
    assert dones.shape == (6,) and dones.dtype == bool and not dones.any()
    assert len(infos) == 6
    assert obs2 is not obs  # SB3 keeps the previous array as _last_obs


def test_truncation_dones_terminal_obs_and_summary():
    venv = SharedPolicyVecEnv(make_factory(max_steps=20), n_envs=2, seed=3)
    obs = venv.reset()
    for t in range(1, 21):
        new_obs, rewards, dones, infos = venv.step(np.full(6, STAY))
        if t < 20:
            assert not dones.any()
            assert not any("episode_summary" in i for i in infos)
            np.testing.assert_array_equal(new_obs, obs)  # nobody moves
    assert dones.all()
    for i, info in enumerate(infos):
        np.testing.assert_array_equal(info["terminal_observation"], obs[i])
        assert info["TimeLimit.truncated"] is True
        assert info["episode"]["l"] == 20
    # one summary per finished copy, on its first agent
    assert [i for i, info in enumerate(infos) if "episode_summary" in info] == [0, 3]
    summary = infos[0]["episode_summary"]
    assert summary["length"] == 20 and summary["success"] == 0.0 and "return_mean" in summary
    assert venv.episode_counts == [2, 2]
    assert not np.array_equal(new_obs, obs)  # reset with a new seed
    assert venv.envs[0].t == 0


def test_termination_on_success():
    venv = SharedPolicyVecEnv(make_factory(), n_envs=3, seed=1)
    obs = venv.reset()
    summaries = []
    for _ in range(12):  # the goal is at most 10 cells away
        obs, rewards, dones, infos = venv.step(toward_goal(obs))
        for c in range(3):
            if dones[3 * c]:
                assert dones[3 * c:3 * c + 3].all()
                assert infos[3 * c]["TimeLimit.truncated"] is False
                assert rewards[3 * c] == pytest.approx(1.0)
                summaries.append(infos[3 * c]["episode_summary"])
    assert len(summaries) >= 3 and all(s["success"] == 1.0 for s in summaries)
    assert sum("episode_summary" in i for i in infos) <= 3


def test_agent_finishing_early_is_done_once_then_fed_zeros():
    venv = SharedPolicyVecEnv(make_factory(individual_done=True), n_envs=1, seed=5)
    obs = venv.reset()
    done_count = np.zeros(3, dtype=int)
    waiting = np.zeros(3, dtype=bool)
    for _ in range(12):
        obs, rewards, dones, infos = venv.step(toward_goal(obs))
        if "episode_summary" in infos[0]:
            assert dones.all() and infos[0]["episode_summary"]["success"] == 1.0
            # robots that finished earlier are done a second time, with a zero terminal obs
            for i in np.flatnonzero(waiting):
                np.testing.assert_array_equal(infos[i]["terminal_observation"], 0.0)
            break
        for i in np.flatnonzero(dones):
            assert np.abs(infos[i]["terminal_observation"][1]) == 0.0  # it stands on the goal
        for i in np.flatnonzero(waiting):
            assert obs[i].tolist() == [0.0, 0.0] and rewards[i] == 0.0 and not dones[i]
        done_count += dones
        waiting |= dones
    else:
        pytest.fail("the scripted policy should finish within 12 steps")
    assert done_count.max() <= 1


def _rollout(venv, steps, action_seed):
    rng = np.random.default_rng(action_seed)
    out = [venv.reset()]
    for _ in range(steps):
        obs, rewards, dones, infos = venv.step(rng.integers(0, 3, venv.num_envs))
        out += [obs, rewards, dones]
    return out


def test_same_seed_same_rollout():
    a = _rollout(SharedPolicyVecEnv(make_factory(), n_envs=2, seed=7), 60, action_seed=0)
    b = _rollout(SharedPolicyVecEnv(make_factory(), n_envs=2, seed=7), 60, action_seed=0)
    c = _rollout(SharedPolicyVecEnv(make_factory(), n_envs=2, seed=8), 60, action_seed=0)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))
    venv = SharedPolicyVecEnv(make_factory(), n_envs=2, seed=7)
    _rollout(venv, 60, action_seed=1)
    venv.seed(7)  # seed() restarts the episode seeds
    d = _rollout(venv, 60, action_seed=0)
    assert all(np.array_equal(x, y) for x, y in zip(a, d))


def test_mismatched_spaces_are_refused():
    class Odd(GoToGoal):
        def observation_space(self, agent):
            return spaces.Box(-1.0, 1.0, (3,), dtype=np.float32) if agent == "robot_2" else self._obs_space

    with pytest.raises(ValueError, match="identical spaces.*robot_2"):
        SharedPolicyVecEnv(lambda seed: Odd(), n_envs=1)


def test_subset_of_agents_with_other_actions():
    with pytest.raises(ValueError, match="other_actions"):
        SharedPolicyVecEnv(make_factory(), n_envs=1, agents=["robot_0", "robot_1"])
    calls = []

    def other_actions(envs, observations):  # one call per step, for every copy
        assert len(envs) == len(observations) == 2
        calls.append([set(obs) for obs in observations])
        return [{a: STAY for a in env.agents if a == "robot_2"} for env in envs]

    venv = SharedPolicyVecEnv(make_factory(), n_envs=2, agents=["robot_0", "robot_1"], other_actions=other_actions)
    assert venv.num_envs == 4
    venv.reset()
    start = venv.envs[0].pos["robot_2"]
    for _ in range(5):
        obs, *_ = venv.step(np.full(4, RIGHT))
    assert obs.shape == (4, 2) and len(calls) == 5
    assert calls[0] == [{"robot_0", "robot_1", "robot_2"}] * 2
    assert venv.envs[0].pos["robot_2"] == start  # the other agent did stay


def test_attribute_access_maps_sub_envs_to_copies():
    venv = SharedPolicyVecEnv(make_factory(), n_envs=2, seed=0)
    venv.reset()
    assert venv.get_attr("variant") == ["default"] * 6
    venv.set_attr("variant", "x", indices=[4])
    assert venv.get_attr("variant") == ["default"] * 3 + ["x"] * 3
    summaries = venv.env_method("episode_summary", indices=[0, 1, 3])
    assert len(summaries) == 3 and summaries[0] is summaries[1]  # called once per copy
    assert venv.env_is_wrapped(object) == [False] * 6
    venv.close()
