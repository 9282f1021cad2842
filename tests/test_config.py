"""harness.config: values are typed, and every error names the key, the value and what was expected."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import pytest

from harness.config import (ConfigError, Range, accepts, build, coerce, describe, merge, option,
                            parse_sets)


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


# --- domains: ranges, patterns, and no NaN or infinity unless declared -----------------------

@dataclass
class Bounded:
    lr: float = option(3e-4, "Learning rate.", domain="positive")
    gamma: float = option(0.9, "Discount.", domain="probability")
    layers: int = option(2, "Hidden layers.", domain="at_least_one")
    angle: float = option(90.0, "Angle.", domain=Range(0, 180, low_open=True, high_open=True))
    free: float = option(1.0, "Any finite number.")
    wild: float = option(1.0, "Anything, NaN too.", domain="any_float")
    sizes: tuple[float, float] = option((1.0, 2.0), "Two sizes.", domain="positive")
    clip: float | None = option(None, "Clip (none: off).", domain="positive")
    device: str = option("cpu", "Device.", domain="torch_device")


@pytest.mark.parametrize("key, value, expected", [
    ("lr", "0", "a finite number > 0"), ("lr", "-1e-3", "a finite number > 0"),
    ("lr", "inf", "a finite number > 0"), ("gamma", "nan", "in [0, 1]"),
    ("gamma", "1.5", "in [0, 1]"), ("layers", "0", "an integer >= 1"),
    ("angle", "180", "in (0, 180)"), ("free", "-inf", "a finite number"),
    ("free", "nan", "a finite number"), ("sizes", "1,-2", "> 0"), ("clip", "0", "> 0"),
    ("device", "gpu", "cpu, cuda, cuda:N or auto"),
])
def test_a_value_outside_the_domain_names_key_value_and_range(key, value, expected):
    with pytest.raises(ConfigError) as err:
        build(Bounded, {key: value}, "ppo")
    message = str(err.value)
    assert f"'ppo.{key}'" in message and expected in message, message


def test_values_inside_the_domain_are_taken():
    cfg = build(Bounded, {"lr": "1e-2", "gamma": "1", "layers": "1", "angle": "179.5",
                          "free": "-3", "wild": "nan", "sizes": "0.5,4", "clip": "none",
                          "device": "cuda:1"}, "ppo")
    assert (cfg.lr, cfg.gamma, cfg.layers, cfg.sizes, cfg.clip, cfg.device) == (
        1e-2, 1.0, 1, (0.5, 4.0), None, "cuda:1")
    assert math.isnan(cfg.wild) and build(Bounded, {"wild": "-inf"}, "x").wild == -math.inf


@pytest.mark.parametrize("value", ["1e400", "inf", "nan", "1.5e0"])
def test_an_int_option_refuses_what_is_no_integer(value):
    with pytest.raises(ConfigError, match="not a valid int"):
        coerce(value, int, "run.n_envs")


def test_a_fixed_length_tuple_keeps_its_length():
    with pytest.raises(ConfigError, match="'task.sizes'.*not a valid tuple"):
        build(Bounded, {"sizes": "1,2,3"}, "task")


def test_defaults_are_held_to_their_domain():
    @dataclass
    class Wrong:
        n: int = option(0, "Robots.", domain="at_least_one")

    with pytest.raises(ConfigError, match="'task.n': 0; expected an integer >= 1"):
        build(Wrong, {}, "task")


def test_an_unknown_domain_name_is_a_mistake_of_the_plugin():
    with pytest.raises(ValueError, match="unknown domain 'positve'.*positive"):
        option(1.0, "x", domain="positve")


def test_describe_accepts_shows_the_domain():
    fields = {f.name: f for f in dataclasses.fields(Bounded)}
    assert accepts(fields["lr"], "float") == "float > 0"
    assert accepts(fields["angle"], "float") == "float in (0, 180)"
    assert accepts(fields["sizes"], "tuple") == "tuple, each > 0"
    assert accepts(fields["device"], "str") == "str: cpu, cuda, cuda:N or auto"
    assert accepts(fields["free"], "float") == "float"  # finite: every float is, undeclared
