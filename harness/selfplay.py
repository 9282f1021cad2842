"""Competitive self-play with Unity ML-Agents' semantics (SPEC 4.2.5, Table 4.1).

One team learns while the other is played by a frozen copy of the learner:
a snapshot drawn uniformly from the last ``window`` snapshots, or, with
probability ``play_against_latest_model_ratio``, the latest policy (frozen
when drawn). A snapshot of the learning policy is saved every ``save_steps``
agent-steps (the first one at the start, as ML-Agents does), a new opponent
is drawn every ``swap_steps``, and the learning team changes every
``team_change`` agent-steps (followed at once by a new draw). All step counts
are the learner's agent-steps, the count the budget uses; in a symmetric game
that is also ML-Agents' ghost-step count for swaps.

Departures from ML-Agents, each for a reason:

* The learning team and the opponent of an environment copy change only when
  that copy starts a new game, so every trajectory and every game result
  belongs to one learner side and one opponent.
* The learner's Elo changes once per game, from the task's ``winner``
  (ML-Agents updates once per agent trajectory, from the sign of the last
  reward, which a dense reward makes meaningless). It plays the opponent's
  rating: a snapshot keeps the rating it had when saved and moves opposite to
  the learner; the latest policy counts as rated like the learner.
* K is explicit (``elo_k``, default 16); the rule is :mod:`leaderboard.ratings`'s
  (:func:`elo_update` is its ``update``).

What lives here: :class:`SelfPlayConfig`; :class:`SelfPlaySchedule`, the
clock-driven bookkeeping, which holds policy weights as opaque objects and
knows no learning library; :class:`SelfPlayEnv`, a view of a two-team task in
which ``learner_i`` / ``opponent_i`` stand for the agents of whichever team
learns; and :func:`learner_score`, a game's result for the learner. What
needs a learning library is not here: :mod:`plugins.sb3.selfplay` snapshots a
Stable-Baselines3 policy and ties schedule, views and policies together for
the SB3 algorithms (``plugins/ppo.py`` is the user).

Task contract: ``competitive = True``, ``teams()`` gives two teams of the same
size whose agents share observation and action spaces (each agent sees the
game in its own mirrored frame), and ``episode_summary()["winner"]`` is +1
when the first team of ``teams()`` won, −1 when the second did, 0 for a draw.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from harness.config import ConfigError, option

# One Elo rule, leaderboard.ratings's (SPEC 4.3.4): the learner's rating during self-play
# uses the same formula and constants as the leaderboard's incremental Elo.
from leaderboard.ratings import DEFAULT_K, INITIAL_RATING  # noqa: F401 (this module's API too)
from leaderboard.ratings import expected as elo_expected  # noqa: F401
from leaderboard.ratings import update as elo_update

LEARNER, OPPONENT = "learner", "opponent"


@dataclass
class SelfPlayConfig:
    """Self-play options; an algorithm exposes them as ``selfplay_<name>`` (see :func:`option_of`)."""

    save_steps: int = option(20_000, "Self-play: learner agent-steps between snapshots of the "
                                     "learning policy (ML-Agents save_steps; Table 4.1: 20000).",
                                     domain="at_least_one")
    team_change: int = option(100_000, "Self-play: learner agent-steps before the other team "
                                       "learns (ML-Agents team_change; Table 4.1: 100000).",
                                       domain="at_least_one")
    swap_steps: int = option(10_000, "Self-play: agent-steps between drawing a new opponent "
                                     "(ML-Agents swap_steps; Table 4.1: 10000).", domain="at_least_one")
    play_against_latest_model_ratio: float = option(
        0.5, "Self-play: chance that a draw picks the latest policy instead of a snapshot "
             "from the window (Table 4.1: 0.5).", domain="probability")
    window: int = option(10, "Self-play: snapshots kept to draw opponents from (ML-Agents "
                             "window; Table 4.1: 10).", domain="at_least_one")
    elo_k: float = option(DEFAULT_K, "Self-play: Elo K factor of the learner's rating against "
                                     "its opponents (ML-Agents' docs: 16; its code: 1).",
                                     domain="positive")

    def __post_init__(self):
        for name in ("save_steps", "team_change", "swap_steps", "window"):
            if getattr(self, name) < 1:
                raise ConfigError(f"bad value for self-play option {name}: "
                                  f"{getattr(self, name)}; expected a number >= 1")
        if not 0.0 <= self.play_against_latest_model_ratio <= 1.0:
            raise ConfigError("bad value for self-play option play_against_latest_model_ratio: "
                              f"{self.play_against_latest_model_ratio}; expected a number in [0, 1]")

    @classmethod
    def from_prefixed(cls, config: Any, prefix: str = "selfplay_") -> SelfPlayConfig:
        """The self-play options held by another config as ``prefix + name`` fields."""
        return cls(**{f.name: getattr(config, prefix + f.name) for f in dataclasses.fields(cls)})


def option_of(name: str):
    """A fresh config field with the default and help of :class:`SelfPlayConfig`'s ``name``,
    for an algorithm's ``Config`` (``selfplay_save_steps: int = option_of("save_steps")``)."""
    f = {f.name: f for f in dataclasses.fields(SelfPlayConfig)}[name]
    return option(f.default, f.metadata["help"], domain=f.metadata.get("domain"))


