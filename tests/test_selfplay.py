"""Self-play: the schedule on a fake clock and the team view (harness/selfplay.py), the SB3
side (plugins/sb3/selfplay.py) and PPO self-play.

``ToyTug`` — a tiny two-team tug of war with volleyball's shape of contract —
is also used by tests/test_match.py and tests/test_attention.py.
"""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest

from harness.config import build
from harness.selfplay import Opponent, SelfPlayConfig, SelfPlayEnv, SelfPlaySchedule, learner_score
from plugins.sb3.selfplay import SelfPlay
from toy_task import FORWARD, STAY, ToyTug

pytestmark = pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")




# --- the schedule, on a fake clock with a fake policy store --------------------------

class FakePolicies:
    """Stands in for a learner: its 'weights' name the step at which they were read."""

    def __init__(self):
        self.step = 0
        self.reads = []

    def weights(self):
        self.reads.append(self.step)
        return f"w@{self.step}"


def drive(schedule, policies, until, every):
    """Advance ``schedule`` on a fake clock from 0 to ``until`` in increments of ``every``."""
    events = schedule.start(0, policies.weights)
    for step in range(every, until + 1, every):
        policies.step = step
        events += schedule.advance(step, policies.weights)
    return events


def kinds(events, kind):
    return [(step, detail) for k, step, detail in events if k == kind]


def test_defaults_are_table_4_1():
    c = SelfPlayConfig()
    assert (c.save_steps, c.team_change, c.swap_steps, c.play_against_latest_model_ratio,
            c.window, c.elo_k) == (20_000, 100_000, 10_000, 0.5, 10, 16)
    with pytest.raises(ValueError, match="window"):
        SelfPlayConfig(window=0)


def test_snapshot_every_save_steps_within_a_window():
    policies = FakePolicies()
    schedule = SelfPlaySchedule(SelfPlayConfig(save_steps=20_000, window=3), ["blue", "purple"])
    events = drive(schedule, policies, until=100_000, every=1000)
    assert kinds(events, "save") == [(0, 0), (20_000, 1), (40_000, 2), (60_000, 3), (80_000, 4),
                                     (100_000, 5)]
    # the window keeps the last three, with the weights of their step
    assert [(s.id, s.step, s.weights) for s in schedule.snapshots] == [
        (3, 60_000, "w@60000"), (4, 80_000, "w@80000"), (5, 100_000, "w@100000")]


def test_events_do_not_drift_with_the_callers_step_size():
    policies = FakePolicies()
    schedule = SelfPlaySchedule(SelfPlayConfig(save_steps=20_000), ["blue", "purple"])
    events = drive(schedule, policies, until=61_000, every=7 * 8)  # 56 agent-steps per vec step
    assert [s for s, _ in kinds(events, "save")] == [0, 20_048, 40_040, 60_032]


def test_new_opponent_every_swap_steps_and_team_change_every_team_change():
    policies = FakePolicies()
    config = SelfPlayConfig(save_steps=20_000, swap_steps=10_000, team_change=100_000)
    schedule = SelfPlaySchedule(config, ["blue", "purple"], seed=1)
    teams_seen = []
    events = schedule.start(0, policies.weights)
    for step in range(1000, 300_001, 1000):
        policies.step = step
        events += schedule.advance(step, policies.weights)
        teams_seen.append(schedule.learning_team)
    assert kinds(events, "team_change") == [(100_000, "purple"), (200_000, "blue"),
                                            (300_000, "purple")]
    assert teams_seen[98] == "blue" and teams_seen[99] == "purple" and teams_seen[199] == "blue"
    assert [s for s, _ in kinds(events, "swap")] == list(range(0, 300_001, 10_000))


def test_opponent_is_latest_with_the_given_ratio_else_from_the_window():
    policies = FakePolicies()
    config = SelfPlayConfig(save_steps=20_000, swap_steps=1000, window=10, team_change=10**9)
    schedule = SelfPlaySchedule(config, ["blue", "purple"], seed=0)
    schedule.start(0, policies.weights)
    picks = Counter()
    for step in range(1000, 2_000_001, 1000):
        policies.step = step
        schedule.advance(step, policies.weights)
        o = schedule.opponent
        if o.snapshot_id is None:
            picks["latest"] += 1
            assert o.weights == f"w@{step}" and o.step == step  # frozen when drawn
        else:
            window = {s.id for s in schedule.snapshots}
            assert o.snapshot_id in window and o.weights == schedule.snapshot(o.snapshot_id).weights
            picks[o.snapshot_id - min(window)] += 1
    assert picks["latest"] / 2000 == pytest.approx(0.5, abs=0.04)
    # snapshots are drawn uniformly from the window
    from_window = [picks[i] for i in range(10)]
    assert min(from_window) > 0.6 * max(from_window)
    for ratio, latest in ((1.0, True), (0.0, False)):
        s = SelfPlaySchedule(SelfPlayConfig(swap_steps=1000, play_against_latest_model_ratio=ratio),
                             ["blue", "purple"])
        drive(s, FakePolicies(), until=20_000, every=1000)
        assert (s.opponent.snapshot_id is None) is latest


