"""Algorithm ``random``: uniform random actions, the floor of every leaderboard."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from harness.api import Algorithm
from harness.hookspecs import hookimpl


@dataclass
class RandomConfig:
    """``random`` has no options."""


class RandomPolicy(Algorithm):
    name = "random"
    description = "uniform random actions (the floor of every leaderboard)"
    Config = RandomConfig
    action_kinds = ("discrete", "continuous", "multi_discrete", "mixed")
    competitive_ok = True
    trains = False

    def __init__(self, config, make_env, seed):
        super().__init__(config, make_env, seed)
        self._rng = np.random.default_rng(seed)

    def act(self, env, observations):
        # Draw from our own generator (not space.sample()) so evaluations are reproducible.
        out = {}
        for agent in observations:
            space = env.action_space(agent)
            if isinstance(space, spaces.Discrete):
                out[agent] = int(space.start + self._rng.integers(space.n))
            elif isinstance(space, spaces.MultiDiscrete):
                out[agent] = (space.start + self._rng.integers(space.nvec)).astype(space.dtype)
            elif isinstance(space, spaces.Box):
                out[agent] = self._rng.uniform(space.low, space.high).astype(space.dtype)
            else:
                raise TypeError(f"random: unsupported action space {space} of agent {agent!r}")
        return out


@hookimpl
def harness_register(registry):
    registry.add_algorithm(RandomPolicy)
