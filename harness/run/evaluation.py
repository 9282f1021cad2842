"""Evaluation: episodes of a policy, summarised; reusable by every command that plays."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from harness.api import Algorithm, Task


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


def evaluate(policy: Algorithm | Callable[[Task, dict], dict], make_env: Callable[[int], Task],
             *, episodes: int, seed: int,
             should_stop: Callable[[], bool] | None = None,
             on_episode: Callable[[int], None] | None = None) -> Evaluation:
    """Play ``episodes`` episodes (seeds ``seed``, ``seed+1``, ...) with ``policy``.

    ``policy`` is an :class:`Algorithm` (its ``act``) or any ``act(env, observations)``.
    Each episode runs until ``env.agents`` is empty; its ``env.episode_summary()``
    is collected. ``should_stop`` is polled every step; when it turns true the
    episodes finished so far come back with ``complete=False``. ``on_episode(n)`` is
    called when ``n`` episodes are done (a progress bar).
    """
    act = policy.act if hasattr(policy, "act") else policy
    env = make_env(seed)
    out = Evaluation([], [])
    try:
        for i in range(episodes):
            observations, _ = env.reset(seed=seed + i)
            while env.agents:
                if should_stop is not None and should_stop():
                    out.complete = False
                    return out
                observations, *_ = env.step(act(env, observations))
            out.episodes.append(dict(env.episode_summary()))
            out.seeds.append(seed + i)
            if on_episode is not None:
                on_episode(len(out.episodes))
    finally:
        env.close()
    return out

