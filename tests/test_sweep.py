"""``harness sweep``: a suite of runs on worker processes (and Ray), re-run without retraining,
a killed worker's run resumed by the next sweep, a bad suite refused before anything runs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import toy_task
from harness.sweep import SuiteError, config_key, load_suite, sweep, validate
from leaderboard.store import Store

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent

TINY = """
[suite]
name = "tiny"
seeds = [0, 1]
steps = 60
sets = ["run.eval_episodes=2", "run.progress=false"]

[[grid]]
name = "walk"
tasks = ["toy_walk"]
variants = ["near", "far"]
algos = ["toy_learner"]

[preset.more]
seeds = 3
"""


def _write(tmp_path: Path, text: str, name: str = "suite.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def _runs(results: Path) -> list[dict]:
    with Store(results / "leaderboard.sqlite") as store:
        return store.runs()


def _metric_rows(results: Path) -> int:
    with Store(results / "leaderboard.sqlite") as store:
        return sum(len(store.metric_series(r["run_id"], k)) for r in store.runs()
                   for k in store.metric_keys(r["run_id"]))


def test_a_suite_run_twice_on_local_workers_trains_nothing_new(tmp_path, capsys):
    suite, results = _write(tmp_path, TINY), tmp_path / "results"
    first = sweep(suite, workers=2, results=results, plugins_factory=toy_task.toy_plugins,
                  progress_every=0.5)
    assert first.exit_code == 0
    assert first.counts["started"] == first.counts["finished"] == 4
    runs = _runs(results)
    assert len(runs) == 4 and {r["status"] for r in runs} == {"finished"}
    assert sorted((r["variant"], r["seed"]) for r in runs) == [
        ("far", 0), ("far", 1), ("near", 0), ("near", 1)]
    assert all(r["config"]["sections"]["run"]["threads"] == 1 for r in runs)
    assert set(first.runs.values()) == {r["run_id"] for r in runs}
    rows = _metric_rows(results)
    err = capsys.readouterr().err
    assert "sweep tiny: 4 runs, 0 finished already, 0 to resume, 4 to start" in err
    assert "sweep tiny: 4/4 done (0 skipped), 0 running, 0 failed, 0 waiting" in err

    again = sweep(suite, workers=2, results=results, plugins_factory=toy_task.toy_plugins)
    assert again.exit_code == 0
    assert again.counts["skipped"] == 4 and again.counts["started"] == 0
    assert again.runs == first.runs
    assert [r["run_id"] for r in _runs(results)] == [r["run_id"] for r in runs]
    assert _metric_rows(results) == rows  # nothing trained, nothing reported
    assert "4/4 done (4 skipped)" in capsys.readouterr().err

    # A preset with more seeds adds only the new points.
    more = sweep(suite, workers=0, results=results, preset="more",
                 plugins_factory=toy_task.toy_plugins)
    assert (more.counts["skipped"], more.counts["started"]) == (4, 2)
    log = [json.loads(line) for line in (results / "sweep.jsonl").read_text().splitlines()]
    assert {e["key"] for e in log} == set(more.runs)


def test_the_key_is_that_of_the_resolved_run(tmp_path, toy_plugins):
    """Two spellings of the same run share a key; any changed option makes another."""
    pm, registry = toy_plugins
    suite = load_suite(_write(tmp_path, TINY))
    validate(suite, registry)
    spelled = load_suite(_write(tmp_path, TINY.replace(
        'sets = ["run.eval_episodes=2"', 'sets = ["toy_learner.learn_rate=0.01", '
                                         '"run.eval_episodes=2"'), "b.toml"))
    validate(spelled, registry)  # 0.01 is the default learn_rate
    assert [p.key for p in spelled.points] == [p.key for p in suite.points]
    assert len({p.key for p in suite.points}) == 4
    from harness import run as runner

    resolved = runner.resolve(suite.points[0].spec(), registry)
    assert config_key(resolved.to_config()) == suite.points[0].key
    assert config_key({**resolved.to_config(), "harness_version": "0"}) == suite.points[0].key


@pytest.mark.parametrize("change, message", [
    (('variants = ["near", "far"]', 'variants = ["near", "farther"]'),
     "point toy_walk/farther/toy_learner/s0: unknown variant 'farther'"),
    (('sets = ["run.eval_episodes=2"', 'sets = ["toy_learner.learn_rat=1", "run.eval_episodes=2"'),
     "point toy_walk/near/toy_learner/s0:"),
    (('algos = ["toy_learner"]', 'algos = ["toy_learner", "nope"]'),
     "point toy_walk/near/nope/s0: unknown algorithm 'nope'"),
    (('name = "walk"', 'name = "walk"\nepochs = 3'), "unknown key(s) 'epochs'"),
    (("seeds = [0, 1]", "seeds = [0, 0]"), "repeat a seed"),
    (('[preset.more]', '[[eval]]\nprotocol = "nope"\n[preset.more]'), "unknown protocol 'nope'"),
    (('[preset.more]', '[[match]]\ntask = "toy_walk"\n[preset.more]'), "is not competitive"),
])
def test_a_bad_suite_is_refused_with_exit_2_before_anything_runs(tmp_path, toy_plugins, capsys,
                                                                 change, message):
    from harness.cli import main

    suite = _write(tmp_path, TINY.replace(*change))
    results = tmp_path / "results"
    assert main(["sweep", str(suite), "--results", str(results)], plugins=toy_plugins) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert not results.exists()  # nothing written


def test_an_unknown_preset_lists_the_suites_presets(tmp_path):
    with pytest.raises(SuiteError, match="unknown preset 'full'; presets of this suite: more"):
        load_suite(_write(tmp_path, TINY), preset="full")


DRIVER = f"""
import sys
sys.path.insert(0, {str(TESTS)!r})
import toy_task
from harness.sweep import sweep
if __name__ == "__main__":  # spawn's workers import this module again
    sys.exit(sweep(sys.argv[1], workers=1, results=sys.argv[2],
                   plugins_factory=toy_task.toy_plugins, progress_every=0.2).exit_code)
