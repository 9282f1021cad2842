"""The command line: exit codes, messages, list/options/run/leaderboard on the toy plugins."""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys

import pytest

from harness.cli import main
from leaderboard.store import Store


@pytest.mark.parametrize("argv, message", [
    (["--task", "nope", "--algo", "toy_random"], "unknown task 'nope'; valid tasks: "),
    (["--task", "toy_walk", "--algo", "nope"], "unknown algorithm 'nope'; valid algorithms: "),
    (["--task", "toy_walk", "--algo", "toy_random", "--backend", "nope"],
     "unknown backend 'nope'; valid backends: toy_flat"),
    (["--task", "toy_walk", "--algo", "toy_random", "--variant", "nope"],
     "unknown variant 'nope' of task 'toy_walk'; valid variants: near, far"),
    (["--task", "toy_walk", "--algo", "toy_random", "--set", "task.length"],
     "bad --set 'task.length': expected section.key=value"),
    (["--task", "toy_walk", "--algo", "toy_random", "--set", "task.length=far"],
     "bad value for 'task.length': 'far' is not a valid int"),
    (["--task", "toy_walk", "--algo", "toy_random", "--set", "toy_learner.crash_at=1"],
     "unknown config section 'toy_learner'; valid sections for this run: task, backend, run, "
     "toy_random"),
    (["--task", "toy_walk", "--algo", "toy_continuous_only"],
     "algorithm 'toy_continuous_only' handles continuous actions, but task 'toy_walk' has "
     "discrete actions"),
    (["--resume", "x", "--task", "toy_walk"], "--resume takes its options from the run's "
                                              "config.json; drop --task"),
    (["--config", "missing.toml", "--task", "toy_walk"], "config file 'missing.toml' does not exist"),
])
def test_run_usage_errors_exit_2_before_anything_is_written(toy_cli, results, capsys, argv, message):
    assert toy_cli("run", *argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("harness: error: ") and message in err
    assert not results.exists()


def test_argparse_errors_exit_2(toy_cli, capsys):
    assert toy_cli("run", "--seed", "abc") == 2
    assert "argument --seed: 'abc' is not a valid int" in capsys.readouterr().err
    assert toy_cli("frobnicate") == 2
    assert toy_cli("list", "everything") == 2


def test_an_argparse_error_is_one_line_without_the_usage(toy_cli, capsys):
    assert toy_cli("run", "--seed", "abc") == 2
    err = capsys.readouterr().err
    assert err.startswith("harness: error: argument --seed: 'abc' is not a valid int")
    assert err.count("\n") == 1 and "usage:" not in err and "harness run --help" in err


# --- a results directory or store that cannot be used: exit 2, nothing written --------------

RUN = ("run", "--task", "toy_walk", "--algo", "toy_random", "--set", "run.eval_episodes=1")


def _refused(toy_cli, capsys, results_dir, *argv, args=RUN):
    assert toy_cli(*args, *argv, results_dir=results_dir) == 2
    err = capsys.readouterr().err
    assert err.startswith("harness: error: ") and "Traceback" not in err, err
    return err


def test_results_that_is_a_file_is_refused(toy_cli, tmp_path, capsys):
    target = tmp_path / "results.txt"
    target.write_text("notes\n")
    assert "is a file, not a directory" in _refused(toy_cli, capsys, target)
    assert "cannot be created" in _refused(toy_cli, capsys, target / "below")
    assert target.read_text() == "notes\n" and sorted(tmp_path.iterdir()) == [target]


def test_results_under_proc_is_refused(toy_cli, capsys):
    assert "is not writable" in _refused(toy_cli, capsys, "/proc/harness-results")


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0,
                    reason="root writes into read-only directories")
def test_results_in_a_read_only_directory_is_refused(toy_cli, tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        assert "is not writable" in _refused(toy_cli, capsys, locked / "results")
        assert "is not writable" in _refused(toy_cli, capsys, locked)
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o755)


