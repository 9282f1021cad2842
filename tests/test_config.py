"""harness.config: values are typed, and every error names the key, the value and what was expected."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from harness.config import ConfigError, build, coerce, describe, merge, option, parse_sets


@dataclass
class Example:
    lr: float = option(3e-4, "Learning rate.")
    layers: int = option(2, "Hidden layers.")
    attention: bool = option(False, "Use attention.")
    reward: str = option("sparse", "Reward mode.", choices=("sparse", "dense"))
    sizes: tuple[int, ...] = option((64, 64), "Hidden sizes.")
    clip: float | None = option(None, "Gradient clip (none: off).")


@pytest.mark.parametrize("value, tp, expected", [
    ("3", int, 3), ("1e5", int, 100_000), ("0.5", float, 0.5), ("true", bool, True),
    ("off", bool, False), ("64,32", tuple[int, ...], (64, 32)), ("none", float | None, None),
    ("2.5", float | None, 2.5), (7, int, 7),
])
def test_coerce_converts_command_line_strings(value, tp, expected):
    assert coerce(value, tp, "x.y") == expected


@pytest.mark.parametrize("value, tp, type_name", [
    ("three", int, "int"), ("1.5", int, "int"), ("maybe", bool, "bool"), ("fast", float, "float"),
    (True, int, "int"), ("1,a", tuple[int, ...], "tuple"),
])
def test_coerce_error_names_key_value_and_type(value, tp, type_name):
    with pytest.raises(ConfigError) as err:
        coerce(value, tp, "ppo.layers")
    message = str(err.value)
    assert "ppo.layers" in message and repr(value).strip("'") in message and type_name in message


def test_build_types_values_and_keeps_defaults():
    cfg = build(Example, {"lr": "1e-3", "attention": "yes", "sizes": "128"}, "ppo")
    assert cfg == Example(lr=1e-3, attention=True, sizes=(128,))


def test_build_unknown_key_lists_valid_ones_and_suggests():
    with pytest.raises(ConfigError) as err:
        build(Example, {"layer": 1}, "ppo")
    message = str(err.value)
    assert "ppo.layer" in message and "did you mean 'layers'" in message
    for key in ("lr", "layers", "attention", "reward", "sizes", "clip"):
        assert key in message


def test_build_bad_choice_lists_the_choices():
    with pytest.raises(ConfigError, match=r"task\.reward.*'dance'.*'sparse', 'dense'"):
        build(Example, {"reward": "dance"}, "task")


def test_build_bad_type_names_section_key_value_and_type():
    with pytest.raises(ConfigError, match=r"'ppo\.layers'.*'two'.*int"):
        build(Example, {"layers": "two"}, "ppo")


def test_parse_sets_groups_by_section():
    assert parse_sets(["task.reward=dense", "ppo.lr=1e-3", "task.n=4", "run.x=a=b"]) == {
        "task": {"reward": "dense", "n": "4"}, "ppo": {"lr": "1e-3"}, "run": {"x": "a=b"}}


@pytest.mark.parametrize("pair, fragment", [
    ("task.reward", "expected section.key=value"),
    ("reward=dense", "must name its section, e.g. task.reward"),
])
def test_parse_sets_errors_show_the_pair_and_the_fix(pair, fragment):
    with pytest.raises(ConfigError) as err:
        parse_sets([pair])
    assert repr(pair) in str(err.value) and fragment in str(err.value)


def test_merge_overrides_per_key():
    assert merge({"task": {"a": 1, "b": 2}}, {"task": {"b": 3}, "run": {"c": 4}}) == {
        "task": {"a": 1, "b": 3}, "run": {"c": 4}}


def test_describe_lists_every_field_with_help():
    rows = {name: (tp, default, help_text) for name, tp, default, help_text in describe(Example)}
    assert rows["lr"] == ("float", 3e-4, "Learning rate.")
    assert rows["sizes"][1] == (64, 64)
    assert all(help_text for _, _, help_text in rows.values())
