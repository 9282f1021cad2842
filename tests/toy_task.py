"""A tiny task, backend and algorithms for the harness's own tests.

``ToyWalk``: walkers on a line of cells must each reach the goal cell. It needs
no physics, so runner and CLI tests take milliseconds. ``ToyLearner`` pretends
to learn (its chance of walking forward grows with training) and can be told
to crash or to send itself SIGINT at a given step, to drive the run life cycle.

This module is self-contained (it imports only ``harness``) so a test can copy
it into a third-party plugin package.
"""

from __future__ import annotations

import json
import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from gymnasium import spaces

from harness import hookimpl
from harness.api import Algorithm, Metric, Task
from harness.config import option
from harness.heuristic import HeuristicPolicy
from harness.sim.physics import BackendConfig, World

BACK, STAY, FORWARD = 0, 1, 2


@dataclass
class ToyWalkConfig:
    length: int = option(4, "Cells from the start to the goal (the 'far' variant doubles it).")
    max_steps: int = option(12, "Steps before the episode is truncated.")
    n_walkers: int = option(2, "Walkers (agents).")


class WalkForward(HeuristicPolicy):
    """ToyWalk's scripted heuristic: every walker walks forward."""

    def actions(self, env):
        return dict.fromkeys(env.agents, FORWARD)


