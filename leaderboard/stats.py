"""Aggregate scores with bootstrap confidence intervals, as rliable computes them.

rliable (Agarwal et al., "Deep RL at the edge of the statistical precipice", NeurIPS
2021) scores each **run** (one training seed) by one number, here the mean of its
evaluation episodes, and aggregates the runs' scores, a ``(runs, tasks)`` matrix:

- :func:`aggregate_mean`: the mean over tasks of the mean over runs;
- :func:`aggregate_iqm`: the **interquartile mean**, ``scipy.stats.trim_mean(scores,
  0.25, axis=None)``: the mean of the middle 50 % of all run scores, cutting
  ``floor(n / 4)`` from each end;
- :func:`aggregate_median`: the median over tasks of the mean over runs (with one
  task it is the mean, so the leaderboard, which aggregates one task at a time, does
  not show it);
- :func:`aggregate_optimality_gap`: ``gamma - mean(min(scores, gamma))``, for
  normalised scores (gamma = 1: the heuristic anchor);
- the interval is rliable's **stratified bootstrap**: each of ``reps`` resamples draws,
  within every task, as many runs as it has, with replacement; the interval is the
  ``level`` percentile interval of the statistic over the resamples (rliable's
  ``get_interval_estimates``, 50,000 resamples by default, its method
  ``"percentile"``).

These are rliable's definitions written out in numpy (so the leaderboard needs no
other package); ``tests/test_report.py`` checks them against rliable's formulas and
``benchmarks/checks/marl_eval_check.py`` against rliable itself, in a Python 3.10 venv.

One run gives one score: its interval has no width, because nothing is known of the
spread between seeds; the report says how many runs and how many distinct evaluation
episodes stand behind each interval. The spread of one policy's own episodes (one run,
a protocol's setting) is a different question with a different name:
:func:`episode_interval`, a bootstrap over the episodes of that one policy.

Nothing here knows about runs, tasks or the store: :func:`aggregate` takes one list
of episode scores per run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

DEFAULT_REPS = 50_000
"""rliable's default number of bootstrap resamples."""
LEVEL = 0.95


def iqm(values) -> float:
    """Interquartile mean of ``values`` (nan for none): the mean after cutting
    ``floor(n / 4)`` values from each end of the sorted scores (``scipy.stats.trim_mean``
    with ``proportiontocut=0.25``)."""
    x = np.sort(np.asarray(values, dtype=float).ravel())
    if x.size == 0:
        return math.nan
    cut = int(0.25 * x.size)
    return float(x[cut:x.size - cut].mean())


# --- rliable's aggregates of a (runs, tasks) score matrix ----------------------------

def aggregate_mean(scores: np.ndarray) -> float:
    return float(np.mean(np.mean(scores, axis=0)))


def aggregate_median(scores: np.ndarray) -> float:
    return float(np.median(np.mean(scores, axis=0)))


def aggregate_iqm(scores: np.ndarray) -> float:
    return iqm(scores)


def aggregate_optimality_gap(scores: np.ndarray, gamma: float = 1.0) -> float:
    return float(gamma - np.mean(np.minimum(scores, gamma)))


def _batched(statistic: str, samples: np.ndarray) -> np.ndarray:
    """``statistic`` of each resample, ``samples`` of shape (reps, runs, tasks)."""
    reps = samples.shape[0]
    if statistic == "mean":
        return samples.mean(axis=1).mean(axis=1)
    if statistic == "median":
        return np.median(samples.mean(axis=1), axis=1)
    if statistic == "iqm":
        flat = np.sort(samples.reshape(reps, -1), axis=1)
        cut = int(0.25 * flat.shape[1])
        return flat[:, cut:flat.shape[1] - cut].mean(axis=1)
    raise ValueError(f"unknown statistic {statistic!r}")


STATISTICS: dict[str, Callable[[np.ndarray], float]] = {
    "mean": aggregate_mean, "median": aggregate_median, "iqm": aggregate_iqm}


