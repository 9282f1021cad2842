"""Reference results (harness/run/reference.py): entries read from their archives in
reference/, a broken one skipped naming it, ref:NAME wherever a run id is taken (matches
recorded under that name, eval, demo record, the hierarchical methods' load_run), and
nothing ever written into reference/."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import pytest

import toy_task
from harness import run as runner
from harness.api import RunConfig
from harness.cli import main
from harness.errors import UsageError
from harness.run import reference
from harness.run.archive import archive_run, load_archive, write_archive_manifest
from leaderboard.store import Store

QUIET = ["run.progress=false"] + (
    ["run.rating_games=0"] if "rating_games" in {f.name for f in dataclasses.fields(RunConfig)}
    else [])  # no rating games a test did not ask for


@pytest.fixture
def ref(tmp_path, monkeypatch):
    """An empty reference directory that $HARNESS_REFERENCE points to."""
    folder = tmp_path / "reference"
    folder.mkdir()
    monkeypatch.setenv(reference.REFERENCE_ENV, str(folder))
    return folder


def _run(results, plugins, task, algo, *, steps=None, sets=()):
    pm, registry = plugins
    return runner.run(runner.RunSpec.from_sources(task=task, algo=algo, steps=steps,
                                                  sets=[*QUIET, "run.eval_episodes=3", *sets]),
                      results=results, pm=pm, registry=registry)


def _tug_entries(results, ref):
    """toy_tug entries ``tug-heuristic`` (task.half=2; 6 games against random, 4 against the
    random entry) and ``tug-random``; returns (plugins, {name: run id})."""
    plugins = toy_task.tug_plugins()
    heuristic = _run(results, plugins, "toy_tug", "heuristic", sets=["task.half=2"]).run_id
    rand = _run(results, plugins, "toy_tug", "random", sets=["task.half=2"]).run_id
    runner.match(heuristic, "random", games=6, results=results, registry=plugins[1])
    runner.match(heuristic, rand, games=4, results=results, registry=plugins[1])
    for name, run_id in (("tug-heuristic", heuristic), ("tug-random", rand)):
        archive_run(run_id, out=ref / name, results=results, registry=plugins[1])
    return plugins, {"tug-heuristic": heuristic, "tug-random": rand}


def _learner_entry(results, ref, toy_plugins, name="walk-learner"):
    done = _run(results, toy_plugins, "toy_walk", "toy_learner", steps=300,
                sets=["toy_learner.learn_rate=0.05"])
    archive_run(done.run_id, out=ref / name, results=results, registry=toy_plugins[1])
    return done.run_id


def _digest(folder: Path) -> dict[str, str]:
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_entries_are_read_from_their_archives(tmp_path, results, ref):
    plugins, ids = _tug_entries(results, ref)
    (ref / "notes").mkdir()  # a folder without a manifest is no entry, and no warning
    found = reference.entries(registry=plugins[1])
    assert [e.name for e in found] == ["tug-heuristic", "tug-random"]
    heuristic = found[0]
    assert (heuristic.run_id, heuristic.task, heuristic.algo, heuristic.variant,
            heuristic.backend, heuristic.seed, heuristic.status) == (
        ids["tug-heuristic"], "toy_tug", "heuristic", "default", "toy_flat", 0, "finished")
    assert heuristic.path == ref / "tug-heuristic" and heuristic.player == "ref:tug-heuristic"
    assert heuristic.setting == {"task.half": 2}  # run.* and defaults are not a setting
    assert heuristic.steps_budget == heuristic.steps_done == 0 and not heuristic.quoted
    assert heuristic.command.startswith("harness run --task toy_tug --algo heuristic")
    with Store(results / "leaderboard.sqlite") as store:
        games = [m for m in store.matches() if m["player_b"] == "random"]
        evaluation = store.latest_evaluation(ids["tug-heuristic"])
    won = sum(1 for g in games if g["winner"] == "a") + 0.5 * sum(
        1 for g in games if g["winner"] == "draw")
    assert heuristic.headline == {"length": evaluation["summary"]["mean"]["length"],
                                  reference.WIN_RATE: won / 6}
    assert reference.WIN_RATE not in found[1].headline  # it never played `random`

    # reference.json: how it was made, the ranking it had, quoted
    (ref / "tug-random" / reference.ENTRY_FILE).write_text(json.dumps(
        {"command": "python scripts/make_reference.py --only tug", "ranking": ["success"],
         "quoted": True}))
    write_archive_manifest(ref / "tug-random")
    made = reference.resolve("ref:tug-random")  # no registry: reference.json's ranking
    assert made.command == "python scripts/make_reference.py --only tug" and made.quoted
    assert list(made.headline) == ["success"]
    assert reference.resolve("tug-random").run_id == ids["tug-random"]


def test_a_broken_entry_is_skipped_naming_it_and_an_unknown_name_lists_the_valid_ones(
        results, ref, capsys):
    _tug_entries(results, ref)
    log = ref / "tug-random" / "run" / "log.txt"
    log.write_text(log.read_text() + "x")
    with pytest.warns(reference.ReferenceWarning, match="'tug-random'.*log.txt"):
        assert [e.name for e in reference.entries()] == ["tug-heuristic"]
    with pytest.raises(UsageError, match="tug-random.*log.txt"):
        reference.resolve("ref:tug-random")
    with pytest.raises(UsageError, match=r"no reference entry 'nope' .*valid: tug-heuristic$"):
        reference.resolve("ref:nope")
    assert main(["match", "ref:nope", "random", "--games", "2", "--task", "toy_tug",
                 "--results", str(results)], plugins=toy_task.tug_plugins()) == 2
    assert "valid: tug-heuristic" in capsys.readouterr().err
    assert main(["list", "reference"], plugins=toy_task.tug_plugins()) == 0
    out = capsys.readouterr()
    assert "tug-heuristic" in out.out and "tug-random" not in out.out
    assert "'tug-random'" in out.err and "skipped" in out.err


def test_the_reference_directory(tmp_path, monkeypatch):
    monkeypatch.delenv(reference.REFERENCE_ENV, raising=False)
    import harness

    assert reference.reference_dir() == Path(harness.__file__).resolve().parent.parent / "reference"
    monkeypatch.setenv(reference.REFERENCE_ENV, str(tmp_path / "none"))
    assert reference.reference_dir() == tmp_path / "none"
    assert reference.entries() == []  # missing: no entries, no error
    with pytest.raises(UsageError, match="it holds none"):
        reference.resolve("anything")
    (tmp_path / "none" / "bad,name").mkdir(parents=True)
    (tmp_path / "none" / "bad,name" / "manifest.json").write_text("{}")
    with pytest.warns(reference.ReferenceWarning, match="ref:NAME can spell"):
        assert reference.entries() == []


def test_add_to_store_records_every_entry_once_with_its_matches(results, ref):
    _, ids = _tug_entries(results, ref)
    with Store(":memory:") as store:
        named = reference.add_to_store(store)
        assert named == {v: k for k, v in ids.items()}
        assert {r["run_id"] for r in store.runs()} == set(ids.values())
        with Store(results / "leaderboard.sqlite") as original:
            assert store.matches() == original.matches()  # the shared 4 games once
        assert store.get_run(ids["tug-random"])["run_dir"] == str(ref / "tug-random" / "run")
        assert reference.add_to_store(store) == named  # held already: left as it is
        assert len(store.matches()) == 10


def test_without_curves_an_entry_is_recorded_with_its_evaluations_and_no_metric_rows(
        results, ref, toy_plugins):
    run_id = _learner_entry(results, ref, toy_plugins)
    with Store(":memory:") as bare, Store(":memory:") as full:
        assert reference.add_to_store(bare, curves=False) == \
            reference.add_to_store(full) == {run_id: "walk-learner"}
        assert full.metric_keys(run_id) and not bare.metric_keys(run_id)
        assert bare.evaluations(run_id) == full.evaluations(run_id) != []
        assert bare.get_run(run_id) == full.get_run(run_id)
    with Store(results / "leaderboard.sqlite") as store:  # read on first use, all of them
        assert load_archive(ref / "walk-learner").run.metrics == \
            store.export_run(run_id)["metrics"]


def test_a_match_against_a_reference_entry_is_recorded_under_its_name(tmp_path, ref, results,
                                                                      capsys):
    _tug_entries(results, ref)
    before = _digest(ref)
    mine = tmp_path / "mine"  # a results directory with no store yet
    plugins = toy_task.tug_plugins()
    assert main(["match", "ref:tug-heuristic", "random", "--games", "4", "--results",
                 str(mine)], plugins=plugins) == 0
    assert "ref:tug-heuristic (A) vs random (B), 4 games" in capsys.readouterr().out
    assert main(["match", "ref:tug-random", "ref:tug-heuristic", "--games", "2", "--results",
                 str(mine)], plugins=plugins) == 0
    with Store(mine / "leaderboard.sqlite") as store:
        assert [(m["player_a"], m["player_b"]) for m in store.matches()] == (
            [("ref:tug-heuristic", "random")] * 4 + [("ref:tug-random", "ref:tug-heuristic")] * 2)
        assert store.runs() == []  # the entries' runs are not copied for a match
    assert _digest(ref) == before


def test_eval_demo_record_and_load_run_take_a_reference_entry(tmp_path, ref, results,
                                                              toy_plugins, toy_cli, capsys):
    run_id = _learner_entry(results, ref, toy_plugins)
    before = _digest(ref)
    mine = tmp_path / "mine"

    # the hierarchical methods' sub-controllers: harness.run.load_run reads it in place
    with runner.open_store(mine) as store:
        stored = runner.load_run(store, "ref:walk-learner", mine)
    assert stored.run_dir == ref / "walk-learner" / "run" and stored.record["run_id"] == run_id
    assert (stored.run_dir / "final").is_dir()

    # demonstrations (gail.expert=ref:NAME records them so): the policy read in place
    out = tmp_path / "demos.npz"
    assert toy_cli("demo", "record", "ref:walk-learner", "--episodes", "2", "--out", str(out),
                   "--results", str(mine)) == 0
    with Store(mine / "leaderboard.sqlite") as store:
        (listed,) = store.demos()
    assert listed["source"] == "run" and listed["source_run"] == "ref:walk-learner"

    # eval records under the run, imported into the results directory first (a copy)
    assert toy_cli("eval", "ref:walk-learner", "--trials", "2", results_dir=mine) == 0
    assert f"run {run_id}, protocol standard, 2 trials" in capsys.readouterr().out
    with Store(mine / "leaderboard.sqlite") as store:
        assert store.get_run(run_id)["run_dir"] == str(mine / "runs" / run_id)
        assert [e["n_episodes"] for e in store.evaluations(run_id)] == [3, 2]
    assert toy_cli("eval", "ref:walk-learner", "--trials", "2", results_dir=mine) == 0  # again

    from harness.run.protocols import evaluate_run

    _, played = evaluate_run("ref:walk-learner", registry=toy_plugins[1], episodes=2)
    assert len(played.episodes) == 2
    assert _digest(ref) == before


def test_list_reference(ref, results, toy_plugins, capsys):
    assert main(["list", "reference"], plugins=toy_plugins) == 0
    assert "no reference entries in" in capsys.readouterr().out
    _learner_entry(results, ref, toy_plugins)
    interrupted = _run(results, toy_plugins, "toy_walk", "toy_learner", steps=300,
                       sets=["toy_learner.interrupt_at=100", "task.length=3"])
    assert interrupted.status == "interrupted"
    archive_run(interrupted.run_id, out=ref / "walk-stopped", results=results,
                registry=toy_plugins[1])
    capsys.readouterr()
    assert main(["list", "references"], plugins=toy_plugins) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"reference entries in {ref}")
    learner = next(line for line in lines if "walk-learner" in line).split()
    assert learner[1:5] == ["toy_walk", "near/toy_flat", "toy_learner",
                            "toy_learner.learn_rate=0.05"]
    assert learner[6:8] == ["of", "300"] and learner[8] == "success"  # no status: finished
    stopped = next(line for line in lines if "walk-stopped" in line)
    assert "of 300 (interrupted)" in stopped and "toy_learner.interrupt_at=100" in stopped


def test_render_writes_a_reference_entrys_gif_into_the_results_directory(tmp_path, ref,
                                                                        capsys):
    from toy_task import cli_run

    results = tmp_path / "results"
    run_id = cli_run(capsys, "--task", "key_to_door", "--algo", "heuristic", "--variant",
                     "door_opening", "--set", "task.max_steps=60", "--set",
                     "run.eval_episodes=1", "--set", "run.progress=false", "--results",
                     str(results))
    assert main(["archive", run_id, "--out", str(ref / "k2d-heuristic"), "--results",
                 str(results)]) == 0
    before = _digest(ref)
    mine = tmp_path / "mine"
    assert main(["render", "ref:k2d-heuristic", "--every", "30", "--results", str(mine)]) == 0
    assert (mine / reference.RESULTS_FOLDER / "k2d-heuristic" / "episode.gif").is_file()
    assert _digest(ref) == before
    assert load_archive(ref / "k2d-heuristic").run_id == run_id


def test_make_reference_makes_a_group_with_its_matches_and_commands(tmp_path, ref, monkeypatch):
    import importlib.util
    import sys

    spec = importlib.util.spec_from_file_location(
        "make_reference", Path(__file__).resolve().parent.parent / "scripts" / "make_reference.py")
    make = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "make_reference", make)  # its dataclass looks itself up
    spec.loader.exec_module(make)
    pm, registry = toy_task.tug_plugins()
    (group,) = [g for g in make.groups(registry) if g.task == "toy_tug"]
    assert group.name == "toy_tug-default-toy_flat"
    make.make_group(group, ref, pm=pm, registry=registry, episodes=3, games=4, log=lambda m: None)
    found = {e.name: e for e in reference.entries()}
    assert set(found) == {"toy_tug-default-toy_flat-random", "toy_tug-default-toy_flat-heuristic"}
    heuristic = found["toy_tug-default-toy_flat-heuristic"]
    assert heuristic.command == ("python scripts/make_reference.py --only toy_tug-default-toy_flat "
                                 "--episodes 3 --games 4")
    assert set(heuristic.headline) == {"length", reference.WIN_RATE}  # from reference.json
    info = json.loads((heuristic.path / reference.ENTRY_FILE).read_text())
    assert [s.split()[1] for s in info["steps"]] == ["run", "match", "match", "archive"]
    assert set(info["cost_s"]) == {"run", "match against random",
                                   f"match against {found['toy_tug-default-toy_flat-random'].run_id}"}
    with Store(":memory:") as store:
        reference.add_to_store(store)
        assert len(store.matches()) == 12  # 4 between them, 4 each against random
    with pytest.raises(UsageError, match="exist"):
        make.make_group(group, ref, pm=pm, registry=registry, episodes=3, games=4)


def test_the_hierarchical_methods_find_reference_subcontrollers_in_place(tmp_path, ref,
                                                                           results):
    """``hier.subcontrollers=ref:A,ref:B``: the plugin's own calls (harness.run.load_run,
    policy_of_run_dir) find the entries and load their policies from reference/. The option's
    domain is set aside here: the plugin's Pattern takes run ids only (see the report)."""
    from types import SimpleNamespace

    from toy_task import KeyCorridor, corridor_plugins

    pm, registry = corridor_plugins()
    small = ["ppo.hidden_units=8", "ppo.buffer_size=64", "ppo.batch_size=32", "run.n_envs=2",
             "run.eval_episodes=1", *QUIET]
    for name, (variant, overrides) in KeyCorridor.subtasks.items():
        done = runner.run(runner.RunSpec.from_sources(
            task="key_corridor", algo="ppo", variant=variant, steps=64,
            sets=small + [f"task.{k}={v}" for k, v in overrides.items()]),
            results=results, pm=pm, registry=registry)
        archive_run(done.run_id, out=ref / f"corridor-{name}", results=results,
                    registry=registry)
    before = _digest(ref)
    resolved = runner.resolve(runner.RunSpec.from_sources(task="key_corridor", algo="hrl",
                                                          sets=small), registry)
    config = dataclasses.replace(resolved.algo_config,
                                 hier_subcontrollers="ref:corridor-key,ref:corridor-door")
    hrl = resolved.algo_cls(config, resolved.make_env, 0)
    subs = hrl._subcontroller_runs(SimpleNamespace(results_dir=str(tmp_path / "mine"),
                                                   registry=registry))
    assert [(s[0], s[1], s[2]) for s in subs] == [
        ("key", "ref:corridor-key", str(ref / "corridor-key" / "run")),
        ("door", "ref:corridor-door", str(ref / "corridor-door" / "run"))]
    hrl._subcontrollers = subs
    assert len(hrl._load_policies(registry)) == 2
    assert _digest(ref) == before
