"""Nothing hidden (issue #30): `harness runs` lists every run; the leaderboard keeps runs of
other algorithm options or budgets apart, names the runs that are not on it with the command
that puts them there, shows the reference runs beside the user's (read into memory, the
user's store untouched) and the thesis's figures as quoted rows, and gives every ranked row a
normalised score between the random and heuristic anchors."""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path

import pytest

from harness.api import Metric
from harness.run.archive import archive_run
from leaderboard import report, thesis
from leaderboard.overlay import StoreCopy
from leaderboard.page import TaskInfo, build_report
from leaderboard.runs import format_runs, run_rows
from leaderboard.store import Store

RANKING = (Metric("success", True, "success"), Metric("length", False, "episode length"))
REPO = Path(__file__).resolve().parent.parent


def _run(store, run_id, algo="ppo", *, task="toy_walk", seed=0, status="finished",
         success=None, length=None, algo_options=None, steps=1000, done=None,
         error=None, parent=None, stage=None, run_dir=None, variant="near",
         backend="toy_flat", reward=None):
    """A run as the runner records it: its config's sections, an evaluation if given."""
    config = {"task": task, "algo": algo, "backend": backend, "variant": variant,
              "seed": seed, "steps": steps,
              "sections": {"task": {"length": 4, **({"reward": reward} if reward else {})},
                           "run": {"eval_episodes": 2},
                           algo: dict(algo_options or {})}}
    store.create_run(run_id, task=task, algo=algo, backend=backend, variant=variant,
                     seed=seed, config=config, run_dir=run_dir, steps_budget=steps,
                     parent_run=parent, stage=stage)
    if status != "running":
        store.set_status(run_id, status, error=error,
                         steps_done=steps if done is None else done)
    elif done is not None:
        store.set_steps_done(run_id, done)
    if success is not None:
        store.add_evaluation(run_id, [{"success": success, "length": length}] * 2)
    return config


# --- entries and normalised scores ----------------------------------------------------

def test_a_run_of_other_algorithm_options_is_a_row_of_its_own_labelled(tmp_path):
    """The issue's case: a sticky.stickiness=5 run vanished behind a later default run of
    the same seed."""
    with Store(tmp_path / "s.sqlite") as store:
        _run(store, "sticky5", "sticky", algo_options={"stickiness": 5}, success=0.9, length=5)
        _run(store, "default", "sticky", algo_options={"stickiness": 0}, success=0.5, length=9)
        _run(store, "rerun", "sticky", algo_options={"stickiness": 0}, success=0.6, length=8)
        _run(store, "short", "sticky", algo_options={"stickiness": 0}, success=0.1, length=9,
             steps=10)
        rows = report.leaderboard_rows(store, "toy_walk", RANKING)
        unranked = report.unranked_rows(store, "toy_walk", {i for r in rows for i in r["run_ids"]})
    got = [(r["rank"], r["algo_options"], r["steps_budget"], r["run_ids"]) for r in rows]
    assert got == [(1, "sticky.stickiness=5", 1000, ["sticky5"]),
                   (2, "sticky.stickiness=0", 1000, ["rerun"]),
                   (3, "sticky.stickiness=0", 10, ["short"])]
    # the seed run twice counts with its newer run; the older is named, not dropped
    [older] = unranked
    assert older["run_id"] == "default" and "counts with its newer run rerun" in older["why"]
    assert older["command"] is None
    table = report.format_rows(rows, RANKING, "table")
    assert table.splitlines()[0].split()[-3:] == ["budget", "algo", "options"]
    assert "sticky.stickiness=5" in table and "1,000" in table


