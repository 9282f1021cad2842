"""resolve is the only gate: what cannot work is refused before anything is written."""

import pytest

from harness import plugins
from harness.errors import UsageError
from harness.run import RunSpec, resolve, run

_, REGISTRY = plugins.build(entry_points=False)


def _refused(tmp_path, **kw):
    spec = RunSpec.from_sources(**kw)
    with pytest.raises(UsageError) as info:
        resolve(spec, REGISTRY)
    with pytest.raises(UsageError):  # and the runner writes nothing
        run(spec, results=tmp_path, registry=REGISTRY, pm=plugins.build(entry_points=False)[0])
    assert not (tmp_path / "runs").exists() and not (tmp_path / "leaderboard.sqlite").exists()
    return str(info.value)


def test_a_camera_too_small_for_the_conv_stack_is_refused_with_its_options(tmp_path):
    for algo in ("dne", "dqn", "ppo"):
        why = _refused(tmp_path, task="collective_transport", algo=algo,
                       sets=["task.camera_width=8"])
        assert "16 pixels" in why and "8x32" in why and algo in why


def test_an_unknown_variant_is_refused_naming_the_valid_ones(tmp_path):
    why = _refused(tmp_path, task="key_to_door", algo="random", variant="nope")
    assert "door_opening" in why and "'nope'" in why


def test_attention_without_an_entity_layout_is_refused_before_training(tmp_path):
    why = _refused(tmp_path, task="key_to_door", algo="ppo", sets=["ppo.attention=true"])
    assert "entity_layout" in why and "key_to_door" in why
    resolve(RunSpec.from_sources(task="volleyball", algo="ppo", sets=["ppo.attention=true"]),
            REGISTRY)  # a task with a layout is fine
