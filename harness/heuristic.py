"""The base of every task's scripted heuristic: a policy object with its own memory.

A task names its policy class in ``Task.heuristic`` (None when it has none) and
keeps it in a module beside its own (``tasks/volleyball_heuristic.py`` beside
``tasks/volleyball.py``, VMAS's ``HeuristicPolicy`` beside its scenario). The
policy reads the task's privileged state — its world, its rules' state — and
keeps what it remembers between steps itself: the task carries no policy state,
so two policies never share memory, and a task without a heuristic is simply
one that names none. The policy's module imports the task's constants, so the
task names its policy by path, imported when first read::

    class Volleyball(Task):
        heuristic = lazy_policy("tasks.volleyball_heuristic:VolleyballHeuristic")

(a policy defined in the task's own module is named directly:
``heuristic = MyPolicy``). Play one like this::

    policy = env.heuristic(env)
    observations, _ = env.reset(seed=0)
    while env.agents:
        observations, *_ = env.step(policy.act(env, observations))

The ``heuristic`` algorithm plugin (plugins/heuristic.py) does the same, one
policy per environment, so ``harness run``, ``harness match`` and evaluations
all play it through ``Algorithm.act``.

:meth:`HeuristicPolicy.act` is the template method: it notices a new episode
(the task's ``steps`` counter reads 0, as every reset sets it, or went back),
forgets the last one (:meth:`~HeuristicPolicy.reset`), and asks
:meth:`~HeuristicPolicy.actions`, the one step a policy must implement, for the
whole swarm. So a policy acts once per env step, as every player does. A policy must not
keep a reference to the task (the plugin holds policies by weak reference to
their task).
"""

from __future__ import annotations

import abc
import importlib
import inspect
from typing import Any


class HeuristicPolicy(abc.ABC):
    """A task's scripted policy. ``HeuristicPolicy(env)`` reads constants from the task's
    options; its memory starts empty and is reset at the first step of every episode."""

    def __init__(self, env):
        self._last_step: int | None = None

    def act(self, env, observations: dict) -> dict[str, Any]:
        """Actions for the agents in ``observations`` (a team, or every live agent).

        The plan is made for every live agent on each call, whoever asks, so the
        memory moves on once per call as it would with one player for all agents.
        """
        if self._last_step is None or env.steps == 0 or env.steps < self._last_step:
            self.reset(env)
        self._last_step = env.steps
        actions = self.actions(env)
        return {a: actions[a] for a in observations}

    def reset(self, env) -> None:
        """Forget the last episode; called before the first action of each episode, with the
        task freshly reset."""

    @abc.abstractmethod
    def actions(self, env) -> dict[str, Any]:
        """Actions for every live agent of ``env`` in its current state."""


def heuristic_refusal(policy) -> str | None:
    """Why ``policy`` (a task's ``heuristic``) cannot play, or None: it must be a class with
    ``act(env, observations)`` and its own ``actions(env)`` (:class:`HeuristicPolicy`); ``heuristic_action``, the old name, is not read."""
    if not inspect.isclass(policy):
        return f"its heuristic must be a HeuristicPolicy class, not {policy!r}"
    actions = getattr(policy, "actions", None)
    abstract = actions is None or getattr(actions, "__isabstractmethod__", False)
    if abstract and hasattr(policy, "heuristic_action"):
        return (f"its heuristic {policy.__name__} implements heuristic_action, an old name "
                "that nothing calls any more; rename it actions(self, env) -> {agent: action}")
    if abstract:
        return (f"its heuristic {policy.__name__} does not implement actions(self, env) -> "
                "{agent: action}, the one step a HeuristicPolicy must have")
    if not callable(getattr(policy, "act", None)):
        return (f"its heuristic {policy.__name__} has no act(env, observations); derive it "
                "from harness.heuristic.HeuristicPolicy")
    return None


class lazy_policy:
    """``Task.heuristic`` given as ``"module:Class"``: reading the attribute (on the class or
    an instance) imports the module and returns the class. It breaks the import circle
    between a task's module and its policy's, which imports the task's constants."""

    def __init__(self, path: str):
        module, _, name = path.partition(":")
        if not module or not name:
            raise ValueError(f"a heuristic is named 'module:Class', not {path!r}")
        self.module, self.name = module, name

    def __get__(self, obj, owner=None) -> type[HeuristicPolicy]:
        policy = getattr(importlib.import_module(self.module), self.name)
        why = heuristic_refusal(policy)
        if why is not None:
            task = getattr(owner, "name", None) or getattr(owner, "__name__", "?")
            raise TypeError(f"task {task!r}: {why}")
        return policy
