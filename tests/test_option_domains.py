"""Every option of every built-in plugin declares its domain, and resolve holds it.

For each option of each registered task, algorithm and backend, and of the run
itself, the values that broke runs in the past (NaN, inf, 0, a negative number,
a value of the wrong type) either are refused by :func:`harness.run.resolve`
with a ConfigError naming the key and the value, or are valid by the option's
own declaration. Nothing is trained here: resolve is the gate.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing

import pytest

from harness import plugins
from harness.api import RunConfig
from harness.cli import main
from harness.config import ConfigError, Pattern, Range
from harness.registry import config_class
from harness.run import RunSpec, resolve, run

PM, REGISTRY = plugins.build(entry_points=False)


def _sections():
    """(section, options class, the run's names) for every options class in view."""
    for name, cls in REGISTRY.tasks.items():
        yield "task", config_class(cls), {"task": name, "algo": "random"}
    for name, cls in REGISTRY.algorithms.items():
        task = next(t for t, tc in REGISTRY.tasks.items() if cls.supports(tc) is None)
        yield name, config_class(cls), {"task": task, "algo": name}
    for name, cls in REGISTRY.backends.items():
        task = next(t for t, tc in REGISTRY.tasks.items()
                    if REGISTRY.backend_supports(cls, tc) is None)
        yield "backend", config_class(cls), {"task": task, "algo": "random", "backend": name}
    yield "run", RunConfig, {"task": "key_to_door", "algo": "random"}


def _base(tp):
    """The type an option holds, Optional and tuple elements unwrapped: (type, is a tuple)."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        tp = next(a for a in typing.get_args(tp) if a is not type(None))
    if typing.get_origin(tp) in (tuple, list):
        return typing.get_args(tp)[0], True
    return tp, False


OPTIONS = []
for _section, _cls, _names in _sections():
    _hints = typing.get_type_hints(_cls)
    for _field in dataclasses.fields(_cls):
        OPTIONS.append(pytest.param(_section, _field, _hints[_field.name], _names,
                                    id=f"{'/'.join(_names.values())}:{_section}.{_field.name}"))

PROBES = ("nan", "inf", "0", "-1", "wrong type")


def _valid_by_declaration(field, tp, probe: str) -> bool:
    base, _ = _base(tp)
    if probe == "wrong type":
        return False
    if base is bool:
        return probe == "0"  # reads as false
    choices = field.metadata.get("choices")
    domain = field.metadata.get("domain")
    if base is str:
        return (choices is not None and probe in choices) or (
            isinstance(domain, Pattern) and domain.contains(probe))
    value = float(probe)
    if base is int and not math.isfinite(value):
        return False
    return domain is not None and domain.contains(value)


def test_the_walk_covers_every_kind_of_plugin():
    sections = {p.values[0] for p in OPTIONS}
    assert {"task", "backend", "run", "ppo", "dqn", "dne"} <= sections
    assert len(OPTIONS) > 100


@pytest.mark.parametrize("section, field, tp, names", OPTIONS)
def test_every_option_states_what_it_accepts(section, field, tp, names):
    base, _ = _base(tp)
    domain = field.metadata.get("domain")
    if base in (int, float):
        assert isinstance(domain, Range), f"{section}.{field.name} declares no domain"
    elif base is str:
        assert field.metadata.get("choices") or isinstance(domain, Pattern), \
            f"{section}.{field.name} is a free string: give it choices or a Pattern"


@pytest.mark.parametrize("probe", PROBES)
@pytest.mark.parametrize("section, field, tp, names", OPTIONS)
def test_resolve_refuses_what_the_declaration_does_not_allow(section, field, tp, names, probe):
    base, _ = _base(tp)
    value = (3 if base is str else "abc") if probe == "wrong type" else probe
    spec = RunSpec(**names, sections={section: {field.name: value}})
    if _valid_by_declaration(field, tp, probe):
        resolve(spec, REGISTRY)
        return
    with pytest.raises(ConfigError) as err:
        resolve(spec, REGISTRY)
    message = str(err.value)
    assert f"{section}.{field.name}" in message and str(value) in message, message


@pytest.mark.parametrize("argv, fragment", [
    (["--task", "collective_transport", "--algo", "random", "--set", "task.food_mass=inf"],
     "'task.food_mass': inf; expected a finite number > 0"),
    (["--task", "key_to_door", "--algo", "ppo", "--set", "ppo.learning_rate=inf"],
     "'ppo.learning_rate': inf"),
    (["--task", "key_to_door", "--algo", "ppo", "--set", "ppo.gamma=nan"],
     "'ppo.gamma': nan; expected a finite number in [0, 1]"),
    (["--task", "key_to_door", "--algo", "ppo", "--set", "ppo.device=gpu"],
     "'ppo.device': 'gpu'; expected cpu, cuda, cuda:N or auto"),
    (["--task", "key_to_door", "--algo", "random", "--set", "run.eval_episodes=0"],
     "'run.eval_episodes': 0; expected an integer in [1, 1,048,576]"),
    (["--task", "key_to_door", "--algo", "random", "--set", "run.eval_episodes=-3"],
     "'run.eval_episodes': -3"),
    (["--task", "key_to_door", "--algo", "ppo", "--set", "run.n_envs=0"], "'run.n_envs': 0"),
    (["--task", "key_to_door", "--algo", "random", "--set", "task.n_robots=0"], "'task.n_robots': 0"),
    (["--task", "key_to_door", "--algo", "ppo", "--steps", "0"],
     "'steps': 0; algorithm 'ppo' trains"),
    (["--task", "key_to_door", "--algo", "random", "--seed", "-1"], "argument --seed: -1; expected"),
    (["--task", "key_to_door", "--algo", "random", "--set", "task.max_steps=1e400"],
     "'task.max_steps': '1e400' is not a valid int"),
])
def test_known_bad_values_exit_2_before_anything_is_written(tmp_path, capsys, argv, fragment):
    results = tmp_path / "results"
    assert main(["run", *argv, "--results", str(results)], plugins=(PM, REGISTRY)) == 2
    err = capsys.readouterr().err
    assert err.startswith("harness: error: ") and fragment in err, err
    assert not results.exists()


def test_the_api_refuses_them_too_and_writes_nothing(tmp_path):
    for sets in (["task.food_mass=inf"], ["run.eval_episodes=0"]):
        with pytest.raises(ConfigError):
            run(RunSpec.from_sources(task="collective_transport", algo="random", sets=sets),
                results=tmp_path, pm=PM, registry=REGISTRY)
    assert list(tmp_path.iterdir()) == []


def test_steps_zero_is_fine_for_a_fixed_policy():
    assert resolve(RunSpec(task="key_to_door", algo="random", steps=0), REGISTRY).steps == 0


@pytest.mark.parametrize("device", ["cpu", "cuda", "cuda:1", "auto"])
def test_torch_devices_are_accepted(device):
    resolved = resolve(RunSpec(task="key_to_door", algo="ppo", sections={"ppo": {"device": device}}),
                       REGISTRY)
    assert resolved.algo_config.device == device
