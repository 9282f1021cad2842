"""The ``ppo`` plugin: tiny real training runs on the toy task of tests/test_vec.py."""

from __future__ import annotations

import os

import numpy as np
import pytest

from harness.config import ConfigError, build
from harness.plugins import build as build_plugins
from plugins.ppo import Config, PPOAlgorithm
from toy_task import FakeContext

from toy_task import GoToGoal

pytestmark = pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")


def make_env(seed):
    return GoToGoal()


def evaluate(policy, episodes=50, seed=10_000) -> float:
    """Success rate of ``policy(env, obs) -> actions`` over fresh toy episodes."""
    successes = []
    for k in range(episodes):
        env = GoToGoal()
        obs, _ = env.reset(seed=seed + k)
        while env.agents:
            obs, *_ = env.step(policy(env, obs))
        successes.append(env.episode_summary()["success"])
    return float(np.mean(successes))


def test_registered_with_thesis_defaults():
    _, registry = build_plugins(builtin=("plugins.ppo",), entry_points=False)
    assert registry.algorithm("ppo") is PPOAlgorithm
    assert PPOAlgorithm.supports(GoToGoal) is None
    c = build(PPOAlgorithm.Config, {}, "ppo")
    assert (c.learning_rate, c.buffer_size, c.batch_size, c.gamma, c.clip_range) == (3e-4, 2048, 128, 0.95, 0.2)
    assert (c.hidden_units, c.num_layers, c.n_epochs, c.ent_coef) == (256, 2, 3, 0.005)
    c = build(PPOAlgorithm.Config, {"learning_rate": "2e-4", "buffer_size": "20480"}, "ppo")
    assert c.learning_rate == 2e-4 and c.buffer_size == 20480
    with pytest.raises(ConfigError, match="n_step"):
        build(PPOAlgorithm.Config, {"n_step": "5"}, "ppo")


def test_tiny_training_run_reports_saves_loads_and_acts(tmp_path):
    config = Config(hidden_units=32)
    algo = PPOAlgorithm(config, make_env, seed=0)
    ctx = FakeContext(tmp_path, total_steps=3000, checkpoint_every=2000)
    algo.learn(ctx)
    # 2 copies x 3 robots = 6 sub-envs; n_steps = 2048 // 6 = 341 -> rollouts of 2046 agent-steps
    assert algo.model.n_steps == 341 and algo.model.n_envs == 6
    assert algo.steps_done == 2 * 2046 and ctx.progress_steps[-1] == algo.steps_done
    episodes = [m for _, m in ctx.reports if "length" in m]
    rollouts = [(s, m) for s, m in ctx.reports if "reward_per_agent_step" in m]
    assert episodes and all({"length", "success", "return_mean"} <= set(m) for m in episodes)
    assert len(episodes) + len(rollouts) == len(ctx.reports)
    assert [s for s, _ in rollouts] == [2046, 4092]  # one report per rollout
    # at most 20 steps per episode: every copy finished at least 4092 / 6 / 20 episodes
    assert len(episodes) >= 2 * (4092 // 6 // 20)
    assert ctx.checkpoints == [2046, 4092]  # at updates: the first at or past 2000, the end past 4000
    assert os.path.exists(tmp_path / "checkpoints" / "latest" / "model.zip")
    assert os.listdir(tmp_path / "tensorboard")

    algo.save(str(tmp_path / "final"))
    restored = PPOAlgorithm(config, make_env, seed=0)
    restored.load(str(tmp_path / "final"))
    assert restored.steps_done == algo.steps_done
    env = GoToGoal()
    obs, _ = env.reset(seed=1)
    actions = restored.act(env, obs)
    assert set(actions) == set(env.agents)
    assert all(type(a) is int and env.action_space(agent).contains(a) for agent, a in actions.items())
    assert actions == algo.act(env, obs)


def test_learns_the_toy_task_better_than_random(tmp_path):
    rng = np.random.default_rng(0)
    random_success = evaluate(lambda env, obs: {a: int(rng.integers(3)) for a in obs})
    algo = PPOAlgorithm(Config(), make_env, seed=0)
    algo.learn(FakeContext(tmp_path, total_steps=40_000, n_envs=4))
    ppo_success = evaluate(algo.act)
    # measured: random 0.02; PPO 0.66 to 1.0 over seeds 0-5 in about 6 s
    assert ppo_success >= max(0.4, random_success + 0.3), (ppo_success, random_success)


def test_stop_saves_checkpoint_and_resume_reaches_budget(tmp_path):
    config = Config(hidden_units=32)
    algo = PPOAlgorithm(config, make_env, seed=0)
    ctx = FakeContext(tmp_path, total_steps=8000, stop_after=3000)
    algo.learn(ctx)
    assert algo.steps_done == 2046  # its last update: the rollout under way at 3000 is dropped
    assert any("stopped" in m for m in ctx.messages)
    latest = tmp_path / "checkpoints" / "latest"
    assert (latest / "model.zip").exists() and (latest / "state.json").exists()

    resumed = PPOAlgorithm(config, make_env, seed=0)
    resumed.load(str(latest))
    assert resumed.steps_done == algo.steps_done
    ctx2 = FakeContext(tmp_path, total_steps=8000)
    resumed.learn(ctx2)
    assert resumed.steps_done >= 8000
    assert ctx2.progress_steps[0] > algo.steps_done  # counting went on, not from zero
    assert ctx2.reports and ctx2.reports[0][0] > algo.steps_done
