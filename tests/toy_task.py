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
from harness.api import Algorithm, Metric, RunContext, Task
from harness.config import option
from harness.heuristic import HeuristicPolicy
from harness.sim.physics import BackendConfig, World

BACK, STAY, FORWARD = 0, 1, 2
LEFT, RIGHT = BACK, FORWARD


@dataclass
class ToyWalkConfig:
    length: int = option(4, "Cells from the start to the goal (the 'far' variant doubles it).")
    max_steps: int = option(12, "Steps before the episode is truncated.")
    n_walkers: int = option(2, "Walkers (agents).", domain="at_least_one")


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
    act_sleep: float = option(0.0, "Seconds to sleep per act, as in evaluation (a slow policy).")
    setup_sleep: float = option(0.0, "Seconds of set-up before training, polling nothing "
                                     "(building many env copies, say).")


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
        c = self.config
        if c.setup_sleep:
            time.sleep(c.setup_sleep)
        env = self.make_env(self.seed)
        rng = np.random.default_rng(self.seed + self.steps_done)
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
                if ctx.should_stop():
                    return
            ctx.report(self.steps_done, {**env.episode_summary(), "p_forward": self.p_forward})
            # Between episodes, as DNE checkpoints between generations: a run resumed from
            # here plays on exactly as it would have (once p_forward is 1, nothing is random).
            if ctx.checkpoint_due(self.steps_done):
                self.save(ctx.checkpoint_dir)

    def act(self, env, observations):
        if self.config.act_sleep:
            time.sleep(self.config.act_sleep)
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


# --- toy tasks and a fake run context shared by several test files -------------------------
# (one module, so a test file never imports another test file)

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


