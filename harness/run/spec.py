"""What a run is of: :class:`RunSpec` (as asked) and :func:`resolve` (checked and typed).

:func:`resolve` is the only gate. Names are looked up, every option is typed
and defaulted, and a combination that cannot work — an unknown variant, a
backend without a feature the task needs, an algorithm that cannot serve the
task *with these options* — is refused with a sentence saying why, before
anything is written or trained. Nothing downstream checks these again: a
:class:`Task` constructor trusts what it is given. The PettingZoo entry points
of the built-in tasks (``tasks.key_to_door.parallel_env(...)``) go through
:func:`make_task`, which applies the same checks.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import harness
from harness import config as hconfig
from harness.api import Algorithm, NoPhysics, RunConfig, Task
from leaderboard.report import DEFAULT_SETTING_OPTIONS
from harness.config import ConfigError, read_toml
from harness.errors import UsageError
from harness.registry import backend_supports, config_class

DEFAULT_STEPS = 100_000
"""Training budget in agent-steps when neither ``--steps`` nor ``Algorithm.default_steps`` says."""

RUN_KEYS = ("task", "algo", "backend", "variant", "seed", "steps")
"""What a run is of: flags, top-level TOML keys, or keys of the ``[run]`` section."""


@dataclass
class RunSpec:
    """A run as asked for: names may be missing (defaults come in :func:`resolve`);
    ``sections`` maps a config section to raw values (strings from ``--set`` are fine)."""

    task: str | None = None
    algo: str | None = None
    backend: str | None = None
    variant: str | None = None
    seed: int | str | None = None
    steps: int | str | None = None
    sections: dict[str, dict[str, Any]] = field(default_factory=dict)
    stored: bool = False
    """A recorded run's config (``from_config``): the task's ``stored_defaults`` fill the
    options it lacks (it was recorded before they existed)."""

    @classmethod
    def from_sources(cls, *, config_file: str | os.PathLike | None = None,
                     sets: list[str] | None = None, **names: Any) -> RunSpec:
        """Combine a TOML file, ``--set`` pairs and flags; later ones win in that order.

        ``names`` are the flags (``task=``, ``algo=``, ...); None means "not given".
        """
        unknown = set(names) - set(RUN_KEYS)
        if unknown:
            raise TypeError(f"unknown run keys {sorted(unknown)}")
        spec = cls()
        if config_file is not None:
            top, sections = load_config_file(config_file)
            spec._take(top)
            spec.sections = sections
        spec.sections = hconfig.merge(spec.sections, hconfig.parse_sets(sets))
        # [run] may also name the run (TOML cannot hold both `task = "x"` and a [task] table).
        run_section = spec.sections.get("run", {})
        spec._take({k: run_section.pop(k) for k in RUN_KEYS if k in run_section})
        spec._take({k: v for k, v in names.items() if v is not None})
        return spec

    def _take(self, values: dict[str, Any]) -> None:
        for key, value in values.items():
            setattr(self, key, value)

    @classmethod
    def from_config(cls, config: dict) -> RunSpec:
        """The spec that a run's ``config.json`` (see :meth:`Resolved.to_config`) describes."""
        return cls(**{k: config[k] for k in RUN_KEYS},
                   sections={k: dict(v) for k, v in config["sections"].items()}, stored=True)


def load_config_file(path: str | os.PathLike) -> tuple[dict[str, Any], dict[str, dict]]:
    """Read a TOML run file into (top-level run keys, sections)."""
    path = Path(path)
    data = read_toml(path, "config file", missing=UsageError, invalid=ConfigError)
    top, sections = {}, {}
    for key, value in data.items():
        if isinstance(value, dict):
            sections[key] = value
        elif key in RUN_KEYS:
            top[key] = value
        else:
            raise ConfigError(
                f"config file {str(path)!r}: unknown top-level key {key!r}; top-level keys "
                f"are {', '.join(RUN_KEYS)}, options go in sections such as [task] or [run]")
    return top, sections



