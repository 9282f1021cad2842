"""Self-play for Stable-Baselines3: snapshots and frozen copies of an SB3 policy.

The schedule (when to snapshot, swap opponents and change the learning team,
the Elo bookkeeping) and the two-team view of a task are framework-free and
live in :mod:`harness.selfplay`; this module holds what needs a model:
:class:`SB3Policies`, which takes snapshots of an SB3 actor-critic's policy and
acts with frozen copies of them, and :class:`SelfPlay`, which ties the
schedule, the views and the policies together for
:class:`plugins.sb3.base.SB3Algorithm` (and writes their checkpoints).
"""

from __future__ import annotations

import copy
import json
import os
from typing import Any, Callable

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space

from harness.selfplay import LEARNER, Opponent, SelfPlayConfig, SelfPlayEnv, SelfPlaySchedule

STATE_FILE = "selfplay.json"
WEIGHTS_FILE = "selfplay_snapshots.pt"

_CRITIC_KEYS = ("value_net.", "mlp_extractor.value_net.", "vf_features_extractor.")
"""State-dict prefixes of an SB3 actor-critic's critic: an opponent never needs them."""


def _plain(policy) -> bool:
    """Whether ``policy`` takes a flat Box observation (no dict, no image) and acts in a
    discrete space: then :meth:`SB3Policies.act` may skip ``predict``'s conversions."""
    return (isinstance(policy.observation_space, spaces.Box) and not is_image_space(policy.observation_space)
            and isinstance(policy.action_space, (spaces.Discrete, spaces.MultiDiscrete)))


class SB3Policies:
    """Weights of an SB3 model's policy, and frozen copies of it that act for opponents."""

    def __init__(self, model):
        self.model = model
        self._frozen: dict[str, Any] = {}

    def weights(self) -> dict:
        """A CPU copy of the actor's parameters (what a snapshot holds; the critic is left
        out, which halves the snapshots that checkpoints carry)."""
        return {k: v.detach().to("cpu", copy=True) for k, v in self.model.policy.state_dict().items()
                if not k.startswith(_CRITIC_KEYS)}

    def act(self, opponent: Opponent, observations: np.ndarray) -> np.ndarray:
        """Sampled actions of the frozen ``opponent`` (stochastic, as ML-Agents' ghosts)."""
        policy = self._frozen.get(opponent.key)
        if policy is None:
            policy = copy.deepcopy(self.model.policy)
            missing, unexpected = policy.load_state_dict(opponent.weights, strict=False)
            if unexpected or not all(k.startswith(_CRITIC_KEYS) for k in missing):
                raise ValueError(f"snapshot {opponent.key} does not fit the policy: missing "
                                 f"{missing}, unexpected {unexpected}")
            policy.set_training_mode(False)
            self._frozen[opponent.key] = policy
        if not _plain(policy):
            actions, _ = policy.predict(observations, deterministic=False)
            return actions
        # SB3's predict less its per-call sugar (eval mode set on every module, input checks):
        # the same forward pass and the same draw from torch's generator, so the same actions.
        with torch.no_grad():
            obs = torch.as_tensor(np.asarray(observations).reshape(-1, *policy.observation_space.shape),
                                  device=policy.device)
            actions = policy._predict(obs, deterministic=False)
        return actions.cpu().numpy().reshape(-1, *policy.action_space.shape)

    def keep_only(self, keys: set[str]) -> None:
        for key in [k for k in self._frozen if k not in keys]:
            del self._frozen[key]


