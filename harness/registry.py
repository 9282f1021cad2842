"""The registry handed to ``harness_register``: names to task, algorithm and backend classes.

It also answers the questions asked of what is registered: which backends can
run a task, which algorithms fit it, the options class of a plugin class, and
which plugins failed to load. Lookups by name fail with a :class:`UsageError`
listing the valid names (and any plugin that failed to load, since it may be
the one that would have provided the name).
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass, field

from harness.errors import UsageError

KINDS = ("task", "algorithm", "backend")


def contract_warnings(kind: str, cls: type) -> list[str]:
    """What a registered class leaves out of the contract, one sentence each: a learner
    (``trains``) that keeps the base ``save``/``load``, which do nothing, so its runs can be
    neither resumed nor played back; a numeric option declared without a ``domain`` (or
    ``choices``), so any value passes."""
    out = []
    if kind == "algorithm" and getattr(cls, "trains", False):
        from harness.api import Algorithm

        kept = [m for m in ("save", "load") if getattr(cls, m, None) is getattr(Algorithm, m)]
        if kept:
            out.append(f"algorithm {cls.name!r} trains but keeps the base {' and '.join(kept)}, "
                       "which do nothing: its runs cannot resume from a checkpoint nor play "
                       "back their policy; implement save(path) and load(path)")
    config = getattr(cls, "Config", None)
    if config is not None and dataclasses.is_dataclass(config):
        for f in dataclasses.fields(config):
            default = f.default
            if (isinstance(default, (int, float)) and not isinstance(default, bool)
                    and "domain" not in f.metadata and "choices" not in f.metadata):
                out.append(f"{kind} {cls.name!r}: option {f.name!r} has no domain, so any "
                           f"number passes; declare one (option(..., domain='positive'), a "
                           f"Range, or choices)")
    return out


@dataclass
class NoOptions:
    """Stands in for a plugin class that declares no ``Config``."""


def config_class(cls: type) -> type:
    """The options dataclass of a task, algorithm or backend class (``NoOptions`` if none)."""
    return getattr(cls, "Config", None) or NoOptions


def backend_supports(backend_cls: type, task_cls: type) -> str | None:
    """None when the backend offers every feature the task needs, else why not."""
    missing = set(getattr(task_cls, "required_features", ())) - set(
        getattr(backend_cls, "features", ()))
    if missing:
        return (f"backend {backend_cls.name!r} lacks the feature(s) "
                f"{', '.join(sorted(missing))} that task {task_cls.name!r} needs")
    return None


class TaskTable(dict):
    """Task name -> class, the registered ones; a name of a plugin's name scheme (the
    PettingZoo adapter's ``pettingzoo:MODULE:CALLABLE``: ``harness_resolve_task``) is also
    *in* it when it resolves, looked up on demand, so every command that reads
    ``registry.tasks[name]`` (the leaderboard, options) treats it like a registered task.
    Listing (``items()``, iteration) shows the registered tasks only."""

    resolve = staticmethod(lambda name: None)
    """name -> task class or None (set by :class:`Registry`: its ``resolve_task``)."""

    def __contains__(self, name) -> bool:
        if dict.__contains__(self, name):
            return True
        try:
            return self.resolve(name) is not None
        except UsageError:
            return False

    def __missing__(self, name):
        cls = self.resolve(name)
        if cls is None:
            raise KeyError(name)
        return cls


@dataclass
class TaskScheme:
    """A family of task names a plugin resolves itself (``harness_resolve_task``)."""

    pattern: str
    """How the names read, e.g. ``pettingzoo:MODULE:CALLABLE``."""
    what: str
    """What such a name stands for, in a few words."""
    example: str = ""
    note: str = ""
    """More for ``harness list tasks`` (where to read about it, say)."""
    provider: str = "?"


@dataclass
class Registry:
    tasks: dict[str, type] = field(default_factory=TaskTable)
    algorithms: dict[str, type] = field(default_factory=dict)
    backends: dict[str, type] = field(default_factory=dict)
    providers: dict[tuple[str, str], str] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)
    """Plugins that failed to load or register: plugin name -> error text."""
    current_plugin: str = "?"
    warnings: list[str] = field(default_factory=list)
    """What registered classes leave out of the plugin author's contract, a sentence each
    (:func:`contract_warnings`; ``harness list`` shows them, as it shows plugin errors)."""
    task_schemes: list[TaskScheme] = field(default_factory=list)
    resolver: object = None
    """The plugins' ``harness_resolve_task`` hook (set by :func:`harness.plugins.build`);
    None: no name schemes."""

    def __post_init__(self) -> None:
        self.tasks.resolve = self.resolve_task

    def resolve_task(self, name: str) -> type | None:
        """The task class a plugin's name scheme makes of ``name`` (``harness_resolve_task``),
        or None when no plugin resolves it; a UsageError from the plugin when ``name`` is of
        its scheme but cannot be made."""
        if self.resolver is None or not isinstance(name, str):
            return None
        return self.resolver(name=name, registry=self)

    def _add(self, kind: str, table: dict, cls: type) -> type:
        name = getattr(cls, "name", None)
        if not isinstance(name, str) or not name:
            raise TypeError(f"{kind} class {cls!r} from plugin {self.current_plugin!r} has no 'name'")
        if name in table:
            other = self.providers[(kind, name)]
            raise ValueError(
                f"duplicate {kind} name {name!r}: registered by plugin {other!r} "
                f"and again by plugin {self.current_plugin!r}")
        if kind == "task":
            from harness.heuristic import heuristic_refusal, lazy_policy

            # A heuristic named by path (lazy_policy) is checked when first read.
            policy = inspect.getattr_static(cls, "heuristic", None)
            if policy is not None and not isinstance(policy, lazy_policy):
                why = heuristic_refusal(policy)
                if why is not None:
                    raise TypeError(f"task {name!r} from plugin {self.current_plugin!r}: {why}")
        for message in contract_warnings(kind, cls):
            self.warnings.append(f"plugin {self.current_plugin!r}: {message}")
        table[name] = cls
        self.providers[(kind, name)] = self.current_plugin
        return cls

    def add_task(self, cls: type) -> type:
        return self._add("task", self.tasks, cls)

    def add_algorithm(self, cls: type) -> type:
        return self._add("algorithm", self.algorithms, cls)

    def add_backend(self, cls: type) -> type:
        return self._add("backend", self.backends, cls)

    def add_task_scheme(self, pattern: str, what: str, *, example: str = "",
                        note: str = "") -> None:
        """Declare a family of task names this plugin resolves in ``harness_resolve_task``,
        so listings and the refusal of an unknown task name mention it."""
        self.task_schemes.append(TaskScheme(pattern, what, example, note, self.current_plugin))

    def _get(self, kind: str, table: dict, name: str) -> type:
        if name not in table:
            valid = ", ".join(sorted(table)) or "(none registered)"
            failed = self.plugin_errors()
            note = ("; plugins that failed to load: " + "; ".join(
                f"{n} ({e})" for n, e in failed.items())) if failed else ""
            also = "".join(f" (or {t.pattern} for {t.what})" for t in self.task_schemes
                           ) if kind == "task" else ""
            raise UsageError(f"unknown {kind} {name!r}; valid {kind}s: {valid}{also}{note}")
        return table[name]

    def task(self, name: str) -> type:
        """The task class of ``name``: a registered one, else what a plugin's name scheme
        makes of it (``harness_resolve_task``: a ``pettingzoo:MODULE:CALLABLE`` name is any
        PettingZoo ParallelEnv, made into a task on demand)."""
        if not dict.__contains__(self.tasks, name):
            made = self.resolve_task(name)
            if made is not None:
                return made
        return self._get("task", self.tasks, name)

    def algorithm(self, name: str) -> type:
        return self._get("algorithm", self.algorithms, name)

    def backend(self, name: str) -> type:
        return self._get("backend", self.backends, name)

    def provider(self, kind: str, name: str) -> str:
        return self.providers[(kind, name)]

    # -- questions about what is registered --------------------------------------------

    def plugin_errors(self) -> dict[str, str]:
        """Plugins that failed to load or register: name -> one-line error."""
        return {k: v for k, v in self.errors.items() if not k.endswith(".traceback")}

    def fitting_backends(self, task_cls: type) -> list[str]:
        """Names of the backends that can run ``task_cls``: its own stand-in's alone where it
        names one (``Task.own_backend``: ``none``, ``native``), else the registered backends
        that offer every feature it needs, in order."""
        own = getattr(task_cls, "own_backend", None)
        if own is not None:
            return [own.name]
        return [n for n, b in self.backends.items() if backend_supports(b, task_cls) is None]

    def fitting_algorithms(self, task_cls: type) -> list[str]:
        """Names of the algorithms whose ``supports`` accepts ``task_cls`` with its defaults."""
        return [n for n, a in self.algorithms.items() if a.supports(task_cls) is None]

    backend_supports = staticmethod(backend_supports)
    config_class = staticmethod(config_class)
