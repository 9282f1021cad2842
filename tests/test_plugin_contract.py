"""The plugin author's contract, enforced where a plugin registers: a heuristic without
``actions`` (or with only the old ``heuristic_action``) is refused with a sentence, a
learner that keeps the do-nothing ``save``/``load`` and a numeric option without a domain
are told so (``registry.warnings``, which ``harness list`` prints); the built-in plugins
break none of it."""

from __future__ import annotations

import re
from dataclasses import dataclass

import pytest

from harness import plugins
from harness.api import Algorithm
from harness.config import option
from harness.heuristic import HeuristicPolicy, lazy_policy
from harness.hookspecs import hookimpl
from harness.registry import Registry


class OldPolicy(HeuristicPolicy):
    actions = HeuristicPolicy.actions  # still abstract

    def heuristic_action(self, env):
        return {}


class NoActions(HeuristicPolicy):
    pass


class GoodPolicy(HeuristicPolicy):
    def actions(self, env):
        return {a: 0 for a in env.agents}


def _task(name, policy):
    """A task class as far as registration and ``supports`` read one."""
    return type(f"Task_{name}", (), {"name": name, "heuristic": policy,
                                     "action_kind": "discrete", "competitive": False,
                                     "shared_spaces": True, "observation_kind": "box"})


@pytest.mark.parametrize("policy, says", [
    (OldPolicy, "implements heuristic_action, an old name"),
    (NoActions, "does not implement actions(self, env)"),
    ("not a class", "must be a HeuristicPolicy class")])
def test_a_heuristic_that_cannot_play_is_refused_when_its_task_registers(policy, says):
    registry = Registry()
    registry.current_plugin = "mine"
    with pytest.raises(TypeError, match=rf"task 'bad' from plugin 'mine': .*{re.escape(says)}"):
        registry.add_task(_task("bad", policy))
    assert "bad" not in registry.tasks
    registry.add_task(_task("good", GoodPolicy))  # and a good one registers


def test_a_heuristic_named_by_path_is_checked_when_read(monkeypatch):
    import sys
    import types

    module = types.ModuleType("contract_policies")
    module.OldPolicy = OldPolicy
    monkeypatch.setitem(sys.modules, "contract_policies", module)
    task = _task("lazy", lazy_policy("contract_policies:OldPolicy"))
    Registry().add_task(task)  # not imported at registration: registering stays cheap
    with pytest.raises(TypeError, match="task 'lazy': its heuristic OldPolicy implements "
                                        "heuristic_action"):
        task.heuristic
    from plugins.heuristic import Heuristic

    assert "heuristic_action" in Heuristic.supports(task)


@dataclass
class LooseConfig:
    rate: float = option(0.1, "A rate with no bounds.")
    steps: int = option(3, "Bounded.", domain="at_least_one")
    verbose: bool = option(False, "A flag needs no domain.")


class Forgetful(Algorithm):
    name = "forgetful"
    Config = LooseConfig

    def act(self, env, observations):
        return {}


class _Loose:
    @staticmethod
    @hookimpl
    def harness_register(registry):
        registry.add_algorithm(Forgetful)


def test_a_learner_that_cannot_save_and_an_unbounded_option_are_told(capsys):
    from harness.cli import main

    registry = Registry()
    registry.current_plugin = "mine"
    registry.add_algorithm(Forgetful)
    said = registry.warnings
    assert any("plugin 'mine': algorithm 'forgetful' trains but keeps the base save and load"
               in m for m in said), said
    assert any("option 'rate' has no domain" in m for m in said), said
    assert not any("'steps'" in m or "'verbose'" in m for m in said), said
    assert registry.algorithms["forgetful"] is Forgetful  # told, still registered
    built = plugins.build(builtin=(), entry_points=False, extra=[("loose", _Loose)])
    assert main(["list", "algos"], plugins=built) == 0
    err = capsys.readouterr().err
    assert "harness: warning: plugin 'loose': algorithm 'forgetful' trains but keeps" in err


def test_the_built_in_plugins_keep_the_contract():
    pm, registry = plugins.build(entry_points=False)
    assert registry.warnings == []
    assert registry.plugin_errors() == {}
    for cls in dict.values(registry.tasks):
        assert cls.heuristic is not None  # every built-in task ships one, and it reads


class _Plugin:
    @staticmethod
    @hookimpl
    def harness_register(registry):
        registry.add_task(_task("broken", NoActions))


def test_a_refused_task_is_reported_as_its_plugins_error_and_the_rest_load():
    pm, registry = plugins.build(builtin=("plugins.random_policy",), entry_points=False,
                                 extra=[("broken-plugin", _Plugin)])
    assert "does not implement actions" in registry.plugin_errors()["broken-plugin"]
    assert "random" in registry.algorithms


class _PhysicsFree:
    """A plugin with a task that needs no physics (the toy GoToGoal, own_backend NoPhysics)."""

    @staticmethod
    @hookimpl
    def harness_register(registry):
        import toy_task
        from harness.api import NoPhysics

        registry.add_task(type("FreeGoal", (toy_task.GoToGoal,),
                               {"name": "free_goal", "own_backend": NoPhysics}))


def test_a_task_that_needs_no_physics_says_so_and_runs_on_none(tmp_path, capsys):
    import toy_task
    from harness import run as runner
    from harness.cli import main

    pm, registry = plugins.build(builtin=("plugins.random_policy",), entry_points=False,
                                 extra=[("toy", toy_task), ("free", _PhysicsFree)])
    assert registry.fitting_backends(registry.task("free_goal")) == ["none"]
    assert main(["list", "tasks"], plugins=(pm, registry)) == 0
    listing = capsys.readouterr().out
    block = listing[listing.index("free_goal"):].split("\n")
    assert next(line for line in block if "backends:" in line).split()[-1] == "none"
    done = runner.run(runner.RunSpec.from_sources(task="free_goal", algo="random",
                                                  sets=["run.eval_episodes=2",
                                                        "run.progress=false"]),
                      results=tmp_path, pm=pm, registry=registry)
    assert done.status == "finished" and "-random-none-s0-" in done.run_id
    assert main(["run", "--task", "free_goal", "--algo", "random", "--backend", "toy_flat",
                 "--results", str(tmp_path)], plugins=(pm, registry)) == 2
    assert ("task 'free_goal' needs no physics: its backend is 'none', not 'toy_flat'; leave "
            "--backend out") in capsys.readouterr().err


def test_ppo_gail_is_not_offered_where_auto_has_no_expert_to_imitate():
    """gail.expert=auto imitates a PPO-dense expert or else the task's heuristic: a task
    with neither is refused by supports (so listings leave ppo_gail out), with what to
    pass instead; one with a heuristic is served."""
    import dataclasses

    import toy_task
    from plugins.ppo_gail import Config, PPOGAILAlgorithm

    bare = type("Bare", (toy_task.GoToGoal,), {"name": "bare", "heuristic": None})
    why = PPOGAILAlgorithm.supports(bare)
    assert "has neither; name an expert (gail.expert=RUN_ID or ref:NAME)" in why, why
    named = dataclasses.replace(Config(), gail_expert="random")
    assert PPOGAILAlgorithm.supports(bare, config=named) is None
    with_heuristic = type("Guided", (toy_task.GoToGoal,), {"name": "guided",
                                                            "heuristic": GoodPolicy})
    assert PPOGAILAlgorithm.supports(with_heuristic) is None
