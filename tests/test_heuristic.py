"""Scripted heuristics as policy objects (harness/heuristic.py), the ``heuristic`` plugin,
and the Task template methods they lean on (``reset`` closes the last world)."""

import subprocess
import sys

import pytest

import toy_task
from harness import plugins
from harness.api import Task
from harness.heuristic import HeuristicPolicy, lazy_policy
from plugins.heuristic import Heuristic
from toy_task import FORWARD, ToyWalk, ToyWalkConfig

_, REGISTRY = plugins.build(entry_points=False)


class CountingPolicy(HeuristicPolicy):
    """Remembers how many steps of the episode it has acted in."""

    resets = 0

    def reset(self, env):
        CountingPolicy.resets += 1
        self.seen = 0

    def actions(self, env):
        self.seen += 1
        return {a: FORWARD for a in env.agents}


class CountingWalk(ToyWalk):
    name = "counting_walk"
    heuristic = CountingPolicy


def test_policy_forgets_its_memory_at_each_new_episode_only():
    env = CountingWalk(config=ToyWalkConfig(length=20, max_steps=5))
    policy = env.heuristic(env)
    CountingPolicy.resets = 0
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        while env.agents:
            obs, *_ = env.step(policy.act(env, obs))
        assert policy.seen == 5
    assert CountingPolicy.resets == 2
    obs, _ = env.reset(seed=2)            # cut short after one step: the next still starts afresh
    env.step(policy.act(env, obs))
    obs, _ = env.reset(seed=3)
    policy.act(env, obs)
    assert policy.seen == 1 and CountingPolicy.resets == 4


def test_policy_answers_for_the_agents_asked_and_plans_for_all():
    env = CountingWalk(config=ToyWalkConfig(n_walkers=3))
    policy = env.heuristic(env)
    obs, _ = env.reset(seed=0)
    assert policy.act(env, {"walker_1": obs["walker_1"]}) == {"walker_1": FORWARD}
    assert policy.seen == 1


def test_plugin_keeps_one_policy_per_environment():
    algo = Heuristic(Heuristic.Config(), make_env=None, seed=0)
    a, b = (CountingWalk(config=ToyWalkConfig(length=20, max_steps=6)) for _ in range(2))
    obs_a, _ = a.reset(seed=0)
    obs_b, _ = b.reset(seed=0)
    for _ in range(3):   # interleaved, as two evaluations sharing one player would be
        obs_a, *_ = a.step(algo.act(a, obs_a))
        obs_a, *_ = a.step(algo.act(a, obs_a))
        obs_b, *_ = b.step(algo.act(b, obs_b))
    assert algo._policies[a].seen == 6 and algo._policies[b].seen == 3


def test_plugin_refuses_a_task_without_a_heuristic():
    class Bare(ToyWalk):
        name = "bare_walk"
        heuristic = None

    assert "ships no scripted heuristic" in Heuristic.supports(Bare)
    assert Heuristic.supports(ToyWalk) is None and Task.heuristic is None


def test_lazy_policy_imports_on_first_read():
    class Named(ToyWalk):
        heuristic = lazy_policy("toy_task:WalkForward")

    assert Named.heuristic is toy_task.WalkForward
    assert Named(config=ToyWalkConfig()).heuristic is toy_task.WalkForward
    with pytest.raises(ValueError, match="module:Class"):
        lazy_policy("toy_task.WalkForward")


@pytest.mark.parametrize("task", sorted(REGISTRY.tasks))
def test_every_builtin_task_ships_a_heuristic_importable_on_its_own(task):
    cls = REGISTRY.tasks[task]
    assert issubclass(cls.heuristic, HeuristicPolicy)
    # The policy module imports the task's; either may be imported first.
    module = cls.heuristic.__module__
    subprocess.run([sys.executable, "-c", f"import {module}, {cls.__module__}"], check=True)


class FakeWorld:
    closed = 0

    def close(self):
        FakeWorld.closed += 1


class WorldWalk(ToyWalk):
    """ToyWalk with a (fake) world per episode, built in ``_reset``."""

    def _reset(self, options):
        self.world = FakeWorld()
        return super()._reset(options)


def test_reset_closes_the_last_episodes_world():
    env = WorldWalk(config=ToyWalkConfig())
    FakeWorld.closed = 0
    env.reset(seed=0)
    first = env.world
    env.reset(seed=1)
    assert FakeWorld.closed == 1 and env.world is not first and env.steps == 0
    env.close()
    assert FakeWorld.closed == 2 and env.world is None


@pytest.mark.parametrize("task", sorted(REGISTRY.tasks))
def test_builtin_tasks_release_their_pybullet_world_on_reset(task):
    if "pybullet" not in REGISTRY.backends:
        pytest.skip("pybullet is not registered")
    small = {"key_to_door": {"n_robots": 4}, "collective_transport": {"n_robots": 6, "camera_width": 8,
                                                                       "camera_height": 8}}
    env = REGISTRY.tasks[task](backend=REGISTRY.backends["pybullet"], config=small.get(task, {}))
    env.reset(seed=0)
    first = env.world
    env.reset(seed=0)
    assert first._cid is None and env.world._cid is not None
    env.close()
    assert env.world is None
