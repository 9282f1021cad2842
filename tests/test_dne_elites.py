"""``benchmarks/investigations/dne_elites.py`` replays a DNE run's populations from its seed and
``individuals.jsonl`` and plays the elites on fixed layouts
(docs/notes/2026-12-collective-transport.md, "DNE's elites on fixed layouts")."""

import json

import numpy as np
import pytest

from benchmarks.investigations import dne_elites
from harness import run as runner
from harness.plugins import build as build_plugins
from plugins.dne import saved_population

PLUGINS = ("plugins.backends.pymunk_backend", "tasks.key_to_door", "plugins.dne")


def _run(tmp_path, generations=3):
    pm, registry = build_plugins(builtin=PLUGINS, entry_points=False)
    spec = runner.RunSpec(task="key_to_door", algo="dne", steps=10 ** 6, seed=4, sections={
        "task": {"max_steps": 12, "n_robots": 4},
        "dne": {"population_size": 4, "hidden_units": 16, "workers": 1, "progress": False,
                "max_generations": generations},
        "run": {"eval_episodes": 1, "progress": False}})
    result = runner.run(spec, results=tmp_path, pm=pm, registry=registry)
    assert result.exit_code == 0
    return result.run_dir, runner.resolve(spec, registry)


def test_replay_reproduces_every_generation_and_the_elites_fitness(tmp_path, monkeypatch, capsys):
    run_dir, resolved = _run(tmp_path)
    elites, lines = dne_elites.replay(run_dir, resolved)
    assert sorted(elites) == [1, 2, 3] and [x["generation"] for x in lines] == [1, 2, 3]
    final, fitness, _ = saved_population(run_dir / "final", resolved.make_env(0), resolved.algo_config)
    assert np.array_equal(elites[3], final[int(np.argmax(fitness))])
    assert np.array_equal(final[0], elites[2])   # generation 2's elite, carried over unchanged

    monkeypatch.setattr(dne_elites.plugins, "get", lambda: build_plugins(builtin=PLUGINS, entry_points=False))
    cache = tmp_path / "fixed.jsonl"
    assert dne_elites.main([str(run_dir), "--every", "2", "--seeds", "7", "8", "--check",
                            "--metric", "length", "--cache", str(cache)]) == 0
    rows = [json.loads(x) for x in cache.read_text().splitlines()]
    assert sorted((r["generation"], r["seed"]) for r in rows) == [(1, 7), (1, 8), (3, 7), (3, 8)]
    out = capsys.readouterr().out
    assert "| 1 |" in out and "| 3 |" in out and "paired difference" in out
    # a second call plays nothing new
    assert dne_elites.main([str(run_dir), "--every", "2", "--seeds", "7", "8", "--metric", "length",
                            "--cache", str(cache)]) == 0
    assert len(cache.read_text().splitlines()) == 4


def test_a_record_that_does_not_match_the_checkpoint_is_refused(tmp_path):
    run_dir, resolved = _run(tmp_path, generations=2)
    path = run_dir / "individuals.jsonl"
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    lines[0]["fitness"][-1] = max(lines[0]["fitness"]) + 100.0   # another elite in generation 1
    path.write_text("".join(json.dumps(x) + "\n" for x in lines))
    with pytest.raises(SystemExit, match="does not reproduce"):
        dne_elites.replay(run_dir, resolved)


def test_replay_follows_the_reevaluated_elite(tmp_path):
    pm, registry = build_plugins(builtin=PLUGINS, entry_points=False)
    spec = runner.RunSpec(task="key_to_door", algo="dne", steps=10 ** 6, seed=1, sections={
        "task": {"max_steps": 30, "n_robots": 4},
        "dne": {"population_size": 4, "hidden_units": 16, "workers": 1, "progress": False,
                "max_generations": 3, "elite_candidates": 2, "elite_episodes": 2},
        "run": {"eval_episodes": 1, "progress": False}})
    result = runner.run(spec, results=tmp_path, pm=pm, registry=registry)
    assert result.exit_code == 0
    elites, _ = dne_elites.replay(result.run_dir, runner.resolve(spec, registry))  # checked to the bit
    lines = [json.loads(x) for x in (result.run_dir / "individuals.jsonl").read_text().splitlines()]
    resolved = runner.resolve(spec, registry)
    final, _, _ = saved_population(result.run_dir / "final", resolved.make_env(0), resolved.algo_config)
    np.testing.assert_array_equal(elites[3], final[lines[-1]["elite"]["chosen"]])
    np.testing.assert_array_equal(final[0], elites[2])
