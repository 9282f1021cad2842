"""The run life cycle on the toy task: resolve, train, checkpoint, interrupt, resume, fail, evaluate."""

from __future__ import annotations

import json
import os
import re
import signal
import types
from pathlib import Path

import pytest

import toy_task
from harness import hookimpl, plugins
from harness import run as runner
from harness.api import RunConfig
from harness.config import ConfigError
from harness.errors import UsageError
from harness.run import RunSpec, resolve
from leaderboard.store import Store


def spec(**kw):
    sets = kw.pop("sets", None)
    return RunSpec.from_sources(sets=sets, **kw)


def run(toy_plugins, results, **kw):
    pm, registry = toy_plugins
    return runner.run(spec(**kw), results=results, pm=pm, registry=registry)


def metric_rows(results, run_id):
    with Store(results / runner.STORE_NAME) as store:
        return [(key, store.metric_series(run_id, key)) for key in store.metric_keys(run_id)]


# --- resolution -----------------------------------------------------------------------------

def test_resolve_fills_defaults(toy_plugins):
    _, registry = toy_plugins
    r = resolve(RunSpec(task="toy_walk", algo="toy_learner"), registry)
    assert (r.backend, r.variant, r.seed, r.steps) == ("toy_flat", "near", 0, 200)
    assert r.run_config == RunConfig() and r.task_config == toy_task.ToyWalkConfig()
    fixed = resolve(RunSpec(task="toy_walk", algo="toy_random", steps=None), registry)
    assert fixed.steps == 0  # a fixed policy has no training budget


@pytest.mark.parametrize("kw, message", [
    (dict(task="nope", algo="toy_random"), "unknown task 'nope'; valid tasks: .*toy_walk"),
    (dict(task="toy_walk", algo="nope"), "unknown algorithm 'nope'; valid algorithms: .*toy_learner"),
    (dict(task="toy_walk", algo="toy_random", backend="nope"),
     "unknown backend 'nope'; valid backends: toy_flat"),
    (dict(task="toy_walk", algo="toy_random", variant="nope"),
     "unknown variant 'nope' of task 'toy_walk'; valid variants: near, far"),
    (dict(task="toy_walk", algo="toy_continuous_only"),
     "handles continuous actions, but task 'toy_walk' has discrete actions"),
    (dict(task="toy_needs_3d", algo="toy_random"), "no registered backend can run task 'toy_needs_3d'"),
    (dict(task="toy_needs_3d", algo="toy_random", backend="toy_flat"),
     "backend 'toy_flat' lacks the feature.* 3d"),
    (dict(algo="toy_random"), "no task given"),
])
def test_resolve_refuses_with_a_sentence(toy_plugins, kw, message):
    with pytest.raises(UsageError, match=message):
        resolve(RunSpec(**kw), toy_plugins[1])


@pytest.mark.parametrize("sets, message", [
    (["ppo.lr=1"], "unknown config section 'ppo'; valid sections for this run: task, backend, "
                   "run, toy_learner"),
    (["task.lenght=3"], r"unknown option task\.lenght \(did you mean 'length'\?\)"),
    (["run.eval_episodes=many"], r"'run\.eval_episodes': 'many' is not a valid int"),
    (["toy_learner.crash_at=soon"], r"'toy_learner\.crash_at': 'soon' is not a valid int"),
])
def test_resolve_bad_options(toy_plugins, sets, message):
    with pytest.raises(ConfigError, match=message):
        resolve(spec(task="toy_walk", algo="toy_learner", sets=sets), toy_plugins[1])


def test_algo_section_alias(toy_plugins):
    r = resolve(spec(task="toy_walk", algo="toy_learner", sets=["algo.learn_rate=0.5"]),
                toy_plugins[1])
    assert r.algo_config.learn_rate == 0.5


