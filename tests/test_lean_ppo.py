"""``ppo.impl=lean`` (plugins/lean_ppo.py): it learns, is reproducible, resumes, refuses what it lacks."""

from __future__ import annotations

import numpy as np
import pytest

from harness.config import ConfigError, build
from plugins.ppo import Config, PPOAlgorithm
from toy_task import FakeContext, GoToGoal
from test_ppo import evaluate, make_env


def lean(**kw) -> Config:
    return Config(impl="lean", **kw)


def test_learns_the_toy_task_better_than_random(tmp_path):
    rng = np.random.default_rng(0)
    random_success = evaluate(lambda env, obs: {a: int(rng.integers(3)) for a in obs})
    algo = PPOAlgorithm(lean(), make_env, seed=0)
    algo.learn(FakeContext(tmp_path, total_steps=40_000, n_envs=4))
    assert algo.model is None  # SB3 never built
    success = evaluate(algo.act)
    assert success >= max(0.4, random_success + 0.3), (success, random_success)


def test_same_seed_same_run_and_reports(tmp_path):
    runs = []
    for k, seed in enumerate((3, 3, 4)):
        algo = PPOAlgorithm(lean(hidden_units=32), make_env, seed=seed)
        ctx = FakeContext(tmp_path / str(k), total_steps=3000)
        algo.learn(ctx)
        runs.append(ctx.reports)
    assert runs[0] == runs[1] and runs[0] != runs[2]
    rollouts = [s for s, m in runs[0] if "reward_per_agent_step" in m]
    assert rollouts == [2046, 4092]  # 6 sub-envs x 341 steps per rollout, as SB3's
    assert any("length" in m for _, m in runs[0])


def test_stop_saves_checkpoint_and_resume_continues(tmp_path):
    config = lean(hidden_units=32)
    algo = PPOAlgorithm(config, make_env, seed=0)
    ctx = FakeContext(tmp_path, total_steps=6000, stop_after=3000)
    algo.learn(ctx)
    assert algo.steps_done == 2046  # its last update: the rollout under way at 3000 is dropped
    latest = tmp_path / "checkpoints" / "latest"
    assert (latest / "lean_ppo.pt").exists()
    resumed = PPOAlgorithm(config, make_env, seed=0)
    resumed.load(str(latest))
    assert resumed.steps_done == algo.steps_done
    resumed.learn(FakeContext(tmp_path, total_steps=6000))
    assert resumed.steps_done >= 6000
    env = GoToGoal()
    obs, _ = env.reset(seed=1)
    resumed.save(str(tmp_path / "final"))
    again = PPOAlgorithm(config, make_env, seed=0)
    again.load(str(tmp_path / "final"))
    assert again.act(env, obs) == resumed.act(env, obs)


def test_refuses_what_it_lacks():
    assert build(PPOAlgorithm.Config, {"impl": "lean"}, "ppo").impl == "lean"
    with pytest.raises(ConfigError, match="sb3.*lean|lean.*sb3"):
        build(PPOAlgorithm.Config, {"impl": "fast"}, "ppo")
    from tasks.volleyball import Volleyball

    why = PPOAlgorithm.supports(Volleyball, None, lean())
    assert why and "self-play" in why and "ppo.impl=sb3" in why
    assert PPOAlgorithm.supports(GoToGoal, None, lean()) is None


def test_each_implementation_is_one_choice_of_ppo_impl():
    """ppo.impl picks one strategy object (plugins.ppo.IMPLEMENTATIONS); the option offers
    exactly those names."""
    import dataclasses

    from plugins import ppo

    impl = next(f for f in dataclasses.fields(ppo.Config) if f.name == "impl")
    assert set(impl.metadata["choices"]) == set(ppo.IMPLEMENTATIONS)