def test_elo_against_latest_and_snapshots():
    schedule = SelfPlaySchedule(SelfPlayConfig(elo_k=16), ["blue", "purple"])
    schedule.start(0, FakePolicies().weights)
    latest = Opponent("latest9", None, 0, "w", 1200.0)
    assert schedule.record_game(latest, 1.0) == pytest.approx(1208.0)  # rated like the learner
    assert schedule.record_game(latest, 0.5) == pytest.approx(1208.0)
    snapshot = schedule.snapshots[0]  # saved at 1200
    opponent = Opponent("snapshot0", 0, 0, snapshot.weights, snapshot.elo)
    elo = schedule.record_game(opponent, 0.0)
    assert elo < 1208.0 and elo + snapshot.elo == pytest.approx(1208.0 + 1200.0)
    assert schedule.games == 3


def test_state_round_trip_continues_identically():
    config = SelfPlayConfig(save_steps=3000, swap_steps=1000, window=3, team_change=7000)
    a, pa = SelfPlaySchedule(config, ["blue", "purple"], seed=5), FakePolicies()
    drive(a, pa, until=12_000, every=500)
    a.record_game(a.opponent, 1.0)
    state = json.loads(json.dumps(a.state()))
    b = SelfPlaySchedule(config, ["blue", "purple"], seed=99)
    b.load_state(state, a.weights())
    assert b.state() == a.state() and b.opponent == a.opponent
    for step in range(12_500, 40_001, 500):
        pa.step = step
        assert a.advance(step, pa.weights) == b.advance(step, pa.weights)
    assert b.state() == a.state()


# --- the team view ------------------------------------------------------------------

def test_view_maps_learner_slots_to_the_learning_team_and_scores_games():
    schedule = SelfPlaySchedule(SelfPlayConfig(), ["blue", "purple"])
    schedule.start(0, lambda: "w")
    view = SelfPlayEnv(ToyTug(), schedule)
    assert view.possible_agents == ["learner_0", "learner_1", "opponent_0", "opponent_1"]
    obs, _ = view.reset(seed=0)
    assert set(obs) == set(view.agents) == set(view.possible_agents)
    assert view._to_task["learner_0"] == "blue_0" and view.opponent is schedule.opponent
    push = {a: np.array([FORWARD, 1]) for a in view.learner_agents}
    push.update({a: np.array([STAY, 0]) for a in view.opponent_agents})
    while view.agents:
        view.step(push)
    summary = view.episode_summary()
    assert summary["winner"] == 1 and summary["learner_score"] == 1.0
    assert summary["elo"] == schedule.elo > 1200 and schedule.games == 1

    schedule.team_index = 1  # as after a team change: purple learns from the next game on
    view.reset(seed=1)
    assert view._to_task["learner_0"] == "purple_0" and view._to_task["opponent_0"] == "blue_0"
    while view.agents:
        view.step(push)
    assert view.episode_summary()["winner"] == -1 and view.episode_summary()["learner_score"] == 1.0
    assert learner_score({"winner": 0.0}, ["blue", "purple"], "blue") == 0.5
    with pytest.raises(KeyError, match="winner"):
        learner_score({}, ["blue", "purple"], "blue")


# --- PPO with self-play ---------------------------------------------------------------

def _fake_context():
    from toy_task import FakeContext
    return FakeContext


