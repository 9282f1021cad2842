"""leaderboard.ratings: the Elo rule, batch Bradley–Terry ratings and Wilson intervals."""

from __future__ import annotations

import math

import pytest

from leaderboard import ratings
from leaderboard.ratings import bradley_terry, expected, update, wilson_interval


def test_elo_expected_and_update_known_values():
    assert expected(1200, 1200) == 0.5
    assert expected(1400, 1200) == pytest.approx(1 / (1 + 10 ** -0.5))  # 0.7597
    assert expected(1200, 1400) + expected(1400, 1200) == pytest.approx(1.0)
    assert ratings.INITIAL_RATING == 1200 and ratings.DEFAULT_K == 16
    # Equal players: a win moves K/2 = 8 points, symmetrically.
    assert update(1200, 1200, 1.0) == (1208.0, 1192.0)
    assert update(1200, 1200, 0.5) == (1200.0, 1200.0)
    assert update(1200, 1200, 0.0, k=32) == (1184.0, 1216.0)
    ra, rb = update(1400, 1200, 1.0, k=10)
    assert ra - 1400 == pytest.approx(10 * (1 - 0.759747), abs=1e-5) and ra + rb == 2600
    with pytest.raises(ValueError, match="score_a"):
        update(1200, 1200, 2.0)



def test_self_play_restates_the_same_elo_rule():
    """harness.selfplay rates the learner with the leaderboard's Elo rule, constants and all."""
    from harness import selfplay

    assert (selfplay.INITIAL_RATING, selfplay.DEFAULT_K) == (ratings.INITIAL_RATING, ratings.DEFAULT_K)
    assert type(selfplay.INITIAL_RATING) is type(ratings.INITIAL_RATING)  # 1200.0 in metrics, not 1200
    for ra, rb in [(1200, 1200), (1400, 1200), (1187.3, 1312.9), (900, 2100)]:
        for score in (0.0, 0.5, 1.0):
            for k in (1.0, 16.0, 32.0):
                assert selfplay.elo_update(ra, rb, score, k) == update(ra, rb, score, k)
    with pytest.raises(ValueError, match="score_a"):
        selfplay.elo_update(1200, 1200, -1.0)

def test_bradley_terry_75_percent_is_191_elo():
    games = [("a", "b", 1.0)] * 75 + [("a", "b", 0.0)] * 25
    r = bradley_terry(games, prior_draws=0)
    assert r.rating["a"] - r.rating["b"] == pytest.approx(400 * math.log10(3), abs=1e-6)  # 190.85
    assert (r.rating["a"] + r.rating["b"]) / 2 == pytest.approx(1200)  # mean anchored
    assert r.anchor == "mean = 1200" and r.ranked() == ["a", "b"]
    assert (r.games["a"], r.wins["a"], r.losses["a"], r.draws["a"]) == (100, 75, 25, 0)
    # The default prior (one virtual draw per pair) shrinks a little: 75.5 / 25.5.
    shrunk = bradley_terry(games)
    assert shrunk.rating["a"] - shrunk.rating["b"] == pytest.approx(400 * math.log10(75.5 / 25.5))


def test_draws_count_as_half_wins_and_anchor_holds_a_player():
    # 50 wins + 50 draws of 100 = a 75 % score again.
    games = [("x", "random", 1.0)] * 50 + [("x", "random", 0.5)] * 50
    r = bradley_terry(games, prior_draws=0, anchor="random", anchor_rating=1000)
    assert r.rating["random"] == pytest.approx(1000)
    assert r.rating["x"] == pytest.approx(1000 + 400 * math.log10(3), abs=1e-6)
    assert r.draws["x"] == 50 and r.anchor == "random = 1000"


def test_three_players_transitive_known_answer():
    # Generated from strengths 0, 200, 400 Elo with exact expected counts: the MLE recovers them.
    games = []
    for (p, rp), (q, rq) in [(("a", 0), ("b", 200)), (("b", 200), ("c", 400)), (("a", 0), ("c", 400))]:
        wins = round(1000 * expected(rp, rq))
        games += [(p, q, 1.0)] * wins + [(p, q, 0.0)] * (1000 - wins)
    r = bradley_terry(games, prior_draws=0, anchor="a", anchor_rating=0)
    assert r.rating["b"] == pytest.approx(200, abs=1.5) and r.rating["c"] == pytest.approx(400, abs=1.5)
    assert r.ranked() == ["c", "b", "a"]


def test_unbeaten_player_needs_a_prior():
    games = [("a", "b", 1.0)] * 10
    with pytest.raises(ValueError, match="prior_draws"):
        bradley_terry(games, prior_draws=0)
    r = bradley_terry(games)  # 10.5 : 0.5
    assert r.rating["a"] - r.rating["b"] == pytest.approx(400 * math.log10(21))


def test_bootstrap_interval_contains_the_estimate_and_is_seeded():
    games = ([("a", "b", 1.0)] * 30 + [("a", "b", 0.0)] * 20 + [("b", "c", 1.0)] * 35
             + [("b", "c", 0.5)] * 5 + [("b", "c", 0.0)] * 10 + [("a", "c", 1.0)] * 8 + [("a", "c", 0.0)] * 2)
    r = bradley_terry(games, anchor="c", bootstrap=200, seed=3)
    for p in "abc":
        assert r.ci_low[p] <= r.rating[p] <= r.ci_high[p]
    assert r.ci_low["c"] == r.ci_high["c"] == pytest.approx(1200)  # the anchor does not move
    assert r.ci_high["a"] - r.ci_low["a"] > 20
    again = bradley_terry(games, anchor="c", bootstrap=200, seed=3)
    assert again.ci_low == r.ci_low and again.ci_high == r.ci_high
    assert math.isnan(bradley_terry(games).ci_low["a"])  # no bootstrap asked


def test_disconnected_groups_are_anchored_separately():
    games = [("a", "b", 1.0), ("a", "b", 0.0), ("c", "d", 1.0), ("c", "d", 1.0), ("c", "d", 0.0)]
    r = bradley_terry(games, players=["lonely"])
    assert r.component["a"] == r.component["b"] != r.component["c"] == r.component["d"]
    assert r.rating["a"] == pytest.approx(1200) and r.rating["lonely"] == 1200
    assert (r.rating["c"] + r.rating["d"]) / 2 == pytest.approx(1200) and r.rating["c"] > 1200


def test_games_from_store_rows():
    rows = [{"player_a": "p", "player_b": "q", "winner": w} for w in ("a", "b", "draw")]
    assert ratings.games_from_matches(rows) == [("p", "q", 1.0), ("p", "q", 0.0), ("p", "q", 0.5)]


def test_wilson_interval_known_values():
    low, high = wilson_interval(473, 500)  # the thesis's PPO-GAIL vs PPO dense
    assert (low, high) == (pytest.approx(0.9226, abs=1e-4), pytest.approx(0.9626, abs=1e-4))
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-4)
    assert wilson_interval(10, 10)[1] == 1.0
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
