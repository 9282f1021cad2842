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

from harness.config import Range, build, option
from harness.heuristic import HeuristicPolicy


@dataclass(frozen=True)
class Metric:
    """One leaderboard criterion: a key of the episode summary and its direction."""

    key: str
    higher_is_better: bool
    label: str = ""


class NoPhysics:
    """Stands in for a physics backend where a task needs none (``Task.own_backend``): its
    runs, listings and run ids say backend ``none``, and ``--backend`` names no other."""

    name = "none"
    description = "no physics: the task simulates itself"
    features: frozenset[str] = frozenset()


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
    """:func:`action_kind_of` the agents' action space, which algorithms' ``action_kinds``
    are checked against before a run; tests/test_task_kinds.py builds every registered
    task and checks that it says what its spaces are."""
    """'discrete' or 'continuous'."""
    competitive: ClassVar[bool] = False
    pickles_exactly: ClassVar[bool] = False
    """True where a pickled copy of the task mid-episode steps on exactly as the original
    (plain-Python state, no engine handle): a training checkpoint then holds the episodes in
    flight and a resumed run is the uninterrupted one bit for bit. The physics tasks are
    False (a pymunk space does not pickle; a pickled pybullet world is broken): their
    episodes in flight at a checkpoint start again on resume (docs/guide/resuming-and-archives.md)."""
    same_results_options: ClassVar[tuple[str, ...]] = ()
    """Options that change how the task computes, not what: every observation and reward
    is the same whatever their value (collective_transport's ``ray_casts``). Runs that
    differ only in them share a leaderboard setting (the run's config records them)."""
    appended_observation_options: ClassVar[tuple[str, ...]] = ()
    """Options that only append values to each agent's flat observation (volleyball's IR
    sensors): the values before them are the same whatever these options are. A policy
    recorded on that first part alone (without the sensors) acts on it where a demonstration
    is recorded or a match is played with these set (a GAIL expert without the sensors showing
    or playing a learner that has them: :func:`harness.run.matches.prefix_view`); one recorded
    with some of the appended part (other sensors) cannot, and is refused."""
    setting_options: ClassVar[tuple[str, ...]] = ("reward",)
    """Task options that make a leaderboard setting of their own, beside the variant: runs
    that differ in one are ranked apart whether or not their other options agree, and the
    leaderboard's ``reward`` column shows their values (a task's reward mode, where it has
    one: an option it lacks is left out). Other options split a ranking only where they
    differ between its runs. A task that declares others has them in its runs' configs."""
    ranking: ClassVar[tuple[Metric, ...]] = ()
    """Leaderboard order: first metric first, ties broken by the next."""
    required_features: ClassVar[frozenset[str]] = frozenset()
    """Backend features the task needs (see World.features)."""
    heuristic: ClassVar[type[HeuristicPolicy] | None] = None
    """The task's scripted policy class (harness.heuristic), None when it has none; a
    :func:`~harness.heuristic.lazy_policy` names one in a module that imports the task's."""
    subtasks: ClassVar[dict[str, tuple[str, dict[str, Any]]]] = {}
    """Sub-task name -> (variant, task options) for hierarchical methods (``hrl``, ``hil``):
    the variant and options (a sub-task's reward, say) a sub-controller is trained on, in
    the order a high-level controller numbers them. Empty: the task has no hierarchy."""
    stored_defaults: ClassVar[dict[str, Any]] = {}
    """Option -> the value a run recorded before the option existed gets, in place of the
    current default: how the task behaved then (an observation's old scaling, say), so a
    stored policy is played on what it was trained on. Applied to recorded runs' configs
    and demonstrations only; new runs take the option's default."""
    Config: ClassVar[type]
    shared_spaces: ClassVar[bool] = True
    """Whether every agent has the same observation and action space: what one network
    shared by all agents needs (see :func:`shared_policy_refusal`)."""
    observation_kind: ClassVar[str] = "box"
    """:func:`observation_kind_of` the agents' observation space: 'box' (a Box), 'dict' (a
    Dict of Boxes), or the space's name for anything else (checked as ``action_kind``)."""
    own_backend: ClassVar[type | None] = None
    """The backends a task needs: None (the default), any registered physics backend that
    offers its ``required_features``; else the one stand-in backend class named here, and
    no other: :class:`NoPhysics` for a task that needs no physics (a grid, a matrix game:
    its runs say backend ``none``), the adapter's ``native`` for a PettingZoo env that
    brings its own simulation (:mod:`plugins.pettingzoo_adapter`)."""
    steps: int = 0
    """Env steps of the current episode: :meth:`reset` sets 0, a task's ``step`` adds 1."""

    @classmethod
    def configured(cls, config) -> type[Task]:
        """The class as the options ``config`` make it. A task whose spaces, action kind or
        teams depend on its options (the PettingZoo adapter) returns a subclass that says
        so; :func:`harness.run.resolve` asks before ``Algorithm.supports``. Default: ``cls``."""
        return cls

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
        closed), reset ``agents`` and ``steps``, then build the episode (:meth:`_reset`);
        in ``human`` render mode, draw it."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._release_world()
        self.agents = list(self.possible_agents)
        self.steps = 0
        out = self._reset(options)
        if self.render_mode == "human":
            self.render()
        return out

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
        if self.render_mode == "human":  # Gymnasium's convention: human mode draws every step
            self.render()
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

    # ---- drawing -------------------------------------------------------------------
    def _top_view(self) -> np.ndarray:
        """The scene from above as an (H, W, 3) uint8 image (``self.world`` exists)."""
        raise NotImplementedError

    def render(self):
        """``rgb_array``: the top view (:meth:`_top_view`); ``human``: the same in a live
        window (:mod:`harness.sim.window`; none without a display), returning None, as
        PettingZoo's ``render_test`` expects; None too before the first reset."""
        if self.render_mode is None or getattr(self, "world", None) is None:
            return None
        frame = self._top_view()
        if self.render_mode == "rgb_array":
            return frame
        if getattr(self, "_window", None) is None:
            from harness.sim.window import TopViewWindow

            self._window = TopViewWindow(self.metadata.get("name", self.name),
                                         self.metadata.get("render_fps", 10))
        self._window.show(frame)
        return None

    def _release_world(self):
        # Backends holding an engine connection (pybullet) release it in close().
        world = getattr(self, "world", None)
        if world is not None and hasattr(world, "close"):
            world.close()
        self.world = None

    def close(self):
        """Release the world (and the engine connection it may hold) and the window."""
        self._release_world()
        window = getattr(self, "_window", None)
        if window is not None:
            window.close()
            self._window = None

    def teams(self) -> dict[str, list[str]]:
        """Team name -> its agents. Agents of a team share one controller."""
        return {"team": list(self.possible_agents)}

    @abc.abstractmethod
    def episode_summary(self) -> dict[str, float]:
        """Metrics of the episode so far: at least ``length``, ``success``, ``return_mean``."""