def test_normalised_scores_put_random_at_0_and_heuristic_at_1(tmp_path):
    with Store(tmp_path / "s.sqlite") as store:
        _run(store, "rnd", "random", success=0.0, length=12)
        _run(store, "heur", "heuristic", success=1.0, length=4)
        _run(store, "ppo", "ppo", success=0.5, length=2)
        _run(store, "far", "ppo", success=0.5, length=2, variant="far")  # no anchors there
        rows = report.leaderboard_rows(store, "toy_walk", RANKING)
    by = {(r["variant"], r["algo"]): r for r in rows}
    assert by["near", "random"]["normalized"] == {"success": 0.0, "length": 0.0}
    assert by["near", "heuristic"]["normalized"] == {"success": 1.0, "length": 1.0}
    # length: lower is better; 2 steps is a quarter of the way past the heuristic's 4
    assert by["near", "ppo"]["normalized"] == {"success": 0.5, "length": pytest.approx(1.25)}
    assert by["near", "ppo"]["anchors"] == {
        "random": {"source": "runs", "backend": "toy_flat", "run_ids": ["rnd"], "reference": []},
        "heuristic": {"source": "runs", "backend": "toy_flat", "run_ids": ["heur"],
                      "reference": []}}
    assert by["far", "ppo"]["normalized"] == {"success": None, "length": None}
    assert by["far", "ppo"]["anchors"] is None
    note = report.anchors_note(rows)
    assert ("near: random from your runs (toy_flat), heuristic from your runs (toy_flat)"
            in note)
    assert "far: none" in note
    assert "length norm" in report.format_rows(rows, RANKING, "table").splitlines()[0]


def test_fixed_policies_anchor_every_reward_setting_of_their_scene(tmp_path):
    """A fixed policy plays the same episodes whatever the reward: anchors made under one
    reward setting normalise a run trained under another, and say so."""
    with Store(tmp_path / "s.sqlite") as store:
        _run(store, "rnd", "random", success=0.0, length=12, reward="sparse")
        _run(store, "heur", "heuristic", success=1.0, length=4, reward="sparse")
        _run(store, "ppo", "ppo", success=0.5, length=8, reward="opendoor")
        _run(store, "far", "ppo", success=0.5, length=8, reward="opendoor", variant="far")
        rows = report.leaderboard_rows(store, "toy_walk", RANKING)
    by = {r["run_ids"][0]: r for r in rows}
    assert by["ppo"]["normalized"] == {"success": 0.5, "length": 0.5}
    assert by["ppo"]["anchors"]["random"]["reward"] == "sparse"
    assert "reward" not in by["rnd"]["anchors"]["random"]   # its own setting's
    assert by["far"]["anchors"] is None                      # another scene: none
    assert "reward sparse: a fixed policy plays the same episodes" in report.anchors_note(rows)


def test_a_row_is_normalised_against_the_anchors_of_its_own_backend(tmp_path):
    with Store(tmp_path / "s.sqlite") as store:
        _run(store, "rnd", "random", success=0.0, length=12)
        _run(store, "heur", "heuristic", success=1.0, length=4)
        _run(store, "rnd3d", "random", success=0.0, length=20, backend="toy_3d")
        _run(store, "heur3d", "heuristic", success=0.5, length=10, backend="toy_3d")
        _run(store, "ppo3d", "ppo", success=0.5, length=10, backend="toy_3d")
        _run(store, "ppo", "ppo", success=0.5, length=8)
        rows = report.leaderboard_rows(store, "toy_walk", RANKING)
    by = {r["run_ids"][0]: r for r in rows}
    assert by["ppo3d"]["normalized"] == {"success": 1.0, "length": 1.0}
    assert by["ppo3d"]["anchors"]["random"]["run_ids"] == ["rnd3d"]
    assert by["ppo"]["normalized"] == {"success": 0.5, "length": 0.5}


def test_reference_rows_stand_beside_the_users_and_anchor_where_the_user_has_none(tmp_path):
    with Store(tmp_path / "s.sqlite") as store:
        _run(store, "ref-rnd", "random", success=0.0, length=12)
        _run(store, "ref-heur", "heuristic", success=1.0, length=4)
        _run(store, "ref-ppo", "ppo", success=1.0, length=6)
        _run(store, "mine", "ppo", success=0.5, length=8)
        reference = {"ref-rnd": "random-toy", "ref-heur": "heuristic-toy", "ref-ppo": "ppo-toy"}
        rows = report.leaderboard_rows(store, "toy_walk", RANKING, reference=reference)
    assert [(r["algo"], r["source"], r["reference"]) for r in rows] == [
        ("heuristic", "reference", ["heuristic-toy"]), ("ppo", "reference", ["ppo-toy"]),
        ("ppo", "runs", []), ("random", "reference", ["random-toy"])]
    mine = rows[2]
    assert mine["normalized"]["success"] == 0.5 and mine["normalized"]["length"] == 0.5
    assert mine["anchors"]["random"] == {"source": "reference", "backend": "toy_flat",
                                         "run_ids": ["ref-rnd"], "reference": ["random-toy"]}
    assert "random from reference random-toy" in report.anchors_note(rows)
    assert report.format_rows(rows, RANKING, "table").splitlines()[0].split()[-1] == "source"


