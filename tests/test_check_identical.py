"""benchmarks/checks/check_identical.py stays a tiny check: every staged method gets tiny stages."""

import dataclasses

from benchmarks.checks import check_identical
from harness.plugins import build as build_plugins
from harness.run import RunSpec, resolve

STAGE_BUDGETS = ("subcontroller_steps", "expert_steps")


def test_every_training_algorithms_small_options_resolve_and_keep_stages_tiny():
    _, registry = build_plugins(entry_points=False)
    checked = 0
    for name, algo_cls in sorted(registry.algorithms.items()):
        if not algo_cls.trains:
            continue
        sets = check_identical.SMALL_TASK["key_to_door"] + check_identical.SMALL_ALGO.get(name, [])
        resolved = resolve(RunSpec.from_sources(task="key_to_door", algo=name, steps=200, seed=3, sets=sets),
                           registry)
        for field in dataclasses.fields(resolved.algo_config):
            if field.name.endswith(STAGE_BUDGETS):
                assert getattr(resolved.algo_config, field.name) <= 1000, (name, field.name)
                checked += 1
    assert checked >= 4   # hrl's sub-controllers; hil's sub-controllers and expert; ppo_gail's expert
