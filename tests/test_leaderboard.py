"""Tests of the results store and the leaderboard built from it, on real SQLite files."""

from __future__ import annotations

import csv
import io
import json
import math
import multiprocessing as mp
import sqlite3

import pytest

from harness.api import Metric
from leaderboard.report import format_rows, leaderboard_rows
from leaderboard.store import SCHEMA_VERSION, Store


def _run(store: Store, run_id: str, *, task="key_to_door", algo="ppo", backend="pymunk",
         variant="default", seed=0, status="finished") -> None:
    store.create_run(run_id, task=task, algo=algo, backend=backend, variant=variant, seed=seed,
                     config={"lr": 3e-4, "layers": [64, 64]}, run_dir=f"runs/{run_id}",
                     steps_budget=1000)
    if status != "running":
        store.set_status(run_id, status, steps_done=1000)


def _evaluated(store: Store, run_id: str, success: float, length: float, **kw) -> None:
    _run(store, run_id, **kw)
    store.add_evaluation(run_id, [{"success": success, "length": length}])


# --- store ------------------------------------------------------------------

def test_schema_is_created_once_and_journal_is_wal(tmp_path):
    path = tmp_path / "nested" / "results.sqlite"
    Store(path).close()
    with Store(path) as store:
        assert store.conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert store.conn.execute("PRAGMA foreign_keys").fetchone()[0] == 1
        assert store.conn.execute("PRAGMA busy_timeout").fetchone()[0] == 30000
        versions = store.conn.execute("SELECT version FROM schema_version").fetchall()
        assert [tuple(r) for r in versions] == [(SCHEMA_VERSION,)]
        names = {r[0] for r in store.conn.execute("SELECT name FROM sqlite_master")}
    assert {"runs", "metrics", "evaluations", "eval_episodes", "matches"} <= names
    assert "metrics_run_key_step" in names


def test_other_schema_version_is_refused(tmp_path):
    path = tmp_path / "results.sqlite"
    Store(path).close()
    with sqlite3.connect(path) as conn:
        conn.execute("UPDATE schema_version SET version = 99")
    with pytest.raises(RuntimeError, match="schema version 99"):
        Store(path)


def test_the_schema_version_is_recorded_in_user_version(tmp_path):
    path = tmp_path / "results.sqlite"
    Store(path).close()
    with sqlite3.connect(path) as conn:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 2


def _old_store(path, user_version: int) -> None:
    """A store as code of schema version 1 wrote it (version 0: before user_version was
    set), holding one finished, evaluated run."""
    from leaderboard.store import _SCHEMA

    with sqlite3.connect(path) as conn:
        conn.executescript(_SCHEMA)
        conn.execute("INSERT INTO schema_version (version) VALUES (1)")
        conn.execute(f"PRAGMA user_version = {user_version}")
        conn.execute("INSERT INTO runs VALUES ('r1', 'key_to_door', 'ppo', 'pymunk', 'default', "
                     "0, 'finished', NULL, '{}', NULL, 10, 10, 1.0, 1.0)")
        conn.execute("INSERT INTO evaluations (run_id, created_at, n_episodes, summary_json) "
                     "VALUES ('r1', 1.0, 1, '{\"n\": 1, \"mean\": {\"success\": 1.0}, "
                     "\"std\": {\"success\": 0.0}}')")
        conn.execute("INSERT INTO eval_episodes VALUES (1, 0, 7, 'success', 1.0)")


@pytest.mark.parametrize("old_version", [0, 1])
def test_an_older_store_is_migrated_on_open_keeping_its_rows(tmp_path, old_version):
    """Version 0 (before user_version was set) and 1 (before evaluation protocols, stages
    and demonstrations): their evaluations become standard ones, runs gain the stage
    columns, the demos table appears, and the file says version 2 afterwards."""
    path = tmp_path / "results.sqlite"
    _old_store(path, old_version)
    with Store(path) as store:
        assert store.get_run("r1")["status"] == "finished"
        latest = store.latest_evaluation("r1")
        assert latest["protocol"] == "standard" and latest["setting"] == {}
        assert latest["episodes"] == [{"success": 1.0}] and latest["seeds"] == [7]
        store.add_evaluation("r1", [{"success": 0.0}], protocol="scalability",
                             setting={"n_robots": 4})
        assert store.latest_evaluation("r1")["eval_id"] == latest["eval_id"]  # still standard
        assert store.latest_evaluation("r1", protocol=None)["setting"] == {"n_robots": 4}
        assert store.get_run("r1")["parent_run"] is None and store.demos() == []
        store.create_run("r2", task="t", algo="a", backend="b", variant="v", seed=0, config={},
                         run_dir=None, steps_budget=1, parent_run="r1", stage="expert")
        assert [r["run_id"] for r in store.stages("r1")] == ["r2"]
    with sqlite3.connect(path) as conn:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        assert conn.execute("SELECT version FROM schema_version").fetchall() == [(SCHEMA_VERSION,)]
    with Store(path) as store:  # opening it again changes nothing
        assert [e["protocol"] for e in store.evaluations("r1")] == ["standard", "scalability"]
        assert len(store.evaluations("r1", protocol="scalability")) == 1


