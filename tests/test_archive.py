"""Archives (harness archive, harness run --resume ARCHIVE): what goes in, that a damaged or
foreign archive is refused naming the file, and that an archived unfinished run resumes in
another results directory as if it had never stopped."""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

import toy_task
from harness import plugins
from harness import run as runner
from harness.cli import main
from harness.config import option
from harness.errors import UsageError
from harness.hookspecs import hookimpl
from harness.run.archive import (FORMAT_VERSION, archive_run, archive_size, import_archive,
                                 load_archive, reproduce_command)
from harness.run.lifecycle import resume_archive
from leaderboard.store import Store

FAST = ["run.eval_episodes=2", "run.progress=false", "toy_learner.learn_rate=0.05"]


def _toy_run(results, pm, registry, steps=300, sets=()):
    return runner.run(runner.RunSpec.from_sources(task="toy_walk", algo="toy_learner",
                                                  steps=steps, sets=[*FAST, *sets]),
                      results=results, pm=pm, registry=registry)


def _interrupted(results, pm, registry):
    """A toy run stopped (SIGINT) at 100 of 300 agent-steps, checkpointed every 40; its
    config.json no longer interrupts it (as tests/test_resume.py does)."""
    first = _toy_run(results, pm, registry, sets=["toy_learner.interrupt_at=100",
                                                  "run.checkpoint_every=40"])
    assert first.status == "interrupted"
    config = first.run_dir / "config.json"
    config.write_text(config.read_text().replace('"interrupt_at": 100', '"interrupt_at": -1'))
    return first


def _files(folder: Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}


def _stored(results: Path, run_id: str):
    with Store(results / "leaderboard.sqlite") as store:
        exported = store.export_run(run_id)
    return exported


