"""``ppo.deterministic=false``: actions drawn from the policy, reproducibly, from the
algorithm's own generator (ML-Agents' inference samples; SB3's evaluation takes the argmax)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from plugins.ppo import Config, PPOAlgorithm
from toy_task import FakeContext, GoToGoal
from test_ppo import make_env


def _observations(n=30):
    envs, observations = [], []
    for seed in range(n):
        env = GoToGoal()
        obs, _ = env.reset(seed=seed)
        envs.append(env)
        observations.append(obs)
    return envs, observations


@pytest.mark.parametrize("impl", ["sb3", "lean"])
def test_sampled_actions_are_reproducible_and_leave_torchs_generator_alone(tmp_path, impl):
    envs, observations = _observations()
    acted = {}
    for deterministic in (True, False):
        runs = []
        for _ in range(2):
            algo = PPOAlgorithm(Config(impl=impl, hidden_units=16, deterministic=deterministic),
                                make_env, seed=0)
            algo.learn(FakeContext(tmp_path / f"{impl}{deterministic}", total_steps=500))
            state = torch.get_rng_state()
            runs.append([algo.act_batch(envs, observations) for _ in range(3)])
            assert torch.equal(state, torch.get_rng_state())  # acting drew none of torch's numbers
        assert runs[0] == runs[1]  # same seed, same actions (greedy or drawn)
        acted[deterministic] = runs[0]
    greedy, sampled = acted[True], acted[False]
    assert greedy[0] == greedy[1] == greedy[2]
    # an almost untrained policy: draws differ from call to call and from the argmax
    assert sampled[0] != sampled[1] and sampled[0] != greedy[0]


def test_sampled_actions_are_those_torch_manual_seed_gives(tmp_path):
    """``seed_draws`` seeds the CPU generator alone (not torch.manual_seed, whose accelerator
    seeding records a stack trace each call): the actions are the ones torch.manual_seed gives."""
    envs, observations = _observations()
    algo = PPOAlgorithm(Config(impl="sb3", hidden_units=16, deterministic=False), make_env, seed=0)
    algo.learn(FakeContext(tmp_path / "run", total_steps=500))
    rng = copy.deepcopy(algo._act_rng)  # ppo.impl=sb3 acts on the algorithm itself
    batch = np.stack([np.asarray(obs[a], dtype=np.float32) for env, obs in zip(envs, observations)
                      for a in env.agents if a in obs])
    expected = []
    for _ in range(3):
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(rng.integers(2 ** 63)))
            expected.append(algo.model.predict(batch, deterministic=False)[0].tolist())
    got = [[u for out in algo.act_batch(envs, observations) for u in out.values()] for _ in range(3)]
    assert got == expected
    assert expected[0] != expected[1]  # the draws move: the comparison could fail