def test_a_store_of_a_newer_version_is_refused_and_left_as_it_is(tmp_path):
    import hashlib

    from leaderboard.store import SchemaVersionError

    path = tmp_path / "results.sqlite"
    with Store(path) as store:
        _evaluated(store, "r1", 1.0, 3.0)
    with sqlite3.connect(path) as conn:
        conn.execute("PRAGMA journal_mode = DELETE")
        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    with pytest.raises(SchemaVersionError, match=f"schema version {SCHEMA_VERSION + 1}, newer "
                                                 f"than this code's version {SCHEMA_VERSION}"):
        Store(path)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.sqlite"]


def test_reopening_keeps_rows(tmp_path):
    path = tmp_path / "results.sqlite"
    with Store(path) as store:
        _run(store, "r1")
        store.add_metrics("r1", 10, {"return_mean": 1.5})
        store.add_evaluation("r1", [{"success": 1.0}], seeds=[7])
        store.add_match(task="volleyball", player_a="ppo", player_b="random", side_a="left",
                        winner="a", score_a=5, score_b=2, length=300, seed=1)
    with Store(path) as store:
        assert store.get_run("r1")["status"] == "finished"
        assert store.metric_series("r1", "return_mean") == [(10, 1.5)]
        assert store.latest_evaluation("r1")["seeds"] == [7]
        assert len(store.matches()) == 1


