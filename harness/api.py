"""Base classes a plugin subclasses: :class:`Task` and :class:`Algorithm`.

A task is a PettingZoo ``ParallelEnv`` that also says what it is: its variants,
reward modes, action kind, teams, primary metric, and a scripted heuristic. An
algorithm says what it can serve (``supports``), trains through a
:class:`RunContext` that the runner hands it, and acts as a policy afterwards.
The runner refuses a pair that cannot work before any training starts.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import numpy as np
from pettingzoo import ParallelEnv

from harness.config import option
from harness.heuristic import HeuristicPolicy


@dataclass(frozen=True)
class Metric:
    """One leaderboard criterion: a key of the episode summary and its direction."""

    key: str
    higher_is_better: bool
    label: str = ""


class Task(ParallelEnv):
    """A multi-agent task. Subclasses set the class attributes and implement the env.

    Constructor convention: ``Task(backend="pymunk", variant=..., config=...,
    backend_config=..., render_mode=None)`` where ``config`` is an instance of
    ``Task.Config`` (or a dict of its fields).

    Template methods: :meth:`reset` reseeds ``_rng``, releases the last episode's
    world and calls :meth:`_reset`, which builds the new episode; a task's
    ``step`` ends with :meth:`_finish_step`, which observes (:meth:`_observe`)
    and builds the five PettingZoo dicts.
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    variants: ClassVar[dict[str, str]] = {}
    """Variant name -> one-line description; the first is the default."""
    action_kind: ClassVar[str] = "discrete"
    """'discrete' or 'continuous'."""
    competitive: ClassVar[bool] = False
    ranking: ClassVar[tuple[Metric, ...]] = ()
    """Leaderboard order: first metric first, ties broken by the next."""
    required_features: ClassVar[frozenset[str]] = frozenset()
    """Backend features the task needs (see World.features)."""
    heuristic: ClassVar[type[HeuristicPolicy] | None] = None
    """The task's scripted policy class (harness.heuristic), None when it has none; a
    :func:`~harness.heuristic.lazy_policy` names one in a module that imports the task's."""
    Config: ClassVar[type]
    steps: int = 0
    """Env steps of the current episode: :meth:`reset` sets 0, a task's ``step`` adds 1."""

    def _setup(self, backend, variant: str, config, render_mode: str | None):
        """The checks every task constructor starts with: a known variant, a render mode
        it offers, a typed config (an instance of ``Config`` or a dict of its fields).
        Sets ``variant``, ``render_mode``, ``cfg`` and ``backend_cls`` (which must offer
        ``required_features``); returns ``cfg``."""
        from harness.config import build

        if variant not in self.variants:
            raise ValueError(f"unknown variant {variant!r} of task {self.name!r}; "
                             f"valid variants: {', '.join(self.variants)}")
        modes = self.metadata.get("render_modes", [])
        if render_mode is not None and render_mode not in modes:
            raise ValueError(f"render_mode must be None or one of {modes}, not {render_mode!r}")
        self.variant, self.render_mode = variant, render_mode
        self.cfg = config if isinstance(config, self.Config) else build(self.Config, config, "task")
        self.backend_cls = resolve_backend(backend)
        missing = self.required_features - set(getattr(self.backend_cls, "features", ()))
        if missing:
            raise ValueError(f"task {self.name!r} needs backend features {', '.join(sorted(missing))}, "
                             f"which backend {self.backend_cls.name!r} does not offer")
        return self.cfg

    # Every agent of a task shares one observation and one action space, which a
    # subclass sets as ``_obs_space`` and ``_act_space`` in its constructor.
    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    # ---- the episode's bookkeeping (template methods) ---------------------------
    def reset(self, seed=None, options=None):
        """Start an episode: reseed the task's generator ``_rng`` when ``seed`` is given,
        close the last episode's world (a pybullet world holds an engine connection until
        closed), reset ``agents`` and ``steps``, then build the episode (:meth:`_reset`)."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.close()
        self.agents = list(self.possible_agents)
        self.steps = 0
        return self._reset(options)

    def _reset(self, options) -> tuple[dict, dict]:
        """Build the new episode's world and state from ``_rng``; return (observations, infos)."""
        raise NotImplementedError

    def _observe(self) -> dict:
        """Observations of the live agents in the current state."""
        raise NotImplementedError

    def _finish_step(self, reward, terminated: bool, truncated: bool):
        """The end of every ``step``: observations (:meth:`_observe`) and the reward,
        termination, truncation and info dicts of the live agents, ``reward`` holding one
        value per agent in ``agents`` order; every agent leaves once the episode ends."""
        obs = self._observe()
        agents = self.agents
        rewards = {a: float(reward[i]) for i, a in enumerate(agents)}
        terms = dict.fromkeys(agents, terminated)
        truncs = dict.fromkeys(agents, truncated)
        infos = {a: {} for a in agents}
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def close(self):
        # Backends holding an engine connection (pybullet) release it in close().
        world = getattr(self, "world", None)
        if world is not None and hasattr(world, "close"):
            world.close()
        self.world = None

    def teams(self) -> dict[str, list[str]]:
        """Team name -> its agents. Agents of a team share one controller."""
        return {"team": list(self.possible_agents)}

    @abc.abstractmethod
    def episode_summary(self) -> dict[str, float]:
        """Metrics of the episode so far: at least ``length``, ``success``, ``return_mean``."""