class CameraGoal(Task):
    """1-D toy with camera-style observations: robots walk to one shared goal cell.

    | agents       | robot_0 .. robot_{n-1} (default 3)                                   |
    | actions      | Discrete(3): left, stay, right                                       |
    | observations | Dict: "image" Box(0, 255, (12, 16, 16), uint8), 4 stacked RGB frames |
    |              | lit on the goal's side; "sensors" Box(0, 1, (10,), float32): own     |
    |              | position, goal to the right, goal to the left, on the goal, zeros    |
    | rewards      | -0.05 * distance / size per step; +1 each when all are on the goal   |
    | summary      | length, success, return_mean, food_nest_distance (mean distance)     |
    """

    name = "camera_goal"
    description = "Toy 1-D task with image + sensor observations."
    variants = {"default": "goal and starts at random"}
    action_kind = "discrete"
    ranking = (Metric("food_nest_distance", False), Metric("length", False))
    metadata = {"name": "camera_goal_v0", "render_modes": []}

    @dataclass
    class Config:
        size: int = option(5, "Cells either side of the centre.")
        max_steps: int = option(20, "Steps before the episode is truncated.")
        n_robots: int = option(3, "Number of robots.")
        side: int = option(16, "Image height and width.")

    def __init__(self, backend=None, variant="default", config=None, backend_config=None, render_mode=None):
        self.config = config if isinstance(config, CameraGoal.Config) else CameraGoal.Config(**(config or {}))
        self.render_mode = render_mode
        c = self.config
        self.possible_agents = [f"robot_{i}" for i in range(c.n_robots)]
        self.agents = []
        self._obs_space = spaces.Dict({"image": spaces.Box(0, 255, (12, c.side, c.side), np.uint8),
                                       "sensors": spaces.Box(0.0, 1.0, (10,), np.float32)})
        self._act_space = spaces.Discrete(3)
        self._rng = np.random.default_rng()

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    def _obs(self, agent):
        c = self.config
        p = self.pos[agent]
        image = np.zeros((12, c.side, c.side), np.uint8)
        if self.goal > p:
            image[:, :, c.side // 2:] = 255
        elif self.goal < p:
            image[:, :, :c.side // 2] = 255
        sensors = np.zeros(10, np.float32)
        sensors[:4] = [(p + c.size) / (2 * c.size), self.goal > p, self.goal < p, self.goal == p]
        return {"image": image, "sensors": sensors}

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        s = self.config.size
        self.agents = list(self.possible_agents)
        self.goal = int(self._rng.integers(-s, s + 1))
        self.pos = {}
        for a in self.agents:
            p = self.goal
            while p == self.goal:
                p = int(self._rng.integers(-s, s + 1))
            self.pos[a] = p
        self.t = 0
        self.returns = {a: 0.0 for a in self.agents}
        self.succeeded = False
        return {a: self._obs(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        s = self.config.size
        self.t += 1
        for a in self.agents:
            self.pos[a] = int(np.clip(self.pos[a] + int(actions[a]) - 1, -s, s))
        success = all(self.pos[a] == self.goal for a in self.agents)
        rewards = {a: -0.05 * abs(self.goal - self.pos[a]) / s + (1.0 if success else 0.0) for a in self.agents}
        terminations = {a: success for a in self.agents}
        truncations = {a: self.t >= self.config.max_steps and not success for a in self.agents}
        obs = {a: self._obs(a) for a in self.agents}
        for a, r in rewards.items():
            self.returns[a] += r
        self.succeeded = self.succeeded or success
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        return obs, rewards, terminations, truncations, {a: {} for a in obs}

    def episode_summary(self):
        return {"length": float(self.t), "success": float(self.succeeded),
                "return_mean": float(np.mean(list(self.returns.values()))),
                "food_nest_distance": float(np.mean([abs(self.goal - p) for p in self.pos.values()]))}


def make_env(seed=None):
    """Module-level, so it pickles for worker processes."""
    return CameraGoal()


@dataclass
class ToyTugConfig:
    half: int = option(3, "Cells from the centre to either team's ground.")
    max_steps: int = option(30, "Steps before the game is a draw.")
    reward: str = option("sparse", "sparse: +1/-1 at the end; dense: +0.1 per cell gained.",
                         choices=("sparse", "dense"))


class PushForward(HeuristicPolicy):
    """ToyTug's scripted heuristic: every agent pushes forward with full effort."""

    def actions(self, env):
        return {a: np.array([FORWARD, 1]) for a in env.agents}


class ToyTug(Task):
    """Two teams push a ball along a line; a team wins when it reaches the other's ground.

    | agents       | blue_0, blue_1, purple_0, purple_1                                 |
    | actions      | MultiDiscrete([3, 2]): back/stay/forward in the own frame, effort  |
    | observations | Box(8), own mirrored frame: ball position, time, then per other     |
    |              | agent (teammate first) its last push and a teammate flag           |
    | winner       | +1 blue, -1 purple, 0 draw (time out)                              |

    The ball moves one cell per step toward where the summed pushes point.
    """

    name = "toy_tug"
    description = "two-team tug of war on a line (test task)"
    variants = {"default": "ball starts at the centre"}
    competitive = True
    ranking = (Metric("length", False),)
    Config = ToyTugConfig
    heuristic = PushForward
    metadata = {"name": "toy_tug_v0", "render_modes": []}
    TEAMS = {"blue": ["blue_0", "blue_1"], "purple": ["purple_0", "purple_1"]}

    def __init__(self, backend="toy_flat", variant="default", config=None, backend_config=None,
                 render_mode=None):
        self.config = config if config is not None else ToyTugConfig()
        self.possible_agents = [a for team in self.TEAMS.values() for a in team]
        self.agents = []
        self.render_mode = render_mode
        self._obs_space = spaces.Box(-1.0, 1.0, (8,), np.float32)
        self._act_space = spaces.MultiDiscrete([3, 2])

    def teams(self):
        return {k: list(v) for k, v in self.TEAMS.items()}

    def entity_layout(self):
        return [(0, 2, "self"), (2, 2, "agent"), (4, 2, "agent"), (6, 2, "agent")]

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    @staticmethod
    def _sign(agent):
        return 1 if agent.startswith("blue") else -1

    def _obs(self, agent):
        s = self._sign(agent)
        team = "blue" if s > 0 else "purple"
        others = [a for a in self.TEAMS[team] if a != agent]
        others += [a for t, members in self.TEAMS.items() if t != team for a in members]
        values = [s * self.x / self.config.half, self.steps / self.config.max_steps]
        for other in others:
            values += [s * self.push[other] / 2.0, float(other in self.TEAMS[team])]
        return np.array(values, np.float32)

    def reset(self, seed=None, options=None):
        self.agents = list(self.possible_agents)
        self.x, self.steps, self.winner = 0, 0, 0
        self.push = dict.fromkeys(self.agents, 0)
        self.returns = dict.fromkeys(self.agents, 0.0)
        return {a: self._obs(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        self.steps += 1
        for agent in self.agents:
            move, effort = (int(v) for v in actions[agent])
            self.push[agent] = self._sign(agent) * (move - 1) * (1 + effort)
        before = self.x
        self.x += int(np.sign(sum(self.push.values())))
        over = abs(self.x) >= self.config.half
        if over:
            self.winner = int(np.sign(self.x))
        timeout = self.steps >= self.config.max_steps
        rewards = {}
        for agent in self.agents:
            s = self._sign(agent)
            if self.config.reward == "dense":
                rewards[agent] = 0.1 * s * (self.x - before)
            else:
                rewards[agent] = float(s * self.winner) if over else 0.0
            self.returns[agent] += rewards[agent]
        observations = {a: self._obs(a) for a in self.agents}
        terms = dict.fromkeys(self.agents, over)
        truncs = dict.fromkeys(self.agents, timeout and not over)
        infos = {a: {} for a in self.agents}
        if over or timeout:
            self.agents = []
        return observations, rewards, terms, truncs, infos

    def episode_summary(self):
        return {"length": float(self.steps), "success": float(self.winner != 0),
                "return_mean": float(np.mean(list(self.returns.values()))),
                "winner": float(self.winner), "score_blue": float(self.winner > 0),
                "score_purple": float(self.winner < 0)}


class TugPlugin:
    """Registers ToyTug alone (the module's own hook registers the other toy plugins)."""

    @staticmethod
    @hookimpl
    def harness_register(registry):
        registry.add_task(ToyTug)


def tug_plugins():
    """Plugin manager and registry: toy backend and tasks, ToyTug, random, heuristic, ppo."""
    import sys

    from harness import plugins

    return plugins.build(builtin=("plugins.random_policy", "plugins.heuristic", "plugins.ppo"),
                         entry_points=False,
                         extra=[("toy", sys.modules[__name__]), ("toy_tug", TugPlugin)])


class FakeContext(RunContext):
    """Collects what the algorithm tells the runner; stops after ``stop_after`` agent-steps."""

    def __init__(self, run_dir, total_steps, seed=0, n_envs=2, stop_after=None, checkpoint_every=None):
        self.run_id = "fake"
        self.run_dir = str(run_dir)
        self.checkpoint_dir = os.path.join(self.run_dir, "checkpoints", "latest")
        self.steps_done = 0
        self.total_steps = total_steps
        self.seed = seed
        self.n_envs = n_envs
        self.stop_after = stop_after
        self.checkpoint_every = checkpoint_every
        self._next_checkpoint = checkpoint_every
        self.reports: list[tuple[int, dict]] = []
        self.progress_steps: list[int] = []
        self.checkpoints: list[int] = []
        self.messages: list[str] = []

    def report(self, step, metrics):
        self.reports.append((step, dict(metrics)))

    def progress(self, step):
        self.progress_steps.append(step)

    def should_stop(self):
        return self.stop_after is not None and bool(self.progress_steps) and self.progress_steps[-1] >= self.stop_after

    def checkpoint_due(self, step):
        if self.checkpoint_every is None or step < self._next_checkpoint:
            return False
        self.checkpoints.append(step)
        self._next_checkpoint += self.checkpoint_every
        return True

    def log(self, message):
        self.messages.append(message)


# --- a two-stage toy task for the hierarchical methods -------------------------------------

class KeyCorridor(Task):
    """1-D toy with two sub-tasks: fetch the key at the left end, then reach the door at the
    right end. Robots on cells ``-size..size`` start at 0. A robot through the door with its
    key is home: it waits there (its actions do nothing) until the episode ends at
    ``max_steps``, so every episode of the full task has the same length and no robot
    gains or loses steps by finishing (imitation rewards paid per step stay unbiased).

    | agents       | robot_0, robot_1                                               |
    | actions      | Discrete(3): left, stay, right                                 |
    | observations | Box(2): own position / size, has the key (0 or 1)              |
    | variants     | full; key (a robot leaves once it has the key); door (start on |
    |              | the key cell with the key)                                     |
    | rewards      | sparse: +1 on coming home (the full task pays only this);      |
    |              | key: +1 on taking the key; door: +1 on coming home             |
    | summary      | success: every robot home; length: the step the last came home |
    """

    name = "key_corridor"
    description = "Toy two-stage task: fetch the key on the left, then open the door on the right."
    variants = {"full": "key, then door", "key": "sub-task: fetch the key",
                "door": "sub-task: start with the key, reach the door"}
    subtasks = {"key": ("key", {"reward": "key"}), "door": ("door", {"reward": "door"})}
    action_kind = "discrete"
    ranking = (Metric("success", True), Metric("length", False))
    metadata = {"name": "key_corridor_v0", "render_modes": []}

    @dataclass
    class Config:
        size: int = option(6, "Cells either side of the start.", domain="at_least_one")
        max_steps: int = option(50, "Steps of an episode.", domain="at_least_one")
        n_robots: int = option(2, "Number of robots.", domain="at_least_one")
        reward: str = option("sparse", "sparse, key or door.", choices=("sparse", "key", "door"))

    def __init__(self, backend=None, variant="full", config=None, backend_config=None,
                 render_mode=None):
        self.cfg = config if isinstance(config, KeyCorridor.Config) else KeyCorridor.Config(**(config or {}))
        self.variant, self.render_mode = variant, render_mode
        self.backend_cls = backend
        self.possible_agents = [f"robot_{i}" for i in range(self.cfg.n_robots)]
        self.agents = []
        self._obs_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._act_space = spaces.Discrete(3)
        self._rng = np.random.default_rng()

    def _obs(self, a):
        return np.array([self.pos[a] / self.cfg.size, float(self.key[a])], dtype=np.float32)

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        start = -self.cfg.size if self.variant == "door" else 0  # door: where the key sub-task ends
        self.pos = dict.fromkeys(self.agents, start)
        self.key = dict.fromkeys(self.agents, self.variant == "door")
        self.home: set[str] = set()
        self.t = self.all_home_at = 0
        self.returns = dict.fromkeys(self.agents, 0.0)
        return {a: self._obs(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        s, c = self.cfg.size, self.cfg
        self.t += 1
        rewards, terms = {}, {}
        for a in self.agents:
            r, leaves = 0.0, False
            if a not in self.home:
                self.pos[a] = int(np.clip(self.pos[a] + int(actions[a]) - 1, -s, s))
                if self.pos[a] == -s and not self.key[a]:
                    self.key[a] = True
                    r += 1.0 if c.reward == "key" else 0.0
                    leaves = self.variant == "key"
                if self.pos[a] == s and self.key[a]:
                    self.home.add(a)
                    r += 1.0 if c.reward in ("sparse", "door") else 0.0
            rewards[a], terms[a] = r, leaves
            self.returns[a] += r
        if len(self.home) == len(self.possible_agents) and not self.all_home_at:
            self.all_home_at = self.t
        truncs = {a: self.t >= c.max_steps and not terms[a] for a in self.agents}
        obs = {a: self._obs(a) for a in self.agents}
        infos = {a: {} for a in self.agents}
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, infos

    def episode_summary(self):
        done = self.all_home_at or self.t
        if self.variant == "key":
            success = all(self.key.values())
        else:
            success = len(self.home) == len(self.possible_agents)
        return {"length": float(done), "success": float(success),
                "return_mean": float(np.mean(list(self.returns.values())))}


class CorridorPlugin:
    @staticmethod
    @hookimpl
    def harness_register(registry):
        registry.add_task(KeyCorridor)


def corridor_plugins():
    """Plugin manager and registry: the toy backend and tasks, KeyCorridor, random, ppo,
    ppo_gail, hrl and hil."""
    import sys

    from harness import plugins

    return plugins.build(builtin=("plugins.random_policy", "plugins.ppo", "plugins.ppo_gail",
                                  "plugins.hierarchical"), entry_points=False,
                         extra=[("toy", sys.modules[__name__]), ("corridor", CorridorPlugin)])


def toy_plugins():
    """Plugin manager and registry with only this module's toy plugins (a picklable factory
    for worker processes, e.g. of ``harness.experiments.sweep``)."""
    import sys

    from harness import plugins

    return plugins.build(builtin=(), entry_points=False, extra=[("toy", sys.modules[__name__])])


def cli_run(capsys, *args: str) -> str:
    """``harness run ARGS`` through the CLI, which must finish; the run's id from its output."""
    import re

    from harness.cli import main

    assert main(["run", *args]) == 0
    return re.search(r"^(\S+): finished", capsys.readouterr().out, re.M).group(1)
