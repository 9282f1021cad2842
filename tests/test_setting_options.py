"""A task declares the options that make a leaderboard setting of their own
(``Task.setting_options``; the reward unless it says otherwise): its runs record them, and
the leaderboard ranks runs that differ in one apart, naming the values in the reward
column, where other options split a ranking only where they differ."""

from __future__ import annotations

import json

import toy_task
from harness import plugins
from harness import run as runner
from harness.cli import main
from harness.hookspecs import hookimpl


class _Sized:
    @staticmethod
    @hookimpl
    def harness_register(registry):
        from harness.api import NoPhysics

        registry.add_task(type("SizedGoal", (toy_task.GoToGoal,), {
            "name": "sized_goal", "own_backend": NoPhysics, "setting_options": ("size",)}))


def test_declared_setting_options_make_settings_of_their_own(tmp_path, capsys):
    pm, registry = plugins.build(builtin=("plugins.random_policy",), entry_points=False,
                                 extra=[("toy", toy_task), ("sized", _Sized)])
    done = {}
    for size in (3, 5):
        done[size] = runner.run(runner.RunSpec.from_sources(
            task="sized_goal", algo="random", sets=["run.eval_episodes=2", "run.progress=false",
                                                    f"task.size={size}"]),
            results=tmp_path, pm=pm, registry=registry)
        assert done[size].status == "finished"
    config = json.loads((done[3].run_dir / "config.json").read_text())
    assert config["setting_options"] == ["size"]
    capsys.readouterr()
    assert main(["leaderboard", "--task", "sized_goal", "--format", "json", "--no-reference",
                 "--results", str(tmp_path)], plugins=(pm, registry)) == 0
    rows = [r for r in json.loads(capsys.readouterr().out) if r.get("kind") == "ranked"]
    assert sorted(r["reward"] for r in rows) == ["size=3", "size=5"]
    assert all(r["options"] == "" for r in rows)  # not a varying option: a setting of its own


def test_a_task_keeping_the_default_records_nothing_new(tmp_path, toy_plugins):
    pm, registry = toy_plugins
    done = runner.run(runner.RunSpec.from_sources(task="toy_walk", algo="toy_random",
                                                  sets=["run.eval_episodes=1",
                                                        "run.progress=false"]),
                      results=tmp_path, pm=pm, registry=registry)
    assert "setting_options" not in json.loads((done.run_dir / "config.json").read_text())
