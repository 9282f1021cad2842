"""Resuming a run: one writer per run, and a clean continuation after a hard kill.

The runs here are real processes (the command line with the toy plugins), so a
run can be killed with SIGKILL at a chosen moment and resumed afterwards.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path

import pytest

from harness import run as runner
from harness.errors import UsageError
from leaderboard.store import Store

from procs import _run_dir, _start, _wait_for


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)


def test_resume_of_a_live_run_is_refused_naming_its_pid(tmp_path, toy_plugins, toy_cli, capsys):
    results = tmp_path / "results"
    proc = _start(tmp_path, results, "--task", "toy_walk", "--algo", "toy_learner",
                  "--steps", "1000000", "--set", "toy_learner.step_sleep=0.01",
                  "--set", "run.progress=false")
    try:
        run_dir = _wait_for(proc, lambda: _run_dir(results), "the run started")
        lock = run_dir / "lock"
        _wait_for(proc, lambda: lock.exists() and lock.read_text().strip() == str(proc.pid),
                  "the run held its lock")
        pm, registry = toy_plugins
        with pytest.raises(UsageError, match=f"being written by process {proc.pid}, which is "
                                             "still alive"):
            runner.resume(run_dir.name, results=results, pm=pm, registry=registry)
        assert toy_cli("run", "--resume", run_dir.name, results_dir=results) == 2
        assert f"process {proc.pid}" in capsys.readouterr().err
        assert proc.poll() is None  # refused, and the live run is left alone
    finally:
        _kill(proc)
    # The dead process's lock is stale: the next writer takes it.
    from harness.run.results import one_writer as _one_writer

    with _one_writer(run_dir, run_dir.name):
        assert lock.read_text().strip() == str(os.getpid())


def _rows(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def _stored(results: Path, run_id: str) -> list[tuple[str, int, float]]:
    with Store(results / "leaderboard.sqlite") as store:
        return [(key, step, value) for key in store.metric_keys(run_id)
                for step, value in store.metric_series(run_id, key)]


def test_a_run_killed_after_a_checkpoint_resumes_as_a_clean_continuation(
        tmp_path, toy_plugins, results):
    steps = 1000
    sets = ["run.checkpoint_every=100", "run.eval_episodes=1", "run.progress=false",
            "toy_learner.learn_rate=0.05"]  # p_forward is 1 after 20 agent-steps
    pm, registry = toy_plugins
    clean = runner.run(runner.RunSpec.from_sources(task="toy_walk", algo="toy_learner",
                                                   steps=steps, sets=sets),
                       results=tmp_path / "clean", pm=pm, registry=registry)
    assert clean.status == "finished"

    proc = _start(tmp_path, results, "--task", "toy_walk", "--algo", "toy_learner",
                  "--steps", str(steps), *(a for s in sets for a in ("--set", s)),
                  "--set", "toy_learner.step_sleep=0.005")
    try:
        run_dir = _wait_for(proc, lambda: _run_dir(results), "the run started")
        saved = run_dir / "checkpoints" / "latest" / "toy.json"

        def reported_past_a_checkpoint():
            if not saved.exists():
                return False
            at = json.loads(saved.read_text())["steps_done"]
            return any(r["step"] > at for r in _rows(run_dir)[:-1])  # the last may be torn

        _wait_for(proc, reported_past_a_checkpoint, "a report past a checkpoint")
    finally:
        _kill(proc)
    assert proc.returncode == -signal.SIGKILL
    run_id = run_dir.name
    at = json.loads(saved.read_text())["steps_done"]
    with Store(results / "leaderboard.sqlite") as store:
        record = store.get_run(run_id)
    assert record["status"] == "running"  # nobody recorded the kill
    assert record["steps_done"] >= at > 0  # but the checkpoints were

    # The next command on the store notices that the run's process is gone.
    from harness.cli import main

    assert main(["leaderboard", "--results", str(results)], plugins=toy_plugins) == 0
    with Store(results / "leaderboard.sqlite") as store:
        record = store.get_run(run_id)
    assert record["status"] == "failed" and record["error"].startswith("crashed")
    assert record["steps_done"] >= at  # kept, for the resume

    again = runner.resume(run_id, results=results, pm=pm, registry=registry)
    assert again.status == "finished"
    assert again.record["steps_done"] == clean.record["steps_done"] >= steps
    rows = _rows(run_dir)
    keys = [(r["step"], k) for r in rows for k in r if k != "step"]
    assert len(keys) == len(set(keys))  # no (step, key) twice
    assert [r["step"] for r in rows] == sorted(r["step"] for r in rows)
    assert rows == _rows(clean.run_dir)  # what a run that was never killed reports
    assert _stored(results, run_id) == _stored(tmp_path / "clean", clean.run_id)
    assert "past the checkpoint" in (run_dir / "log.txt").read_text()


def test_dropping_reports_past_a_step_also_drops_a_torn_line(tmp_path):
    from harness.run.results import drop_metrics_after

    path = tmp_path / "metrics.jsonl"
    path.write_text('{"step": 8, "a": 1}\n{"step": 16, "a": 2}\n{"step": 24, "a": 3}\n{"step": 3')
    assert drop_metrics_after(tmp_path, 16) == 2
    assert path.read_text() == '{"step": 8, "a": 1}\n{"step": 16, "a": 2}\n'
    assert drop_metrics_after(tmp_path, 16) == 0
    assert drop_metrics_after(tmp_path / "nothing-here", 0) == 0


# --- a checkpoint that cannot be read: named, and the run's progress kept -------------------

def _break_and_resume(results, run_id, pm, registry, name, expect=None):
    """Corrupt ``name`` in the latest checkpoint, with no previous one to fall back to."""
    import shutil

    with Store(results / "leaderboard.sqlite") as store:
        store.set_status(run_id, "interrupted")
        before = store.get_run(run_id)["steps_done"]
    run_dir = results / "runs" / run_id
    checkpoint = run_dir / "checkpoints" / "latest"
    shutil.rmtree(run_dir / "checkpoints" / "previous")
    (checkpoint / name).write_text('{"steps_done": 12')  # cut short by a full disk, say
    rows = (run_dir / "metrics.jsonl").read_text()
    out = runner.resume(run_id, results=results, pm=pm, registry=registry)
    assert (out.status, out.exit_code) == ("failed", 1)
    assert (expect or f"checkpoint {checkpoint}: {name} is not valid JSON") in out.record["error"]
    assert out.record["steps_done"] == before > 0  # not reset to 0
    assert (run_dir / "metrics.jsonl").read_text() == rows  # nothing dropped either
    return out


def test_a_corrupted_checkpoint_is_named_and_the_run_keeps_its_progress(toy_plugins, results,
                                                                        capsys):
    pm, registry = toy_plugins
    first = runner.run(runner.RunSpec.from_sources(
        task="toy_walk", algo="toy_learner", steps=300,
        sets=["toy_learner.interrupt_at=100", "run.checkpoint_every=40"]),
        results=results, pm=pm, registry=registry)
    assert first.status == "interrupted"
    latest = first.run_dir / "checkpoints" / "latest"
    _break_and_resume(results, first.run_id, pm, registry, "toy.json",
                      expect=f"checkpoint {latest} is corrupted: toy.json has 17 bytes, its "
                             "manifest says")
    assert "there is no previous checkpoint to fall back to" in capsys.readouterr().err

    # Without its manifest (a kill mid-save leaves none), its own load has the word.
    (latest / "manifest.json").unlink()
    out = runner.resume(first.run_id, results=results, pm=pm, registry=registry)
    assert out.status == "failed"
    assert f"checkpoint {latest}: toy.json is not valid JSON" in out.record["error"]


def test_a_corrupted_sb3_state_json_is_named(results):
    from toy_task import tug_plugins

    pm, registry = tug_plugins()
    first = runner.run(runner.RunSpec.from_sources(
        task="toy_walk", algo="ppo", steps=128,
        sets=["run.checkpoint_every=64", "run.n_envs=1", "run.eval_episodes=1",
              "ppo.buffer_size=64", "ppo.batch_size=32", "ppo.hidden_units=8", "ppo.n_epochs=1"]),
        results=results, pm=pm, registry=registry)
    assert first.status == "finished"
    _break_and_resume(results, first.run_id, pm, registry, "state.json")


def test_a_live_run_is_not_reaped(tmp_path):
    """A run whose writer still holds its lock stays 'running'."""
    import fcntl
    import os

    from harness.run.results import reap_crashed

    run_dir = tmp_path / "runs" / "r1"
    run_dir.mkdir(parents=True)
    with Store(tmp_path / "leaderboard.sqlite") as store:
        store.create_run("r1", task="t", algo="a", backend="b", variant="v", seed=0,
                         config={}, run_dir=str(run_dir), steps_budget=10)
        fd = os.open(run_dir / "lock", os.O_RDWR | os.O_CREAT)
        fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            # flock locks are per open file: a second open of the same file conflicts.
            assert reap_crashed(store, tmp_path) == []
            assert store.get_run("r1")["status"] == "running"
        finally:
            os.close(fd)
        assert reap_crashed(store, tmp_path) == ["r1"]
        assert store.get_run("r1")["status"] == "failed"


# --- the last two checkpoints are kept, and verified ------------------------------------------

def _interrupted_toy_run(results, pm, registry):
    first = runner.run(runner.RunSpec.from_sources(
        task="toy_walk", algo="toy_learner", steps=300,
        sets=["toy_learner.interrupt_at=100", "run.checkpoint_every=40", "run.eval_episodes=2"]),
        results=results, pm=pm, registry=registry)
    assert first.status == "interrupted"
    config = first.run_dir / "config.json"  # resumed, it must not interrupt itself again
    config.write_text(config.read_text().replace('"interrupt_at": 100', '"interrupt_at": -1'))
    return first


def _at(checkpoint):
    return json.loads((checkpoint / "toy.json").read_text())["steps_done"]


def test_the_last_two_checkpoints_are_kept_with_manifests(toy_plugins, results):
    from harness.run.results import verify_checkpoint

    pm, registry = toy_plugins
    first = _interrupted_toy_run(results, pm, registry)
    latest = first.run_dir / "checkpoints" / "latest"
    previous = first.run_dir / "checkpoints" / "previous"
    assert 80 <= _at(previous) < _at(latest) == first.record["steps_done"]
    for checkpoint in (latest, previous):
        manifest = json.loads((checkpoint / "manifest.json").read_text())
        assert set(manifest["files"]) == {"toy.json"}
        assert manifest["files"]["toy.json"]["size"] == (checkpoint / "toy.json").stat().st_size
        assert verify_checkpoint(checkpoint) is None


@pytest.mark.parametrize("damage", ["truncate", "flip", "delete", "truncate_no_manifest"])
def test_a_damaged_latest_checkpoint_falls_back_to_the_previous(toy_plugins, results, damage):
    pm, registry = toy_plugins
    first = _interrupted_toy_run(results, pm, registry)
    run_dir = first.run_dir
    latest = run_dir / "checkpoints" / "latest"
    saved = (latest / "toy.json").read_text()
    at = _at(run_dir / "checkpoints" / "previous")
    if damage == "truncate":
        (latest / "toy.json").write_text(saved[:10])
    elif damage == "flip":  # same size, other bytes
        (latest / "toy.json").write_text(saved.replace('"steps_done": 1', '"steps_done": 9'))
    elif damage == "delete":
        (latest / "toy.json").unlink()
    else:  # killed mid-save: no manifest yet, and a file cut short
        (latest / "manifest.json").unlink()
        (latest / "toy.json").write_text(saved[:10])
    out = runner.resume(first.run_id, results=results, pm=pm, registry=registry)
    assert out.status == "finished", out.record["error"]
    assert out.record["steps_done"] >= 300
    log = (run_dir / "log.txt").read_text()
    why = {"truncate": "toy.json has 10 bytes, its manifest says",
           "flip": "toy.json does not match the sha256 of its manifest",
           "delete": "toy.json is missing",
           "truncate_no_manifest": "it has no manifest and checkpoint"}[damage]
    assert f"checkpoint {latest} is not usable ({why}" in log, log
    assert "resuming from the previous checkpoint" in log
    assert f"loaded checkpoint {run_dir / 'checkpoints' / 'previous'} ({at:,} agent-steps)" in log
    assert (run_dir / "checkpoints" / "rejected").is_dir()
    rows = _rows(run_dir)
    assert [r["step"] for r in rows] == sorted(r["step"] for r in rows)
    assert len({r["step"] for r in rows}) == len(rows)  # the steps past `at` trained again


def test_a_latest_checkpoint_without_manifest_that_loads_is_used(toy_plugins, results):
    pm, registry = toy_plugins
    first = _interrupted_toy_run(results, pm, registry)
    latest = first.run_dir / "checkpoints" / "latest"
    (latest / "manifest.json").unlink()
    at = _at(latest)
    out = runner.resume(first.run_id, results=results, pm=pm, registry=registry)
    assert out.status == "finished"
    assert f"loaded checkpoint {latest} ({at:,} agent-steps)" in (
        first.run_dir / "log.txt").read_text()