def test_run_life_cycle(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        _run(store, "r1", status="running")
        run = store.get_run("r1")
        assert run["status"] == "running" and run["steps_done"] == 0
        assert run["config"] == {"lr": 3e-4, "layers": [64, 64]}
        # stored relative to the store's directory, read back absolute
        assert run["run_dir"] == str(tmp_path.resolve() / "runs" / "r1")
        assert run["steps_budget"] == 1000

        store.set_status("r1", "failed", error="boom", steps_done=400)
        run = store.get_run("r1")
        assert (run["status"], run["error"], run["steps_done"]) == ("failed", "boom", 400)
        assert run["updated_at"] >= run["created_at"]

        # A resumed run that finishes must not keep the old error.
        store.set_status("r1", "finished")
        run = store.get_run("r1")
        assert (run["status"], run["error"], run["steps_done"]) == ("finished", None, 400)

        _run(store, "r2", task="other", status="interrupted")
        assert [r["run_id"] for r in store.runs()] == ["r1", "r2"]
        assert [r["run_id"] for r in store.runs(task="other")] == ["r2"]
        assert [r["run_id"] for r in store.runs(status="finished")] == ["r1"]


def test_run_errors_name_the_run(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        _run(store, "r1")
        with pytest.raises(ValueError, match="'r1' already exists"):
            _run(store, "r1")
        with pytest.raises(KeyError, match="'nope'"):
            store.get_run("nope")
        with pytest.raises(KeyError, match="'nope'"):
            store.set_status("nope", "finished")
        with pytest.raises(ValueError, match="'done'.*running, finished, interrupted, failed"):
            store.set_status("r1", "done")
        with pytest.raises(KeyError, match="'nope'"):
            store.add_metrics("nope", 0, {"x": 1.0})
        with pytest.raises(KeyError, match="'nope'"):
            store.add_evaluation("nope", [{"x": 1.0}])


def test_metric_series_is_sorted_by_step(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        _run(store, "r1")
        store.add_metrics("r1", 30, {"loss": 3.0, "length": 30})
        store.add_metrics("r1", 10, {"loss": 1.0, "done": True, "note": "skipped"})
        store.add_metrics_many("r1", [(20, "loss", 2.0), (5, "loss", 0.5)])
        assert store.metric_series("r1", "loss") == [(5, 0.5), (10, 1.0), (20, 2.0), (30, 3.0)]
        assert store.metric_series("r1", "done") == [(10, 1.0)]
        assert store.metric_keys("r1") == ["done", "length", "loss"]
        assert store.metric_series("r1", "missing") == []


def test_non_finite_values_are_stored_as_null(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        _run(store, "r1")
        store.add_metrics("r1", 1, {"loss": float("nan"), "grad": float("inf")})
        assert math.isnan(store.metric_series("r1", "loss")[0][1])
        assert store.conn.execute("SELECT COUNT(*) FROM metrics WHERE value IS NULL"
                                  ).fetchone()[0] == 2
        store.add_evaluation("r1", [{"x": 1.0}, {"x": float("nan")}, {"x": 3.0}])
        summary = store.latest_evaluation("r1")["summary"]
        assert summary["mean"]["x"] == 2.0 and summary["n"] == 3


def test_evaluation_summary(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        _run(store, "r1")
        episodes = [{"success": True, "length": 10, "winner": "a"},
                    {"success": False, "length": 30, "winner": "b"}]
        first = store.add_evaluation("r1", episodes, seeds=[100, 101])
        second = store.add_evaluation("r1", [{"success": 1.0, "length": 5}])
        assert second > first

        evaluations = store.evaluations("r1")
        assert [e["eval_id"] for e in evaluations] == [first, second]
        ev = evaluations[0]
        assert ev["n_episodes"] == 2
        assert ev["summary"]["n"] == 2
        assert ev["summary"]["mean"] == {"length": 20.0, "success": 0.5}
        assert ev["summary"]["std"] == {"length": 10.0, "success": 0.5}
        assert ev["episodes"] == [{"success": 1.0, "length": 10.0},
                                  {"success": 0.0, "length": 30.0}]
        assert ev["seeds"] == [100, 101]
        assert store.latest_evaluation("r1")["eval_id"] == second

        _run(store, "r2")
        assert store.latest_evaluation("r2") is None
        with pytest.raises(ValueError, match="1 seeds for 2 episodes"):
            store.add_evaluation("r2", episodes, seeds=[1])
        with pytest.raises(ValueError, match="no episodes"):
            store.add_evaluation("r2", [])


def test_matches(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        a = store.add_match(task="volleyball", player_a="ppo", player_b="random", side_a="left",
                            winner="a", score_a=5, score_b=2, length=300, seed=1)
        b = store.add_match(task="volleyball", player_a="random", player_b="ppo", side_a="right",
                            winner="draw", score_a=3, score_b=3, length=500, seed=2)
        store.add_match(task="other", player_a="x", player_b="y", side_a=None,
                        winner="b", score_a=0, score_b=1, length=10, seed=None)
        found = store.matches("volleyball")
        assert [m["match_id"] for m in found] == [a, b]
        assert found[0]["winner"] == "a" and found[0]["score_a"] == 5.0
        assert len(store.matches()) == 3
        with pytest.raises(ValueError, match="'c'.*a, b, draw"):
            store.add_match(task="volleyball", player_a="x", player_b="y", side_a="left",
                            winner="c", score_a=0, score_b=0, length=1, seed=0)


def _writer(path: str, worker: int, barrier) -> None:
    store = Store(path)
    run_id = f"w{worker}"
    store.create_run(run_id, task="key_to_door", algo="ppo", backend="pymunk",
                     variant="default", seed=worker, config={"worker": worker},
                     run_dir=None, steps_budget=200)
    barrier.wait()  # start writing together, so the transactions really contend
    for step in range(200):
        store.add_metrics(run_id, step, {"loss": float(step)})
    store.add_evaluation(run_id, [{"success": 1.0, "length": 5.0}] * 3)
    for i in range(20):
        store.add_match(task="volleyball", player_a=run_id, player_b="random", side_a="left",
                        winner="a", score_a=1, score_b=0, length=i, seed=i)
    store.set_status(run_id, "finished", steps_done=200)
    store.close()


def test_concurrent_writers_lose_no_rows(tmp_path):
    path = str(tmp_path / "results.sqlite")
    Store(path).close()
    ctx = mp.get_context("spawn")
    barrier = ctx.Barrier(4)
    workers = [ctx.Process(target=_writer, args=(path, i, barrier)) for i in range(4)]
    for w in workers:
        w.start()
    for w in workers:
        w.join(timeout=120)
    assert [w.exitcode for w in workers] == [0, 0, 0, 0]

    with Store(path) as store:
        count = lambda table: store.conn.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0]
        assert count("runs") == 4
        assert count("metrics") == 4 * 200
        assert count("evaluations") == 4
        assert count("eval_episodes") == 4 * 3 * 2
        assert count("matches") == 4 * 20
        for i in range(4):
            assert store.metric_series(f"w{i}", "loss") == [(s, float(s)) for s in range(200)]
            assert store.get_run(f"w{i}")["status"] == "finished"


def test_store_refuses_use_across_fork(tmp_path):
    store = Store(tmp_path / "results.sqlite")
    store._pid = -1  # as a forked child would see it
    with pytest.raises(RuntimeError, match="open a new Store"):
        store.runs()


# --- leaderboard ------------------------------------------------------------

SUCCESS_THEN_SHORT = (Metric("success", True, "success rate"), Metric("length", False))


def test_ranking_aggregates_seeds(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        _evaluated(store, "ppo0", 0.6, 100, algo="ppo", seed=0)
        _evaluated(store, "ppo1", 0.8, 120, algo="ppo", seed=1)
        _evaluated(store, "rnd0", 0.1, 300, algo="random", seed=0)
        _run(store, "unevaluated", algo="mappo")
        _evaluated(store, "running", 1.0, 1, algo="ippo", status="running")

        rows = leaderboard_rows(store, "key_to_door", SUCCESS_THEN_SHORT)
        assert [r["algo"] for r in rows] == ["ppo", "random"]
        best = rows[0]
        assert best["rank"] == 1 and best["n_seeds"] == 2
        assert best["seeds"] == [0, 1] and best["run_ids"] == ["ppo0", "ppo1"]
        assert best["metrics"]["success"]["mean"] == pytest.approx(0.7)
        assert best["metrics"]["success"]["std"] == pytest.approx(0.1)
        assert best["metrics"]["length"]["mean"] == pytest.approx(110)
        assert rows[1]["metrics"]["success"]["std"] == 0.0

        rows = leaderboard_rows(store, "key_to_door", SUCCESS_THEN_SHORT,
                                include_status=("finished", "running"))
        assert [r["algo"] for r in rows] == ["ippo", "ppo", "random"]


def test_ranking_direction_and_tie_break(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        _evaluated(store, "slow", 1.0, 200, algo="slow")
        _evaluated(store, "fast", 1.0, 50, algo="fast")
        _evaluated(store, "weak", 0.5, 10, algo="weak")

        rows = leaderboard_rows(store, "key_to_door", SUCCESS_THEN_SHORT)
        assert [(r["rank"], r["algo"]) for r in rows] == [(1, "fast"), (2, "slow"), (3, "weak")]

        lower_success = (Metric("success", False), Metric("length", True))
        rows = leaderboard_rows(store, "key_to_door", lower_success)
        assert [r["algo"] for r in rows] == ["weak", "slow", "fast"]

        rows = leaderboard_rows(store, "key_to_door", (Metric("length", False),))
        assert [r["algo"] for r in rows] == ["weak", "fast", "slow"]


def test_full_ties_share_a_rank_and_missing_metrics_sort_last(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        _evaluated(store, "a", 1.0, 50, algo="a")
        _evaluated(store, "b", 1.0, 50, algo="b")
        _run(store, "c", algo="c")
        store.add_evaluation("c", [{"length": 1.0}])  # no success key at all
        rows = leaderboard_rows(store, "key_to_door", SUCCESS_THEN_SHORT)
        assert [(r["rank"], r["algo"]) for r in rows] == [(1, "a"), (1, "b"), (3, "c")]
        assert rows[2]["metrics"]["success"] == {"mean": None, "std": None}


def test_rerun_seed_counts_once(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        _evaluated(store, "old", 0.0, 100, seed=3)
        _evaluated(store, "new", 1.0, 100, seed=3)
        [row] = leaderboard_rows(store, "key_to_door", SUCCESS_THEN_SHORT)
        assert row["n_seeds"] == 1 and row["run_ids"] == ["new"]
        assert row["metrics"]["success"]["mean"] == 1.0


@pytest.fixture
def rows(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        _evaluated(store, "ppo0", 0.6, 100, algo="ppo", seed=0)
        _evaluated(store, "ppo1", 0.8, 120, algo="ppo", seed=1)
        _evaluated(store, "rnd0", 0.1, 300, algo="random", seed=0)
        yield leaderboard_rows(store, "key_to_door", SUCCESS_THEN_SHORT)


def _with_reward(store, run_id, reward, success, *, variant="default", algo="ppo", seed=0,
                 n_robots=9):
    store.create_run(run_id, task="key_to_door", algo=algo, backend="pymunk", variant=variant,
                     seed=seed, config={"sections": {"task": {"reward": reward,
                                                              "n_robots": n_robots}}},
                     run_dir=None, steps_budget=10)
    store.set_status(run_id, "finished")
    store.add_evaluation(run_id, [{"success": success, "length": 100.0}])


def test_variants_and_reward_settings_never_share_a_ranking(tmp_path):
    """The issue's example: ppo on door_opening shared rank 2 with random on full."""
    with Store(tmp_path / "results.sqlite") as store:
        _with_reward(store, "a", "sparse", 0.9, variant="full", algo="heuristic")
        _with_reward(store, "b", "sparse", 0.0, variant="full", algo="random")
        _with_reward(store, "c", "sparse", 0.5, variant="door_opening", algo="ppo")
        _with_reward(store, "d", "dense", 0.7, variant="full", algo="ppo")
        _with_reward(store, "e", "sparse", 0.4, variant="full", algo="ppo")
        rows = leaderboard_rows(store, "key_to_door", SUCCESS_THEN_SHORT)
    got = [(r["variant"], r["reward"], r["rank"], r["algo"]) for r in rows]
    assert got == [("full", "sparse", 1, "heuristic"), ("full", "sparse", 2, "ppo"),
                   ("full", "sparse", 3, "random"), ("door_opening", "sparse", 1, "ppo"),
                   ("full", "dense", 1, "ppo")]
    table = format_rows(rows, SUCCESS_THEN_SHORT, "table").splitlines()
    assert table[5] == "" and table[7] == ""  # a blank line between rankings
    assert "options" not in table[0]  # every run has the same other task options


def test_runs_with_other_task_options_never_share_a_ranking(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        _with_reward(store, "a", "sparse", 0.9, algo="heuristic")
        _with_reward(store, "b", "sparse", 0.5, algo="ppo", n_robots=4)
        _with_reward(store, "c", "sparse", 0.1, algo="random")
        rows = leaderboard_rows(store, "key_to_door", SUCCESS_THEN_SHORT)
    assert [(r["options"], r["rank"], r["algo"]) for r in rows] == [
        ("n_robots=9", 1, "heuristic"), ("n_robots=9", 2, "random"), ("n_robots=4", 1, "ppo")]
    table = format_rows(rows, SUCCESS_THEN_SHORT, "table").splitlines()
    assert table[0].split()[-1] == "options" and table[-1].endswith("n_robots=4")


def test_format_table(rows):
    text = format_rows(rows, SUCCESS_THEN_SHORT, "table")
    lines = text.splitlines()
    assert lines[0].split() == ["rank", "algo", "backend", "variant", "reward", "success",
                                "rate", "length", "n_seeds"]
    assert "0.7 ± 0.1" in lines[2] and "110 ± 10" in lines[2]
    assert lines[2].split()[:2] == ["1", "ppo"] and lines[3].split()[:2] == ["2", "random"]
    assert len({len(line) for line in lines[:2]}) == 1  # fixed width: header as wide as rule


def test_format_csv(rows):
    parsed = list(csv.DictReader(io.StringIO(format_rows(rows, SUCCESS_THEN_SHORT, "csv"))))
    assert list(parsed[0]) == ["rank", "algo", "backend", "variant", "reward", "success_mean",
                               "success_std", "length_mean", "length_std", "n_seeds", "seeds",
                               "run_ids", "options", "algo_options", "steps_budget", "source",
                               "reference", "success_normalized", "length_normalized"]
    assert parsed[0]["algo"] == "ppo" and float(parsed[0]["success_mean"]) == pytest.approx(0.7)
    assert parsed[0]["run_ids"] == "ppo0;ppo1"


def test_format_json(rows):
    parsed = json.loads(format_rows(rows, SUCCESS_THEN_SHORT, "json"))
    assert [r["algo"] for r in parsed] == ["ppo", "random"]
    assert parsed[0]["metrics"]["length"]["mean"] == pytest.approx(110)


def test_format_unknown(rows):
    with pytest.raises(ValueError, match="'html'.*table, csv, json"):
        format_rows(rows, SUCCESS_THEN_SHORT, "html")
