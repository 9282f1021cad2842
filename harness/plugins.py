"""Building the plugin manager: hookspecs, built-in plugins, entry points.

Built-in plugins are listed in one tuple. Third-party packages declare an entry
point in group ``harness``; they are loaded the same way. A plugin that fails
to import or register is reported by name (``registry.errors``) and the others
keep working. ``HARNESS_BLOCK_PLUGINS=name,name`` skips named plugins.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import traceback

import pluggy

from harness import hookspecs
from harness.registry import Registry

BUILTIN_PLUGINS = (
    "plugins.backends.pymunk_backend",
    "plugins.backends.pybullet_backend",
    "plugins.random_policy",
    "plugins.heuristic",
    "plugins.ppo",
    "plugins.ppo_gail",
    "plugins.hierarchical",
    "plugins.dne",
    "plugins.dqn",
    "tasks.key_to_door",
    "tasks.volleyball",
    "tasks.collective_transport",
    "plugins.pettingzoo_adapter",
)

ENTRY_POINT_GROUP = "harness"
BLOCK_ENV = "HARNESS_BLOCK_PLUGINS"


def _blocked() -> set[str]:
    return {n.strip() for n in os.environ.get(BLOCK_ENV, "").split(",") if n.strip()}


def _error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def build(builtin=BUILTIN_PLUGINS, entry_points: bool = True, extra=()) -> tuple[pluggy.PluginManager, Registry]:
    """The plugin manager and the registry filled by every plugin's ``harness_register``."""
    pm = pluggy.PluginManager("harness")
    pm.add_hookspecs(hookspecs)
    registry = Registry()
    blocked = _blocked()
    candidates: list[tuple[str, object]] = []  # (name, module or loader)
    for modname in builtin:
        if modname in blocked or modname.rsplit(".", 1)[-1] in blocked:
            continue
        candidates.append((modname, lambda m=modname: importlib.import_module(m)))
    if entry_points:
        for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
            if ep.name in blocked:
                continue
            candidates.append((ep.name, ep.load))
    for name, plugin in extra:
        candidates.append((name, lambda p=plugin: p))
    for name, load in candidates:
        try:
            module = load()
            pm.register(module, name=name)
        except Exception as exc:  # a broken plugin must not take the others down
            registry.errors[name] = _error_text(exc)
            continue
        registry.current_plugin = name
        try:
            impl = getattr(module, "harness_register", None)
            if impl is not None:
                impl(registry=registry)
        except ValueError as exc:
            if "duplicate" in str(exc):
                raise
            registry.errors[name] = _error_text(exc)
            registry.errors[name + ".traceback"] = traceback.format_exc()
        except Exception as exc:
            registry.errors[name] = _error_text(exc)
            registry.errors[name + ".traceback"] = traceback.format_exc()
    pm.check_pending()
    registry.current_plugin = "?"
    registry.resolver = pm.hook.harness_resolve_task
    return pm, registry


_CACHE: tuple | None = None


def get(refresh: bool = False) -> tuple[pluggy.PluginManager, Registry]:
    """The process-wide plugin manager and registry (built on first use)."""
    global _CACHE
    if _CACHE is None or refresh:
        _CACHE = build()
    return _CACHE