def test_ppo_trains_with_self_play_reports_elo_and_resumes_with_snapshots(tmp_path):
    from plugins.ppo import PPOAlgorithm

    FakeContext = _fake_context()
    assert PPOAlgorithm.supports(ToyTug) is None and PPOAlgorithm.competitive_ok
    config = build(PPOAlgorithm.Config, {
        "hidden_units": 16, "buffer_size": 256, "batch_size": 64, "n_epochs": 1,
        "selfplay_save_steps": 400, "selfplay_swap_steps": 200, "selfplay_team_change": 1000,
        "selfplay_window": 3}, "ppo")
    algo = PPOAlgorithm(config, lambda seed: ToyTug(), seed=0)
    ctx = FakeContext(tmp_path, total_steps=1500, n_envs=2, stop_after=1200)
    algo.learn(ctx)
    # 2 copies x 2 learners = 4 sub-envs: only the learning team counts as agent-steps
    assert algo.model.n_envs == 4
    games = [m for _, m in ctx.reports if "winner" in m]
    assert games and all("elo" in m and "learner_score" in m for m in games)
    schedule = algo.selfplay.schedule
    assert schedule.games == len(games) and games[-1]["elo"] == schedule.elo
    assert [s.step for s in schedule.snapshots][-3:] == [400, 800, 1200]  # window of 3
    assert schedule.learning_team == "purple"  # changed at 1000
    assert any("team purple learns now" in m for m in ctx.messages)

    # an opponent acts with its snapshot's actor, not with the learner's current weights
    import torch
    s = schedule.snapshots[0]
    opponent = Opponent(f"snapshot{s.id}", s.id, s.step, s.weights, s.elo)
    algo.selfplay.policies.act(opponent, np.zeros((2, 8), np.float32))
    frozen = algo.selfplay.policies._frozen[opponent.key].state_dict()
    learner = algo.model.policy.state_dict()
    assert not any(k.startswith("value_net") for k in s.weights)  # snapshots hold the actor only
    assert all(torch.equal(frozen[k], v) for k, v in s.weights.items())
    assert not torch.equal(frozen["action_net.weight"], learner["action_net.weight"])
    # act skips predict's sugar, not its numbers: the same actions from the same generator state
    obs = np.random.default_rng(0).uniform(-1, 1, (64, 8)).astype(np.float32)
    torch.manual_seed(5)
    fast = algo.selfplay.policies.act(opponent, obs)
    torch.manual_seed(5)
    slow, _ = algo.selfplay.policies._frozen[opponent.key].predict(obs, deterministic=False)
    assert fast.shape == slow.shape == (64, 2) and fast.dtype == slow.dtype
    assert np.array_equal(fast, slow) and len(np.unique(fast, axis=0)) > 1

    latest = tmp_path / "checkpoints" / "latest"
    assert (latest / "selfplay.json").exists() and (latest / "selfplay_snapshots.pt").exists()
    reloaded = SelfPlay(SelfPlayConfig.from_prefixed(config), ToyTug.TEAMS, seed=123)
    reloaded.load(str(latest))
    # the checkpoint written at the stop holds the schedule as it was at the last update (1024
    # agent-steps: 4 sub-envs x 64 steps a rollout); the rollout under way is dropped
    assert algo.steps_done == 1024
    at = reloaded.schedule
    assert [s.step for s in at.snapshots] == [0, 400, 800] and at.learning_team == "purple"
    assert at.games < schedule.games and (at.next_save, at.next_swap) == (1200, 1200)

    resumed = PPOAlgorithm(config, lambda seed: ToyTug(), seed=0)
    resumed.load(str(latest))
    ctx2 = FakeContext(tmp_path, total_steps=1500, n_envs=2)
    resumed.learn(ctx2)
    restored = resumed.selfplay.schedule
    assert restored.games >= schedule.games and restored.next_id >= schedule.next_id
    ids = [s.id for s in restored.snapshots]
    assert ids == sorted(ids) and ids[0] >= [s.id for s in schedule.snapshots][0]
    first = restored.snapshot(schedule.snapshots[-1].id)  # still in the window after 300 steps
    assert first is not None and all(torch.equal(first.weights[k], v)
                                     for k, v in schedule.snapshots[-1].weights.items())
    assert resumed.steps_done >= 1500
    # the trained policy plays both teams of the raw task
    env = ToyTug()
    obs, _ = env.reset(seed=0)
    actions = resumed.act(env, obs)
    assert set(actions) == set(env.agents)
    assert all(env.action_space(a).contains(u) for a, u in actions.items())


def test_self_play_wiring_without_ppo():
    """SelfPlay.opponent_actions uses the frozen copy of the view's opponent."""
    class Model:  # the two things SB3Policies reads
        class policy:
            @staticmethod
            def state_dict():
                return {}

    sp = SelfPlay(SelfPlayConfig(), ToyTug.TEAMS, seed=0)
    make = sp.wrap(lambda seed: ToyTug())
    view = make(0)
    sp.attach(Model(), 0)
    calls = []

    def act(opponent, obs):
        calls.append((opponent.key, len(obs)))
        return np.tile([FORWARD, 1], (len(obs), 1))

    sp.policies.act = act
    other = make(1)
    obs, _ = view.reset()
    other_obs, _ = other.reset()
    acts, other_acts = sp.opponent_actions([view, other], [obs, other_obs])
    assert set(acts) == set(other_acts) == {"opponent_0", "opponent_1"}
    assert list(acts["opponent_0"]) == [FORWARD, 1]
    # Both copies play the same opponent: one batched call for their four agents.
    assert calls == [(view.opponent.key, 4)]