def test_toml_file_set_and_flags_layer_in_that_order(toy_plugins, tmp_path):
    path = tmp_path / "exp.toml"
    path.write_text('algo = "toy_learner"\nseed = 3\n'
                    '[run]\ntask = "toy_walk"\nsteps = 40\neval_episodes = 2\n'
                    '[task]\nlength = 6\nmax_steps = 30\n'
                    '[toy_learner]\nlearn_rate = 0.2\n')
    s = RunSpec.from_sources(config_file=path, sets=["task.length=7", "run.seed=4"], seed=5)
    r = resolve(s, toy_plugins[1])
    assert (r.task, r.algo, r.seed, r.steps) == ("toy_walk", "toy_learner", 5, 40)
    assert (r.task_config.length, r.task_config.max_steps) == (7, 30)
    assert r.run_config.eval_episodes == 2 and r.algo_config.learn_rate == 0.2


def test_toml_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("seed = \n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        RunSpec.from_sources(config_file=bad)
    stray = tmp_path / "stray.toml"
    stray.write_text("learning_rate = 1\n")
    with pytest.raises(ConfigError, match="unknown top-level key 'learning_rate'"):
        RunSpec.from_sources(config_file=stray)
    with pytest.raises(UsageError, match="does not exist"):
        RunSpec.from_sources(config_file=tmp_path / "missing.toml")


def test_results_dir_precedence(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(runner.RESULTS_ENV, raising=False)
    assert runner.results_dir() == tmp_path / "results"
    monkeypatch.setenv(runner.RESULTS_ENV, str(tmp_path / "env"))
    assert runner.results_dir() == tmp_path / "env"
    assert runner.results_dir(tmp_path / "flag") == tmp_path / "flag"


# --- the life cycle -------------------------------------------------------------------------

def test_finished_run_records_everything(toy_plugins, results, capsys):
    out = run(toy_plugins, results, task="toy_walk", algo="toy_learner", seed=2,
              sets=["run.eval_episodes=3", "task.length=3"])
    assert (out.status, out.exit_code) == ("finished", 0)
    assert re.fullmatch(r"toy_walk-toy_learner-toy_flat-s2-\d{8}-\d{6}-[0-9a-f]{4}", out.run_id)
    assert out.run_dir == results / "runs" / out.run_id
    assert "finished; success 1, length 3" in capsys.readouterr().out

    config = json.loads((out.run_dir / "config.json").read_text())
    assert {k: config[k] for k in runner.RUN_KEYS} == {
        "task": "toy_walk", "algo": "toy_learner", "backend": "toy_flat", "variant": "near",
        "seed": 2, "steps": 200}
    assert config["harness_version"]
    assert config["sections"]["task"] == {"length": 3, "max_steps": 12, "n_walkers": 2}
    assert config["sections"]["run"]["checkpoint_every"] == RunConfig().checkpoint_every
    assert set(config["sections"]) == {"task", "backend", "run", "toy_learner"}

    with Store(results / runner.STORE_NAME) as store:
        record = store.get_run(out.run_id)
        assert record["status"] == "finished" and record["error"] is None
        assert record["steps_budget"] == 200 and 200 <= record["steps_done"] <= 201
        assert record["config"] == config
        evaluation = store.latest_evaluation(out.run_id)
    # evaluation seeds derived from the run's seed (2): a block of its own, above training's
    first = 2 ** 32 + 2 * 2 ** 20
    assert evaluation["n_episodes"] == 3 and evaluation["seeds"] == [first, first + 1, first + 2]
    assert evaluation["summary"]["mean"]["success"] == 1.0

    saved = json.loads((out.run_dir / "eval.json").read_text())
    assert saved["seeds"] == evaluation["seeds"] and saved["mean"]["length"] == 3.0
    assert (out.run_dir / "final" / "toy.json").exists()
    lines = [json.loads(x) for x in (out.run_dir / "metrics.jsonl").read_text().splitlines()]
    assert lines and all("step" in x and "p_forward" in x for x in lines)
    assert len(dict(metric_rows(results, out.run_id))["p_forward"]) == len(lines)
    log = (out.run_dir / "log.txt").read_text()
    assert "evaluating over 3 episodes" in log


def test_fixed_policy_runs_without_training(toy_plugins, results):
    out = run(toy_plugins, results, task="toy_walk", algo="toy_random",
              sets=["run.eval_episodes=2", "toy_random.forward_bias=1.0"])
    assert out.status == "finished" and out.evaluation.mean()["success"] == 1.0
    assert not (out.run_dir / "checkpoints").exists()
    assert out.record["steps_budget"] == 0


def test_interrupted_run_keeps_its_rows_and_resumes(toy_plugins, results, capsys):
    before = signal.getsignal(signal.SIGINT)
    out = run(toy_plugins, results, task="toy_walk", algo="toy_learner", steps=300,
              sets=["toy_learner.interrupt_at=100", "run.checkpoint_every=40",
                    "run.eval_episodes=2"])
    assert signal.getsignal(signal.SIGINT) is before  # our handler is gone again
    assert (out.status, out.exit_code) == ("interrupted", 130)
    assert 100 <= out.record["steps_done"] < 300
    assert out.evaluation is None
    assert f"resume with: harness run --resume {out.run_id} --results {results}" in \
        capsys.readouterr().err
    checkpoint = json.loads((out.run_dir / "checkpoints/latest/toy.json").read_text())
    assert checkpoint["steps_done"] == out.record["steps_done"]
    rows_before = dict(metric_rows(results, out.run_id))
    assert rows_before["p_forward"]
    lines_before = (out.run_dir / "metrics.jsonl").read_text()

    pm, registry = toy_plugins
    again = runner.resume(out.run_id, results=results, pm=pm, registry=registry)
    assert (again.status, again.exit_code) == ("finished", 0)
    assert again.run_dir == out.run_dir
    assert again.record["steps_done"] == 300 and again.record["error"] is None
    rows_after = dict(metric_rows(results, out.run_id))
    assert rows_after["p_forward"][:len(rows_before["p_forward"])] == rows_before["p_forward"]
    assert rows_after["p_forward"][-1][0] == 300  # continued from the checkpoint to the budget
    assert (out.run_dir / "metrics.jsonl").read_text().startswith(lines_before)
    assert "resuming" in (out.run_dir / "log.txt").read_text()

    with pytest.raises(UsageError, match="already finished"):
        runner.resume(out.run_id, results=results, pm=pm, registry=registry)


def test_resume_unknown_run(toy_plugins, results):
    pm, registry = toy_plugins
    with pytest.raises(UsageError, match="no results store"):
        runner.resume("nope", results=results, pm=pm, registry=registry)
    run(toy_plugins, results, task="toy_walk", algo="toy_random", sets=["run.eval_episodes=1"])
    with pytest.raises(UsageError, match="no run 'nope' in .*latest runs: toy_walk-toy_random"):
        runner.resume("nope", results=results, pm=pm, registry=registry)


def test_crashing_algorithm_is_recorded_failed(toy_plugins, results, capsys):
    out = run(toy_plugins, results, task="toy_walk", algo="toy_learner",
              sets=["toy_learner.crash_at=30"])
    assert (out.status, out.exit_code) == ("failed", 1)
    assert out.record["error"].startswith("RuntimeError: toy crash at step 3")
    assert 0 < out.record["steps_done"] <= 30  # the last progress reported before the crash
    log = (out.run_dir / "log.txt").read_text()
    assert "Traceback" in log and "in _learn" in log
    err = capsys.readouterr().err
    assert "failed: RuntimeError: toy crash" in err and "Traceback" not in err


def test_run_finished_hook_sees_the_record(toy_plugins, results):
    seen = []
    watcher = types.ModuleType("watcher")
    watcher.harness_run_finished = hookimpl(
        lambda run_dir, record: seen.append((run_dir, record["status"])))
    pm, registry = plugins.build(builtin=(), entry_points=False,
                                 extra=[("toy", toy_task), ("watcher", watcher)])
    out = runner.run(spec(task="toy_walk", algo="toy_random", sets=["run.eval_episodes=1"]),
                     results=results, pm=pm, registry=registry)
    assert seen == [(str(out.run_dir), "finished")]


def test_failing_hook_does_not_change_the_outcome(toy_plugins, results):
    broken = types.ModuleType("broken_hook")

    def explode(run_dir, record):
        raise OSError("disk full")

    broken.harness_run_finished = hookimpl(explode)
    pm, registry = plugins.build(builtin=(), entry_points=False,
                                 extra=[("toy", toy_task), ("broken_hook", broken)])
    out = runner.run(spec(task="toy_walk", algo="toy_random", sets=["run.eval_episodes=1"]),
                     results=results, pm=pm, registry=registry)
    assert out.exit_code == 0
    assert "hook failed: OSError: disk full" in (out.run_dir / "log.txt").read_text()


def test_checkpoint_due_every_n_agent_steps(toy_plugins, tmp_path):
    import logging
    import threading

    resolved = resolve(spec(task="toy_walk", algo="toy_learner",
                            sets=["run.checkpoint_every=50"]), toy_plugins[1])
    from harness.run.lifecycle import _Context

    learner = toy_task.ToyLearner(toy_task.ToyLearnerConfig(), resolved.make_env, seed=0)
    learner.steps_done = 60
    store = Store(":memory:")
    store.create_run("x", task="toy_walk", algo="toy_learner", backend="toy_flat", variant="near",
                     seed=0, config={}, run_dir=str(tmp_path), steps_budget=300)
    ctx = _Context(run_id="x", run_dir=tmp_path, resolved=resolved, store=store,
                   logger=logging.getLogger("test"), stop=threading.Event(), algorithm=learner)
    try:
        due = []
        for s in range(60, 260, 2):
            learner.steps_done = s
            if ctx.checkpoint_due(s):
                due.append(s)
                assert store.get_run("x")["steps_done"] == s  # the store follows the checkpoints
    finally:
        ctx.close()
        store.close()
    assert due == [100, 150, 200, 250]


def test_evaluate_is_seeded_and_stoppable(toy_plugins):
    resolved = resolve(spec(task="toy_walk", algo="toy_random"), toy_plugins[1])
    policy = toy_task.ToyRandom(toy_task.ToyRandomConfig(), resolved.make_env, seed=0)
    a = runner.evaluate(policy, resolved.make_env, episodes=3, seed=7)
    b = runner.evaluate(policy.act, resolved.make_env, episodes=3, seed=7)
    assert a.seeds == [7, 8, 9] and a.episodes == b.episodes and a.complete
    assert set(a.mean()) >= {"length", "success", "return_mean"}
    calls = iter(range(1000))
    stopped = runner.evaluate(policy, resolved.make_env, episodes=3, seed=7, in_flight=1,
                              should_stop=lambda: next(calls) >= 15)
    assert not stopped.complete and len(stopped.episodes) == 1
    # All three in flight (12 steps each): stopped before the 12th step, none has finished.
    calls = iter(range(1000))
    stopped = runner.evaluate(policy, resolved.make_env, episodes=3, seed=7,
                              should_stop=lambda: next(calls) >= 11)
    assert not stopped.complete and stopped.episodes == []


def test_evaluate_batched_equals_one_after_another(toy_plugins):
    """Episodes in flight together give each episode's summary, in order, as if played
    alone, whether all fit at once or copies are reused for later episodes."""
    resolved = resolve(spec(task="toy_walk", algo="toy_random"), toy_plugins[1])
    policy = toy_task.ToyRandom(toy_task.ToyRandomConfig(forward_bias=0.3), resolved.make_env, seed=0)
    alone = runner.evaluate(policy, resolved.make_env, episodes=7, seed=3, in_flight=1)
    for k in (2, 7, 64):
        batched = runner.evaluate(policy, resolved.make_env, episodes=7, seed=3, in_flight=k)
        assert batched.seeds == alone.seeds == list(range(3, 10))
        assert batched.episodes == alone.episodes
    with pytest.raises(ValueError, match="in_flight"):
        runner.evaluate(policy, resolved.make_env, episodes=1, seed=0, in_flight=0)


def test_evaluate_honours_an_act_overridden_below_act_batch(toy_plugins):
    """A subclass that changes ``act`` but inherits a batched ``act_batch`` is played
    through its own ``act``."""
    resolved = resolve(spec(task="toy_walk", algo="toy_random"), toy_plugins[1])

    class Batched(toy_task.ToyRandom):
        def act_batch(self, envs, observations):
            return [{a: 0 for a in env.agents} for env in envs]

    class Overrides(Batched):
        calls = 0

        def act(self, env, observations):
            Overrides.calls += 1
            return super().act(env, observations)

    args = (toy_task.ToyRandomConfig(), resolved.make_env, 0)
    runner.evaluate(Overrides(*args), resolved.make_env, episodes=2, seed=0)
    assert Overrides.calls > 0
    assert runner.evaluation._batch_is_current(Batched(*args))


# --- end to end on the real task, once it exists -----------------------------------------------

def _real_registry(*needed):
    try:
        import tasks.key_to_door  # noqa: F401
    except ImportError as exc:
        pytest.skip(f"tasks.key_to_door is not importable yet: {exc}")
    pm, registry = plugins.build(entry_points=False)
    missing = [n for n in needed if n not in registry.algorithms]
    if missing:
        pytest.skip(f"algorithm(s) {', '.join(missing)} not registered yet: "
                    f"{registry.plugin_errors()}")
    return pm, registry


@pytest.mark.parametrize("algo", ["random", "heuristic"])
def test_key_to_door_fixed_policy_end_to_end(results, algo):
    pm, registry = _real_registry(algo)
    out = runner.run(spec(task="key_to_door", algo=algo, sets=[
        "task.max_steps=60", "run.eval_episodes=2"]), results=results, pm=pm, registry=registry)
    assert out.status == "finished" and out.record["backend"] == "pymunk"
    assert out.record["variant"] == "full"
    assert out.evaluation.mean()["length"] <= 60


def test_key_to_door_ppo_end_to_end(results):
    pm, registry = _real_registry("ppo")
    out = runner.run(spec(task="key_to_door", algo="ppo", variant="door_opening", steps=600,
                          sets=["task.reward=opendoor", "task.max_steps=40",
                                "run.eval_episodes=1", "run.n_envs=1", "ppo.buffer_size=288",
                                "ppo.batch_size=96", "ppo.hidden_units=32", "ppo.n_epochs=1"]),
                     results=results, pm=pm, registry=registry)
    assert out.status == "finished", out.record.get("error")
    assert out.record["steps_done"] >= 600
    assert (Path(out.run_dir) / "final").is_dir()


def test_thread_policy_sets_torch_and_child_processes_threads(toy_plugins, results, monkeypatch):
    import torch

    from harness.run.lifecycle import apply_threads, usable_cores

    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        monkeypatch.setenv(name, "1")  # restored after the test
    assert apply_threads(0, 1) == max(1, usable_cores() // 2)
    assert apply_threads(0, 64) == 1 and torch.get_num_threads() == 1
    pm, registry = toy_plugins
    out = runner.run(spec(task="toy_walk", algo="toy_learner", steps=20,
                          sets=["run.threads=3", "run.eval_episodes=1"]),
                     results=results, pm=pm, registry=registry)
    assert out.exit_code == 0
    assert torch.get_num_threads() == 3 and os.environ["OMP_NUM_THREADS"] == "3"
    with pytest.raises(ConfigError, match="run.threads"):
        resolve(spec(task="toy_walk", algo="toy_learner", sets=["run.threads=-1"]), registry)
