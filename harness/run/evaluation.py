"""Evaluation: episodes of a policy, summarised; reusable by every command that plays.

All episodes are in flight at once (up to ``in_flight`` of them): one copy of the
task per episode, every copy stepped together (``Task.step_copies``: one sensor
sweep for all of them where the task vectorises) and one policy call per step for
every copy (``Algorithm.act_batch``: one batched forward pass for a network
policy). Episode ``i`` is still reset with seed ``seed + i`` and summaries come
back in episode order, so a policy whose actions depend only on its copy's
observations (a trained network acting deterministically, a task's heuristic)
gives exactly the results of playing the episodes one after another. A policy
that draws from one generator for every copy (``random``) draws in another
order when copies interleave: its results are as reproducible per seed, and
``in_flight=1`` gives the one-after-another order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from harness.api import Algorithm, Task

IN_FLIGHT = 64

EVAL_SEEDS_FROM = 2 ** 32
"""Derived evaluation seeds start here: above every training reset seed (a run seed below
2^31 plus an env copy's index, or a 32-bit derived seed)."""
EVAL_SEEDS_PER_RUN = 2 ** 20
"""Each run seed's block of evaluation seeds (``run.eval_episodes`` is at most this)."""


def eval_seed_of(resolved) -> int:
    """The reset seed of a run's first evaluation episode: ``run.eval_seed`` where it is
    set, else ``2^32 + seed * 2^20``: disjoint blocks for different run seeds, so seeds are
    independent samples, and none of them a training seed."""
    given = resolved.run_config.eval_seed
    return int(given) if given is not None else EVAL_SEEDS_FROM + int(resolved.seed) * EVAL_SEEDS_PER_RUN
"""Most evaluation episodes stepped together by default (each holds one world)."""


@dataclass
class Evaluation:
    """Episode summaries of one policy; ``complete`` is False if it was stopped early."""

    episodes: list[dict[str, Any]]
    seeds: list[int]
    complete: bool = True

    def mean(self) -> dict[str, float]:
        return _aggregate(self.episodes, np.mean)

    def std(self) -> dict[str, float]:
        return _aggregate(self.episodes, np.std)


def _aggregate(episodes: list[dict], fn) -> dict[str, float]:
    values: dict[str, list[float]] = {}
    for episode in episodes:
        for key, value in episode.items():
            if isinstance(value, (int, float, np.number, np.bool_)):
                values.setdefault(key, [])
                if math.isfinite(float(value)):
                    values[key].append(float(value))
    return {k: float(fn(v)) if v else math.nan for k, v in values.items()}


def _batch_is_current(policy) -> bool:
    """False when a subclass overrides ``act`` below the class whose ``act_batch`` it
    inherits (say, a plugin built on ppo that changes how it acts): then its ``act`` is
    called copy by copy, so the batched path never bypasses it."""
    mro = type(policy).__mro__
    act_owner = next((c for c in mro if "act" in c.__dict__), None)
    batch_owner = next((c for c in mro if "act_batch" in c.__dict__), None)
    return act_owner is None or batch_owner is None or issubclass(batch_owner, act_owner)


def evaluate(policy: Algorithm | Callable[[Task, dict], dict], make_env: Callable[[int], Task],
             *, episodes: int, seed: int,
             should_stop: Callable[[], bool] | None = None,
             in_flight: int = IN_FLIGHT,
             on_episode: Callable[[int], None] | None = None) -> Evaluation:
    """Play ``episodes`` episodes (seeds ``seed``, ``seed+1``, ...) with ``policy``.

    ``policy`` is an :class:`Algorithm` (its ``act_batch``) or any ``act(env,
    observations)``. Up to ``in_flight`` episodes run at once, each in its own copy of
    the task, stepped together (see the module docstring); a copy whose episode ends
    (``env.agents`` empty) starts the next episode not yet begun. Each episode's
    ``env.episode_summary()`` is collected, in episode order. ``should_stop`` is polled
    every step; when it turns true the episodes finished so far come back with
    ``complete=False``. ``on_episode(n)`` is called when ``n`` episodes are done (a
    progress bar).
    """
    if in_flight < 1:
        raise ValueError(f"in_flight must be at least 1, got {in_flight}")
    if hasattr(policy, "act_batch") and _batch_is_current(policy):
        act_batch = policy.act_batch
    else:
        act = policy.act if hasattr(policy, "act") else policy

        def act_batch(envs, observations):
            return [act(env, obs) for env, obs in zip(envs, observations)]

    envs: list[Task] = []
    episode_of: list[int] = []       # the episode each copy plays
    observations: list[dict] = []
    finished: dict[int, dict] = {}
    out = Evaluation([], [])
    try:
        for i in range(min(episodes, in_flight)):
            envs.append(make_env(seed))
            obs, _ = envs[i].reset(seed=seed + i)
            episode_of.append(i)
            observations.append(obs)
        next_episode = len(envs)
        live = list(range(len(envs)))
        if len(envs) > 1:
            step_copies = type(envs[0]).step_copies
        else:  # one copy: its own step (a wrapper of it, such as render's, is honoured)
            def step_copies(playing, actions):
                return [playing[0].step(actions[0])]
        while live:
            if should_stop is not None and should_stop():
                out.complete = False
                break
            playing = [envs[k] for k in live]
            actions = act_batch(playing, [observations[k] for k in live])
            results = step_copies(playing, actions)
            still = []
            for k, result in zip(live, results):
                env = envs[k]
                observations[k] = result[0]
                if env.agents:
                    still.append(k)
                    continue
                finished[episode_of[k]] = dict(env.episode_summary())
                if on_episode is not None:
                    on_episode(len(finished))
                if next_episode < episodes:
                    observations[k], _ = env.reset(seed=seed + next_episode)
                    episode_of[k] = next_episode
                    next_episode += 1
                    still.append(k)
            live = still
    finally:
        for env in envs:
            env.close()
    for i in sorted(finished):
        out.episodes.append(finished[i])
        out.seeds.append(seed + i)
    return out
