"""Algorithm ``heuristic``: each task's scripted policy (``Task.heuristic_actions``).

It proves the physics allow the task and anchors the leaderboard between
``random`` and the learners. A task without a heuristic is refused before the run.
"""

from __future__ import annotations

from dataclasses import dataclass

from harness.api import Algorithm, Task
from harness.hookspecs import hookimpl


@dataclass
class HeuristicConfig:
    """``heuristic`` has no options; a task's heuristic takes its task's options."""


class Heuristic(Algorithm):
    name = "heuristic"
    description = "the task's scripted policy (privileged state; anchors the leaderboard)"
    Config = HeuristicConfig
    action_kinds = ("discrete", "continuous")
    competitive_ok = True
    trains = False

    @classmethod
    def supports(cls, task_cls, task_config=None, config=None):
        reason = super().supports(task_cls, task_config, config)
        if reason:
            return reason
        if (task_cls.heuristic_actions is Task.heuristic_actions
                and task_cls.heuristic_action is Task.heuristic_action):
            return f"task {task_cls.name!r} ships no scripted heuristic"
        return None

    def act(self, env, observations):
        actions = env.heuristic_actions()
        return {a: actions[a] for a in observations}


@hookimpl
def harness_register(registry):
    registry.add_algorithm(Heuristic)
