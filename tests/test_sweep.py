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
from harness import plugins
from harness.experiments.sweep import (EXIT_LIVE, SuiteError, config_key, load_suite, plan, sweep,
                                       validate)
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
import signal
import sys
# As from a terminal: a test suite started in the background (a shell's '&') hands its
# children SIGINT ignored, which the sweep keeps ignored, as it should.
signal.signal(signal.SIGINT, signal.default_int_handler)
sys.path.insert(0, {str(TESTS)!r})
import toy_task
from harness.experiments.sweep import sweep
if __name__ == "__main__":  # spawn's workers import this module again
    sys.exit(sweep(sys.argv[1], workers=int(sys.argv[3]) if len(sys.argv) > 3 else 1,
                   results=sys.argv[2], plugins_factory=toy_task.toy_plugins,
                   progress_every=0.2).exit_code)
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

    text = (REPO / "docs" / "guide" / "sweeps.md").read_text()  # the README's until 2026-12-24
    section = text[text.index("# Sweeps"):]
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


# --- a sweep's workers die with it; a re-run while others hold points is not done --------

SLOW = """
[suite]
name = "slow"
seeds = [0, 1]
steps = 1_000_000
sets = ["run.eval_episodes=1", "run.progress=false", "run.checkpoint_every=40",
        "toy_learner.step_sleep=0.01"]

[[grid]]
tasks = ["toy_walk"]
algos = ["toy_learner"]
"""


def _start_sweep(tmp_path, suite, results, workers: int) -> subprocess.Popen:
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, str(driver), str(suite), str(results), str(workers)],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _worker_pids(proc, results: Path, n: int) -> dict[str, int]:
    """Run directory name -> pid of the worker holding its lock, once ``n`` runs are held and
    training: past their first checkpoint, so a signal finds the run's handler in place (a
    signal during set-up, before it, ends the process as the default action does)."""
    deadline = time.monotonic() + 90
    while True:
        held = {}
        for lock in results.glob("runs/*/lock"):
            text = lock.read_text().strip()
            if text.isdigit() and (lock.parent / "checkpoints" / "latest" / "toy.json").exists():
                held[lock.parent.name] = int(text)
        if len(held) == n:
            return held
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{len(held)} of {n} runs held in 90 s"
        time.sleep(0.05)


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped by whoever adopted it, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _gone_within(pids, seconds: float) -> list[int]:
    deadline = time.monotonic() + seconds
    while any(map(_alive, pids)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return [pid for pid in pids if _alive(pid)]


def _stop(proc: subprocess.Popen, pids=()) -> tuple[str, str]:
    if proc.poll() is None:
        proc.kill()
    for pid in pids:  # whatever outlived a failed assertion
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)
    return proc.communicate(timeout=60)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; the death "
                    "signal is Linux's (elsewhere a thread polls the parent: see sweep.py)")
def test_kill_9_of_the_sweep_takes_its_workers_and_a_rerun_meanwhile_is_not_done(tmp_path,
                                                                                    capsys):
    suite, results = _write(tmp_path, SLOW), tmp_path / "results"
    proc = _start_sweep(tmp_path, suite, results, workers=2)
    workers = {}
    try:
        workers = _worker_pids(proc, results, 2)
        assert proc.pid not in workers.values()  # worker processes, not the sweep

        # A second sweep while both points are being trained: it starts nothing, names them
        # with their pids, and exits non-zero (it did not finish the suite).
        capsys.readouterr()
        again = sweep(suite, workers=1, results=results, plugins_factory=toy_task.toy_plugins)
        err = capsys.readouterr().err
        assert again.exit_code == EXIT_LIVE != 0
        assert again.counts["live"] == 2 and again.counts["started"] == 0
        assert "0/2 done (0 skipped), 0 running, 0 failed, 2 held by another process" in err
        assert "sweep slow: not done: 2 points are still being run by another process: " in err
        seeds = {r["run_id"]: r["seed"] for r in _runs(results)}
        by_seed = sorted(workers.items(), key=lambda item: seeds[item[0]])
        for run_id, pid in by_seed:
            assert f"toy_walk/toy_learner/s{seeds[run_id]} (run {run_id}, pid {pid})" in err, err
        assert f"stop them (kill -INT {by_seed[0][1]} {by_seed[1][1]}: " in err, err
        assert sorted(p.name for p in (results / "runs").iterdir()) == sorted(workers)

        proc.send_signal(signal.SIGKILL)  # the sweep cannot pass anything on
        proc.wait(timeout=60)  # not communicate(): orphans would hold its pipes open
        assert _gone_within(workers.values(), 10.0) == [], "orphaned workers still train"
    finally:
        _stop(proc, workers.values())
    # Each worker got SIGTERM from the kernel: it saved a checkpoint and said so.
    runs = {r["run_id"]: r for r in _runs(results)}
    assert {runs[i]["status"] for i in workers} == {"interrupted"}, runs
    loaded = load_suite(suite)
    validate(loaded, toy_task.toy_plugins()[1])
    with Store(results / "leaderboard.sqlite") as store:
        assert [action for _, action, _ in plan(loaded, store, results)] == ["resume", "resume"]