@dataclass
class RunConfig:
    """Options of the run itself (``--set run.KEY=VALUE``)."""

    eval_episodes: int = option(10, "Evaluation episodes of the final policy.")
    eval_seed: int = option(10_000, "Seed of the first evaluation episode (then +1 each).")
    checkpoint_every: int = option(50_000, "Agent-steps between checkpoints.")
    n_envs: int = option(4, "Environment copies stepped together while training.")
    progress: bool = option(True, "Show a progress bar.")


class RunContext(abc.ABC):
    """What the runner gives an algorithm while it trains."""

    run_dir: str
    seed: int
    total_steps: int
    """Budget in agent-steps summed over the learning agents (ML-Agents' count)."""

    @abc.abstractmethod
    def report(self, step: int, metrics: dict[str, float]) -> None:
        """Record metrics at agent-step ``step`` (e.g. one finished episode's summary)."""

    @abc.abstractmethod
    def progress(self, step: int) -> None:
        """Tell the runner how many agent-steps are done (progress bar, checkpoints)."""

    @abc.abstractmethod
    def should_stop(self) -> bool:
        """True after Ctrl-C / SIGTERM: save state and return from ``learn`` soon."""

    @abc.abstractmethod
    def checkpoint_due(self, step: int) -> bool:
        """True when a checkpoint should be written now."""

    @abc.abstractmethod
    def log(self, message: str) -> None: ...


class Algorithm(abc.ABC):
    """A controller-learning algorithm (or a fixed policy such as ``random``).

    Life cycle, driven by the runner: ``__init__`` → (``load`` when resuming) →
    ``learn`` → ``save`` → ``act`` during evaluation.
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    Config: ClassVar[type]
    action_kinds: ClassVar[tuple[str, ...]] = ("discrete",)
    competitive_ok: ClassVar[bool] = False
    trains: ClassVar[bool] = True
    """False for fixed policies: the runner skips training and checkpoints."""

    @classmethod
    def supports(cls, task_cls: type[Task]) -> str | None:
        """None when this algorithm can serve the task, else a sentence saying why not."""
        if task_cls.action_kind not in cls.action_kinds:
            return (f"algorithm {cls.name!r} handles {' and '.join(cls.action_kinds)} actions, "
                    f"but task {task_cls.name!r} has {task_cls.action_kind} actions")
        if task_cls.competitive and not cls.competitive_ok:
            return (f"algorithm {cls.name!r} cannot train on the competitive task "
                    f"{task_cls.name!r} (it has no self-play)")
        return None

    def __init__(self, config, make_env: Callable[[int], Task], seed: int):
        """``make_env(seed)`` builds a fresh task instance with the run's options."""
        self.config = config
        self.make_env = make_env
        self.seed = seed
        self.steps_done = 0

    def learn(self, ctx: RunContext) -> None:
        """Train until ``ctx.total_steps`` agent-steps or ``ctx.should_stop()``."""
        if not self.trains:
            return
        self._learn(ctx)

    def _learn(self, ctx: RunContext) -> None:
        raise NotImplementedError

    @abc.abstractmethod
    def act(self, env: Task, observations: dict[str, np.ndarray]) -> dict[str, Any]:
        """Actions for every live agent (deterministic where the policy allows)."""

    def save(self, path: str) -> None:
        """Write everything needed to resume training or act later into directory ``path``."""

    def load(self, path: str) -> None:
        """Restore what ``save`` wrote."""


def resolve_backend(backend) -> type:
    """A backend class from a class or a registered name (UsageError lists the valid names)."""
    if isinstance(backend, str):
        from harness import plugins

        return plugins.get()[1].backend(backend)
    return backend
