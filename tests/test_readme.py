"""The task plugin example of docs/guide/writing-plugins.md (the README's until 2026-12-24) runs as
written, on every backend, with random and ppo."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

from harness import plugins
from harness.config import ConfigError
from harness.run import RunSpec, resolve, run

PAGE = Path(__file__).resolve().parents[1] / "docs" / "guide" / "writing-plugins.md"


def _example_module(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", PAGE.read_text(), re.S)
    (code,) = [b for b in blocks if b.startswith("# my-harness-plugin/my_pkg/gather.py")]
    path = tmp_path / "readme_gather.py"
    path.write_text(code)
    spec = importlib.util.spec_from_file_location("readme_gather", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def gather_plugins(tmp_path):
    return plugins.build(entry_points=False, extra=[("gather", _example_module(tmp_path))])


@pytest.mark.parametrize("backend", ["pymunk", "pybullet"])
def test_the_readme_task_runs_random_on_every_backend(gather_plugins, tmp_path, backend):
    pm, registry = gather_plugins
    out = run(RunSpec.from_sources(task="gather", algo="random", backend=backend,
                                   sets=["task.max_steps=40", "run.eval_episodes=2"]),
              results=tmp_path, pm=pm, registry=registry)
    assert out.status == "finished", (out.run_dir / "log.txt").read_text()[-2000:]
    assert out.evaluation.mean()["length"] <= 40


def test_the_readme_task_trains_with_ppo_and_refuses_bad_options(gather_plugins, tmp_path):
    pm, registry = gather_plugins
    out = run(RunSpec.from_sources(task="gather", algo="ppo", steps=256, sets=[
        "task.max_steps=30", "run.eval_episodes=1", "run.n_envs=1", "run.progress=false",
        "ppo.buffer_size=64", "ppo.batch_size=32", "ppo.hidden_units=16"]),
        results=tmp_path, pm=pm, registry=registry)
    assert out.status == "finished", (out.run_dir / "log.txt").read_text()[-2000:]
    with pytest.raises(ConfigError, match="n_robots must lie in 1..16"):
        resolve(RunSpec.from_sources(task="gather", algo="random", sets=["task.n_robots=0"]),
                registry)