def test_a_finished_run_is_archived_with_its_files_and_a_manifest(tmp_path, toy_plugins,
                                                                    results, toy_cli, capsys):
    pm, registry = toy_plugins
    done = _toy_run(results, pm, registry, sets=["run.checkpoint_every=40"])
    out = tmp_path / "archive"
    assert toy_cli("archive", done.run_id, "--out", str(out), "--results", str(results)) == 0
    assert f"{out}: run {done.run_id} (finished)" in capsys.readouterr().out
    files = _files(out)
    # store/metrics.jsonl is left out: run/metrics.jsonl holds the same rows.
    assert files == {"manifest.json", "archive.json", "provenance.json", "store/run.json",
                     "store/evaluations.json", "store/matches.json",
                     "run/config.json", "run/metrics.jsonl", "run/eval.json", "run/log.txt",
                     "run/provenance.jsonl", "run/final/toy.json"}
    assert (done.run_dir / "checkpoints" / "latest").is_dir()  # left out: final/ is the policy
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["format_version"] == FORMAT_VERSION
    assert set(manifest["files"]) == files - {"manifest.json"}
    for name, entry in manifest["files"].items():
        data = (out / name).read_bytes()
        assert entry == {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    assert (out / "run" / "metrics.jsonl").read_bytes() == (
        done.run_dir / "metrics.jsonl").read_bytes()

    info = json.loads((out / "archive.json").read_text())
    assert info["run_id"] == done.run_id and info["status"] == "finished"
    assert info["resume"] is None
    assert set(info["runs"]["left_out"]) == {"checkpoints/latest", "checkpoints/previous",
                                             "lock"}
    # The command rebuilds the run's config: only what differs from the defaults, checked.
    assert info["command_checked"] is True
    argv = info["argv"]
    assert argv[:2] == ["harness", "run"]
    assert [a for a in argv if "=" in a] == ["run.eval_episodes=2", "run.checkpoint_every=40",
                                             "run.progress=false", "toy_learner.learn_rate=0.05"]
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["run"]["steps_budget"] == 300 and provenance["run"]["steps_done"] >= 300
    assert provenance["run"]["wall_time_s"] >= 0
    assert provenance["archived_with"]["cpu"] and provenance["archived_with"]["python"]
    assert "torch" in provenance["archived_with"]["packages"]

    # Read without any results directory: what the store has.
    archive = load_archive(out)
    stored = _stored(results, done.run_id)
    assert {k: v for k, v in stored["record"].items() if k != "run_dir"} == archive.run.record
    assert archive.run.metrics == stored["metrics"]
    assert [{k: v for k, v in e.items() if k not in ("eval_id", "run_id")}
            for e in stored["evaluations"]] == archive.run.evaluations
    assert archive.run.stages == []

    # A finished run cannot be resumed; imported, it shows on the leaderboard.
    elsewhere = tmp_path / "elsewhere"
    assert toy_cli("run", "--resume", str(out), results_dir=elsewhere) == 2
    err = capsys.readouterr().err
    assert "is finished: there is nothing to resume" in err and "--import" in err
    assert not elsewhere.exists()  # refused before anything is written
    assert toy_cli("archive", "--import", str(out), "--results", str(elsewhere)) == 0
    assert "recorded 1 run(s)" in capsys.readouterr().out
    again = _stored(elsewhere, done.run_id)
    assert again["record"]["run_dir"] == str(elsewhere / "runs" / done.run_id)
    assert {k: v for k, v in again["record"].items() if k != "run_dir"} == archive.run.record
    assert again["metrics"] == stored["metrics"]
    assert [e["summary"] for e in again["evaluations"]] == [
        e["summary"] for e in stored["evaluations"]]
    assert toy_cli("leaderboard", "--format", "json", results_dir=elsewhere) == 0
    assert done.run_id in capsys.readouterr().out
    # The same run again: nothing to do. Into its own results directory too.
    assert toy_cli("archive", "--import", str(out), "--results", str(elsewhere)) == 0
    assert "already recorded there, as archived" in capsys.readouterr().out
    assert import_archive(out, results).added == []


def test_an_imported_run_archived_again_still_says_what_was_left_out(tmp_path, toy_plugins,
                                                                     results):
    """A reference entry is re-archived from its import (a longer evaluation recorded, say):
    what the first archive left out is not in the imported directory either, so the second
    archive lists it, saying where it was left out, rather than dropping the reasons."""
    pm, registry = toy_plugins
    done = _toy_run(results, pm, registry, sets=["run.checkpoint_every=40"])
    first = archive_run(done.run_id, out=tmp_path / "first", results=results, registry=registry)
    before = json.loads((first / "archive.json").read_text())["runs"]["left_out"]
    assert {"checkpoints/latest", "checkpoints/previous"} <= set(before)
    elsewhere = tmp_path / "elsewhere"
    import_archive(first, elsewhere)
    run_dir = elsewhere / "runs" / done.run_id
    assert not (run_dir / "checkpoints").exists()
    (run_dir / "notes.txt").write_text("a file the first archive never saw\n")
    second = archive_run(done.run_id, out=tmp_path / "second", results=elsewhere,
                         registry=registry)
    after = json.loads((second / "archive.json").read_text())["runs"]["left_out"]
    for key in ("checkpoints/latest", "checkpoints/previous"):
        assert after[key] == f"left out of the archive it was imported from: {before[key]}"
    assert "run/notes.txt" in _files(second)
    assert not any("archive_left_out" in name for name in _files(second))
    # a third round does not say it twice
    third_dir = tmp_path / "third-results"
    import_archive(second, third_dir)
    third = archive_run(done.run_id, out=tmp_path / "third", results=third_dir, registry=registry)
    assert json.loads((third / "archive.json").read_text())["runs"]["left_out"] == after


def test_an_archived_crashed_run_resumes_elsewhere_as_if_never_stopped(
        tmp_path, toy_plugins, results, toy_cli, capsys):
    """A run that crashed after a checkpoint (a kill, say: its latest checkpoint has no
    manifest yet) resumes from its archive, in a new results directory, with the rows of the
    run that never stopped (the toy learner checkpoints between episodes)."""
    pm, registry = toy_plugins
    sets = ["run.checkpoint_every=40"]
    clean = _toy_run(tmp_path / "clean", pm, registry, sets=sets)
    first = _toy_run(results, pm, registry, sets=[*sets, "toy_learner.crash_at=150"])
    assert first.status == "failed"
    config = first.run_dir / "config.json"  # resumed, it must not crash again
    config.write_text(config.read_text().replace('"crash_at": 150', '"crash_at": -1'))
    out = archive_run(first.run_id, out=tmp_path / "a", results=results, registry=registry)
    info = json.loads((out / "archive.json").read_text())
    assert info["status"] == "failed" and info["resume"]
    # latest may be cut short (no manifest): previous, the resume's fall-back, goes in too
    assert {"run/checkpoints/latest/toy.json", "run/checkpoints/previous/toy.json",
            "run/checkpoints/previous/manifest.json"} <= _files(out)
    shutil.rmtree(results)

    new = tmp_path / "new"
    assert toy_cli("run", "--resume", str(out), results_dir=new) == 0
    record = _stored(new, first.run_id)["record"]
    assert record["status"] == "finished"
    assert record["steps_done"] == clean.record["steps_done"] >= 300
    rows = (new / "runs" / first.run_id / "metrics.jsonl").read_text()
    assert rows == (clean.run_dir / "metrics.jsonl").read_text()
    assert _stored(new, first.run_id)["metrics"] == _stored(tmp_path / "clean",
                                                            clean.run_id)["metrics"]
    # The run there has moved on: the archive is no longer that run.
    capsys.readouterr()
    assert toy_cli("run", "--resume", str(out), results_dir=new) == 2
    err = capsys.readouterr().err
    assert f"holds run {first.run_id!r} already, and not as archived" in err
    assert "status" in err and "steps_done" in err


def test_an_interrupted_run_keeps_the_checkpoint_that_verifies(tmp_path, toy_plugins, results):
    pm, registry = toy_plugins
    first = _interrupted(results, pm, registry)
    out = archive_run(first.run_id, out=tmp_path / "a", results=results)
    info = json.loads((out / "archive.json").read_text())
    assert info["command_checked"] is None  # no plugins given: every option, unchecked
    assert {"run/checkpoints/latest/toy.json", "run/checkpoints/latest/manifest.json"} <= \
        _files(out)
    assert not any(f.startswith("run/checkpoints/previous") for f in _files(out))
    assert info["runs"]["left_out"]["checkpoints/previous"] == (
        "checkpoints/latest matches its manifest")

    latest = first.run_dir / "checkpoints" / "latest" / "toy.json"
    latest.write_text(latest.read_text().replace('"steps_done": 1', '"steps_done": 9'))
    out = archive_run(first.run_id, out=tmp_path / "b", results=results)
    assert not any(f.startswith("run/checkpoints/latest") for f in _files(out))
    assert "run/checkpoints/previous/toy.json" in _files(out)
    why = json.loads((out / "archive.json").read_text())["runs"]["left_out"]
    assert why["checkpoints/latest"] == ("corrupted: toy.json does not match the sha256 of "
                                         "its manifest")
    done = resume_archive(out, results=tmp_path / "new", pm=pm, registry=registry)
    assert done.status == "finished" and done.record["steps_done"] >= 300


def _damage(out: Path, how: str) -> str:
    """Damage the archive at ``out``; returns the file the refusal must name."""
    name = "run/checkpoints/latest/toy.json"
    path = out / name
    if how == "flip":
        data = bytearray(path.read_bytes())
        data[len(data) // 2] ^= 0x01
        path.write_bytes(bytes(data))
    elif how == "truncate":
        path.write_bytes(path.read_bytes()[:-5])
    elif how == "remove":
        path.unlink()
    else:  # an extra file
        name = "run/notes.txt"
        (out / name).write_text("added later")
    return name


@pytest.mark.parametrize("how", ["flip", "truncate", "remove", "extra"])
def test_a_damaged_archive_is_refused_naming_the_file(tmp_path, toy_plugins, results, toy_cli,
                                                      capsys, how):
    pm, registry = toy_plugins
    first = _interrupted(results, pm, registry)
    out = archive_run(first.run_id, out=tmp_path / "a", results=results)
    name = _damage(out, how)
    capsys.readouterr()
    expected = {"flip": f"{name} does not match its sha256",
                "truncate": f"{name} has", "remove": f"{name} is missing",
                "extra": f"{name} is not in its manifest"}[how]
    new = tmp_path / "new"
    assert toy_cli("run", "--resume", str(out), results_dir=new) == 2
    err = capsys.readouterr().err
    assert f"archive {out} is refused: {expected}" in err, err
    assert err.count("\n") == 1  # one sentence
    assert toy_cli("archive", "--import", str(out), "--results", str(new)) == 2
    assert expected in capsys.readouterr().err
    assert not new.exists()
    with pytest.raises(UsageError, match=expected):
        load_archive(out)


def test_an_archive_of_another_format_version_is_refused(tmp_path, toy_plugins, results,
                                                         toy_cli, capsys):
    pm, registry = toy_plugins
    done = _toy_run(results, pm, registry)
    out = archive_run(done.run_id, out=tmp_path / "a", results=results)
    manifest = json.loads((out / "manifest.json").read_text())
    (out / "manifest.json").write_text(json.dumps({**manifest, "format_version": 3}))
    assert toy_cli("archive", "--import", str(out), "--results", str(tmp_path / "new")) == 2
    assert (f"archive {out} is refused: it is of archive format version 3, and this harness"
            in capsys.readouterr().err)
    assert toy_cli("run", "--resume", str(tmp_path / "nothing"), results_dir=tmp_path / "n") == 2
    assert "is not a directory" in capsys.readouterr().err


def test_archive_refuses_an_existing_folder_and_an_unknown_run(tmp_path, toy_plugins, results,
                                                               toy_cli, capsys):
    pm, registry = toy_plugins
    done = _toy_run(results, pm, registry)
    out = tmp_path / "a"
    out.mkdir()
    assert toy_cli("archive", done.run_id, "--out", str(out), "--results", str(results)) == 2
    assert "exists already" in capsys.readouterr().err
    assert toy_cli("archive", "nope", "--out", str(tmp_path / "b"), "--results",
                   str(results)) == 2
    assert f"no run 'nope'" in capsys.readouterr().err
    assert toy_cli("archive", "--results", str(results)) == 2
    assert not (tmp_path / "b").exists() and list(tmp_path.glob(".*partial*")) == []


def test_a_ppo_sized_run_leaves_tensorboard_out_and_stays_small(tmp_path, results):
    """PPO's default network (2 x 256 units, with Adam's state: about 1.3 MB a model.zip)
    on the toy task; an unfinished run keeps two checkpoints (a latest without manifest)."""
    pm, registry = toy_task.tug_plugins()
    done = runner.run(runner.RunSpec.from_sources(
        task="toy_walk", algo="ppo", steps=128,
        sets=["run.checkpoint_every=64", "run.n_envs=1", "run.eval_episodes=1",
              "run.progress=false", "ppo.buffer_size=64", "ppo.batch_size=32", "ppo.n_epochs=1"]),
        results=results, pm=pm, registry=registry)
    assert done.status == "finished"
    assert any((done.run_dir / "tensorboard").rglob("events.out.tfevents.*"))
    out = archive_run(done.run_id, out=tmp_path / "finished", results=results, registry=registry)
    files = _files(out)
    assert not any("tensorboard" in f or "checkpoints" in f for f in files)
    assert {"run/final/model.zip", "run/final/state.json"} <= files
    assert archive_size(out) <= 5_000_000
    assert json.loads((out / "archive.json").read_text())["runs"]["left_out"]["tensorboard/"]

    with Store(results / "leaderboard.sqlite") as store:  # as if it had been stopped
        store.set_status(done.run_id, "interrupted")
    out = archive_run(done.run_id, out=tmp_path / "unfinished", results=results)
    assert {"run/checkpoints/latest/model.zip", "run/checkpoints/previous/model.zip"} <= _files(out)
    assert archive_size(out) <= 5_000_000, archive_size(out)


def test_the_command_spells_every_option_without_plugins():
    config = {"task": "toy_walk", "algo": "toy_learner", "backend": "toy_flat", "variant": "near",
              "seed": 3, "steps": 50, "sections": {"task": {"n": 2, "names": ["a", "b"]},
                                                   "run": {"progress": False, "x": 1e-05}}}
    argv, checked = reproduce_command(config)
    assert checked is None
    assert argv == ["harness", "run", "--task", "toy_walk", "--algo", "toy_learner",
                    "--backend", "toy_flat", "--variant", "near", "--seed", "3", "--steps", "50",
                    "--set", "task.n=2", "--set", "task.names=a,b", "--set", "run.progress=false",
                    "--set", "run.x=1e-05"]


def test_a_run_from_before_an_option_existed_gets_the_short_command():
    """A config without an option added since (run.eval_every, say): the short command
    (the options that differ from today's defaults) still rebuilds every option it has."""
    from harness import plugins
    from harness.run.spec import RunSpec, resolve

    registry = plugins.build(entry_points=False)[1]
    config = resolve(RunSpec.from_sources(task="key_to_door", algo="random", steps=0, seed=2,
                                          sets=["run.eval_seed=10000", "task.max_steps=300"]),
                     registry).to_config()
    del config["sections"]["run"]["eval_every"]          # not an option when it was made
    argv, checked = reproduce_command(config, registry)
    assert checked is True
    assert [a for a in argv if "=" in a] == ["task.max_steps=300", "run.eval_seed=10000"]


# --- a pipeline: a run with a stage run of its own -------------------------------------------

@dataclass
class PipelineConfig(toy_task.ToyLearnerConfig):
    stage_steps: int = option(60, "Agent-steps of the warm-up stage.")
    stage_interrupt_at: int = option(-1, "interrupt_at of the warm-up stage.")


class ToyPipeline(toy_task.ToyLearner):
    """A stage run (toy_learner, 'warmup') first, then the toy learner's own training."""

    name = "toy_pipeline"
    Config = PipelineConfig

    def _learn(self, ctx):
        stage = ctx.run_stage("warmup", algo="toy_learner", steps=self.config.stage_steps,
                              sections={"toy_learner": {
                                  "learn_rate": 0.05,
                                  "interrupt_at": self.config.stage_interrupt_at}})
        if stage.status == "finished":
            super()._learn(ctx)


class PipelinePlugin:
    @staticmethod
    @hookimpl
    def harness_register(registry):
        registry.add_algorithm(ToyPipeline)


def test_a_pipeline_is_archived_with_its_stage_and_resumes_with_it(tmp_path, results, capsys):
    toy = plugins.build(builtin=(), entry_points=False,
                        extra=[("toy", toy_task), ("pipeline", PipelinePlugin)])
    pm, registry = toy
    first = runner.run(runner.RunSpec.from_sources(
        task="toy_walk", algo="toy_pipeline", steps=200,
        sets=[*FAST[:2], "toy_pipeline.stage_interrupt_at=30", "run.checkpoint_every=20"]),
        results=results, pm=pm, registry=registry)
    assert first.status == "interrupted"
    with Store(results / "leaderboard.sqlite") as store:
        (child,) = store.stages(first.run_id)
    assert child["status"] == "interrupted"
    config = Path(child["run_dir"]) / "config.json"  # resumed, it must not interrupt itself
    config.write_text(config.read_text().replace('"interrupt_at": 30', '"interrupt_at": -1'))

    out = tmp_path / "a"
    assert main(["archive", first.run_id, "--out", str(out), "--results", str(results)],
                plugins=toy) == 0
    stage = f"stages/{child['run_id']}"
    assert {f"{stage}/store/run.json", f"{stage}/run/config.json",
            f"{stage}/run/checkpoints/latest/toy.json"} <= _files(out)
    archive = load_archive(out)
    assert [r.run_id for r in archive.runs()] == [first.run_id, child["run_id"]]
    assert archive.run.stages[0].record["parent_run"] == first.run_id
    assert archive.run.stages[0].record["stage"] == "warmup"
    shutil.rmtree(results)

    new = tmp_path / "new"
    assert main(["run", "--resume", str(out), "--results", str(new)], plugins=toy) == 0
    with Store(new / "leaderboard.sqlite") as store:
        parent, (stage_run,) = store.get_run(first.run_id), store.stages(first.run_id)
    assert parent["status"] == stage_run["status"] == "finished"
    assert stage_run["run_id"] == child["run_id"] and stage_run["steps_done"] >= 60
    assert stage_run["run_dir"] == str(new / "runs" / child["run_id"])
    assert parent["steps_done"] >= 200
    assert f"stage warmup: resuming run {child['run_id']}" in (
        new / "runs" / first.run_id / "log.txt").read_text()


def test_the_matches_a_run_played_travel_with_it_once(tmp_path, results):
    """Both players' archives hold their games; imported together, each game is recorded once."""
    pm, registry = toy_task.tug_plugins()
    players = [runner.run(runner.RunSpec.from_sources(
        task="toy_tug", algo=algo, sets=["run.eval_episodes=1", "run.progress=false"]),
        results=results, pm=pm, registry=registry).run_id for algo in ("random", "heuristic")]
    played = runner.match(*players, games=4, results=results, registry=registry)
    runner.match(players[0], "random", games=2, results=results, registry=registry)
    archives = [archive_run(p, out=tmp_path / f"a{i}", results=results)
                for i, p in enumerate(players)]
    assert [len(load_archive(a).run.matches) for a in archives] == [6, 4]
    new = tmp_path / "new"
    for a in archives:
        import_archive(a, new)
    with Store(new / "leaderboard.sqlite") as store, Store(results / "leaderboard.sqlite") as old:
        assert store.matches() == old.matches()  # in the order played, times and scores kept
        assert len(store.matches()) == len(played.games) + 2


def test_resume_tells_an_archive_from_a_run_id(tmp_path, monkeypatch):
    from harness.run.archive import is_archive_path

    monkeypatch.chdir(tmp_path)
    (tmp_path / "a-run-id").mkdir()  # a run directory, say: no manifest
    (tmp_path / "an-archive").mkdir()
    (tmp_path / "an-archive" / "manifest.json").write_text("{}")
    assert not is_archive_path("a-run-id") and not is_archive_path("other-run-id")
    assert is_archive_path("an-archive") and is_archive_path("archives/x")


def test_large_curves_are_gzipped_and_restored_on_import(tmp_path, results, monkeypatch):
    """A metrics.jsonl over the threshold goes in as metrics.jsonl.gz (a 20 M-step run's
    rows are ~120 MB of JSON lines); the import restores it byte for byte."""
    import harness.run.archive as archive

    monkeypatch.setattr(archive, "COMPRESS_OVER", 100)
    pm, registry = plugins.build(builtin=(), entry_points=False, extra=[("toy", toy_task)])
    done = runner.run(runner.RunSpec.from_sources(task="toy_walk", algo="toy_learner",
                                                  steps=200, sets=FAST),
                      results=results, pm=pm, registry=registry)
    out = archive_run(done.run_id, out=tmp_path / "a", results=results)
    files = _files(out)
    assert "run/metrics.jsonl.gz" in files and "run/metrics.jsonl" not in files
    assert not any(f.startswith("store/metrics") for f in files)  # the same rows: once
    loaded = load_archive(out)
    with Store(results / "leaderboard.sqlite") as store:
        assert loaded.run.metrics == store.export_run(done.run_id)["metrics"]
    new = tmp_path / "new"
    import_archive(out, new)
    assert (new / "runs" / done.run_id / "metrics.jsonl").read_bytes() == \
        (done.run_dir / "metrics.jsonl").read_bytes()
    assert not (new / "runs" / done.run_id / "metrics.jsonl.gz").exists()


def _as_version_1(out: Path, rows: str) -> None:
    """Make the archive ``out`` what format version 1 wrote: ``store/metrics.jsonl`` beside
    the run's (``rows``), version 1 in archive.json and the manifest."""
    import harness.run.archive as archive

    (out / "store" / "metrics.jsonl").write_text(rows)
    info = json.loads((out / "archive.json").read_text())
    (out / "archive.json").write_text(json.dumps({**info, "format_version": 1}))
    archive.write_archive_manifest(out)
    manifest = json.loads((out / "manifest.json").read_text())
    (out / "manifest.json").write_text(json.dumps({**manifest, "format_version": 1}))


def test_curves_that_differ_from_the_stores_travel_twice_and_version_1_still_reads(
        tmp_path, toy_plugins, results):
    """The store's metric rows are left out only where the run's metrics.jsonl holds them
    exactly; an archive of version 1 (which always held both) reads and upgrades in place."""
    from harness.run.archive import READS, upgrade_archive

    pm, registry = toy_plugins
    done = _toy_run(results, pm, registry)
    stored = _stored(results, done.run_id)["metrics"]
    lines = (done.run_dir / "metrics.jsonl").read_text().splitlines(keepends=True)
    (done.run_dir / "metrics.jsonl").write_text("".join(lines[:-1]))  # one report short
    out = archive_run(done.run_id, out=tmp_path / "a", results=results)
    assert "store/metrics.jsonl" in _files(out)
    assert load_archive(out).run.metrics == stored  # the store's rows, not the file's

    same = tmp_path / "same"
    (done.run_dir / "metrics.jsonl").write_text("".join(lines))
    out = archive_run(done.run_id, out=same, results=results)
    assert "store/metrics.jsonl" not in _files(out)
    assert load_archive(out).run.metrics == stored
    _as_version_1(out, (tmp_path / "a" / "store" / "metrics.jsonl").read_text())
    assert 1 in READS and json.loads((out / "manifest.json").read_text())["format_version"] == 1
    assert load_archive(out).run.metrics == stored
    assert upgrade_archive(out) is True
    assert "store/metrics.jsonl" not in _files(out)
    assert load_archive(out).info["format_version"] == FORMAT_VERSION
    assert load_archive(out).run.metrics == stored
    assert upgrade_archive(out) is False


def test_a_finished_run_leaves_its_recorded_demonstrations_out_an_unfinished_one_keeps_them(
        tmp_path):
    """HIL at 3 M agent-steps recorded 170 MB of its sub-controllers' demonstrations: a finished
    run's policy no longer needs them (they are made again from the experts it names); an
    unfinished one keeps them to resume. HIL declares them (Algorithm.training_only)."""
    from harness.run.archive import _run_files
    from plugins.hierarchical import HILAlgorithm

    run_dir = tmp_path / "run"
    (run_dir / "final").mkdir(parents=True)
    for name in ("config.json", "demos.npz", "demos-transport.npz", "final/model.zip",
                 "final/demos.npz"):
        (run_dir / name).write_text("x")
    kept, left = _run_files(run_dir, "finished", HILAlgorithm.training_only)
    assert {p.as_posix() for p in kept} == {"config.json", "final/model.zip", "final/demos.npz"}
    assert set(left) == {"demos.npz", "demos-transport.npz"}
    assert all("harness demo record" in why for why in left.values())
    kept, left = _run_files(run_dir, "interrupted", HILAlgorithm.training_only)
    assert {"demos.npz", "demos-transport.npz"} <= {p.as_posix() for p in kept} and not left
    kept, left = _run_files(run_dir, "finished")  # an algorithm that declares nothing
    assert {"demos.npz", "demos-transport.npz"} <= {p.as_posix() for p in kept} and not left
