"""A small PettingZoo ParallelEnv that knows nothing of the harness, for the adapter's tests.

Agents walk on a line towards a beacon; an agent's ``infos`` say ``success`` once
every agent stands within ``reach`` of it. ``parallel_env`` has typed keyword
parameters, an untyped one (``start``) and a keyword-only ``render_mode``;
``needs_reach`` has a parameter without a default; ``kwargs_only`` hides its
parameters behind ``**kwargs`` as PettingZoo's wrappers do.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv


class Beacon(ParallelEnv):
    metadata = {"name": "beacon_v0", "render_modes": ["rgb_array"]}

    def __init__(self, n_agents: int = 2, reach: float = 0.5, max_steps: int = 12, start=None,
                 continuous: bool = False, render_mode: str | None = None):
        if n_agents < 1:
            raise ValueError(f"n_agents must be at least 1, got {n_agents}")
        self.n, self.reach, self.max_steps = n_agents, reach, max_steps
        self.start = start
        self.continuous = continuous
        self.render_mode = render_mode
        self.possible_agents = [f"walker_{i}" for i in range(n_agents)]
        self.agents = []

    def observation_space(self, agent):
        return spaces.Box(-10.0, 10.0, (2,), np.float32)

    def action_space(self, agent):
        return spaces.Box(-1.0, 1.0, (1,), np.float32) if self.continuous else spaces.Discrete(3)

    def _obs(self):
        return {a: np.array([self.pos[i], self.beacon - self.pos[i]], np.float32)
                for i, a in enumerate(self.possible_agents) if a in self.agents}

    def reset(self, seed=None, options=None):
        rng = np.random.default_rng(seed)
        self.pos = (np.full(self.n, float(self.start)) if self.start is not None
                    else rng.uniform(-3, 3, self.n))
        self.beacon = 0.0
        self.t = 0
        self.agents = list(self.possible_agents)
        return self._obs(), {a: {} for a in self.agents}

    def step(self, actions):
        for i, a in enumerate(self.possible_agents):
            if a in actions:
                u = actions[a]
                self.pos[i] += 0.5 * (float(np.asarray(u).reshape(-1)[0]) if self.continuous
                                      else int(u) - 1)
        self.t += 1
        near = np.abs(self.pos - self.beacon) <= self.reach
        done = bool(near.all())
        over = self.t >= self.max_steps
        obs = self._obs()
        rewards = {a: -abs(float(self.pos[i] - self.beacon)) for i, a in enumerate(self.possible_agents)}
        infos = {a: {"success": done} for a in self.agents}
        terms = dict.fromkeys(self.agents, done)
        truncs = dict.fromkeys(self.agents, over and not done)
        if done or over:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def render(self):
        return np.zeros((8, 8, 3), np.uint8)


def parallel_env(n_agents: int = 2, reach: float = 0.5, max_steps: int = 12, start=None,
                 continuous: bool = False, *, render_mode: str | None = None):
    return Beacon(n_agents, reach, max_steps, start, continuous, render_mode)


def needs_reach(reach: float, render_mode=None):
    return Beacon(reach=reach, render_mode=render_mode)


def _wrap(fn):
    def wrapped(**kwargs):
        return fn(**kwargs)
    return wrapped


kwargs_only = _wrap(parallel_env)
