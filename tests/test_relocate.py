"""A results directory is self-contained: the store keeps every path relative to it, so a
copy (or a moved or renamed directory) resumes, reads and writes only itself."""

from __future__ import annotations

import hashlib
import shutil
import signal
import sqlite3

from harness import run as runner
from leaderboard.store import Store

from procs import _run_dir, _start, _wait_for


def _hashes(root) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_the_store_keeps_run_dirs_relative_to_the_results_directory(tmp_path):
    root = tmp_path / "results"
    with Store(root / "leaderboard.sqlite") as store:
        store.create_run("r1", task="t", algo="a", backend="b", variant="v", seed=0, config={},
                         run_dir=root / "runs" / "r1", steps_budget=10)
        store.create_run("r2", task="t", algo="a", backend="b", variant="v", seed=0, config={},
                         run_dir=tmp_path / "elsewhere" / "r2", steps_budget=10)
    raw = dict(sqlite3.connect(root / "leaderboard.sqlite").execute(
        "SELECT run_id, run_dir FROM runs").fetchall())
    assert raw == {"r1": "runs/r1", "r2": str((tmp_path / "elsewhere" / "r2").resolve())}
    moved = tmp_path / "moved"
    root.rename(moved)
    with Store(moved / "leaderboard.sqlite") as store:
        assert store.get_run("r1")["run_dir"] == str(moved.resolve() / "runs" / "r1")


def test_a_store_of_absolute_paths_reads_the_copys_own_run_dirs(tmp_path):
    """A store written before paths were relative: a copy's own run directory wins."""
    root = tmp_path / "results"
    (root / "runs" / "r1").mkdir(parents=True)
    with Store(root / "leaderboard.sqlite") as store:
        store.create_run("r1", task="t", algo="a", backend="b", variant="v", seed=0, config={},
                         run_dir=None, steps_budget=10)
    with sqlite3.connect(root / "leaderboard.sqlite") as conn:
        conn.execute("UPDATE runs SET run_dir = ?", (str(root.resolve() / "runs" / "r1"),))
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    with Store(copy / "leaderboard.sqlite") as store:
        assert store.get_run("r1")["run_dir"] == str(copy.resolve() / "runs" / "r1")


def test_resuming_in_a_copy_touches_only_the_copy(tmp_path, toy_plugins):
    """``cp -a R R2; harness run --resume ID --results R2``: R unchanged, R2 finished."""
    results, copy = tmp_path / "R", tmp_path / "R2"
    proc = _start(tmp_path, results, "--task", "toy_walk", "--algo", "toy_learner",
                  "--steps", "1500", "--set", "run.checkpoint_every=50",
                  "--set", "toy_learner.step_sleep=0.002", "--set", "run.eval_episodes=1",
                  "--set", "run.progress=false")
    run_dir = _wait_for(proc, lambda: _run_dir(results), "the run started")
    _wait_for(proc, lambda: (run_dir / "checkpoints" / "latest").is_dir(), "a checkpoint")
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    assert proc.returncode == 130
    shutil.copytree(results, copy, symlinks=True)
    before = _hashes(results)

    pm, registry = toy_plugins
    result = runner.resume(run_dir.name, results=copy, pm=pm, registry=registry)
    assert result.status == "finished", result.record.get("error")
    assert _hashes(results) == before
    with Store(copy / "leaderboard.sqlite") as store:
        record = store.get_run(run_dir.name)
    assert record["status"] == "finished"
    assert record["run_dir"] == str(copy.resolve() / "runs" / run_dir.name)
    assert (copy / "runs" / run_dir.name / "eval.json").is_file()
    assert not (results / "runs" / run_dir.name / "eval.json").exists()
    with Store(results / "leaderboard.sqlite") as store:
        assert store.get_run(run_dir.name)["status"] == "interrupted"
