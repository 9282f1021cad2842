"""The hook specifications: the only ways a plugin extends the harness.

A plugin is a module or object with functions named like these and decorated
with ``harness.hookimpl``. Built-in plugins and third-party packages (entry
point group ``harness``) use the same hooks.
"""

from __future__ import annotations

import pluggy

hookspec = pluggy.HookspecMarker("harness")
hookimpl = pluggy.HookimplMarker("harness")


@hookspec
def harness_register(registry) -> None:
    """Called once when the plugin manager is built.

    Add tasks, algorithms and physics backends to ``registry``
    (:class:`harness.registry.Registry`) with ``registry.add_task(cls)``,
    ``registry.add_algorithm(cls)`` and ``registry.add_backend(cls)``. Each class
    is keyed by its ``name``; a name another plugin already took is an error
    naming both plugins. Do nothing else expensive here: it runs on every
    command, ``harness list`` included.
    """


@hookspec(firstresult=True)
def harness_resolve_task(name: str, registry):
    """Called for a task name that no plugin registered (``registry.task(name)``,
    ``name in registry.tasks``): a plugin with a name scheme of its own (the PettingZoo
    adapter's ``pettingzoo:MODULE:CALLABLE``) returns the task class ``name`` stands for,
    or None when ``name`` is not of its scheme. The first answer that is not None wins.

    A name of the plugin's scheme that cannot be made (a module that does not import) is
    a :class:`harness.errors.UsageError` with a sentence, raised here. Declare the scheme
    in ``harness_register`` with ``registry.add_task_scheme(pattern, what)``, so that
    ``harness list tasks`` and the refusal of an unknown name mention it.
    """


@hookspec
def harness_run_finished(run_dir: str, record: dict) -> None:
    """Called after a run ended (finished, interrupted or failed) and was recorded.

    ``record`` is the run's row as stored in the leaderboard. Plugins may write
    extra artefacts into ``run_dir``; they must not change what is stored.
    """
