"""Everything on Ray, on one local instance of 2 CPUs for the whole module: a suite run
twice (the second trains nothing new), a killed Ray worker's run resumed by the next
sweep, DNE evaluating its population as Ray tasks (the same fitnesses and elite as local
processes), also from inside a Ray task while every CPU is taken (no deadlock).

Ray is the optional extra ``ray``; scripts/setup.sh installs it for CI, and without it
(no network) this module skips, saying why."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import toy_task
from harness.experiments.sweep import sweep
from leaderboard.store import Store

ray = pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'harness-marl[ray]' "
                                        "(scripts/setup.sh installs it when it can)")

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    """One local Ray instance for the module; its workers import the toy plugins, so
    they must find tests/ and this checkout."""
    if ray.is_initialized():
        ray.shutdown()
    path = os.pathsep.join([str(TESTS), str(REPO)])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": path, "OMP_NUM_THREADS": "1"}})
    yield
    ray.shutdown()


def _write(tmp_path: Path, text: str) -> Path:
    from test_sweep import _write as write

    return write(tmp_path, text)


def _runs(results: Path) -> list[dict]:
    with Store(results / "leaderboard.sqlite") as store:
        return store.runs()


def test_a_suite_run_twice_on_ray_trains_nothing_new(tmp_path):
    from test_sweep import TINY, _metric_rows

    suite, results = _write(tmp_path, TINY), tmp_path / "results"
    first = sweep(suite, workers=2, results=results, ray=True,
                  plugins_factory=toy_task.toy_plugins, progress_every=0.5)
    assert first.exit_code == 0 and first.counts["finished"] == first.counts["started"] == 4
    runs = _runs(results)
    assert {r["status"] for r in runs} == {"finished"} and len(runs) == 4
    rows = _metric_rows(results)
    again = sweep(suite, workers=2, results=results, ray=True,
                  plugins_factory=toy_task.toy_plugins)
    assert again.exit_code == 0
    assert (again.counts["skipped"], again.counts["started"], again.counts["resumed"]) == (4, 0, 0)
    assert again.runs == first.runs
    assert [r["run_id"] for r in _runs(results)] == [r["run_id"] for r in runs]
    assert _metric_rows(results) == rows  # nothing trained, nothing reported
    assert ray.is_initialized()  # the sweep used the running instance and left it running


def test_a_killed_ray_worker_leaves_a_run_that_the_next_sweep_finishes(tmp_path, capsys):
    from test_sweep import KILLED

    suite, results = _write(tmp_path, KILLED), tmp_path / "results"
    killed: dict = {}

    def kill_when_checkpointed():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            for saved in results.glob("runs/*/checkpoints/latest/toy.json"):
                run_dir = saved.parents[2]
                pid = int((run_dir / "lock").read_text())
                config = (run_dir / "config.json").read_text()
                if '"step_sleep": 0.005' in config:
                    killed.update(run_dir=run_dir, pid=pid)
                    os.kill(pid, signal.SIGKILL)
                    return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_when_checkpointed, daemon=True)
    killer.start()
    first = sweep(suite, workers=2, results=results, ray=True,
                  plugins_factory=toy_task.toy_plugins, progress_every=0.5)
    killer.join(timeout=5)
    assert killed, "the slow run never wrote a checkpoint"
    assert killed["pid"] != os.getpid()  # a Ray worker, not the sweep
    assert first.exit_code == 1  # a run failed, the sweep went on
    err = capsys.readouterr().err
    assert "slow/s0 failed: crashed" in err
    runs = {r["run_id"]: r for r in _runs(results)}
    victim = runs[killed["run_dir"].name]
    assert victim["status"] == "failed" and victim["error"].startswith("crashed")
    assert 0 < victim["steps_done"] < 1500
    assert [r["status"] for r in runs.values()].count("finished") == 1

    again = sweep(suite, workers=2, results=results, ray=True,
                  plugins_factory=toy_task.toy_plugins)
    assert again.exit_code == 0
    assert (again.counts["skipped"], again.counts["resumed"], again.counts["started"]) == (1, 1, 0)
    after = {r["run_id"]: r for r in _runs(results)}
    assert set(after) == set(runs)  # resumed in place, no new run
    assert after[victim["run_id"]]["status"] == "finished"
    assert after[victim["run_id"]]["steps_done"] >= 1500
    assert "resuming" in (killed["run_dir"] / "log.txt").read_text()


# --- DNE on Ray ---------------------------------------------------------------------------

DNE = dict(hidden_units=16, conv_channels=8, population_size=4, progress=False,
           max_generations=2, sigma=0.1)


def _train(executor: str, run_dir: str, workers: int = 1) -> dict:
    from plugins.dne import Config, DNEAlgorithm

    algo = DNEAlgorithm(Config(**DNE, executor=executor, workers=workers), toy_task.make_env,
                        seed=3)
    ctx = toy_task.FakeContext(run_dir, total_steps=10 ** 9)
    algo.learn(ctx)
    return {"fitness": algo.fitness, "population": algo.population, "elite": algo.elite(),
            "steps": algo.steps_done, "generation": algo.generation,
            "messages": ctx.messages}


def test_dne_on_ray_equals_local_processes(tmp_path):
    local = _train("processes", str(tmp_path / "local"), workers=2)
    on_ray = _train("ray", str(tmp_path / "ray"))
    assert on_ray["generation"] == local["generation"] == 2
    np.testing.assert_array_equal(on_ray["fitness"], local["fitness"])
    np.testing.assert_array_equal(on_ray["elite"], local["elite"])
    np.testing.assert_array_equal(on_ray["population"], local["population"])
    assert on_ray["steps"] == local["steps"]
    assert any("evaluating on Ray (the running instance, 2 CPUs)" in m
               for m in on_ray["messages"])


def test_dne_inside_ray_tasks_holding_every_cpu_does_not_deadlock(tmp_path):
    """Two DNE runs, each a Ray task of one CPU on the 2-CPU instance, evaluate their
    populations as Ray tasks too: they can only run because a task blocked in ray.wait /
    ray.get gives its CPU back."""
    inline = _train("processes", str(tmp_path / "inline"), workers=1)
    remote = ray.remote(num_cpus=1, max_retries=0)(_train)
    refs = [remote.remote("ray", str(tmp_path / f"nested{i}")) for i in range(2)]
    ready, _ = ray.wait(refs, num_returns=2, timeout=180)
    assert len(ready) == 2, "nested DNE on Ray did not finish in 180 s (a deadlock?)"
    for out in ray.get(refs):
        np.testing.assert_array_equal(out["fitness"], inline["fitness"])
        np.testing.assert_array_equal(out["elite"], inline["elite"])
