"""The plugin manager: built-ins, entry points, broken and blocked plugins, third-party packages."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import types
from pathlib import Path

import pytest

import toy_task
from harness import hookimpl, plugins
from harness.errors import UsageError

REPO = Path(__file__).resolve().parents[1]


def _plugin(name: str, register) -> types.ModuleType:
    module = types.ModuleType(name)
    module.harness_register = hookimpl(register)
    return module


def test_toy_plugin_registers_everything(toy_plugins):
    _, registry = toy_plugins
    assert registry.task("toy_walk") is toy_task.ToyWalk
    assert registry.algorithm("toy_learner") is toy_task.ToyLearner
    assert registry.backend("toy_flat") is toy_task.ToyBackend
    assert registry.provider("task", "toy_walk") == "toy"
    assert registry.errors == {}


def test_unknown_name_lists_valid_ones(toy_plugins):
    _, registry = toy_plugins
    with pytest.raises(UsageError, match="unknown algorithm 'nope'; valid algorithms: .*toy_learner"):
        registry.algorithm("nope")


def test_duplicate_name_names_both_plugins():
    def register(registry):
        registry.add_task(toy_task.ToyWalk)

    first, second = _plugin("first", register), _plugin("second", register)
    with pytest.raises(ValueError) as err:
        plugins.build(builtin=(), entry_points=False,
                      extra=[("first_pkg", first), ("second_pkg", second)])
    assert "'toy_walk'" in str(err.value)
    assert "first_pkg" in str(err.value) and "second_pkg" in str(err.value)


def test_plugin_that_fails_to_import_is_reported_and_others_load(tmp_path, monkeypatch):
    (tmp_path / "broken_on_import.py").write_text("raise RuntimeError('boom at import')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    _, registry = plugins.build(builtin=("broken_on_import", "toy_task"), entry_points=False)
    assert "boom at import" in registry.errors["broken_on_import"]
    assert "toy_walk" in registry.tasks


def test_plugin_whose_register_hook_raises_is_reported(toy_plugins):
    def register(registry):
        raise KeyError("missing asset")

    _, registry = plugins.build(builtin=(), entry_points=False,
                                extra=[("flaky", _plugin("flaky", register)), ("toy", toy_task)])
    assert "missing asset" in registry.errors["flaky"]
    assert "Traceback" in registry.errors["flaky.traceback"]
    assert "toy_learner" in registry.algorithms


def test_block_plugins_env_skips_named_plugins(monkeypatch):
    monkeypatch.setenv(plugins.BLOCK_ENV, "toy_task, other")
    _, registry = plugins.build(builtin=("toy_task",), entry_points=False)
    assert registry.tasks == {} and registry.errors == {}


def test_unknown_name_mentions_plugins_that_failed(tmp_path, monkeypatch):
    from harness.run import RunSpec, resolve

    (tmp_path / "broken_task.py").write_text("import no_such_dependency\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    _, registry = plugins.build(builtin=("toy_task", "broken_task"), entry_points=False)
    with pytest.raises(UsageError, match="unknown task 'broken'.*broken_task.*no_such_dependency"):
        resolve(RunSpec(task="broken", algo="toy_random"), registry)


# --- a third-party package, installed with pip, found through the entry point group -----------

EXT_PLUGIN = '''
"""A third-party harness plugin: an algorithm (and a task, so it runs without the built-ins)."""

from dataclasses import dataclass

from harness import hookimpl
from harness.api import Algorithm
from harness.config import option
from harness_ext_toy.toy import ToyBackend, ToyLearner, ToyWalk


class ExtWalk(ToyWalk):
    name = "ext_walk"


class ExtFlat(ToyBackend):
    name = "ext_flat"


class ExtLearner(ToyLearner):
    name = "ext_learner"


@dataclass
class ForwardConfig:
    patience: int = option(0, "Steps to stand still before walking.")


class AlwaysForward(Algorithm):
    name = "ext_forward"
    description = "walks forward, from a separately installed package"
    Config = ForwardConfig
    trains = False

    def act(self, env, observations):
        return {agent: 2 if env.steps >= self.config.patience else 1 for agent in env.agents}


@hookimpl
def harness_register(registry):
    registry.add_task(ExtWalk)
    registry.add_backend(ExtFlat)
    registry.add_algorithm(AlwaysForward)
    registry.add_algorithm(ExtLearner)
'''

EXT_PYPROJECT = '''
[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "harness-ext-toy"
version = "0.0.1"

[project.entry-points.harness]
ext_toy = "harness_ext_toy.plugin"

[tool.setuptools]
packages = ["harness_ext_toy"]
'''


@pytest.fixture(scope="module")
def ext_site(tmp_path_factory):
    """The package built and installed by pip into its own directory (put on PYTHONPATH).

    ``pip install --target`` rather than into the venv: the venv is shared by
    everything else running meanwhile, and a target directory cannot outlive
    the test even if it is killed.
    """
    root = tmp_path_factory.mktemp("ext")
    package = root / "src" / "harness_ext_toy"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    shutil.copy(Path(toy_task.__file__), package / "toy.py")
    (package / "plugin.py").write_text(textwrap.dedent(EXT_PLUGIN))
    (root / "src" / "pyproject.toml").write_text(textwrap.dedent(EXT_PYPROJECT))
    site = root / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-index",
                    "--no-build-isolation", "--target", str(site), str(root / "src")],
                   check=True, capture_output=True, text=True)
    assert list(site.glob("harness_ext_toy-*.dist-info"))
    return site


def _harness(args, site, cwd, **kwargs):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    env.pop("HARNESS_RESULTS", None)
    return subprocess.run([sys.executable, "-m", "harness", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120, **kwargs)


def test_third_party_package_is_listed_and_runs(ext_site, tmp_path):
    listed = _harness(["list"], ext_site, tmp_path)
    assert listed.returncode == 0, listed.stderr
    assert "ext_forward" in listed.stdout and "walks forward, from a separately" in listed.stdout
    assert "ext_walk" in listed.stdout and "ext_flat" in listed.stdout

    ran = _harness(["run", "--task", "ext_walk", "--algo", "ext_forward", "--backend", "ext_flat",
                    "--set", "ext_forward.patience=1", "--set", "run.eval_episodes=2"],
                   ext_site, tmp_path)
    assert ran.returncode == 0, ran.stderr
    assert "finished; success 1" in ran.stdout
    (run_dir,) = (tmp_path / "results" / "runs").iterdir()  # ./results by default
    config = json.loads((run_dir / "config.json").read_text())
    assert config["algo"] == "ext_forward" and config["sections"]["ext_forward"] == {"patience": 1}


def test_sigint_interrupts_a_subprocess_run(ext_site, tmp_path):
    """A real Ctrl-C: the run saves a checkpoint, is recorded 'interrupted' and exits 130."""
    results = tmp_path / "res"
    proc = subprocess.Popen(
        [sys.executable, "-m", "harness", "run", "--task", "ext_walk", "--algo", "ext_learner",
         "--backend", "ext_flat", "--steps", "1000000", "--results", str(results),
         "--set", "ext_learner.step_sleep=0.002"],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(ext_site)})
    try:
        deadline = time.monotonic() + 60
        while not list(results.glob("runs/*/metrics.jsonl")) or not any(
                p.stat().st_size for p in results.glob("runs/*/metrics.jsonl")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the run never reported a metric"
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "resume with: harness run --resume ext_walk-ext_learner" in stderr
    from leaderboard.store import Store

    with Store(results / "leaderboard.sqlite") as store:
        (record,) = store.runs()
        assert record["status"] == "interrupted"
        assert 0 < record["steps_done"] < 1_000_000
        assert store.metric_keys(record["run_id"])
    assert (Path(record["run_dir"]) / "checkpoints" / "latest" / "toy.json").exists()


def test_readme_plugin_example_registers_and_runs(tmp_path, monkeypatch):
    """The plugin module of docs/guide/writing-plugins.md, taken verbatim, registers its algorithm
    and runs a task."""
    from harness import run as runner

    page = REPO / "docs" / "guide" / "writing-plugins.md"
    section = page.read_text().split("# Write a plugin in a separate package", 1)[1]
    toml_block = section.split("```toml", 1)[1].split("```", 1)[0]
    assert 'myalgo = "my_pkg.plugin"' in toml_block
    code = section.split("```python", 1)[1].split("```", 1)[0]
    module = types.ModuleType("my_pkg.plugin")
    monkeypatch.setitem(sys.modules, module.__name__, module)  # dataclasses look it up
    exec(compile(code, str(page), "exec"), module.__dict__)
    pm, registry = plugins.build(builtin=(), entry_points=False,
                                 extra=[("toy", toy_task), ("myalgo", module)])
    assert registry.provider("algorithm", "sticky_random") == "myalgo"
    out = runner.run(runner.RunSpec.from_sources(
        task="toy_walk", algo="sticky_random", sets=["sticky_random.stickiness=0.5",
                                                     "run.eval_episodes=2"]),
        results=tmp_path, pm=pm, registry=registry)
    assert out.status == "finished"


def test_every_builtin_plugin_loads():
    # A built-in plugin that fails to import is only reported at run time, and its
    # backend's or task's parametrised tests would silently vanish: fail here instead.
    from harness import plugins as plugin_manager

    _, registry = plugin_manager.build(entry_points=False)
    assert {k: v for k, v in registry.errors.items() if not k.endswith(".traceback")} == {}
    assert {"pymunk", "pybullet"} <= set(registry.backends)
    assert {"key_to_door", "collective_transport", "volleyball"} <= set(registry.tasks)
    assert {"random", "heuristic", "ppo", "dne", "dqn"} <= set(registry.algorithms)