class SelfPlay:
    """Self-play for an algorithm that trains one SB3 policy over a SharedPolicyVecEnv.

    Use: ``wrap(make_env)`` builds the environment copies; pass
    ``agents=learner_agents`` and ``other_actions=opponent_actions`` to the vec
    env; ``attach(model, step)`` once the model exists; ``on_step(step)`` from
    the training callback; ``save``/``load`` with the checkpoints.
    """

    def __init__(self, config: SelfPlayConfig, teams: dict[str, list[str]], seed: int = 0):
        self.schedule = SelfPlaySchedule(config, list(teams), seed)
        n = len(next(iter(teams.values())))
        self.learner_agents = [f"{LEARNER}_{i}" for i in range(n)]
        self.policies: SB3Policies | None = None
        self._views: list[SelfPlayEnv] = []
        self.log: Callable[[str], None] = lambda message: None

    def wrap(self, make_env: Callable[[int], Any]) -> Callable[[int], SelfPlayEnv]:
        def make(seed: int) -> SelfPlayEnv:
            view = SelfPlayEnv(make_env(seed), self.schedule)
            self._views.append(view)
            return view

        self._views = []
        return make

    def adopt(self, views: list[SelfPlayEnv]) -> None:
        """The copies a continuation restored (unpickled views of this schedule) are the
        ones played now."""
        self._views = list(views)

    def attach(self, model, step: int) -> None:
        self.policies = SB3Policies(model)
        if not self.schedule.started:
            self._log_events(self.schedule.start(step, self.policies.weights))

    def on_step(self, step: int) -> None:
        events = self.schedule.advance(step, self.policies.weights)
        if events:
            self._log_events(events)
            in_use = {v.opponent.key for v in self._views if v.opponent is not None}
            self.policies.keep_only(in_use | {self.schedule.opponent.key})

    def _log_events(self, events: list[tuple]) -> None:
        # Team changes only: saves and swaps come every 10-20 k steps, too many for a log.
        for kind, step, detail in events:
            if kind == "team_change":
                s = self.schedule
                self.log(f"self-play at {step:,} agent-steps: team {detail} learns now; learner "
                         f"Elo {s.elo:.1f} after {s.games:,} games, {len(s.snapshots)} snapshots")

    def opponent_actions(self, views: list[SelfPlayEnv], observations: list[dict]) -> list[dict]:
        """The opponents' actions in every copy: the copies that play the same frozen
        opponent are predicted together, one batched call per opponent and step."""
        out: list[dict] = [{} for _ in views]
        groups: dict[str, list[tuple[int, str]]] = {}
        for c, view in enumerate(views):
            for a in view.agents:
                if a in view.opponent_agents:
                    groups.setdefault(view.opponent.key, []).append((c, a))
        for members in groups.values():
            opponent = views[members[0][0]].opponent
            stacked = np.stack([np.asarray(observations[c][a], dtype=np.float32) for c, a in members])
            actions = self.policies.act(opponent, stacked)
            discrete = actions.ndim == 1  # Discrete: plain ints, as the learner's actions are
            for (c, a), u in zip(members, actions):
                out[c][a] = int(u) if discrete else u
        return out

    @property
    def elo(self) -> float:
        return self.schedule.elo

    def snapshot(self) -> tuple[dict, dict]:
        """The schedule as it is now: its JSON state and the weights it holds (references:
        a snapshot's weights are never changed in place), for :meth:`save` later."""
        return self.schedule.state(), self.schedule.weights()

    def save(self, path: str) -> list[str]:
        """Write the schedule as it is now into ``path`` (:func:`save_schedule`)."""
        return save_schedule(path, *self.snapshot())

    @staticmethod
    def saved_in(path: str) -> bool:
        return os.path.exists(os.path.join(path, STATE_FILE))

    @staticmethod
    def read(path: str) -> tuple[dict, dict]:
        """(state, weights) as :meth:`save` wrote them into ``path``; raises when a file does
        not deserialize or the weights lack a snapshot the state names."""
        with open(os.path.join(path, STATE_FILE)) as f:
            state = json.load(f)
        weights = torch.load(os.path.join(path, WEIGHTS_FILE), map_location="cpu")
        named = [f"snapshot{s['id']}" for s in state["snapshots"]]
        o = state.get("opponent")
        if o is not None:
            named.append(o["key"] if o["snapshot_id"] is None else f"snapshot{o['snapshot_id']}")
        missing = [k for k in named if k not in weights]
        if missing:
            raise ValueError(f"{WEIGHTS_FILE} lacks {', '.join(missing)}, which {STATE_FILE} names")
        return state, weights

    def load(self, path: str) -> None:
        self.schedule.load_state(*self.read(path))


def save_schedule(path: str, state: dict, weights: dict) -> list[str]:
    """Write a schedule's ``state`` (``selfplay.json``) and ``weights`` (its snapshots'
    weights) into ``path``, as :meth:`SelfPlay.snapshot` gives them; returns the files."""
    os.makedirs(path, exist_ok=True)
    # Each file through a temporary, so a Ctrl-C mid-write keeps the previous one.
    target = os.path.join(path, WEIGHTS_FILE)
    torch.save(weights, target + ".tmp")
    os.replace(target + ".tmp", target)
    target = os.path.join(path, STATE_FILE)
    with open(target + ".tmp", "w") as f:
        json.dump(state, f)
    os.replace(target + ".tmp", target)
    return [WEIGHTS_FILE, STATE_FILE]