@dataclass
class RunConfig:
    """Options of the run itself (``--set run.KEY=VALUE``)."""

    eval_episodes: int = option(10, "Evaluation episodes of the final policy (at most 2^20).",
                                domain=Range(1, 2**20))
    eval_seed: int | None = option(
        None, "Reset seed of the first evaluation episode (then +1 each). Default (none): "
              "derived from the run's seed, 2^32 + seed * 2^20, so every seed plays its own "
              "evaluation episodes, none of them a training reset seed; set it to make every "
              "seed play the same start layouts (a paired comparison).",
        domain="seed")
    eval_every: int = option(
        0, "Agent-steps between evaluations of the current policy during training, on the "
           "run's evaluation seeds (run.eval_episodes episodes each; 0: none). Each is "
           "recorded at its grid step (k * eval_every), as BenchMARL's evaluation interval, "
           "for the report's evaluation curves and the marl-eval export; the training itself "
           "is the same with or without them.",
        domain=Range(0, 2**53))
    checkpoint_every: int = option(50_000, "Agent-steps between checkpoints.",
                                   domain=Range(1, 2**53))
    n_envs: int = option(
        4, "Environment copies stepped together while training, at most 1024: every copy is "
           "a physics world built and stepped in this one process, and the algorithm's "
           "buffers and observation arrays grow with the copies times the robots, while the "
           "step rate stops growing long before (100,000 copies took 9 GB and minutes to build).",
        domain=Range(1, 1024))
    progress: bool = option(True, "Show a progress bar.")
    rating_games: int = option(
        20, "On a competitive task, games a finished run plays against each of random, "
            "heuristic and the reference players of its setting (sides swapped every game), "
            "recorded as matches, so the run ends with a rating and a win rate against random "
            "(seconds on volleyball); 0: none. Stage runs of a pipeline are not rated.",
        domain=Range(0, 10**6))
    threads: int = option(
        0, "Torch/BLAS threads of the training process (and of worker processes it starts). "
           "0: automatic, usable cores // (2 x the algorithm's worker processes), at least 1, "
           "so a neighbouring job on the machine does not make the threads fight "
           "(see docs/guide/threads.md).", domain="non_negative")


