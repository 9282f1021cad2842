"""gail.expert=auto imitates the reference PPO-dense policy of the task's setting where
reference/ holds one (no expert stage then), and trains the expert stage where it does not."""

from __future__ import annotations

import sys

import toy_task
from harness import plugins
from harness import run as runner
from harness.run.archive import archive_run

TINY = ["ppo.buffer_size=128", "ppo.batch_size=64", "ppo.n_epochs=1", "ppo.hidden_units=16",
        "run.eval_episodes=1", "run.progress=false", "run.rating_games=0"]


def _registry():
    return plugins.build(builtin=("plugins.random_policy", "plugins.heuristic", "plugins.ppo",
                                  "plugins.ppo_gail"), entry_points=False,
                         extra=[("toy", sys.modules["toy_task"]), ("toy_tug", toy_task.TugPlugin)])


def _gail(registry, *sets):
    spec = runner.RunSpec.from_sources(task="toy_tug", algo="ppo_gail", steps=256,
                                       sets=[*TINY, *sets])
    resolved = runner.resolve(spec, registry)
    return resolved.algo_cls(resolved.algo_config, resolved.make_env, resolved.seed)


def test_auto_takes_the_reference_expert_of_the_setting(tmp_path, monkeypatch, results):
    pm, registry = _registry()
    reference = tmp_path / "reference"
    monkeypatch.setenv("HARNESS_REFERENCE", str(reference))
    assert _gail(registry).planned_stages() == [("expert", "ppo", 100_000)]
    assert _gail(registry)._reference_expert() is None

    dense = runner.run(runner.RunSpec.from_sources(task="toy_tug", algo="ppo", steps=256,
                                                   sets=[*TINY, "task.reward=dense"]),
                       results=results, pm=pm, registry=registry)
    assert dense.status == "finished"
    archive_run(dense.run_id, out=reference / "tug-dense", results=results)
    gail = _gail(registry)
    assert gail._reference_expert() == "ref:tug-dense"
    assert gail.planned_stages() == []  # nothing to train first
    # another setting (a shorter ground) has no reference expert
    assert _gail(registry, "task.half=2")._reference_expert() is None
    # an expert named explicitly, or demonstrations given, plan no stage either
    assert _gail(registry, "gail.expert=heuristic").planned_stages() == []


def test_a_sim1_expert_records_sim2_demonstrations_on_the_observation_it_knows(tmp_path,
                                                                              monkeypatch):
    """The reference PPO-dense expert has no IR sensors; gail.expert=auto on task.n_rays=6
    takes it, and its demonstrations hold the learner's whole observation (11 + 6 x 6
    values) while it acts on the first 11."""
    from harness.run.demonstrations import record_demos

    from pathlib import Path

    _, registry = plugins.get()
    expert = "ref:volleyball-point-pymunk-ppo-dense-t43-s0"
    # the repository's entry alone (conftest keeps reference/ out of the tests)
    (tmp_path / "ref").mkdir()
    (tmp_path / "ref" / expert[4:]).symlink_to(Path(__file__).parents[1] / "reference" / expert[4:])
    monkeypatch.setenv("HARNESS_REFERENCE", str(tmp_path / "ref"))
    spec = runner.RunSpec.from_sources(task="volleyball", algo="ppo_gail", steps=256,
                                       sets=["task.n_rays=6", "run.progress=false"])
    resolved = runner.resolve(spec, registry)
    gail = resolved.algo_cls(resolved.algo_config, resolved.make_env, resolved.seed)
    assert gail._reference_expert() == expert and gail.planned_stages() == []
    lines = []
    demos = record_demos(expert, episodes=1, sections={"task": {"n_rays": 6, "max_steps": 40}},
                         out=tmp_path / "d.npz", results=tmp_path / "r", registry=registry,
                         log=lines.append)
    assert demos.obs.shape[1] == 11 + 36 and len(demos) >= 4
    assert demos.meta["expert_observation_prefix"] == 11
    assert any("acts on the first 11 values" in line for line in lines)
    assert not (demos.obs[:, 11:] == 1).all()   # the rays saw something


def test_an_expert_is_refused_observations_changed_by_other_options():
    """record_demos' view: only the task's appended_observation_options may change the
    expert's observation space (and only by appending); anything else is a usage error."""
    import dataclasses

    import numpy as np
    import pytest
    from gymnasium import spaces

    from harness.errors import UsageError
    from harness.run.matches import prefix_view

    @dataclasses.dataclass
    class Cfg:
        rays: int = 0
        width: int = 3

    class Env:
        """3 base values, then 2 per ray, each holding its ray count (as a fan laid out anew)."""
        possible_agents = ["a"]

        def __init__(self, n):
            self.n = n

        def observation_space(self, agent):
            return spaces.Box(-1, 1, (self.n,))

        def action_space(self, agent):
            return spaces.Discrete(3)

        def _obs(self):
            return {"a": np.r_[np.zeros(3), np.full(self.n - 3, (self.n - 3) / 2)]}

        def reset(self, seed=None):
            return self._obs(), {}

        def step(self, actions):
            return self._obs(), {}, {}, {}, {}

        def close(self):
            pass

    class Task:
        appended_observation_options = ("rays",)

    class Resolved:
        task_cls = Task

        def __init__(self, cfg, n):
            self.task_config, self.make_env = cfg, lambda seed=0: Env(n)

    class Policy:
        def act(self, env, observations):
            return {k: int(len(o)) for k, o in observations.items()}

    trained = Resolved(Cfg(), 3)
    same = Policy()
    assert prefix_view(same, trained, Resolved(Cfg(), 3), "x") == same.act   # nothing changed
    view = prefix_view(Policy(), trained, Resolved(Cfg(rays=2), 5), "x")
    assert view.prefix == 3 and view(None, {"a": np.zeros(5)}) == {"a": 3}
    with pytest.raises(UsageError, match="only options that append"):
        prefix_view(Policy(), trained, Resolved(Cfg(width=5), 5), "x")
    # a policy with some of the appended part reads other values there: refused
    with pytest.raises(UsageError, match="not the ones it was trained on"):
        prefix_view(Policy(), Resolved(Cfg(rays=1), 5), Resolved(Cfg(rays=2), 7), "x")