@dataclass
class Resolved:
    """A run with every name looked up and every option typed and defaulted."""

    task_cls: type[Task]
    algo_cls: type[Algorithm]
    backend_cls: type
    variant: str
    seed: int
    steps: int
    task_config: Any
    backend_config: Any
    run_config: RunConfig
    algo_config: Any

    @property
    def task(self) -> str:
        return self.task_cls.name

    @property
    def algo(self) -> str:
        return self.algo_cls.name

    @property
    def backend(self) -> str:
        return self.backend_cls.name

    def make_env(self, seed: int | None = None, render_mode: str | None = None) -> Task:
        """A fresh task instance with this run's options, its RNG seeded with ``seed``."""
        env = self.task_cls(backend=self.backend_cls, variant=self.variant,
                            config=self.task_config, backend_config=self.backend_config,
                            render_mode=render_mode)
        if seed is not None:
            env.reset(seed=seed)
        return env

    def to_config(self) -> dict:
        """What ``config.json`` holds: enough to rebuild this exact run (and, where the task
        has any, the options that do not change its results and those that make a setting
        other than the reward: the leaderboard reads them)."""
        same = {"same_results_options": list(self.task_cls.same_results_options)} \
            if self.task_cls.same_results_options else {}
        setting = self.task_cls.setting_options
        if tuple(setting) != DEFAULT_SETTING_OPTIONS:  # the default goes unsaid (older runs)
            same["setting_options"] = list(setting)
        return {**same,
            "harness_version": harness.__version__,
            "task": self.task, "algo": self.algo, "backend": self.backend,
            "variant": self.variant, "seed": self.seed, "steps": self.steps,
            "sections": {
                "task": dataclasses.asdict(self.task_config),
                "backend": dataclasses.asdict(self.backend_config),
                "run": dataclasses.asdict(self.run_config),
                self.algo: dataclasses.asdict(self.algo_config),
            },
        }



def check_task(task_cls: type[Task], backend_cls: type, variant: str | None) -> str:
    """The variant to use (the task's first when None); UsageError for an unknown
    variant or a backend lacking a feature the task needs."""
    why = backend_supports(backend_cls, task_cls)
    if why:
        raise UsageError(why)
    variants = list(getattr(task_cls, "variants", {}) or {})
    chosen = variant or (variants[0] if variants else "default")
    if chosen not in (variants or ["default"]):
        raise UsageError(f"unknown variant {chosen!r} of task {task_cls.name!r}; valid "
                         f"variants: {', '.join(variants) or '(none)'}")
    return chosen


def make_task(task_cls: type[Task], *, backend: str | type = "pymunk", variant: str | None = None,
              config=None, backend_config=None, render_mode: str | None = None,
              registry=None) -> Task:
    """A task instance built through the same checks as :func:`resolve`, for code that
    makes an environment without a run (PettingZoo's ``parallel_env(...)`` convention).

    ``backend`` is a registered name or a backend class; ``config`` and ``backend_config``
    are instances of the classes' ``Config`` or mappings of their fields.
    """
    if isinstance(backend, str):
        if registry is None:
            from harness import plugins

            registry = plugins.get()[1]
        backend = registry.backend(backend)
    variant = check_task(task_cls, backend, variant)
    if not isinstance(config, config_class(task_cls)):
        config = hconfig.build(config_class(task_cls), config, "task")
    if not isinstance(backend_config, config_class(backend)):
        backend_config = hconfig.build(config_class(backend), backend_config, "backend")
    return task_cls(backend=backend, variant=variant, config=config,
                    backend_config=backend_config, render_mode=render_mode)


def task_entry_points(task_cls: type[Task]):
    """PettingZoo's two entry points of a task's module, made once for every task::

        parallel_env, env = task_entry_points(MyTask)

    ``parallel_env(backend="pymunk", variant=..., config={...})`` is checked as a run's
    options are (:func:`make_task`); ``env(...)`` is the same task as an AEC env."""
    def parallel_env(**kwargs) -> Task:
        return make_task(task_cls, **kwargs)

    def env(**kwargs):
        from pettingzoo.utils.conversions import parallel_to_aec

        return parallel_to_aec(parallel_env(**kwargs))

    parallel_env.__doc__ = (f"PettingZoo's entry point of {task_cls.name}: ``parallel_env("
                            f"backend=\"pymunk\", variant=..., config={{...}})``, checked as a "
                            "run's options are (harness.run.make_task).")
    env.__doc__ = f"{task_cls.name} as a PettingZoo AEC env (parallel_to_aec of parallel_env)."
    return parallel_env, env


def algo_sections(given: dict[str, dict], algo_cls: type[Algorithm],
                  task_cls: type[Task]) -> dict[str, dict]:
    """The config sections with the algorithm's gathered into one: ``algo.KEY`` and the
    algorithm's ``section_aliases`` map onto its own section, over its preset for the task
    (:attr:`Algorithm.presets`), so what is given wins over the preset."""
    sections = {k: dict(v) for k, v in given.items()}
    own = sections.pop(algo_cls.name, {})
    merged: dict[str, Any] = dict(algo_cls.preset_for(task_cls.name)[1])
    for alias, prefix in algo_cls.section_aliases.items():
        if alias != algo_cls.name and alias in sections:
            merged.update({prefix + k: v for k, v in sections.pop(alias).items()})
    merged.update(sections.pop("algo", {}))  # `--set algo.x=1` means the chosen algorithm's
    merged.update(own)
    if merged:
        sections[algo_cls.name] = merged
    return sections