def test_a_store_that_is_not_a_database_is_refused(toy_cli, results, capsys):
    results.mkdir()
    (results / "leaderboard.sqlite").write_text("these are my notes, not SQLite\n")
    err = _refused(toy_cli, capsys, results)
    assert "cannot use the results store" in err and "not a database" in err
    assert not (results / "runs").exists()
    assert "not a database" in _refused(toy_cli, capsys, results, args=("leaderboard",))
    assert "not a database" in _refused(toy_cli, capsys, results, args=("run", "--resume", "x"))
    assert (results / "leaderboard.sqlite").read_text() == "these are my notes, not SQLite\n"


def test_a_store_of_a_newer_schema_version_is_refused_writing_nothing(toy_cli, results,
                                                                     capsys):
    import hashlib
    import sqlite3

    from leaderboard.store import SCHEMA_VERSION, Store

    Store(results / "leaderboard.sqlite").close()
    with sqlite3.connect(results / "leaderboard.sqlite") as conn:
        conn.execute("PRAGMA journal_mode = DELETE")
        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 5}")
    files = lambda: {p.name: hashlib.sha256(p.read_bytes()).hexdigest()  # noqa: E731
                     for p in results.rglob("*")}
    before = files()
    for args in (None, ("leaderboard",), ("run", "--resume", "x")):
        err = _refused(toy_cli, capsys, results, **({} if args is None else {"args": args}))
        assert err.startswith("harness: error:")
        assert (f"schema version {SCHEMA_VERSION + 5}, newer than this code's version "
                f"{SCHEMA_VERSION}") in err
    assert files() == before


def test_a_match_of_an_unknown_run_creates_no_store(toy_cli, results, capsys):
    assert toy_cli("match", "nope-run", "random", "--results", str(results)) == 2
    assert "no run 'nope-run' in " in capsys.readouterr().err
    assert not results.exists()


def test_help_exits_0(toy_cli, capsys):
    assert toy_cli("run", "--help") == 0
    out = capsys.readouterr().out
    assert "--resume RUN_ID" in out and "harness options" in out


def test_list_shows_names_variants_and_fits(toy_cli, capsys):
    assert toy_cli("list") == 0
    out = capsys.readouterr().out
    assert "toy_walk" in out and "variants: near (default), far" in out
    assert "toy_random" in out and "(fixed policy)" in out and "toy_flat" in out
    tasks_block = out.split("\n\nalgorithms:")[0]
    continuous = tasks_block.partition("toy_continuous ")[2]
    assert "algorithms: toy_continuous_only" in continuous  # only the one that fits
    assert toy_cli("list", "backends") == 0
    out = capsys.readouterr().out
    assert out.startswith("backends:") and "tasks: toy_walk, toy_continuous" in out


