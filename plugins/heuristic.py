"""Algorithm ``heuristic``: each task's scripted policy (``Task.heuristic``, harness/heuristic.py).

It proves the physics allow the task and anchors the leaderboard between
``random`` and the learners. A task without a heuristic is refused before the run.
The policy keeps its own memory, so this plugin keeps one policy per environment
it is asked to act in (an evaluation's, a match's); the policy notices each new
episode itself.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

from harness.api import Algorithm
from harness.hookspecs import hookimpl


@dataclass
class HeuristicConfig:
    """``heuristic`` has no options; a task's heuristic takes its task's options."""


class Heuristic(Algorithm):
    name = "heuristic"
    description = "the task's scripted policy (privileged state; anchors the leaderboard)"
    Config = HeuristicConfig
    action_kinds = ("discrete", "continuous", "multi_discrete")
    competitive_ok = True
    trains = False

    def __init__(self, config, make_env, seed):
        super().__init__(config, make_env, seed)
        # env -> its policy; an env that is gone takes its policy with it.
        self._policies: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    @classmethod
    def supports(cls, task_cls, task_config=None, config=None):
        reason = super().supports(task_cls, task_config, config)
        if reason:
            return reason
        try:
            policy = task_cls.heuristic
        except TypeError as exc:  # a lazy_policy whose class breaks the contract
            return str(exc)
        if policy is None:
            return f"task {task_cls.name!r} ships no scripted heuristic"
        return None

    def act(self, env, observations):
        policy = self._policies.get(env)
        if policy is None:
            policy = self._policies[env] = env.heuristic(env)
        return policy.act(env, observations)


@hookimpl
def harness_register(registry):
    registry.add_algorithm(Heuristic)