class ToyWalk(Task):
    """Walkers on a line; each is done when it stands on the goal cell.

    | agents | ``walker_0`` .. ``walker_{n-1}`` |
    | observation | Box(1,): own position / goal distance |
    | actions | Discrete(3): back, stay, forward |
    | reward | +1 on reaching the goal |
    """

    name = "toy_walk"
    description = "walkers on a line must reach the goal (test task)"
    variants = {"near": "goal `length` cells away", "far": "goal 2 x `length` cells away"}
    ranking = (Metric("success", True, "success"), Metric("length", False, "episode length"))
    Config = ToyWalkConfig
    heuristic = WalkForward
    metadata = {"name": "toy_walk_v0", "render_modes": []}

    def __init__(self, backend="toy_flat", variant="near", config=None, backend_config=None,
                 render_mode=None):
        self.config = config if config is not None else ToyWalkConfig()
        self.variant = variant
        self.backend = backend
        self.render_mode = render_mode
        self.goal = self.config.length * (2 if variant == "far" else 1)
        self.possible_agents = [f"walker_{i}" for i in range(self.config.n_walkers)]
        self.agents = []
        self._rng = np.random.default_rng()

    def observation_space(self, agent):
        return spaces.Box(0.0, 1.0, (1,), np.float32)

    def action_space(self, agent):
        return spaces.Discrete(3)

    def _obs(self, agent):
        return np.array([self.position[agent] / self.goal], np.float32)

    def _reset(self, options):
        self.position = {a: 0 for a in self.agents}
        self.returns = {a: 0.0 for a in self.agents}
        return {a: self._obs(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        self.steps += 1
        rewards, terminations, truncations = {}, {}, {}
        for agent in self.agents:
            move = int(actions[agent]) - 1
            self.position[agent] = int(np.clip(self.position[agent] + move, 0, self.goal))
            arrived = self.position[agent] == self.goal
            rewards[agent] = 1.0 if arrived else 0.0
            self.returns[agent] += rewards[agent]
            terminations[agent] = arrived
            truncations[agent] = self.steps >= self.config.max_steps
        observations = {a: self._obs(a) for a in self.agents}
        infos = {a: {} for a in self.agents}
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        return observations, rewards, terminations, truncations, infos

    def episode_summary(self):
        arrived = [self.position[a] == self.goal for a in self.possible_agents]
        return {"length": float(self.steps), "success": float(all(arrived)),
                "return_mean": float(np.mean(list(self.returns.values()))),
                "arrived": float(sum(arrived))}


class ToyNeeds3D(ToyWalk):
    """Like ToyWalk but asks for a backend feature no toy backend has."""

    name = "toy_needs_3d"
    required_features = frozenset({"3d"})


class ToyContinuous(ToyWalk):
    name = "toy_continuous"
    action_kind = "continuous"


class ToyBackend(World):
    """Never instantiated: the toy tasks do their own (one-dimensional) physics."""

    name = "toy_flat"
    description = "no physics at all (test backend)"
    features = frozenset({"flat"})
    Config = BackendConfig


@dataclass
class ToyRandomConfig:
    forward_bias: float = option(0.0, "Extra chance of walking forward.")


class ToyRandom(Algorithm):
    name = "toy_random"
    description = "uniformly random actions (test policy)"
    Config = ToyRandomConfig
    trains = False

    def act(self, env, observations):
        rng = np.random.default_rng(self.seed + env.steps)
        return {a: FORWARD if rng.random() < self.config.forward_bias else int(rng.integers(3))
                for a in env.agents}


@dataclass
class ToyLearnerConfig:
    learn_rate: float = option(0.01, "Chance of walking forward gained per agent-step.")
    crash_at: int = option(-1, "Raise RuntimeError at this agent-step (-1: never).")
    interrupt_at: int = option(-1, "Send SIGINT to this process at this agent-step (-1: never).")
    step_sleep: float = option(0.0, "Seconds to sleep per environment step (a slow learner).")


class ToyLearner(Algorithm):
    """Pretends to learn: p(forward) grows with agent-steps. Saves and loads that state."""

    name = "toy_learner"
    description = "a fake learner for testing the run life cycle"
    Config = ToyLearnerConfig
    trains = True
    default_steps = 200

    def __init__(self, config, make_env, seed):
        super().__init__(config, make_env, seed)
        self.p_forward = 0.0
        self.saved = []

    def _learn(self, ctx):
        env = self.make_env(self.seed)
        rng = np.random.default_rng(self.seed + self.steps_done)
        c = self.config
        while self.steps_done < ctx.total_steps and not ctx.should_stop():
            observations, _ = env.reset()
            while env.agents and self.steps_done < ctx.total_steps:
                actions = {a: FORWARD if rng.random() < self.p_forward else int(rng.integers(3))
                           for a in env.agents}
                before = self.steps_done
                self.steps_done += len(env.agents)
                env.step(actions)
                self.p_forward = min(1.0, self.p_forward + c.learn_rate * len(actions))
                if c.step_sleep:
                    time.sleep(c.step_sleep)
                if before < c.crash_at <= self.steps_done:
                    raise RuntimeError(f"toy crash at step {self.steps_done}")
                if before < c.interrupt_at <= self.steps_done:
                    os.kill(os.getpid(), signal.SIGINT)
                ctx.progress(self.steps_done)
                if ctx.checkpoint_due(self.steps_done):
                    self.save(ctx.checkpoint_dir)
                if ctx.should_stop():
                    return
            ctx.report(self.steps_done, {**env.episode_summary(), "p_forward": self.p_forward})

    def act(self, env, observations):
        return {a: FORWARD if self.p_forward >= 0.5 else STAY for a in env.agents}

    def save(self, path):
        Path(path).mkdir(parents=True, exist_ok=True)
        state = {"p_forward": self.p_forward, "steps_done": self.steps_done}
        (Path(path) / "toy.json").write_text(json.dumps(state))
        self.saved.append((str(path), self.steps_done))

    def load(self, path):
        state = json.loads((Path(path) / "toy.json").read_text())
        self.p_forward = state["p_forward"]
        self.steps_done = state["steps_done"]


class ToyContinuousOnly(ToyRandom):
    name = "toy_continuous_only"
    action_kinds = ("continuous",)


@hookimpl
def harness_register(registry):
    registry.add_backend(ToyBackend)
    for task in (ToyWalk, ToyNeeds3D, ToyContinuous):
        registry.add_task(task)
    for algo in (ToyRandom, ToyLearner, ToyContinuousOnly):
        registry.add_algorithm(algo)