"""

KILLED = """
[suite]
name = "killed"
sets = ["run.eval_episodes=1", "run.progress=false", "run.checkpoint_every=40"]

[[grid]]
tasks = ["toy_walk"]
algos = ["toy_learner"]
steps = 1500
overrides = {slow = ["toy_learner.step_sleep=0.005"], fast = []}
"""


def test_a_killed_worker_leaves_a_run_that_the_next_sweep_finishes(tmp_path, capsys):
    suite, results = _write(tmp_path, KILLED), tmp_path / "results"
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, str(driver), str(suite), str(results)], cwd=tmp_path,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while True:  # the slow point runs first: wait for its checkpoint
            saved = list(results.glob("runs/*/checkpoints/latest/toy.json"))
            if saved:
                break
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no checkpoint in 60 s"
            time.sleep(0.02)
        run_dir = saved[0].parents[2]
        worker = int((run_dir / "lock").read_text())
        assert worker != proc.pid  # a worker process, not the sweep
        os.kill(worker, signal.SIGKILL)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1, err  # a run failed, the sweep went on
    assert "slow/s0 failed: crashed" in err
    assert "2/2" not in err and "1/2 done (0 skipped), 0 running, 1 failed, 0 waiting" in err
    runs = {r["run_id"]: r for r in _runs(results)}
    killed = runs[run_dir.name]
    assert killed["status"] == "failed" and killed["error"].startswith("crashed")
    assert 0 < killed["steps_done"] < 1500
    assert [r["status"] for r in runs.values()].count("finished") == 1

    again = sweep(suite, workers=1, results=results, plugins_factory=toy_task.toy_plugins)
    assert again.exit_code == 0
    assert (again.counts["skipped"], again.counts["resumed"], again.counts["started"]) == (1, 1, 0)
    after = {r["run_id"]: r for r in _runs(results)}
    assert set(after) == set(runs)  # resumed in place, no new run
    assert after[run_dir.name]["status"] == "finished"
    assert after[run_dir.name]["steps_done"] >= 1500
    assert "resuming" in (run_dir / "log.txt").read_text()


FOLLOW_UPS = """
[suite]
name = "tug"
sets = ["run.eval_episodes=2", "run.progress=false"]