class RunContext(abc.ABC):
    """What the runner gives an algorithm while it trains."""

    run_id: str
    run_dir: str
    """The run's directory; an algorithm may write its own artefacts (TensorBoard logs) here."""
    results_dir: str
    """The results directory holding the store and every run (stages go there too)."""
    registry: Any = None
    """The plugin registry this run was resolved with (for stages and recorded policies)."""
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

    def run_stage(self, stage: str, *, algo: str, steps: int, variant: str | None = None,
                  sections: dict[str, dict[str, Any]] | None = None) -> StageResult:
        """Run (or resume, or find finished) the stage ``stage`` of this run: a run of its
        own of ``algo`` on this run's task, backend and seed, linked to this run in the
        store (``parent_run``, ``stage``). ``sections`` are its options (``task``,
        ``run``, the algorithm's), ``variant`` its variant (default: this run's). A stage
        that already finished is not run again; one that was interrupted is resumed.
        When it ends interrupted, :meth:`should_stop` turns true: return from ``learn``.

        A pipeline algorithm (``ppo_gail``: expert, demonstrations, imitation) calls it
        from ``learn``; runners that cannot run stages raise NotImplementedError."""
        raise NotImplementedError(f"this runner cannot run stage {stage!r}")


@dataclass
class StageResult:
    """A stage's run as :meth:`RunContext.run_stage` left it."""

    stage: str
    run_id: str
    run_dir: str
    status: str
    """``finished``, ``interrupted`` or ``failed``."""
    error: str | None = None


def action_kind_of(space) -> str:
    """What ``Task.action_kind`` says of an action space: ``discrete`` (Discrete),
    ``continuous`` (Box), ``multi_discrete`` (MultiDiscrete), else the space's class name."""
    from gymnasium import spaces

    if isinstance(space, spaces.Discrete):
        return "discrete"
    if isinstance(space, spaces.Box):
        return "continuous"
    if isinstance(space, spaces.MultiDiscrete):
        return "multi_discrete"
    return type(space).__name__.lower()


def observation_kind_of(space) -> str:
    """What ``Task.observation_kind`` says of an observation space: ``box``, ``dict`` (a
    Dict of Boxes), ``dict_of_other`` (a Dict holding anything else), else the space's
    class name."""
    from gymnasium import spaces

    if isinstance(space, spaces.Box):
        return "box"
    if isinstance(space, spaces.Dict):
        boxes = all(isinstance(s, spaces.Box) for s in space.spaces.values())
        return "dict" if boxes else "dict_of_other"
    return type(space).__name__.lower()


def shared_policy_refusal(algorithm: str, task_cls: type[Task]) -> str | None:
    """Why one network shared by every agent cannot drive ``task_cls``, or None: its agents
    must share their spaces, and observations must be a Box or a Dict of Boxes. For the
    ``supports`` of algorithms that share a policy (ppo, dqn, dne)."""
    if not getattr(task_cls, "shared_spaces", True):
        return (f"algorithm {algorithm!r} drives every agent with one shared network, but the "
                f"agents of task {task_cls.name!r} have different spaces "
                f"({getattr(task_cls, 'spaces_text', '')}); 'random' serves any spaces")
    kind = getattr(task_cls, "observation_kind", "box")
    if kind not in ("box", "dict"):
        return (f"algorithm {algorithm!r} takes Box (or Dict of Box) observations, but task "
                f"{task_cls.name!r} has {kind} observations")
    return None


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

    presets: ClassVar[dict[str, tuple[str, dict[str, Any]]]] = {}
    """Task name -> (where the values come from, option values): the defaults this
    algorithm takes on that task instead of its Config's (the thesis's per-task tables).
    ``--set`` and a run file still win; ``harness options ALGO --task T`` shows the result."""

    section_aliases: ClassVar[dict[str, str]] = {}
    """Other config sections that set this algorithm's options: section -> prefix of its
    option names (``ppo_gail`` reads ``--set gail.strength=...`` as ``gail_strength`` and
    ``--set ppo.gamma=...`` as ``gamma``)."""

    training_only: ClassVar[dict[str, str]] = {}
    """Files of a run directory that only training (and so resuming it) reads: glob pattern
    relative to the run directory (``final/...`` for what :meth:`save` writes there) -> why.
    The archive of a *finished* run leaves them out (a finished run is never trained on), and
    :meth:`load` of a ``final/`` without them must still give a policy that acts: a self-play
    pool of past snapshots, a GAIL discriminator, demonstrations recorded from experts."""

    @classmethod
    def preset_for(cls, task_name: str) -> tuple[str, dict[str, Any]]:
        """(source, values) of this algorithm's preset on task ``task_name``; ("", {}) if none."""
        return cls.presets.get(task_name, ("", {}))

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

    @classmethod
    def check_run(cls, resolved) -> str | None:
        """None when this algorithm can run ``resolved`` (a :class:`harness.run.Resolved`:
        typed configs, and ``make_env`` for checks that need the task's spaces), else a
        sentence saying why not. :func:`harness.run.resolve` calls it last; most
        algorithms need no more than :meth:`supports`."""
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

    def planned_stages(self) -> list[tuple[str, str, int]]:
        """A pipeline's stage runs, ``(stage, algo, agent-steps)`` in the order ``learn`` will
        call :meth:`RunContext.run_stage` with them (this run's own training comes after
        them); the runner says "stage 1 of 3" and how much is left. Default: none."""
        return []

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
