"""A finished run on a competitive task ends rated: it plays ``run.rating_games`` games against
each fixed player of its task, recorded as matches, and prints its rating."""

from __future__ import annotations

import toy_task
from harness import run as runner
from leaderboard.store import Store

TINY = ["ppo.buffer_size=256", "ppo.batch_size=64", "ppo.n_epochs=1", "ppo.hidden_units=16",
        "run.eval_episodes=1", "run.progress=false"]


def _train(results, *sets):
    pm, registry = toy_task.tug_plugins()
    spec = runner.RunSpec.from_sources(task="toy_tug", algo="ppo", steps=512,
                                       sets=[*TINY, *sets])
    return runner.run(spec, results=results, pm=pm, registry=registry)


def test_a_finished_competitive_run_is_rated_against_random_and_heuristic(results, capsys):
    result = _train(results, "run.rating_games=4")
    assert result.status == "finished"
    with Store(results / "leaderboard.sqlite") as store:
        matches = store.matches(task="toy_tug")
    assert sorted({m["player_b"] for m in matches}) == ["heuristic", "random"]
    assert all(m["player_a"] == result.run_id for m in matches) and len(matches) == 8
    assert {m["side_a"] for m in matches} == {"blue", "purple"}  # sides swapped every game
    out = capsys.readouterr().out
    assert f"{result.run_id}: rated " in out and "(random = 1200; 8 games" in out
    assert "against random " in out and "of 4 (" in out and "against heuristic" in out


def test_rating_games_0_plays_none(results, capsys):
    result = _train(results, "run.rating_games=0")
    assert result.status == "finished"
    with Store(results / "leaderboard.sqlite") as store:
        assert store.matches() == []
    assert "rated" not in capsys.readouterr().out
