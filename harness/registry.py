"""The registry handed to ``harness_register``: names to task, algorithm and backend classes.

It also answers the questions asked of what is registered: which backends can
run a task, which algorithms fit it, the options class of a plugin class, and
which plugins failed to load. Lookups by name fail with a :class:`UsageError`
listing the valid names (and any plugin that failed to load, since it may be
the one that would have provided the name).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from harness.errors import UsageError

KINDS = ("task", "algorithm", "backend")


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
    """Task name -> class, the registered ones; a ``pettingzoo:MODULE:CALLABLE`` name is also
    *in* it (when its module imports) and looked up on demand, so every command that reads
    ``registry.tasks[name]`` (the leaderboard, options) treats it like a registered task.
    Listing (``items()``, iteration) shows the registered tasks only."""

    def __contains__(self, name) -> bool:
        if dict.__contains__(self, name):
            return True
        from harness import pettingzoo_adapter

        if not pettingzoo_adapter.is_adapter_name(name):
            return False
        try:
            pettingzoo_adapter.adapter_class(name)
        except UsageError:
            return False
        return True

    def __missing__(self, name):
        from harness import pettingzoo_adapter

        if pettingzoo_adapter.is_adapter_name(name):
            return pettingzoo_adapter.adapter_class(name)
        raise KeyError(name)


@dataclass
class Registry:
    tasks: dict[str, type] = field(default_factory=TaskTable)
    algorithms: dict[str, type] = field(default_factory=dict)
    backends: dict[str, type] = field(default_factory=dict)
    providers: dict[tuple[str, str], str] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)
    """Plugins that failed to load or register: plugin name -> error text."""
    current_plugin: str = "?"

    def _add(self, kind: str, table: dict, cls: type) -> type:
        name = getattr(cls, "name", None)
        if not isinstance(name, str) or not name:
            raise TypeError(f"{kind} class {cls!r} from plugin {self.current_plugin!r} has no 'name'")
        if name in table:
            other = self.providers[(kind, name)]
            raise ValueError(
                f"duplicate {kind} name {name!r}: registered by plugin {other!r} "
                f"and again by plugin {self.current_plugin!r}")
        table[name] = cls
        self.providers[(kind, name)] = self.current_plugin
        return cls

    def add_task(self, cls: type) -> type:
        return self._add("task", self.tasks, cls)

    def add_algorithm(self, cls: type) -> type:
        return self._add("algorithm", self.algorithms, cls)

    def add_backend(self, cls: type) -> type:
        return self._add("backend", self.backends, cls)

    def _get(self, kind: str, table: dict, name: str) -> type:
        if name not in table:
            valid = ", ".join(sorted(table)) or "(none registered)"
            failed = self.plugin_errors()
            note = ("; plugins that failed to load: " + "; ".join(
                f"{n} ({e})" for n, e in failed.items())) if failed else ""
            also = (" (or pettingzoo:MODULE:CALLABLE for any PettingZoo ParallelEnv)"
                    if kind == "task" else "")
            raise UsageError(f"unknown {kind} {name!r}; valid {kind}s: {valid}{also}{note}")
        return table[name]

    def task(self, name: str) -> type:
        """The task class of ``name``; a ``pettingzoo:MODULE:CALLABLE`` name is any
        PettingZoo ParallelEnv, made into a task on demand (harness.pettingzoo_adapter)."""
        from harness import pettingzoo_adapter

        if pettingzoo_adapter.is_adapter_name(name) and name not in dict.keys(self.tasks):
            return pettingzoo_adapter.adapter_class(name)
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
        """Names of the backends that offer every feature ``task_cls`` needs, in order."""
        return [n for n, b in self.backends.items() if backend_supports(b, task_cls) is None]

    def fitting_algorithms(self, task_cls: type) -> list[str]:
        """Names of the algorithms whose ``supports`` accepts ``task_cls`` with its defaults."""
        return [n for n, a in self.algorithms.items() if a.supports(task_cls) is None]

    backend_supports = staticmethod(backend_supports)
    config_class = staticmethod(config_class)
