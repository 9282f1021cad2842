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
from typing import Any, Callable, ClassVar, Sequence

import numpy as np
from pettingzoo import ParallelEnv

from harness.config import ConfigError, build, option
from harness.heuristic import HeuristicPolicy


@dataclass(frozen=True)
class Metric:
    """One leaderboard criterion: a key of the episode summary and its direction."""

    key: str
    higher_is_better: bool
    label: str = ""


class Task(ParallelEnv):
    """A multi-agent task. Subclasses set the class attributes and implement the env.

    Constructor convention: ``Task(backend=BackendClass, variant=..., config=...,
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
        """What every task constructor starts with. Sets ``variant``, ``render_mode``,
        ``cfg`` (``config`` as given, or built from a mapping of its fields) and
        ``backend_cls``; returns ``cfg``.

        The variant, the backend's features and the options are checked once, by
        :func:`harness.run.resolve` (or :func:`harness.run.make_task`, which the
        PettingZoo entry points ``parallel_env``/``env`` use), not here.
        """
        if not isinstance(backend, type):
            raise TypeError(f"task {self.name!r} takes a backend class, not {backend!r}; to "
                            "build a task from names use its module's parallel_env(backend=NAME, "
                            "...) or harness.run.make_task")
        modes = self.metadata.get("render_modes", [])
        if render_mode is not None and render_mode not in modes:
            raise ValueError(f"render_mode must be None or one of {modes}, not {render_mode!r}")
        self.variant, self.render_mode = variant, render_mode
        self.cfg = config if isinstance(config, self.Config) else build(self.Config, config, "task")
        self.backend_cls = backend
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

    def _finish_step(self, reward, terminated: bool, truncated: bool, obs: dict | None = None):
        """The end of every ``step``: observations (:meth:`_observe`, or ``obs`` when the
        caller has them already) and the reward, termination, truncation and info dicts of
        the live agents, ``reward`` holding one value per agent in ``agents`` order; every
        agent leaves once the episode ends."""
        if obs is None:
            obs = self._observe()
        agents = self.agents
        rewards = {a: float(reward[i]) for i, a in enumerate(agents)}
        terms = dict.fromkeys(agents, terminated)
        truncs = dict.fromkeys(agents, truncated)
        infos = {a: {} for a in agents}
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    # ---- copies stepped together -------------------------------------------------
    @classmethod
    def step_copies(cls, envs: Sequence[Task], actions: Sequence[dict]) -> list[tuple]:
        """``envs[i].step(actions[i])`` for copies of this task (one class, one set of
        options), in one call: what evaluation and the training vec env use. A task that
        vectorises across copies (one sensor sweep, one observation array) overrides it;
        each copy's results are exactly those of its own ``step``. The default steps the
        copies one after another."""
        return [env.step(a) for env, a in zip(envs, actions)]

    step_arrays: ClassVar[Callable | None] = None
    """Optional classmethod ``step_arrays(envs, actions) -> (observations, rewards,
    terminated, truncated)`` of tasks whose agents all act every step and leave together:
    ``actions`` (N, n_agents) in ``possible_agents`` order; observations (N, n_agents, ...),
    rewards (N, n_agents), terminated and truncated (N,). The array form of
    :meth:`step_copies`, without per-agent dicts (plugins/sb3/vec.py uses it)."""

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

    eval_episodes: int = option(10, "Evaluation episodes of the final policy.", domain="at_least_one")
    eval_seed: int = option(10_000, "Seed of the first evaluation episode (then +1 each).",
                            domain="non_negative")
    checkpoint_every: int = option(50_000, "Agent-steps between checkpoints.", domain="at_least_one")
    n_envs: int = option(4, "Environment copies stepped together while training.",
                         domain="at_least_one")
    progress: bool = option(True, "Show a progress bar.")
    threads: int = option(
        0, "Torch/BLAS threads of the training process (and of worker processes it starts). "
           "0: automatic, usable cores // (2 x the algorithm's worker processes), at least 1, "
           "so a neighbouring job on the machine does not make the threads fight "
           "(see README, Threads).", domain="non_negative")

    def __post_init__(self):
        if self.threads < 0:
            raise ConfigError(f"bad value for run.threads: {self.threads}; expected 0 (automatic) "
                              "or a number of threads >= 1")


class RunContext(abc.ABC):
    """What the runner gives an algorithm while it trains."""

    run_id: str
    run_dir: str
    """The run's directory; an algorithm may write its own artefacts (TensorBoard logs) here."""
    checkpoint_dir: str
    """Where ``save`` writes the checkpoint the run resumes from (``run_dir/checkpoints/latest``)."""
    seed: int
    total_steps: int
    """Budget in agent-steps summed over the learning agents (ML-Agents' count)."""
    n_envs: int
    """Environment copies to step together (``run.n_envs``)."""
    steps_done: int
    """Agent-steps done so far: the algorithm's own ``steps_done`` (restored by ``load``
    on resume), advanced by :meth:`progress` and :meth:`report`."""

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
        """True when a checkpoint should be written now: save into ``checkpoint_dir`` then.

        Before it returns True the runner moves the checkpoint already there to
        ``checkpoints/previous`` (with a manifest of its files), so a save cut short
        by a kill leaves the one before it to resume from."""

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

    default_steps: ClassVar[int | None] = None
    """Training budget in agent-steps when ``--steps`` is not given (None: the runner's
    ``DEFAULT_STEPS``)."""

    @classmethod
    def supports(cls, task_cls: type[Task], task_config=None, config=None) -> str | None:
        """None when this algorithm can serve the task, else a sentence saying why not.

        :func:`harness.run.resolve` calls it once with the run's typed ``task_config``
        and algorithm ``config``, so a refusal can depend on the options (an attention
        layer needs an entity layout); listings call it with the class alone, and an
        override must then answer for the defaults. Overrides call ``super()`` first.
        """
        if task_cls.action_kind not in cls.action_kinds:
            return (f"algorithm {cls.name!r} handles {' and '.join(cls.action_kinds)} actions, "
                    f"but task {task_cls.name!r} has {task_cls.action_kind} actions")
        if task_cls.competitive and not cls.competitive_ok:
            return (f"algorithm {cls.name!r} cannot train on the competitive task "
                    f"{task_cls.name!r} (it has no self-play)")
        return None

    def __init__(self, config, make_env: Callable[[int], Task], seed: int):
        """``make_env(seed)`` builds a fresh task instance with the run's options and
        resets it once with ``seed`` (so its RNG is seeded; reset it again with a seed of
        your own before each episode). ``config`` is an instance of ``Config``."""
        self.config = config
        self.make_env = make_env
        self.seed = seed
        self.steps_done = 0
        """Agent-steps trained; the one count of a run's progress (save it, restore it in load)."""

    def worker_processes(self) -> int:
        """CPU-bound processes this algorithm runs at once, itself included (the runner's
        automatic thread count divides the cores among them)."""
        return 1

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

    def act_batch(self, envs: Sequence[Task], observations: Sequence[dict]) -> list[dict[str, Any]]:
        """:meth:`act` for several copies of a task at once (evaluation steps its episodes
        together): ``observations[i]`` belongs to ``envs[i]``. A network policy overrides it
        with one batched forward pass; the default calls ``act`` copy by copy, in order."""
        return [self.act(env, obs) for env, obs in zip(envs, observations)]

    def save(self, path: str) -> None:
        """Write everything needed to resume training or act later into directory ``path``,
        creating it when missing (the runner does not). The runner calls it with
        ``run_dir/final`` after training and with ``ctx.checkpoint_dir`` when the run
        is stopped; ``learn`` calls it with ``ctx.checkpoint_dir`` whenever
        ``ctx.checkpoint_due(step)`` says so. Write atomically (a temporary file, then
        ``os.replace``): a signal may come mid-write."""

    def load(self, path: str) -> None:
        """Restore what ``save`` wrote (``steps_done`` included); called before ``learn``
        when resuming and before ``act`` when a recorded policy plays."""
