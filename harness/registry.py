"""The registry handed to ``harness_register``: names to task, algorithm and backend classes."""

from __future__ import annotations

from dataclasses import dataclass, field

from harness.errors import UsageError

KINDS = ("task", "algorithm", "backend")


@dataclass
class Registry:
    tasks: dict[str, type] = field(default_factory=dict)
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
            raise UsageError(f"unknown {kind} {name!r}; valid {kind}s: {valid}")
        return table[name]

    def task(self, name: str) -> type:
        return self._get("task", self.tasks, name)

    def algorithm(self, name: str) -> type:
        return self._get("algorithm", self.algorithms, name)

    def backend(self, name: str) -> type:
        return self._get("backend", self.backends, name)

    def provider(self, kind: str, name: str) -> str:
        return self.providers[(kind, name)]
