"""The dense reward's learning signal (issue #16): uniform random actions, where a learner
starts, send the ball over the net now and then, so PPO with ``reward=dense`` has something to
learn from. How often is measured by ``benchmarks/checks/learning_signal.py``
(docs/notes/2026-12-learning-signal.md), not asserted here; these runs are seeded and
deterministic."""

import numpy as np
import pytest

from harness import plugins
from tasks.volleyball import Volleyball

_, REGISTRY = plugins.build(entry_points=False)


def _random_dense_episodes(backend, episodes):
    """Episodes of random play (all four agents) with a positive dense reward, and their count."""
    env = Volleyball(backend=REGISTRY.backends[backend], config={"reward": "dense"})
    rng = np.random.default_rng(0)
    rewarded = 0
    for seed in range(episodes):
        env.reset(seed=seed)
        got = False
        while env.agents:
            _, rewards, _, _, _ = env.step({a: rng.integers([3, 3, 3, 2]) for a in env.agents})
            got |= any(r > 0 for r in rewards.values())
        rewarded += got
    env.close()
    return rewarded


@pytest.mark.parametrize("backend,episodes", [("pymunk", 200), ("pybullet", 100)])
def test_random_actions_earn_a_dense_reward_in_some_episodes(backend, episodes):
    if backend not in REGISTRY.backends:
        pytest.skip(f"backend {backend!r} is not installed")
    assert _random_dense_episodes(backend, episodes) > 0
