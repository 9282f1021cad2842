"""``harness match`` and the rated leaderboard of competitive tasks, on ToyTug."""

from __future__ import annotations

import json

import pytest

from harness.cli import main
from leaderboard.store import Store

from toy_task import tug_plugins

pytestmark = pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")




@pytest.fixture(scope="module")
def plugins():
    return tug_plugins()


@pytest.fixture
def cli(plugins, results):
    def call(*argv):
        return main([*argv, "--results", str(results)], plugins=plugins)

    return call


def test_match_records_every_game_swaps_sides_and_prints_a_wilson_interval(cli, results, capsys):
    assert cli("match", "heuristic", "random", "--games", "10", "--seed", "7", "--task", "toy_tug") == 0
    out = capsys.readouterr().out
    assert "toy_tug: heuristic (A) vs random (B), 10 games, seeds 7 to 16" in out
    assert "A played blue in 5, purple in 5" in out and "95% Wilson CI" in out
    with Store(results / "leaderboard.sqlite") as store:
        games = store.matches("toy_tug")
    assert len(games) == 10
    assert [g["side_a"] for g in games] == ["blue", "purple"] * 5
    assert [g["seed"] for g in games] == list(range(7, 17))
    assert all(g["player_a"] == "heuristic" and g["player_b"] == "random" for g in games)
    # the heuristic pushes forward with full effort: random cannot hold it
    assert sum(g["winner"] == "a" for g in games) >= 9
    assert all(g["score_a"] + g["score_b"] <= 1 and g["length"] >= 3 for g in games)
    wins = sum(g["winner"] == "a" for g in games)
    assert f"A wins {wins}, B wins" in out


@pytest.mark.parametrize("argv, message", [
    (["match", "nope-run", "random", "--games", "2"], "no run 'nope-run' in "),
    (["match", "random", "heuristic", "--games", "2"], "name the task with --task"),
    (["match", "random", "random", "--games", "2", "--task", "toy_tug"], "cannot play itself"),
    (["match", "random", "heuristic", "--games", "2", "--task", "toy_walk"], "is not competitive"),
    (["match", "random", "heuristic", "--games", "0", "--task", "toy_tug"], "expected an integer in [1, 1,000,000]"),
    (["match", "random", "heuristic", "--task", "nope"], "unknown task 'nope'"),
])
def test_match_usage_errors_exit_2(cli, results, capsys, argv, message):
    assert cli(*argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("harness: error: ") and message in err
    if (results / "leaderboard.sqlite").exists():
        with Store(results / "leaderboard.sqlite") as store:
            assert store.matches() == []


def test_trained_run_plays_matches_and_the_leaderboard_rates_everyone(cli, results, capsys):
    assert cli("run", "--task", "toy_tug", "--algo", "ppo", "--steps", "300",
               "--set", "ppo.hidden_units=16", "--set", "ppo.buffer_size=128",
               "--set", "ppo.batch_size=64", "--set", "ppo.n_epochs=1",
               "--set", "ppo.selfplay_save_steps=100", "--set", "ppo.selfplay_swap_steps=50",
               "--set", "run.n_envs=1", "--set", "run.eval_episodes=2",
               "--set", "run.progress=false", "--set", "run.rating_games=0") == 0
    with Store(results / "leaderboard.sqlite") as store:
        (run,) = store.runs()
        elo = store.metric_series(run["run_id"], "elo")
    assert elo and all(600 < v < 1800 for _, v in elo)  # the learner's Elo in the run's series
    run_id = run["run_id"]
    assert (results / "runs" / run_id / "final" / "selfplay.json").exists()
    capsys.readouterr()

    assert cli("match", run_id, "random", "--games", "6") == 0
    assert cli("match", "heuristic", run_id, "--games", "6", "--seed", "100") == 0
    assert cli("match", "heuristic", "random", "--games", "6", "--task", "toy_tug") == 0
    out = capsys.readouterr().out
    assert f"toy_tug: {run_id} (A) vs random (B), 6 games" in out
    with Store(results / "leaderboard.sqlite") as store:
        games = store.matches("toy_tug")
    assert len(games) == 18 and games[0]["player_a"] == run_id

    assert cli("leaderboard", "--task", "toy_tug") == 0
    table = capsys.readouterr().out
    assert "95% CI" in table and "random = 1200" in table and run_id in table
    assert cli("leaderboard", "--task", "toy_tug", "--format", "json") == 0
    rows = json.loads(capsys.readouterr().out)
    by_player = {r["player"]: r for r in rows}
    assert set(by_player) == {run_id, "random", "heuristic"}
    assert by_player["random"]["rating"] == pytest.approx(1200)
    assert by_player["heuristic"]["rank"] == 1 and by_player[run_id]["algo"] == "ppo"
    for r in rows:
        assert r["ci_low"] <= r["rating"] <= r["ci_high"] and r["games"] == 12