def test_unranked_runs_are_named_with_the_command_that_puts_them_on_the_table(tmp_path):
    with Store(tmp_path / "s.sqlite") as store:
        _run(store, "done", success=1.0, length=4)
        _run(store, "stopped", status="interrupted", done=400)
        _run(store, "broke", status="failed", done=100, error="crashed: boom\ntraceback")
        _run(store, "going", status="running", done=50)
        _run(store, "unevaluated")
        _run(store, "pipeline", "ppo_gail", status="interrupted", done=0)
        _run(store, "expert", "ppo", status="interrupted", done=10, parent="pipeline",
             stage="expert", seed=1)
        rows = report.leaderboard_rows(store, "toy_walk", RANKING)
        unranked = report.unranked_rows(store, "toy_walk", rows[0]["run_ids"])
    by = {r["run_id"]: r for r in unranked}
    assert list(by) == ["stopped", "broke", "going", "unevaluated", "pipeline", "expert"]
    assert by["stopped"]["why"] == "interrupted at 400 of 1,000 agent-steps"
    assert by["stopped"]["resume"] == "harness run --resume stopped"
    assert by["broke"]["error"] == "crashed: boom" and by["broke"]["status"] == "failed"
    assert by["going"]["why"].startswith("running: 50 of 1,000 agent-steps so far")
    assert by["unevaluated"]["resume"] is None
    assert by["unevaluated"]["command"] == "harness eval unevaluated"
    # a stage resumes with its pipeline
    assert by["expert"]["resume"] == "harness run --resume pipeline"
    assert "stage expert of run pipeline" in by["expert"]["why"]
    text = report.format_unranked(unranked)
    assert text.startswith("not ranked (6 runs):")
    assert "      resume: harness run --resume stopped" in text


def test_ratings_name_reference_players_and_normalise_between_the_fixed_ones(tmp_path):
    with Store(tmp_path / "s.sqlite") as store:
        _run(store, "mine", "ppo", task="toy_tug")
        _run(store, "theirs", "ppo", task="toy_tug", seed=1)
        for g in range(12):
            for a, b, winner in (("heuristic", "random", "a" if g % 4 else "b"),
                                 ("mine", "random", "a" if g % 2 else "b"),
                                 ("ref:best", "mine", "a" if g % 3 else "b")):
                store.add_match(task="toy_tug", player_a=a, player_b=b, side_a=None,
                                winner=winner, score_a=1, score_b=0, length=5, seed=g)
        rows = report.rating_rows(store, "toy_tug", bootstrap=0, reference={"theirs": "best"})
        alone = report.rating_rows(store, "toy_tug", bootstrap=0, reference={"theirs": "best"},
                                   without_reference=True)
    by = {r["player"]: r for r in rows}
    # ref:best, as a match names it, is the reference run 'theirs'
    assert set(by) == {"theirs", "mine", "heuristic", "random"}
    assert by["theirs"]["source"] == "reference" and by["theirs"]["reference"] == ["best"]
    assert by["random"]["source"] == "fixed" and by["mine"]["source"] == "runs"
    assert by["random"]["normalized"]["rating"] == 0.0
    assert by["heuristic"]["normalized"]["rating"] == pytest.approx(1.0)
    assert all(r["kind"] == "rated" for r in rows)
    assert {r["player"] for r in alone} == {"mine", "heuristic", "random"}
    table = report.format_rating_rows(rows, "table")
    assert "reference best" in table and "norm: random = 0, heuristic = 1" in table


# --- the thesis's figures -----------------------------------------------------------------

def test_every_thesis_figure_names_a_claim_whose_thesis_text_holds_its_number():
    claims = {}
    for suite in sorted((REPO / "suites").glob("chapter*.toml")):
        for claim in tomllib.loads(suite.read_text())["claim"]:
            claims[claim["id"]] = claim
    assert thesis.FIGURES
    for figure in thesis.FIGURES:
        claim = claims[figure.claim]
        assert f"{figure.value:g}" in claim["thesis"], figure
        selected = claim.get("select") or claim["a"]
        assert (selected["task"], selected["algo"]) == (figure.task, figure.algo), figure
        assert selected.get("variant", figure.variant) == figure.variant, figure
    [hil] = [r for r in thesis.quoted_rows("key_to_door") if r["claim"] == "5.1-exp4-hil"]
    assert hil["label"] == "thesis (Unity ML-Agents, 90 M steps): episode length ≈ 500"
    assert (hil["kind"], hil["rank"], hil["source"]) == ("quoted", None, "thesis")
    assert (hil["reward"], hil["options"]) == ("sparse", "button=fixed")
    assert hil["metrics"] == {"length": {"mean": 500.0, "std": None}}


