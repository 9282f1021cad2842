"""SharedPolicyVecEnv (plugins/sb3/vec.py) on a tiny self-contained task (no physics, no registry).

``GoToGoal`` is also imported by tests/test_ppo.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from gymnasium import spaces

from harness.api import Metric, Task
from harness.config import option
from plugins.sb3.vec import SharedPolicyVecEnv

LEFT, STAY, RIGHT = 0, 1, 2


class GoToGoal(Task):
    """1-D toy: robots on cells ``-size..size`` walk to one shared goal cell.

    | agents       | robot_0, robot_1, robot_2                                   |
    | actions      | Discrete(3): left, stay, right                              |
    | observations | Box(2): own position / size, (goal - position) / (2 size)   |
    | rewards      | -0.05 * distance / size per step; +1 each when all are on the goal |
    | success      | all robots on the goal at once (episode terminates)         |

    With ``individual_done`` a robot that reaches the goal leaves the episode,
    and success is that every robot got there.
    """

    name = "go_to_goal"
    description = "Toy 1-D task: all robots meet on the goal cell."
    variants = {"default": "goal and starts at random"}
    action_kind = "discrete"
    ranking = (Metric("success", True), Metric("length", False))
    metadata = {"name": "go_to_goal_v0", "render_modes": []}

    @dataclass
    class Config:
        size: int = option(5, "Cells either side of the centre.")
        max_steps: int = option(20, "Steps before the episode is truncated.")
        n_robots: int = option(3, "Number of robots.")
        individual_done: bool = option(False, "A robot that reaches the goal leaves the episode.")

    def __init__(self, backend=None, variant="default", config=None, backend_config=None, render_mode=None):
        self.config = config if isinstance(config, GoToGoal.Config) else GoToGoal.Config(**(config or {}))
        self.variant = variant
        self.render_mode = render_mode
        self.possible_agents = [f"robot_{i}" for i in range(self.config.n_robots)]
        self.agents = []
        self._obs_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._act_space = spaces.Discrete(3)
        self._rng = np.random.default_rng()

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    def _obs(self, agent):
        s = self.config.size
        p = self.pos[agent]
        return np.array([p / s, (self.goal - p) / (2 * s)], dtype=np.float32)

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        s = self.config.size
        self.agents = list(self.possible_agents)
        self.goal = int(self._rng.integers(-s, s + 1))
        self.pos = {}
        for a in self.agents:  # nobody starts on the goal
            p = self.goal
            while p == self.goal:
                p = int(self._rng.integers(-s, s + 1))
            self.pos[a] = p
        self.reached = set()
        self.t = 0
        self.returns = {a: 0.0 for a in self.agents}
        self.succeeded = False
        return {a: self._obs(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        s = self.config.size
        self.t += 1
        for a in self.agents:
            self.pos[a] = int(np.clip(self.pos[a] + int(actions[a]) - 1, -s, s))
        on_goal = {a for a in self.agents if self.pos[a] == self.goal}
        if self.config.individual_done:
            self.reached |= on_goal
            success = len(self.reached) == len(self.possible_agents)
        else:
            success = len(on_goal) == len(self.agents)
        rewards = {a: -0.05 * abs(self.goal - self.pos[a]) / s + (1.0 if success else 0.0) for a in self.agents}
        terminations = {a: success or (self.config.individual_done and a in on_goal) for a in self.agents}
        truncations = {a: self.t >= self.config.max_steps and not terminations[a] for a in self.agents}
        obs = {a: self._obs(a) for a in self.agents}
        for a, r in rewards.items():
            self.returns[a] += r
        self.succeeded = self.succeeded or success
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        return obs, rewards, terminations, truncations, {a: {} for a in obs}

    def episode_summary(self):
        return {"length": float(self.t), "success": float(self.succeeded),
                "return_mean": float(np.mean(list(self.returns.values())))}


def toward_goal(obs: np.ndarray) -> np.ndarray:
    """The scripted policy on stacked observations: step toward the goal, stay on it."""
    return np.where(obs[:, 1] > 0, RIGHT, np.where(obs[:, 1] < 0, LEFT, STAY))


def make_factory(**config):
    return lambda seed: GoToGoal(config=GoToGoal.Config(**config))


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

    def other_actions(env, obs):
        calls.append(set(obs))
        return {a: STAY for a in env.agents if a == "robot_2"}

    venv = SharedPolicyVecEnv(make_factory(), n_envs=2, agents=["robot_0", "robot_1"], other_actions=other_actions)
    assert venv.num_envs == 4
    venv.reset()
    start = venv.envs[0].pos["robot_2"]
    for _ in range(5):
        obs, *_ = venv.step(np.full(4, RIGHT))
    assert obs.shape == (4, 2) and len(calls) == 10
    assert calls[0] == {"robot_0", "robot_1", "robot_2"}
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