def stratified_bootstrap(scores: np.ndarray, statistic: str, *, reps: int = DEFAULT_REPS,
                         level: float = LEVEL, seed: int = 0) -> tuple[float, float]:
    """rliable's percentile interval of ``statistic`` (``mean``, ``median``, ``iqm``) of
    ``scores`` (runs, tasks): every resample draws each task's runs with replacement."""
    scores = np.asarray(scores, dtype=float)
    runs, tasks = scores.shape
    rng = np.random.default_rng(seed)
    out = np.empty(reps)
    chunk = max(1, 2_000_000 // max(1, runs * tasks))  # bounded memory, whatever reps is
    for start in range(0, reps, chunk):
        n = min(chunk, reps - start)
        idx = rng.integers(0, runs, size=(n, runs, tasks))
        out[start:start + n] = _batched(statistic, np.take_along_axis(
            np.broadcast_to(scores, (n, runs, tasks)), idx, axis=1))
    tail = (1 - level) / 2 * 100
    low, high = np.percentile(out, [tail, 100 - tail])
    return float(low), float(high)


# --- the leaderboard's rows ---------------------------------------------------------

@dataclass(frozen=True)
class Interval:
    """A point estimate and its bootstrap interval (``low == high == value`` for one score)."""

    value: float
    low: float
    high: float

    def as_dict(self) -> dict:
        return {"value": self.value, "low": self.low, "high": self.high}


@dataclass(frozen=True)
class Aggregate:
    """rliable's mean and IQM of the runs' scores, each with its stratified-bootstrap
    interval; ``n_seeds`` runs, ``n_scores`` evaluation episodes in all, of which
    ``distinct_episodes`` distinct (None: not known; fewer than ``n_scores`` when runs
    played the same episodes, e.g. a shared ``run.eval_seed``)."""

    mean: Interval
    iqm: Interval
    n_seeds: int
    n_scores: int
    level: float
    run_scores: tuple[float, ...] = ()
    distinct_episodes: int | None = None

    def as_dict(self) -> dict:
        return {"mean": self.mean.as_dict(), "iqm": self.iqm.as_dict(),
                "n_seeds": self.n_seeds, "n_runs": self.n_seeds, "n_scores": self.n_scores,
                "distinct_episodes": self.distinct_episodes,
                "run_scores": list(self.run_scores), "level": self.level,
                "method": "rliable: per-run means, stratified bootstrap over runs"}


def _check(reps: int, level: float) -> None:
    if not 0 < level < 1:
        raise ValueError(f"level must lie in (0, 1), not {level}")
    if reps < 1:
        raise ValueError(f"reps must be at least 1, not {reps}")


def _finite(scores) -> np.ndarray:
    x = np.asarray(scores, dtype=float).ravel()
    return x[np.isfinite(x)]


def aggregate(per_run: list, *, reps: int = DEFAULT_REPS, level: float = LEVEL,
              seed: int = 0, distinct_episodes: int | None = None) -> Aggregate | None:
    """rliable's mean and IQM of the runs in ``per_run`` (one sequence of evaluation
    episode scores per run, i.e. per training seed), each run scored by the mean of its
    episodes, with ``level`` stratified-bootstrap intervals from ``reps`` resamples over
    the runs. Non-finite scores are dropped, and runs left without one; None when no
    run is left. Seeded: the same input gives the same interval."""
    _check(reps, level)
    cleaned = [x for x in (_finite(s) for s in per_run) if x.size]
    if not cleaned:
        return None
    scores = np.array([[x.mean()] for x in cleaned])   # (runs, 1 task)
    n = sum(x.size for x in cleaned)
    out = {}
    for name in ("mean", "iqm"):
        value = STATISTICS[name](scores)
        low, high = ((value, value) if len(cleaned) == 1 else
                     stratified_bootstrap(scores, name, reps=reps, level=level, seed=seed))
        out[name] = Interval(value, low, high)
    return Aggregate(out["mean"], out["iqm"], len(cleaned), n, level,
                     tuple(float(v) for v in scores[:, 0]), distinct_episodes)


def episode_interval(scores, *, reps: int = 2000, level: float = LEVEL,
                     seed: int = 0) -> Interval | None:
    """The mean of one policy's episode ``scores`` with a percentile bootstrap over the
    episodes: the spread of its own evaluation, not of an algorithm over seeds (that
    is :func:`aggregate`). None when no finite score is left."""
    _check(reps, level)
    x = _finite(scores)
    if not x.size:
        return None
    value = float(x.mean())
    if x.size == 1:
        return Interval(value, value, value)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(reps, x.size))].mean(axis=1)
    tail = (1 - level) / 2 * 100
    low, high = np.percentile(means, [tail, 100 - tail])
    return Interval(value, float(low), float(high))