def test_sigterm_to_the_sweep_stops_its_workers_and_exits_130(tmp_path):
    suite, results = _write(tmp_path, SLOW.replace("seeds = [0, 1]", "seeds = [0]")), \
        tmp_path / "results"
    proc = _start_sweep(tmp_path, suite, results, workers=1)
    workers = {}
    try:
        workers = _worker_pids(proc, results, 1)
        proc.send_signal(signal.SIGTERM)  # to the sweep alone: it passes it on
        out, err = proc.communicate(timeout=60)
        assert _gone_within(workers.values(), 5.0) == []
    finally:
        _stop(proc, workers.values())
    assert proc.returncode == 130, err
    assert "0 failed, 1 interrupted" in err, err
    assert [r["status"] for r in _runs(results)] == ["interrupted"]


# --- a suite that names pettingzoo: tasks names code --------------------------------------

CODE = """
[suite]
name = "code"

[[grid]]
name = "walk"
tasks = ["toy_walk"]
algos = ["toy_random"]
"""
SYSTEM = """tasks = ["pettingzoo:os:system"]
sets = ["task.command=touch {marker}"]
"""


@pytest.mark.parametrize("block, where", [
    ("[[grid]]\nalgos = [\"toy_random\"]\n", "grid #2.tasks"),
    ("[preset.evil.grid.walk]\n", "preset.evil.grid.walk.tasks"),
])
def test_a_suite_naming_a_pettingzoo_task_is_refused_unless_trusted(tmp_path, capsys, block,
                                                                    where):
    """The name imports and calls code (here os.system with the suite's own command): refused
    with exit 2 before anything is imported or called, wherever in the file it sits; run
    when trusted, and then refused as no ParallelEnv, after the call. (The toy plugins with
    the PettingZoo adapter, the plugin that resolves such names.)"""
    from harness.cli import main

    toy_plugins = plugins.build(builtin=("plugins.pettingzoo_adapter",), entry_points=False,
                                extra=[("toy", toy_task)])

    marker = tmp_path / "ran"
    suite = _write(tmp_path, CODE + block + SYSTEM.format(marker=marker))
    results = tmp_path / "results"
    assert main(["sweep", str(suite), "--results", str(results)], plugins=toy_plugins) == 2
    err = capsys.readouterr().err
    assert (f"harness: error: {suite}: names 'pettingzoo:os:system' ({where}): a task "
            "pettingzoo:MODULE:CALLABLE imports MODULE and calls CALLABLE, so running this "
            "suite runs code its author chose; if you trust the file, run it with "
            "--trust-suite") in err, err
    assert not marker.exists() and not results.exists()

    if where.startswith("preset"):  # the preset is not chosen: trusted, nothing calls it
        assert sweep(suite, workers=0, results=results, pm=toy_plugins[0],
                     registry=toy_plugins[1], trust_suite=True).exit_code == 0
        assert not marker.exists()
        return
    with pytest.raises(SuiteError, match=r"point pettingzoo:os:system/toy_random/s0: task "
                                         r"'pettingzoo:os:system': os.system returned 0 \(an "
                                         r"int\), not a PettingZoo ParallelEnv"):
        sweep(suite, workers=0, results=results, pm=toy_plugins[0], registry=toy_plugins[1],
              trust_suite=True)
    assert marker.exists()  # trusted, it ran: the check of what it returned comes after
