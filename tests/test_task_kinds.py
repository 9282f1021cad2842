"""Every registered task says what its spaces are: ``action_kind`` and
``observation_kind`` (what algorithms' ``supports`` read before a run, from the class
alone) are what :func:`harness.api.action_kind_of` and ``observation_kind_of`` make of
the spaces of a built task, for every agent, and ``shared_spaces`` holds."""

from __future__ import annotations

import pytest
from gymnasium import spaces

from harness import plugins
from harness.api import action_kind_of, observation_kind_of
from harness.run import make_task

_, REGISTRY = plugins.build(entry_points=False)


@pytest.mark.parametrize("name", sorted(dict.keys(REGISTRY.tasks)))
def test_a_task_declares_the_kinds_its_spaces_have(name):
    cls = REGISTRY.tasks[name]
    env = make_task(cls, backend=REGISTRY.fitting_backends(cls)[0], registry=REGISTRY)
    try:
        agents = env.possible_agents
        assert {action_kind_of(env.action_space(a)) for a in agents} == {cls.action_kind}
        assert {observation_kind_of(env.observation_space(a)) for a in agents} == {
            cls.observation_kind}
        if cls.shared_spaces:
            assert len({str(env.action_space(a)) for a in agents}) == 1
            assert len({str(env.observation_space(a)) for a in agents}) == 1
    finally:
        env.close()


def test_the_kinds_read_the_space_not_its_name():
    assert action_kind_of(spaces.MultiDiscrete([3, 3, 3, 2])) == "multi_discrete"
    assert action_kind_of(spaces.Discrete(7)) == "discrete"
    assert action_kind_of(spaces.Box(-1, 1, (2,))) == "continuous"
    assert action_kind_of(spaces.Tuple([spaces.Discrete(2)])) == "tuple"
    assert observation_kind_of(spaces.Dict({"a": spaces.Box(0, 1, (1,))})) == "dict"
    assert observation_kind_of(spaces.Dict({"a": spaces.Discrete(2)})) == "dict_of_other"
