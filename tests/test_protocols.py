"""`harness eval RUN_ID --protocol P`: settings from the thesis, stored with their protocol,
refusals that say why; and the progress line of long commands when not on a terminal."""

from __future__ import annotations

import io
import json
import re
from types import SimpleNamespace

import pytest

from harness.cli import main
from toy_task import cli_run
from harness.errors import UsageError
from harness.run.progress import Progress
from harness.run.protocols import settings_for
from leaderboard.store import Store


def test_settings_follow_the_thesis_and_refuse_tasks_they_do_not_fit():
    config = SimpleNamespace(n_robots=36, failed_robots=0, fail_at=1000, max_steps=2000)
    assert [s.changes["n_robots"] for s in settings_for("scalability", "key_to_door", config,
                                                        "full")] == [4, 6, 9, 18, 36]
    assert [s.changes["n_robots"] for s in settings_for("scalability", "collective_transport",
                                                        config, "standard")] == [6, 12, 24, 36, 48]
    flexible = [s.changes for s in settings_for("flexibility", "key_to_door", config, "full")]
    assert {"food_shape": "pentagram"} in flexible and {"n_food": 8} in flexible
    assert {"button": "random"} in flexible
    assert [s.changes for s in settings_for("flexibility", "collective_transport", config,
                                            "standard")] == [{"variant": "standard"},
                                                             {"variant": "obstacles"}]
    faults = [s.changes for s in settings_for("fault_tolerance", "collective_transport", config,
                                              "standard")]
    assert faults == [{"failed_robots": k, "fail_at": 1000} for k in (0, 6, 12, 18)]
    short = SimpleNamespace(n_robots=12, failed_robots=0, fail_at=1000, max_steps=400)
    assert settings_for("fault_tolerance", "collective_transport", short, "standard")[1].changes \
        == {"failed_robots": 2, "fail_at": 200}  # fails within the episode
    with pytest.raises(UsageError, match="robot count, which task 'volleyball' does not have; "
                                         "it applies to collective_transport, key_to_door"):
        settings_for("scalability", "volleyball", SimpleNamespace(), "point")
    with pytest.raises(UsageError, match="failed_robots, which task 'key_to_door' does not"):
        settings_for("fault_tolerance", "key_to_door", SimpleNamespace(n_robots=9), "full")
    with pytest.raises(UsageError, match="unknown protocol 'nope'; valid: standard, scalability"):
        settings_for("nope", "key_to_door", config, "full")


def test_scalability_of_the_key_to_door_heuristic_is_recorded_per_robot_count(tmp_path, capsys):
    results = str(tmp_path / "results")
    run_id = cli_run(capsys, "--task", "key_to_door", "--algo", "heuristic", "--variant", "door_opening",
                     "--set", "task.max_steps=200", "--set", "run.eval_episodes=1",
                     "--set", "run.eval_seed=10000",   # a layout 9 robots finish in 200 steps
                     "--results", results)
    assert main(["eval", run_id, "--protocol", "scalability", "--trials", "1",
                 "--results", results]) == 0
    out, err = capsys.readouterr()
    assert re.search(r"4 robots: success 0 ", out) and re.search(r"9 robots: success 1 ", out)
    with Store(tmp_path / "results" / "leaderboard.sqlite") as store:
        evals = store.evaluations(run_id, protocol="scalability")
        assert [e["setting"] for e in evals] == [{"n_robots": n} for n in (4, 6, 9, 18, 36)]
        assert [e["episodes"][0]["success"] for e in evals][0::2] == [0.0, 1.0, 1.0]
        standard = store.latest_evaluation(run_id)
        assert standard["protocol"] == "standard" and standard["setting"] == {}
    saved = json.loads((tmp_path / "results" / "runs" / run_id / "eval_scalability.json")
                       .read_text())
    assert [s["changes"] for s in saved["settings"]][0] == {"n_robots": 4}

    assert main(["eval", run_id, "--protocol", "standard", "--trials", "2", "--seed", "5",
                 "--render", "--results", results]) == 0  # the leaderboard's new entry
    assert (tmp_path / "results" / "runs" / run_id / "eval_standard" /
            "the_run_s_options.gif").is_file()
    with Store(tmp_path / "results" / "leaderboard.sqlite") as store:
        latest = store.latest_evaluation(run_id)
        assert latest["protocol"] == "standard" and latest["seeds"] == [5, 6]
        assert len(store.evaluations(run_id, protocol="standard")) == 2
    capsys.readouterr()

    assert main(["eval", run_id, "--protocol", "fault_tolerance", "--results", results]) == 2
    assert "it applies to collective_transport" in capsys.readouterr().err
    assert main(["eval", run_id, "--protocol", "scalability", "--trials", "0",
                 "--results", results]) == 2
    assert "--trials/--episodes: 0; expected an integer in [1, 1,000,000]" in capsys.readouterr().err
    assert main(["eval", "no-such-run", "--results", results]) == 2
    assert "no run 'no-such-run'" in capsys.readouterr().err

    assert main(["report", "--results", results, "--out", str(tmp_path / "report"),
                 "--bootstrap", "200"]) == 0
    page = (tmp_path / "report" / "index.html").read_text()
    assert "scalability (harness eval --protocol scalability)" in page
    assert (tmp_path / "report" / "img" /
            "protocol_key_to_door_scalability_n_robots_success.png").is_file()


def test_progress_prints_a_status_line_off_a_terminal_and_never_passes_its_total():
    stream = io.StringIO()
    with Progress(10, "eval standard", stream=stream, every_s=0.0, tty=False) as bar:
        for done in (3, 7, 12):
            bar.update(done, "x")
        assert bar.done == 10
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("harness: eval standard: 3/10 episodes (30%), ")
    assert "left (x)" in lines[0]
    assert lines[-1].startswith("harness: eval standard: 10/10 episodes (100%)")
    assert all("/10 " in line for line in lines)

    resumed = io.StringIO()
    with Progress(20_000, "ppo on key_to_door", unit="agent-step", stream=resumed, every_s=0.0,
                  tty=False, initial=12_000) as bar:
        bar.update(20_500)  # an algorithm may overshoot its budget by part of a rollout
    assert resumed.getvalue().splitlines()[-1].startswith(
        "harness: ppo on key_to_door: 20,000/20,000 agent-steps (100%)")

    quiet = io.StringIO()
    with Progress(5, "match", stream=quiet, tty=False, enabled=False) as bar:
        bar.update(5)
    assert quiet.getvalue() == ""


def test_setting_plays_only_the_named_settings_and_a_bad_one_lists_the_valid(tmp_path, capsys):
    results = str(tmp_path / "results")
    run_id = cli_run(capsys, "--task", "key_to_door", "--algo", "heuristic", "--variant", "door_opening",
                     "--set", "task.max_steps=100", "--set", "run.eval_episodes=1", "--results", results)
    assert main(["eval", run_id, "--protocol", "scalability", "--trials", "1", "--setting",
                 "n_robots=9", "--setting", "n_robots=4", "--results", results]) == 0
    with Store(tmp_path / "results" / "leaderboard.sqlite") as store:
        evals = store.evaluations(run_id, protocol="scalability")
        assert [e["setting"] for e in evals] == [{"n_robots": 4}, {"n_robots": 9}]
    capsys.readouterr()
    assert main(["eval", run_id, "--protocol", "scalability", "--setting", "n_robots=7",
                 "--results", results]) == 2
    err = capsys.readouterr().err
    assert "--setting 'n_robots=7' is not a setting" in err and "n_robots=36" in err