def test_list_reports_plugins_that_failed_on_stderr(tmp_path, monkeypatch, capsys):
    from harness import plugins

    (tmp_path / "broken_plugin.py").write_text("raise ImportError('needs libfoo')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    loaded = plugins.build(builtin=("toy_task", "broken_plugin"), entry_points=False)
    assert main(["list"], plugins=loaded) == 0
    captured = capsys.readouterr()
    assert "toy_walk" in captured.out
    assert "plugin 'broken_plugin' failed to load: ImportError: needs libfoo" in captured.err


def test_options_prints_fields_with_help(toy_cli, capsys):
    assert toy_cli("options", "toy_learner") == 0
    out = capsys.readouterr().out
    assert "toy_learner.crash_at (int, default -1)" in out and "Raise RuntimeError" in out
    assert toy_cli("options", "toy_walk") == 0
    assert "task.length (int, default 4)" in capsys.readouterr().out
    assert toy_cli("options", "run") == 0
    assert "run.eval_episodes" in capsys.readouterr().out
    assert toy_cli("options", "nope") == 2
    assert "known: " in capsys.readouterr().err


def test_run_interrupt_resume_and_failure_exit_codes(toy_cli, results, capsys):
    assert toy_cli("run", "--task", "toy_walk", "--algo", "toy_learner", "--steps", "120",
                   "--set", "toy_learner.interrupt_at=50", "--set", "run.eval_episodes=2") == 130
    err = capsys.readouterr().err
    run_id = err.split("harness run --resume ")[1].split()[0]
    assert toy_cli("run", "--resume", run_id) == 0
    assert f"{run_id}: finished" in capsys.readouterr().out
    assert toy_cli("run", "--resume", run_id) == 2
    assert "already finished" in capsys.readouterr().err

    assert toy_cli("run", "--task", "toy_walk", "--algo", "toy_learner",
                   "--set", "toy_learner.crash_at=10") == 1
    with Store(results / "leaderboard.sqlite") as store:
        statuses = {r["run_id"]: (r["status"], r["error"]) for r in store.runs()}
    assert statuses[run_id] == ("finished", None)
    assert sorted(s for s, _ in statuses.values()) == ["failed", "finished"]


def test_run_reads_a_toml_config(toy_cli, results, tmp_path, capsys):
    path = tmp_path / "walk.toml"
    path.write_text('[run]\ntask = "toy_walk"\nalgo = "toy_random"\neval_episodes = 1\n'
                    '[toy_random]\nforward_bias = 1.0\n')
    assert toy_cli("run", "--config", str(path), "--variant", "far") == 0
    assert "finished; success 1, length 8" in capsys.readouterr().out


@pytest.fixture
def filled(toy_cli, results, capsys):
    """Two seeds of a learner and one of a fixed policy on toy_walk."""
    for seed in ("0", "1"):
        assert toy_cli("run", "--task", "toy_walk", "--algo", "toy_learner", "--seed", seed,
                       "--set", "run.eval_episodes=2") == 0
    assert toy_cli("run", "--task", "toy_walk", "--algo", "toy_random",
                   "--set", "run.eval_episodes=2") == 0
    capsys.readouterr()
    return results


def test_leaderboard_formats(toy_cli, filled, capsys):
    assert toy_cli("leaderboard", "--task", "toy_walk") == 0
    table = capsys.readouterr().out
    assert table.index("toy_learner") < table.index("toy_random")  # ranked by success

    assert toy_cli("leaderboard", "--task", "toy_walk", "--format", "csv") == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert [r["algo"] for r in rows] == ["toy_learner", "toy_random"]

    assert toy_cli("leaderboard", "--task", "toy_walk", "--format", "json") == 0
    data = json.loads(capsys.readouterr().out)
    assert [r["algo"] for r in data] == ["toy_learner", "toy_random"]
    assert data[0]["n_seeds"] == 2

    assert toy_cli("leaderboard", "--format", "json") == 0  # every task with runs
    assert list(json.loads(capsys.readouterr().out)) == ["toy_walk"]


def test_leaderboard_report_and_errors(toy_cli, filled, tmp_path, capsys):
    assert toy_cli("leaderboard", "--report", str(tmp_path / "report")) == 0
    assert "toy_learner" in (tmp_path / "report" / "index.html").read_text()
    assert (tmp_path / "report" / "report.md").exists()
    assert toy_cli("report", "--out", str(tmp_path / "again"), "--task", "toy_walk") == 0
    assert "report written to" in capsys.readouterr().err
    assert (tmp_path / "again" / "index.html").exists()
    assert toy_cli("report", "--task", "nope") == 2
    assert toy_cli("leaderboard", "--task", "nope") == 2
    assert "unknown task 'nope'" in capsys.readouterr().err


def test_leaderboard_without_results(toy_cli, tmp_path, capsys):
    assert toy_cli("leaderboard", results_dir=tmp_path / "empty") == 0
    assert "no runs recorded" in capsys.readouterr().out
    assert not (tmp_path / "empty").exists()


def test_python_dash_m_harness():
    done = subprocess.run([sys.executable, "-m", "harness", "--version"], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.startswith("harness ")


def test_list_prints_no_pybullet_banner():
    # pybullet's C code prints "pybullet build time: ..." when imported; the backend hides it
    done = subprocess.run([sys.executable, "-m", "harness", "list", "backends"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("backends:\n") and "pybullet" in done.stdout
    assert "build time" not in done.stdout + done.stderr


def test_conformance_command_checks_a_named_backend(capsys):
    assert main(["conformance", "no_such_backend"]) == 2
    err = capsys.readouterr().err
    assert "unknown backend 'no_such_backend'" in err and "pymunk" in err.split("valid backends:")[1]
    # the real suite on a real backend, one check of it
    assert main(["conformance", "pymunk", "-k", "units_and_frames"]) == 0