# --- harness runs -------------------------------------------------------------------------

def test_harness_runs_lists_every_run_with_steps_setting_and_resume(toy_cli, results, capsys):
    assert toy_cli("run", "--task", "toy_walk", "--algo", "toy_learner", "--steps", "300",
                   "--set", "toy_learner.interrupt_at=100", "--set", "run.eval_episodes=2",
                   "--set", "run.progress=false") == 130
    assert toy_cli("run", "--task", "toy_walk", "--algo", "toy_learner", "--seed", "1",
                   "--set", "toy_learner.crash_at=50", "--set", "run.progress=false") == 1
    assert toy_cli("run", "--task", "toy_walk", "--algo", "toy_random",
                   "--set", "run.eval_episodes=2") == 0
    capsys.readouterr()
    assert toy_cli("runs", "--results", str(results), "--format", "json") == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["status"] for r in rows] == ["interrupted", "failed", "finished"]
    stopped, crashed, done = rows
    assert (stopped["steps_done"], stopped["steps_budget"]) == (100, 300)
    assert stopped["setting"] == {"run.eval_episodes": 2, "run.progress": False,
                                  "toy_learner.interrupt_at": 100}
    flag = f" --results {results.resolve()}"
    assert stopped["resume"] == f"harness run --resume {stopped['run_id']}{flag}"
    assert crashed["error"].startswith("RuntimeError: toy crash") or "toy crash" in crashed["error"]
    assert crashed["resume"] == f"harness run --resume {crashed['run_id']}{flag}"
    assert done["resume"] is None and done["evaluated"] is True
    assert done["setting"] == {"run.eval_episodes": 2}

    assert toy_cli("runs", "--results", str(results)) == 0
    text = capsys.readouterr().out
    assert "interrupted" in text and "100 of 300" in text
    assert "toy_learner.interrupt_at=100" in text
    assert f"      harness run --resume {stopped['run_id']}{flag}" in text
    assert text.rstrip().endswith("3 runs: 1 interrupted, 1 failed, 1 finished")

    assert toy_cli("runs", "--results", str(results), "--status", "failed",
                   "--format", "json") == 0
    assert [r["run_id"] for r in json.loads(capsys.readouterr().out)] == [crashed["run_id"]]
    assert toy_cli("runs", "--results", str(results / "none")) == 0
    assert "no runs recorded" in capsys.readouterr().out
    assert not (results / "none").exists()


def test_run_rows_say_when_defaults_are_unknown(tmp_path):
    with Store(tmp_path / "s.sqlite") as store:
        _run(store, "r", status="interrupted", done=3)
        rows = run_rows(store)
    assert rows[0]["setting"] is None and rows[0]["resume"] == "harness run --resume r"
    assert "defaults unknown" in format_runs(rows, "text")


# --- the leaderboard command: unranked runs, reference runs, the store left as it was -------

def test_leaderboard_names_unranked_runs_under_its_table(toy_cli, results, capsys):
    assert toy_cli("run", "--task", "toy_walk", "--algo", "toy_random",
                   "--set", "run.eval_episodes=2") == 0
    assert toy_cli("run", "--task", "toy_walk", "--algo", "toy_learner", "--steps", "300",
                   "--set", "toy_learner.interrupt_at=100", "--set", "run.progress=false") == 130
    capsys.readouterr()
    assert toy_cli("leaderboard", "--task", "toy_walk") == 0
    text = capsys.readouterr().out
    table, _, below = text.partition("not ranked (1 run):")
    assert "toy_random" in table and "toy_learner" not in table
    assert "interrupted at 100 of 300 agent-steps" in below
    assert "resume: harness run --resume toy_walk-toy_learner" in below
    assert toy_cli("leaderboard", "--task", "toy_walk", "--format", "json") == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["kind"], r["algo"]) for r in rows] == [("ranked", "toy_random"),
                                                      ("unranked", "toy_learner")]
    assert rows[1]["resume"].startswith("harness run --resume toy_walk-toy_learner")