[[grid]]
tasks = ["toy_tug"]
algos = ["random", "heuristic"]

[[eval]]
protocol = "standard"
trials = 3
algos = ["heuristic"]

[[match]]
task = "toy_tug"
games = 4
players = ["random"]

[report]
out = "report/tug"
bootstrap = 50
"""


def test_follow_ups_run_once_eval_match_and_report(tmp_path):
    suite, results = _write(tmp_path, FOLLOW_UPS), tmp_path / "results"
    pm, registry = toy_task.tug_plugins()
    first = sweep(suite, workers=0, results=results, pm=pm, registry=registry)
    assert first.exit_code == 0 and first.counts["finished"] == 2
    ids = {r["algo"]: r["run_id"] for r in _runs(results)}
    with Store(results / "leaderboard.sqlite") as store:
        evals = store.evaluations(ids["heuristic"], protocol="standard")
        # The run's own final evaluation, then the suite's (for heuristic only)
        assert [e["n_episodes"] for e in evals] == [2, 3]
        assert len(store.evaluations(ids["random"], protocol="standard")) == 1
        games = store.matches("toy_tug")
    pairs = [frozenset((g["player_a"], g["player_b"])) for g in games]
    # Three players, a round robin: each pair plays its 4 games.
    assert sorted(map(sorted, set(pairs))) == sorted(map(sorted, [
        {ids["random"], ids["heuristic"]}, {ids["random"], "random"},
        {ids["heuristic"], "random"}]))
    assert all(pairs.count(p) == 4 for p in set(pairs))
    assert (results / "report" / "tug" / "index.html").exists() or list(
        (results / "report" / "tug").glob("*.html"))

    sweep(suite, workers=0, results=results, pm=pm, registry=registry)
    with Store(results / "leaderboard.sqlite") as store:
        assert len(store.matches("toy_tug")) == len(games)  # nothing played twice
        assert len(store.evaluations(ids["heuristic"], protocol="standard")) == len(evals)


# On a local Ray instance: tests/test_ray.py (the same suites, twice, and a killed worker).


@pytest.mark.parametrize("chapter", [3, 4, 5])
@pytest.mark.parametrize("preset", [None, "full"])
def test_the_chapter_suites_resolve(chapter, preset):
    """Every point of the thesis suites, at both budgets, passes the run gate."""
    from harness import plugins

    suite = load_suite(REPO / "suites" / f"chapter{chapter}.toml", preset=preset)
    validate(suite, plugins.get()[1])
    assert suite.name == f"chapter{chapter}" and suite.report is not None
    steps = {p.steps for p in suite.points}
    if preset == "full":
        assert min(steps) >= 50_000_000
        assert {p.seed for p in suite.points} == {0, 1, 2}
    else:
        assert max(steps) <= 2_000_000


def test_the_readme_suite_resolves(tmp_path):
    import re

    from harness import plugins

    text = (REPO / "README.md").read_text()
    section = text[text.index("## Sweeps"):]
    block = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    for preset in (None, "full"):
        suite = load_suite(_write(tmp_path, block), preset=preset)
        validate(suite, plugins.get()[1])
        assert len(suite.points) == (2 * 2 * 3 if preset is None else 2 * 2 * 10)


def test_ctrl_c_leaves_the_running_point_interrupted_and_the_next_sweep_resumes_it(tmp_path):
    """SIGINT to the sweep and its worker (a terminal's Ctrl-C): the point is counted as
    interrupted, not failed, the sweep exits 130, and the next sweep resumes the run."""
    suite, results = _write(tmp_path, KILLED), tmp_path / "results"
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, str(driver), str(suite), str(results)], cwd=tmp_path,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while not list(results.glob("runs/*/checkpoints/latest/toy.json")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no checkpoint in 60 s"
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == 130, err
    assert "0 failed, 1 interrupted" in err, err
    runs = _runs(results)
    assert [r["status"] for r in runs] == ["interrupted"]
    again = sweep(suite, workers=1, results=results, plugins_factory=toy_task.toy_plugins)
    assert again.exit_code == 0 and again.counts["resumed"] == 1
    assert [r["status"] for r in _runs(results)].count("finished") == 2