def resolve(spec: RunSpec, registry) -> Resolved:
    """Look up names, apply defaults, type-check every option, refuse unworkable pairs.

    Raises UsageError (unknown name, a pair that cannot work) or ConfigError
    (bad option) before anything is built or trained.
    """
    if not spec.task:
        raise UsageError("no task given: use --task NAME (see `harness list tasks`)")
    if not spec.algo:
        raise UsageError("no algorithm given: use --algo NAME (see `harness list algos`)")
    task_cls = registry.task(spec.task)
    algo_cls = registry.algorithm(spec.algo)

    own = getattr(task_cls, "own_backend", None)
    if own is not None:  # no physics (NoPhysics), or a PettingZoo env's own simulation
        if spec.backend and spec.backend != own.name:
            what = "needs no physics" if own is NoPhysics else "brings its own simulation"
            raise UsageError(f"task {task_cls.name!r} {what}: its backend is "
                             f"{own.name!r}, not {spec.backend!r}; leave --backend out")
        backend_cls = own
    elif spec.backend:
        backend_cls = registry.backend(spec.backend)
    else:
        fitting = registry.fitting_backends(task_cls)
        if not fitting:
            raise UsageError(f"no registered backend can run task {task_cls.name!r} "
                             f"(registered: {', '.join(registry.backends) or 'none'})")
        backend_cls = registry.backends[fitting[0]]
    variant = check_task(task_cls, backend_cls, spec.variant)

    # harness.config's "seed" domain: what numpy's, torch's and Python's seeding all take
    seed = hconfig.coerce(0 if spec.seed is None else spec.seed, int, "seed", domain="seed")
    if spec.steps is None:
        steps = algo_cls.default_steps or DEFAULT_STEPS if algo_cls.trains else 0
    else:
        steps = hconfig.coerce(spec.steps, int, "steps", domain="agent_steps")
        if steps == 0 and algo_cls.trains:
            raise ConfigError(f"bad value for 'steps': 0; algorithm {algo_cls.name!r} trains, so "
                              "its budget is at least 1 agent-step (a fixed policy such as "
                              "'random' needs none)")

    sections = spec.sections
    if spec.stored and task_cls.stored_defaults:
        sections = {**sections, "task": {**task_cls.stored_defaults, **sections.get("task", {})}}
    sections = algo_sections(sections, algo_cls, task_cls)
    classes = {"task": config_class(task_cls), "backend": config_class(backend_cls),
               "run": RunConfig, algo_cls.name: config_class(algo_cls)}
    unknown = [s for s in sections if s not in classes]
    if unknown:
        aliases = "".join(f", '{a}'" for a in algo_cls.section_aliases if a != algo_cls.name)
        raise ConfigError(f"unknown config section {unknown[0]!r}; valid sections for this "
                          f"run: {', '.join(classes)} (and 'algo'{aliases} for {algo_cls.name!r})")
    built = {s: hconfig.build(cls, sections.get(s), s) for s, cls in classes.items()}
    task_cls = task_cls.configured(built["task"])  # spaces that depend on the options
    # With the options in view: an attention layer needs the task's entity layout,
    # a camera network an image large enough for its convolutions, and so on.
    why = algo_cls.supports(task_cls, built["task"], built[algo_cls.name])
    if why:
        raise UsageError(why)
    resolved = Resolved(task_cls=task_cls, algo_cls=algo_cls, backend_cls=backend_cls,
                        variant=variant, seed=seed, steps=steps, task_config=built["task"],
                        backend_config=built["backend"], run_config=built["run"],
                        algo_config=built[algo_cls.name])
    why = algo_cls.check_run(resolved)  # checks that need the task built (demos' spaces)
    if why:
        raise UsageError(why)
    return resolved


def check_render_mode(resolved: Resolved, render_mode: str | None) -> None:
    """UsageError unless the task draws in ``render_mode`` (None: no drawing, always fine)."""
    modes = list(resolved.task_cls.metadata.get("render_modes", []) or [])
    if render_mode is not None and render_mode not in modes:
        raise UsageError(f"task {resolved.task!r} cannot render {render_mode!r}; its render "
                         f"modes: {', '.join(modes) or '(none)'}")
