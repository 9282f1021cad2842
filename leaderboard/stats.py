"""Aggregate scores with bootstrap confidence intervals: the mean and the interquartile mean.

The method is rliable's (Agarwal et al., "Deep RL at the edge of the statistical
precipice", NeurIPS 2021), written out in numpy so that the leaderboard needs no
other package:

- the **interquartile mean** (IQM) is the mean of the middle 50 % of the scores,
  cutting ``floor(n / 4)`` from each end as ``scipy.stats.trim_mean(x, 0.25)`` does:
  robust to an outlier seed, yet far less noisy than the median;
- the interval is a **percentile bootstrap**: ``reps`` resamples, each drawing the
  runs (training seeds) with replacement, as rliable's stratified bootstrap
  resamples runs within a task, and then, inside each drawn run, its evaluation
  episodes with replacement, so the interval holds both the spread between seeds and
  the noise of a finite evaluation. With one seed only the episodes are resampled;
  the interval is then about that one policy, not about the algorithm, and the report
  says how many seeds stand behind each row.

Nothing here knows about runs, tasks or the store: :func:`aggregate` takes one list
of episode scores per seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_REPS = 2000
LEVEL = 0.95


def iqm(values) -> float:
    """Interquartile mean of ``values`` (nan for none): the mean after cutting
    ``floor(n / 4)`` values from each end of the sorted scores."""
    x = np.sort(np.asarray(values, dtype=float).ravel())
    if x.size == 0:
        return math.nan
    cut = int(0.25 * x.size)
    return float(x[cut:x.size - cut].mean())


def _iqm_rows(x: np.ndarray) -> np.ndarray:
    """IQM of each row of a 2-D array (all rows the same length)."""
    n = x.shape[1]
    cut = int(0.25 * n)
    return np.sort(x, axis=1)[:, cut:n - cut].mean(axis=1)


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
    """Mean and IQM of the scores of several seeds, each with its interval."""

    mean: Interval
    iqm: Interval
    n_seeds: int
    n_scores: int
    level: float

    def as_dict(self) -> dict:
        return {"mean": self.mean.as_dict(), "iqm": self.iqm.as_dict(),
                "n_seeds": self.n_seeds, "n_scores": self.n_scores, "level": self.level}


def _resample(per_seed: list[np.ndarray], reps: int, rng: np.random.Generator) -> np.ndarray:
    """``reps`` bootstrap samples as one ``(reps, n_scores)`` array: seeds drawn with
    replacement, then each drawn seed's scores drawn with replacement. Seeds whose
    score counts differ give samples of varying size; they are padded with nan and the
    statistics below skip it."""
    k = len(per_seed)
    counts = np.array([len(s) for s in per_seed])
    chosen = rng.integers(0, k, size=(reps, k)) if k > 1 else np.zeros((reps, 1), int)
    if np.all(counts == counts[0]):
        n = int(counts[0])
        scores = np.stack(per_seed)                                   # (k, n)
        within = rng.integers(0, n, size=(reps, k, n))
        return scores[chosen[:, :, None], within].reshape(reps, k * n)
    width = int(counts.max()) * k
    out = np.full((reps, width), np.nan)
    for r in range(reps):  # ragged seeds: rare (a rerun with another episode count)
        parts = [per_seed[s][rng.integers(0, counts[s], counts[s])] for s in chosen[r]]
        flat = np.concatenate(parts)
        out[r, :flat.size] = flat
    return out


def _nan_iqm_rows(x: np.ndarray) -> np.ndarray:
    if not np.isnan(x).any():
        return _iqm_rows(x)
    return np.array([iqm(row[~np.isnan(row)]) for row in x])


def aggregate(per_seed: list, *, reps: int = DEFAULT_REPS, level: float = LEVEL,
              seed: int = 0) -> Aggregate | None:
    """Mean and IQM over all scores of ``per_seed`` (one sequence of episode scores
    per training seed), each with a ``level`` percentile-bootstrap interval from
    ``reps`` resamples (see the module docstring). Non-finite scores are dropped, and
    seeds left without one; None when no score is left. Seeded: the same input gives
    the same interval."""
    if not 0 < level < 1:
        raise ValueError(f"level must lie in (0, 1), not {level}")
    if reps < 1:
        raise ValueError(f"reps must be at least 1, not {reps}")
    cleaned = []
    for scores in per_seed:
        x = np.asarray(scores, dtype=float).ravel()
        x = x[np.isfinite(x)]
        if x.size:
            cleaned.append(x)
    if not cleaned:
        return None
    everything = np.concatenate(cleaned)
    mean, middle = float(everything.mean()), iqm(everything)
    n = everything.size
    if n == 1:
        return Aggregate(Interval(mean, mean, mean), Interval(middle, middle, middle),
                         len(cleaned), n, level)
    samples = _resample(cleaned, reps, np.random.default_rng(seed))
    tail = (1 - level) / 2 * 100
    means = np.nanmean(samples, axis=1)
    iqms = _nan_iqm_rows(samples)
    lo_m, hi_m = np.percentile(means, [tail, 100 - tail])
    lo_i, hi_i = np.percentile(iqms, [tail, 100 - tail])
    return Aggregate(Interval(mean, float(lo_m), float(hi_m)),
                     Interval(middle, float(lo_i), float(hi_i)), len(cleaned), n, level)