def _reference_archive(reference: Path, name: str, task: str, algo: str, *, variant: str,
                       sections: dict, episodes=(), matches=(), tmp: Path) -> str:
    """A reference archive made the way `harness archive` makes one, of a run recorded
    here (no training: a store row, its config and evaluation, its games)."""
    results = tmp / f"made-{name}"
    run_id = f"{task}-{algo}-{name}"
    run_dir = results / "runs" / run_id
    run_dir.mkdir(parents=True)
    config = {"task": task, "algo": algo, "backend": "pymunk", "variant": variant, "seed": 0,
              "steps": 0 if algo in ("random", "heuristic") else 1000, "sections": sections}
    (run_dir / "config.json").write_text(json.dumps(config))
    with Store(results / "leaderboard.sqlite") as store:
        store.create_run(run_id, task=task, algo=algo, backend="pymunk", variant=variant,
                         seed=0, config=config, run_dir=run_dir, steps_budget=config["steps"])
        store.set_status(run_id, "finished", steps_done=config["steps"])
        if episodes:
            store.add_evaluation(run_id, list(episodes))
        for g, (other, winner) in enumerate(matches):
            store.add_match(task=task, player_a=run_id, player_b=other, side_a="blue",
                            winner=winner, score_a=1, score_b=0, length=30, seed=g)
    archive_run(run_id, out=reference / name, results=results)
    return run_id


@pytest.fixture
def reference_dir(tmp_path, monkeypatch):
    """$HARNESS_REFERENCE: key_to_door's random and heuristic, a rated volleyball run."""
    reference = tmp_path / "reference"
    reference.mkdir()
    k2d = {"task": {"reward": "sparse", "button": "fixed"}}
    made = {
        "random": _reference_archive(
            reference, "key_to_door-random", "key_to_door", "random", variant="full",
            sections=k2d, tmp=tmp_path,
            episodes=[{"success": 0.0, "length": 4000.0}] * 3),
        "heuristic": _reference_archive(
            reference, "key_to_door-heuristic", "key_to_door", "heuristic", variant="full",
            sections=k2d, tmp=tmp_path,
            episodes=[{"success": 1.0, "length": 1500.0 + 100 * i} for i in range(3)]),
        "volleyball": _reference_archive(
            reference, "volleyball-ppo", "volleyball", "ppo", variant="point",
            sections={"task": {"reward": "dense", "n_rays": 0}}, tmp=tmp_path,
            episodes=[{"length": 180.0}],
            matches=[("random", "a")] * 7 + [("random", "b")] * 3
            + [("heuristic", "a")] * 4 + [("heuristic", "b")] * 6),
    }
    monkeypatch.setenv("HARNESS_REFERENCE", str(reference))
    return made


@pytest.fixture
def real_cli(results):
    from harness import plugins
    from harness.cli import main

    found = plugins.build(entry_points=False)

    def call(*argv):
        return main(list(argv), plugins=found)

    return call


def test_an_empty_results_directory_shows_reference_rows_with_a_normalised_score(
        real_cli, reference_dir, results, capsys):
    assert real_cli("leaderboard", "--task", "key_to_door", "--format", "json",
                    "--results", str(results)) == 0
    rows = json.loads(capsys.readouterr().out)
    ranked = {r["algo"]: r for r in rows if r["kind"] == "ranked"}
    assert set(ranked) == {"random", "heuristic"}
    for algo, row in ranked.items():
        assert row["source"] == "reference" and row["reference"] == [f"key_to_door-{algo}"]
        assert row["run_ids"] == [reference_dir[algo]]
    assert ranked["random"]["normalized"] == {"success": 0.0, "length": 0.0}
    assert ranked["heuristic"]["normalized"] == {"success": 1.0, "length": 1.0}
    assert ranked["heuristic"]["anchors"]["random"]["source"] == "reference"
    quoted = [r for r in rows if r["kind"] == "quoted"]
    assert {r["algo"] for r in quoted} == {"ppo", "hrl", "hil"}
    assert all(r["rank"] is None and "normalized" not in r for r in quoted)  # never ranked
    assert not results.exists()  # a read: nothing written, not even the directory

    assert real_cli("leaderboard", "--task", "key_to_door", "--results", str(results)) == 0
    text = capsys.readouterr().out
    assert "reference key_to_door-heuristic" in text
    assert "anchors full/sparse: random from reference key_to_door-random" in text
    assert "thesis (Unity ML-Agents, 90 M steps): episode length ≈ 500" in text

    assert real_cli("leaderboard", "--task", "key_to_door", "--no-reference",
                    "--results", str(results)) == 0
    assert "no runs recorded" in capsys.readouterr().out