# --- the schedule ---------------------------------------------------------------

@dataclass
class Snapshot:
    id: int
    """Save order, from 0 (the initial policy)."""
    step: int
    weights: Any
    elo: float


@dataclass(frozen=True)
class Opponent:
    """A frozen policy drawn to play the other team."""

    key: str
    """Unique name: ``snapshot<id>`` or ``latest<draw>``."""
    snapshot_id: int | None
    """The window snapshot it is, or None for the latest policy frozen when drawn."""
    step: int
    """Learner agent-step at which its weights were taken."""
    weights: Any = dataclasses.field(compare=False, repr=False)
    elo: float = 0.0
    """Its rating when drawn (used if its snapshot leaves the window mid-game)."""


def _next_multiple(step: int, every: int) -> int:
    return (int(step) // every + 1) * every


class SelfPlaySchedule:
    """When to snapshot, swap opponents and change the learning team; the Elo bookkeeping.

    Driven by a clock: :meth:`start` once, then :meth:`advance` with the
    learner's agent-step count as often as convenient. ``get_weights()`` is
    called only when weights are needed (a snapshot, or a draw of the latest
    policy). Events happen at the first call at or past each multiple of their
    period, so the schedule does not drift with the caller's step size.
    """

    def __init__(self, config: SelfPlayConfig, teams: Sequence[str], seed: int = 0):
        if len(teams) != 2:
            raise ValueError(f"self-play needs exactly two teams, got {list(teams)}")
        self.config = config
        self.teams = list(teams)
        self.rng = np.random.default_rng(seed)
        self.team_index = 0
        self.snapshots: deque[Snapshot] = deque(maxlen=config.window)
        self.next_id = 0
        self.draws = 0
        self.games = 0
        self.elo = INITIAL_RATING
        self.opponent: Opponent | None = None
        self.next_save = self.next_swap = self.next_team_change = 0
        self.started = False

    @property
    def learning_team(self) -> str:
        return self.teams[self.team_index]

    def start(self, step: int, get_weights: Callable[[], Any]) -> list[tuple]:
        """Snapshot the initial policy and draw the first opponent."""
        if self.started:
            raise RuntimeError("the self-play schedule has already started")
        self.started = True
        events = [self._save(step, get_weights), self._swap(step, get_weights)]
        self.next_save = _next_multiple(step, self.config.save_steps)
        self.next_swap = _next_multiple(step, self.config.swap_steps)
        self.next_team_change = _next_multiple(step, self.config.team_change)
        return events

    def advance(self, step: int, get_weights: Callable[[], Any]) -> list[tuple]:
        """Do what is due at ``step``; returns the events as ``(kind, step, detail)`` tuples."""
        if not self.started:
            raise RuntimeError("call start() before advance()")
        c = self.config
        events = []
        team_changed = step >= self.next_team_change
        if team_changed:
            self.team_index = 1 - self.team_index
            self.next_team_change = _next_multiple(step, c.team_change)
            events.append(("team_change", step, self.learning_team))
        if step >= self.next_save:
            events.append(self._save(step, get_weights))
            self.next_save = _next_multiple(step, c.save_steps)
        if team_changed or step >= self.next_swap:
            events.append(self._swap(step, get_weights))
            self.next_swap = _next_multiple(step, c.swap_steps)
        return events

    def _save(self, step: int, get_weights) -> tuple:
        snapshot = Snapshot(self.next_id, int(step), get_weights(), self.elo)
        self.snapshots.append(snapshot)  # the oldest falls out of the window
        self.next_id += 1
        return ("save", step, snapshot.id)

    def _swap(self, step: int, get_weights) -> tuple:
        self.draws += 1
        if self.rng.random() < self.config.play_against_latest_model_ratio:
            self.opponent = Opponent(f"latest{self.draws}", None, int(step), get_weights(), self.elo)
        else:
            s = self.snapshots[int(self.rng.integers(len(self.snapshots)))]
            self.opponent = Opponent(f"snapshot{s.id}", s.id, s.step, s.weights, s.elo)
        return ("swap", step, self.opponent.key)

    def snapshot(self, snapshot_id: int) -> Snapshot | None:
        for s in self.snapshots:
            if s.id == snapshot_id:
                return s
        return None

    def record_game(self, opponent: Opponent, learner_score: float) -> float:
        """Update the Elo ratings after a game against ``opponent``; the learner's new rating."""
        snapshot = None if opponent.snapshot_id is None else self.snapshot(opponent.snapshot_id)
        if opponent.snapshot_id is None:
            rating = self.elo  # the latest policy is as strong as the learner, as in ML-Agents
        else:
            rating = snapshot.elo if snapshot is not None else opponent.elo
        self.elo, rating = elo_update(self.elo, rating, learner_score, self.config.elo_k)
        if snapshot is not None:
            snapshot.elo = rating
        self.games += 1
        return self.elo

    # -- checkpoints: JSON state here, weights by the caller ---------------------------

    def state(self) -> dict:
        o = self.opponent
        return {
            "teams": self.teams, "team_index": self.team_index, "elo": self.elo,
            "games": self.games, "draws": self.draws, "next_id": self.next_id,
            "next_save": self.next_save, "next_swap": self.next_swap,
            "next_team_change": self.next_team_change, "started": self.started,
            "snapshots": [{"id": s.id, "step": s.step, "elo": s.elo} for s in self.snapshots],
            "opponent": None if o is None else {"key": o.key, "snapshot_id": o.snapshot_id,
                                                "step": o.step, "elo": o.elo},
            "rng": self.rng.bit_generator.state,
        }

    def weights(self) -> dict[str, Any]:
        """Weights to save with :meth:`state`: ``snapshot<id>`` and, if drawn, the latest."""
        out = {f"snapshot{s.id}": s.weights for s in self.snapshots}
        if self.opponent is not None and self.opponent.snapshot_id is None:
            out[self.opponent.key] = self.opponent.weights
        return out

    def load_state(self, state: dict, weights: dict[str, Any]) -> None:
        if state["teams"] != self.teams:
            raise ValueError(f"self-play state is for teams {state['teams']}, not {self.teams}")
        for key in ("team_index", "elo", "games", "draws", "next_id", "next_save", "next_swap",
                    "next_team_change", "started"):
            setattr(self, key, state[key])
        self.snapshots.clear()
        for s in state["snapshots"][-self.config.window:]:
            self.snapshots.append(Snapshot(s["id"], s["step"], weights[f"snapshot{s['id']}"], s["elo"]))
        o = state["opponent"]
        self.opponent = None if o is None else Opponent(
            o["key"], o["snapshot_id"], o["step"],
            weights[o["key"] if o["snapshot_id"] is None else f"snapshot{o['snapshot_id']}"],
            o["elo"])
        self.rng.bit_generator.state = state["rng"]


# --- the environment view ---------------------------------------------------------

def learner_score(summary: dict, teams: Sequence[str], team: str) -> float:
    """1 if ``team`` won the game ``summary`` describes, 0.5 for a draw, 0 if it lost."""
    if "winner" not in summary:
        raise KeyError("a competitive task's episode_summary() must give 'winner' "
                       "(+1 first team of teams(), -1 second, 0 draw)")
    winner = float(summary["winner"])
    if winner == 0:
        return 0.5
    return 1.0 if (winner > 0) == (team == teams[0]) else 0.0


class SelfPlayEnv:
    """A two-team task seen as ``learner_i`` and ``opponent_i`` agents.

    At each reset the learner slots map to the agents of the schedule's
    learning team and the copy takes the schedule's current opponent. When the
    game ends, its result goes into the schedule's Elo, and the episode
    summary gains ``elo`` (the learner's rating after the game) and
    ``learner_score`` (1 win, 0.5 draw, 0 loss).
    """

    def __init__(self, task, schedule: SelfPlaySchedule):
        self.task = task
        self.schedule = schedule
        self.teams = task.teams()
        names = list(self.teams)
        if names != schedule.teams:
            raise ValueError(f"task teams {names} differ from the schedule's {schedule.teams}")
        sizes = {len(v) for v in self.teams.values()}
        if len(sizes) != 1:
            raise ValueError(f"self-play needs teams of one size, got {self.teams}")
        n = sizes.pop()
        self.learner_agents = [f"{LEARNER}_{i}" for i in range(n)]
        self.opponent_agents = [f"{OPPONENT}_{i}" for i in range(n)]
        self.possible_agents = self.learner_agents + self.opponent_agents
        self.metadata = getattr(task, "metadata", {})
        self.render_mode = getattr(task, "render_mode", None)
        self.opponent: Opponent | None = None
        self._summary: dict | None = None
        self._assign(schedule.learning_team)

    def _assign(self, learning_team: str) -> None:
        other = next(t for t in self.teams if t != learning_team)
        self.learning_team = learning_team
        self._to_task = dict(zip(self.learner_agents, self.teams[learning_team]))
        self._to_task.update(zip(self.opponent_agents, self.teams[other]))
        self._from_task = {v: k for k, v in self._to_task.items()}

    @property
    def agents(self) -> list[str]:
        return [self._from_task[a] for a in self.task.agents]

    @property
    def unwrapped(self):
        return self.task

    @property
    def pickles_exactly(self) -> bool:
        """The task's word: a pickled copy of this view mid-game plays on exactly (the
        schedule it shares is the caller's to pickle by reference)."""
        return bool(getattr(self.task, "pickles_exactly", False))

    def observation_space(self, agent: str):
        return self.task.observation_space(self._to_task[agent])

    def action_space(self, agent: str):
        return self.task.action_space(self._to_task[agent])

    def _slots(self, per_agent: dict | None) -> dict:
        return {self._from_task[a]: v for a, v in (per_agent or {}).items()}

    def reset(self, seed=None, options=None):
        if self.schedule.opponent is None:
            raise RuntimeError("the self-play schedule has not started: no opponent to play")
        self._assign(self.schedule.learning_team)
        self.opponent = self.schedule.opponent
        self._summary = None
        observations, infos = self.task.reset(seed=seed, options=options)
        return self._slots(observations), self._slots(infos)

    def step(self, actions: dict):
        observations, rewards, terms, truncs, infos = self.task.step(
            {self._to_task[s]: a for s, a in actions.items()})
        if not self.task.agents:
            summary = dict(self.task.episode_summary())
            score = learner_score(summary, list(self.teams), self.learning_team)
            elo = self.schedule.record_game(self.opponent, score)
            self._summary = {**summary, "elo": elo, "learner_score": score}
        return (self._slots(observations), self._slots(rewards), self._slots(terms),
                self._slots(truncs), self._slots(infos))

    def episode_summary(self) -> dict:
        return dict(self._summary) if self._summary is not None else self.task.episode_summary()

    def close(self) -> None:
        self.task.close()
