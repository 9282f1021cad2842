"""The compact replay buffer (plugins/sb3/replay.py) against SB3's DictReplayBuffer."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from stable_baselines3.common.buffers import DictReplayBuffer

from harness import plugins
from plugins.sb3.replay import CompactFrameReplayBuffer
from plugins.sb3.vec import SharedPolicyVecEnv

_, REGISTRY = plugins.build(entry_points=False)


def _venv(max_steps=13):
    cls = REGISTRY.task("collective_transport")

    def make_env(seed):
        env = cls(backend=REGISTRY.backends["pymunk"],
                  config={"n_robots": 3, "max_steps": max_steps, "camera_width": 16, "camera_height": 16})
        env.reset(seed=seed)
        return env

    return SharedPolicyVecEnv(make_env, n_envs=2, seed=0)


def _fill(buffers, venv, steps, seed=0):
    """Add transitions to every buffer as SB3's off-policy loop does (terminal observations
    as the next observation of finished sub-envs)."""
    rng = np.random.default_rng(seed)
    obs = venv.reset()
    for _ in range(steps):
        actions = rng.integers(0, venv.action_space.n, venv.num_envs)
        new_obs, rewards, dones, infos = venv.step(actions)
        next_obs = copy.deepcopy(new_obs)
        for i in np.flatnonzero(dones):
            for k in next_obs:
                next_obs[k][i] = infos[i]["terminal_observation"][k]
        for b in buffers:
            b.add(obs, next_obs, actions[:, None], rewards, dones, infos)
        obs = new_obs


@pytest.mark.parametrize("size", [600, 60])   # 100 per sub-env: no wrap; 10: wraps many times
def test_samples_are_sb3s_bit_for_bit(size):
    venv = _venv()
    args = (size, venv.observation_space, venv.action_space, "cpu", venv.num_envs)
    sb3, compact = DictReplayBuffer(*args), CompactFrameReplayBuffer(*args)
    for rounds in range(3):
        _fill([sb3, compact], venv, 30, seed=rounds)   # 13-step episodes: several ends
        for draw in range(3):
            np.random.seed(100 * rounds + draw)
            a = sb3.sample(64)
            np.random.seed(100 * rounds + draw)
            b = compact.sample(64)
            for k in a.observations:
                assert np.array_equal(a.observations[k].numpy(), b.observations[k].numpy()), k
                assert np.array_equal(a.next_observations[k].numpy(), b.next_observations[k].numpy()), k
            for field in ("actions", "rewards", "dones"):
                assert np.array_equal(getattr(a, field).numpy(), getattr(b, field).numpy())
    assert compact.dones.any()  # episode ends were sampled from
    # One byte a pixel, each frame once (plus the stack's depth and one ahead): against SB3's
    # observation and next observation of 12 channels each, 24 x fewer bytes, less the ring's slack.
    image_bytes = sum(v.nbytes for v in compact.frames.values())
    slots = compact.ring / compact.buffer_size
    assert image_bytes == (2 * sb3.observations["image"].nbytes) / 24 * slots


def test_refuses_stacks_it_cannot_rebuild():
    venv = _venv()
    buffer = CompactFrameReplayBuffer(60, venv.observation_space, venv.action_space, "cpu", venv.num_envs)
    obs = venv.reset()
    new_obs, rewards, dones, infos = venv.step(np.zeros(venv.num_envs, int))
    unrelated = copy.deepcopy(new_obs)
    unrelated["image"][:] = 7
    with pytest.raises(ValueError, match="shifted by one frame.*compact_buffer=false"):
        buffer.add(obs, unrelated, np.zeros((venv.num_envs, 1)), rewards, dones, infos)


def test_thesis_camera_buffer_fits_in_4_gb():
    from gymnasium import spaces

    obs = spaces.Dict({"image": spaces.Box(0, 255, (12, 128, 128), np.uint8),
                       "sensors": spaces.Box(0, 1, (14,), np.float32)})
    buffer = CompactFrameReplayBuffer(100_000, obs, spaces.Discrete(3), "cpu", n_envs=144)
    assert buffer.nbytes() < 4e9   # (np.zeros: nothing resident until written)