def test_volleyball_has_a_rated_reference_row(real_cli, reference_dir, results, capsys):
    assert real_cli("leaderboard", "--task", "volleyball", "--format", "json",
                    "--results", str(results)) == 0
    rows = json.loads(capsys.readouterr().out)
    rated = {r["player"]: r for r in rows if r["kind"] == "rated"}
    assert set(rated) == {reference_dir["volleyball"], "random", "heuristic"}
    row = rated[reference_dir["volleyball"]]
    assert row["source"] == "reference" and row["reference"] == ["volleyball-ppo"]
    assert row["games"] == 20 and row["normalized"]["rating"] is not None
    assert rated["random"]["rating"] == pytest.approx(1200)
    assert {r["metric"] for r in rows if r["kind"] == "quoted"} == {"length", "rating"}


def test_the_users_store_is_read_not_written_and_reference_runs_stay_out_of_it(
        toy_cli, real_cli, reference_dir, results, tmp_path, capsys):
    with Store(results / "leaderboard.sqlite") as store:
        _run(store, "mine", "ppo", task="key_to_door", variant="full", success=0.5,
             length=2750)
        store.conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    path = results / "leaderboard.sqlite"
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    assert real_cli("leaderboard", "--task", "key_to_door", "--format", "json",
                    "--results", str(results)) == 0
    rows = json.loads(capsys.readouterr().out)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before
    with Store(path) as store:
        assert [r["run_id"] for r in store.runs()] == ["mine"]
    ranked = [r for r in rows if r["kind"] == "ranked"]
    # "mine" has no reward option: another setting than the reference anchors'
    assert {r["source"] for r in ranked} == {"runs", "reference"}
    report_dir = tmp_path / "report"
    assert real_cli("report", "--task", "key_to_door", "--results", str(results),
                    "--out", str(report_dir), "--bootstrap", "50") == 0
    page = (report_dir / "index.html").read_text()
    assert "reference key_to_door-heuristic" in page
    assert "The thesis&#x27;s figures (quoted, not ranked)" in page
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before


def test_store_copy_keeps_paths_of_the_original_directory(tmp_path):
    with Store(tmp_path / "results" / "leaderboard.sqlite") as store:
        _run(store, "r", run_dir=tmp_path / "results" / "runs" / "r")
        copy = StoreCopy(store)
    try:
        assert copy.get_run("r")["run_dir"] == str((tmp_path / "results" / "runs" / "r"))
        copy.create_run("added", task="t", algo="a", backend="b", variant="v", seed=0,
                        config={}, run_dir=None, steps_budget=1)
    finally:
        copy.close()
    with Store(tmp_path / "results" / "leaderboard.sqlite") as store:
        assert [r["run_id"] for r in store.runs()] == ["r"]


# --- the report ----------------------------------------------------------------------------

def test_the_reports_curves_and_seed_counts_use_finished_runs_only(tmp_path, monkeypatch):
    from leaderboard import page

    drawn = []
    curve = page._Builder.curve

    def recording(self, task, variant, reward, options, key, entries, anchors):
        drawn.append((key, {label: [r["run_id"] for r in runs]
                            for label, runs in entries.items()}))
        return curve(self, task, variant, reward, options, key, entries, anchors)

    monkeypatch.setattr(page._Builder, "curve", recording)
    info = TaskInfo("toy_walk", RANKING)
    with Store(tmp_path / "results" / "leaderboard.sqlite") as store:
        for run_id, status in (("ok", "finished"), ("broke", "failed")):
            _run(store, run_id, status=status, done=500,
                 **({"success": 1.0, "length": 4} if status == "finished" else {}))
            store.add_metrics_many(run_id, [(s, "length", 10 - s / 100) for s in range(0, 500, 50)])
        paths = build_report(store, [info], tmp_path / "report", reps=50)
    page = paths["html"].read_text()
    data = json.loads(paths["json"].read_text())
    assert [u["run_id"] for u in data[0]["unranked"]] == ["broke"]
    assert "Not on the tables (1 run)" in page and "harness run --resume broke" in page
    assert data[0]["settings"][0]["rows"][0]["n_seeds"] == 1
    assert drawn == [("length", {"ppo/toy_flat": ["ok"]})]  # the failed run is no seed
