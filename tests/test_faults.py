"""Fault injection: a signal in the middle of an evaluation, and many runs writing one store.

The runs are real processes (the command line with the toy plugins, as in
test_resume.py), so the faults are the ones a user's machine produces.
"""

from __future__ import annotations

import json
import signal
import sqlite3
import time
from pathlib import Path

from procs import _run_dir, _start, _wait_for
from leaderboard.store import Store


def _store(results: Path) -> Store:
    return Store(results / "leaderboard.sqlite")


def test_sigterm_during_the_evaluation_interrupts_and_a_resume_evaluates(tmp_path):
    results = tmp_path / "results"
    # 100 agent-steps of training take a moment; then 30 episodes of 4 steps at 20 ms an act.
    sets = ["run.eval_episodes=30", "run.progress=false", "run.checkpoint_every=50",
            "toy_learner.learn_rate=0.05", "toy_learner.act_sleep=0.02"]
    proc = _start(tmp_path, results, "--task", "toy_walk", "--algo", "toy_learner",
                  "--steps", "100", *(a for s in sets for a in ("--set", s)))
    try:
        run_dir = _wait_for(proc, lambda: _run_dir(results), "the run started")
        log = run_dir / "log.txt"
        _wait_for(proc, lambda: log.exists() and "evaluating over 30" in log.read_text(),
                  "the evaluation started")
        time.sleep(0.2)  # well inside it: it takes 2.4 s
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert "SIGTERM: stopping soon" in err and "resume with: harness run --resume" in err
    run_id = run_dir.name
    with _store(results) as store:
        record = store.get_run(run_id)
        assert record["status"] == "interrupted"
        assert record["steps_done"] >= 100
        assert store.conn.execute("SELECT count(*) FROM evaluations WHERE run_id = ?",
                                  (run_id,)).fetchone()[0] == 0
    assert not (run_dir / "eval.json").exists()
    assert (run_dir / "checkpoints" / "latest" / "toy.json").exists()

    proc = _start(tmp_path, results, "--resume", run_id)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert f"{run_id}: finished" in out
    with _store(results) as store:
        record = store.get_run(run_id)
        assert record["status"] == "finished"
        assert store.conn.execute("SELECT count(*) FROM evaluations WHERE run_id = ?",
                                  (run_id,)).fetchone()[0] == 1
    assert len(json.loads((run_dir / "eval.json").read_text())["episodes"]) == 30


def test_sixteen_concurrent_runs_into_one_store_lose_nothing(tmp_path):
    """16 processes at once: every run finished, every metric row and evaluation episode
    stored, and no writer ever saw "database is locked"."""
    results = tmp_path / "results"
    episodes = 8
    procs = []
    for i in range(16):
        # Half are fixed policies (evaluation rows only), half learn (metric rows too).
        algo = ("--algo", "toy_random") if i % 2 == 0 else ("--algo", "toy_learner",
                                                             "--steps", "200")
        procs.append(_start(tmp_path, results, "--task", "toy_walk", *algo, "--seed", str(i),
                            "--set", f"run.eval_episodes={episodes}",
                            "--set", "run.progress=false", "--set", "run.checkpoint_every=40"))
    outcomes = []
    for proc in procs:
        out, err = proc.communicate(timeout=120)
        outcomes.append((proc.returncode, out, err))
    for code, out, err in outcomes:
        assert code == 0 and ": finished;" in out, err
        assert "locked" not in err.lower() and "busy" not in err.lower(), err
    with _store(results) as store:
        runs = store.runs()
        assert len(runs) == 16
        assert {r["status"] for r in runs} == {"finished"}
        for record in runs:
            run_id, run_dir = record["run_id"], Path(record["run_dir"])
            assert "locked" not in (run_dir / "log.txt").read_text().lower()
            reported = [json.loads(line) for line in
                        (run_dir / "metrics.jsonl").read_text().splitlines()]
            expected = sorted((k, r["step"]) for r in reported for k in r if k != "step")
            stored = sorted((k, step) for k in store.metric_keys(run_id)
                            for step, _ in store.metric_series(run_id, k))
            assert stored == expected
            if record["algo"] == "toy_learner":
                assert expected  # the learner reported
            evals = store.conn.execute(
                "SELECT eval_id FROM evaluations WHERE run_id = ?", (run_id,)).fetchall()
            assert len(evals) == 1
            n = store.conn.execute("SELECT count(DISTINCT episode) FROM eval_episodes "
                                   "WHERE eval_id = ?", (evals[0][0],)).fetchone()[0]
            assert n == episodes == len(json.loads((run_dir / "eval.json").read_text())
                                        ["episodes"])
    with sqlite3.connect(results / "leaderboard.sqlite") as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