def test_volleyball_runs_with_different_ir_fans_never_read_each_other():
    """On the real task: a policy without rays reads the 11 base values of a 6-ray
    observation; one with 6 rays cannot read a 20-ray observation (its rays 1-5 point
    elsewhere), though 53 values are a prefix of 151 in length."""
    import pytest

    from harness.errors import UsageError
    from harness.run.matches import prefix_view

    pm, registry = plugins.get()

    def resolved(rays):
        return runner.resolve(runner.RunSpec.from_sources(
            task="volleyball", algo="random", sets=[f"task.n_rays={rays}"]), registry)

    class Policy:
        def act(self, env, observations):
            return {}

    assert prefix_view(Policy(), resolved(0), resolved(6), "sim1").prefix == 11
    with pytest.raises(UsageError, match="not the ones it was trained on"):
        prefix_view(Policy(), resolved(6), resolved(20), "ir6")


def test_a_run_with_ir_sensors_plays_the_sim1_expert_which_acts_on_the_base_values(
        tmp_path, monkeypatch, results):
    """A match between players whose observations differ only in what the task appends (a
    Sim. 2 run with 6 IR rays against Sim. 1's PPO-dense reference, none): it is played on
    the task of the one that sees more, in either order of players."""
    from pathlib import Path

    from harness.run.matches import match

    pm, registry = plugins.get()
    expert = "ref:volleyball-point-pymunk-ppo-dense-t43-s0"
    (tmp_path / "ref").mkdir()
    (tmp_path / "ref" / expert[4:]).symlink_to(Path(__file__).parents[1] / "reference" / expert[4:])
    monkeypatch.setenv("HARNESS_REFERENCE", str(tmp_path / "ref"))
    ir6 = runner.run(runner.RunSpec.from_sources(
        task="volleyball", algo="ppo", steps=256,
        sets=[*TINY, "task.n_rays=6", "run.n_envs=1", "ppo.selfplay_save_steps=100",
              "ppo.selfplay_swap_steps=50"]), results=results, pm=pm, registry=registry)
    assert ir6.status == "finished"
    for a, b in ((ir6.run_id, expert), (expert, ir6.run_id)):
        out = match(a, b, games=2, seed=7, results=results, registry=registry)
        assert len(out.games) == 2 and all(g["length"] > 0 for g in out.games)


def test_a_finished_runs_archive_leaves_out_what_only_training_reads_and_still_plays(
        tmp_path, monkeypatch, results):
    """ppo_gail declares its self-play pool, discriminator and recorded demonstrations
    training-only (Algorithm.training_only): a finished run's archive leaves them out, says
    why, and its policy still plays from reference/; prune_archive drops the same files from
    an archive written without the registry (which keeps everything)."""
    import json

    from harness.run.archive import load_archive, prune_archive

    pm, registry = _registry()
    reference = tmp_path / "reference"
    monkeypatch.setenv("HARNESS_REFERENCE", str(reference))
    done = runner.run(runner.RunSpec.from_sources(
        task="toy_tug", algo="ppo_gail", steps=256,
        sets=[*TINY, "gail.expert=heuristic", "gail.demo_episodes=1",
              "ppo.selfplay_save_steps=64"]), results=results, pm=pm, registry=registry)
    assert done.status == "finished"
    only = {"final/selfplay_snapshots.pt", "final/selfplay.json", "final/gail.pt", "demos.npz"}
    assert all((done.run_dir / f).is_file() for f in only)  # the run directory keeps them

    pruned = archive_run(done.run_id, out=reference / "tug-gail", results=results,
                         registry=registry)
    left = json.loads((pruned / "archive.json").read_text())["runs"]["left_out"]
    assert only <= set(left) and all(left[f].startswith("only training reads it") for f in only)
    assert not any((pruned / "run" / f).exists() for f in only)
    assert (pruned / "run" / "final" / "model.zip").is_file()
    played = runner.match("ref:tug-gail", "random", games=2, results=results,
                          registry=registry)
    assert len(played.games) == 2 and played.complete

    kept = archive_run(done.run_id, out=tmp_path / "kept", results=results)  # no registry
    assert all((kept / "run" / f).is_file() for f in only)
    assert sorted(prune_archive(kept, registry)) == sorted(f"run/{f}" for f in only)
    assert load_archive(kept).info["runs"]["left_out"] == left  # verifies, says the same
    assert {p.relative_to(kept).as_posix() for p in kept.rglob("*") if p.is_file()} - \
        {"archive.json", "manifest.json", "provenance.json"} == \
        {p.relative_to(pruned).as_posix() for p in pruned.rglob("*") if p.is_file()} - \
        {"archive.json", "manifest.json", "provenance.json"}
    assert prune_archive(kept, registry) == []  # nothing more to drop
