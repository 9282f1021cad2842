"""Ratings of competitive players: incremental Elo, batch Bradley–Terry, Wilson intervals.

* :func:`expected` and :func:`update` are the Elo rule of SPEC 4.3.4
  (E_A = 1 / (1 + 10^((R_B − R_A)/400)), R'_A = R_A + K·(S_A − E_A), initial
  1200). Self-play uses them for the learner's rating against its snapshots.
* :func:`bradley_terry` rates every player at once from all recorded games:
  the maximum-likelihood Bradley–Terry model P(A beats B) = σ(θ_A − θ_B),
  reported on the Elo scale (rating = 400/ln 10 · θ), so a 75 % score against
  a player is +190.8 Elo over it. Bootstrap intervals resample the games.
* :func:`wilson_interval` is the score interval for a win rate.

K (**open** in the thesis): :data:`DEFAULT_K` = 16, the value Unity ML-Agents'
self-play documentation shows, because the code's own update (no multiplier,
K = 1) moves a 1200 rating by at most one point a game, so the curve would
stay flat for the thesis's tens of thousands of games per run. K is a
parameter everywhere (``ppo.selfplay_elo_k`` in training).

Nothing here knows about tasks, runs or the store; games come in as
``(player_a, player_b, score_a)`` with score_a 1 (A won), 0.5 (draw) or 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

INITIAL_RATING = 1200.0
"""Rating of a new player (SPEC 4.3.4) and the anchor of batch ratings."""
DEFAULT_K = 16.0
"""Elo K factor; see the module docstring for why 16 and not ML-Agents' implicit 1."""
ELO_PER_LOGIT = 400.0 / math.log(10.0)
"""Elo points per unit of the Bradley–Terry strength θ (≈ 173.7)."""


# --- incremental Elo --------------------------------------------------------

def expected(ra: float, rb: float) -> float:
    """Expected score of a player rated ``ra`` against one rated ``rb``."""
    return 1.0 / (1.0 + 10.0 ** ((rb - ra) / 400.0))


def update(ra: float, rb: float, score_a: float, k: float = DEFAULT_K) -> tuple[float, float]:
    """Both ratings after one game in which A scored ``score_a`` (1 win, 0.5 draw, 0 loss).

    The change is symmetric: what A gains, B loses.
    """
    if not 0.0 <= score_a <= 1.0:
        raise ValueError(f"score_a must be in [0, 1] (1 win, 0.5 draw, 0 loss), got {score_a}")
    change = k * (score_a - expected(ra, rb))
    return ra + change, rb - change


# --- batch ratings ----------------------------------------------------------

@dataclass
class Ratings:
    """Batch ratings of every player that appears in the games.

    ``rating`` is on the Elo scale; ``ci_low``/``ci_high`` the bootstrap
    percentile interval (nan without bootstrap); ``games``, ``wins``,
    ``draws``, ``losses`` count each player's games; ``component`` numbers
    the groups of players connected by games (ratings compare only within one).
    """

    players: list[str]
    rating: dict[str, float]
    ci_low: dict[str, float] = field(default_factory=dict)
    ci_high: dict[str, float] = field(default_factory=dict)
    games: dict[str, int] = field(default_factory=dict)
    wins: dict[str, int] = field(default_factory=dict)
    draws: dict[str, int] = field(default_factory=dict)
    losses: dict[str, int] = field(default_factory=dict)
    component: dict[str, int] = field(default_factory=dict)
    anchor: str = ""
    """What is fixed: ``'<player> = R'`` or ``'mean = R'`` (per component)."""

    def ranked(self) -> list[str]:
        """Players, highest rating first (ties by name)."""
        return sorted(self.players, key=lambda p: (-self.rating[p], p))


def _tables(ia: np.ndarray, ib: np.ndarray, sa: np.ndarray, n: int):
    """Games between each pair (symmetric) and points each player took from each other."""
    counts = np.zeros((n, n))
    scores = np.zeros((n, n))
    np.add.at(counts, (ia, ib), 1.0)
    np.add.at(counts, (ib, ia), 1.0)
    np.add.at(scores, (ia, ib), sa)
    np.add.at(scores, (ib, ia), 1.0 - sa)
    return counts, scores


def _components(counts: np.ndarray) -> np.ndarray:
    n = len(counts)
    label = -np.ones(n, dtype=int)
    for start in range(n):
        if label[start] >= 0:
            continue
        label[start] = c = label.max() + 1
        stack = [start]
        while stack:
            i = stack.pop()
            for j in np.nonzero(counts[i] > 0)[0]:
                if label[j] < 0:
                    label[j] = c
                    stack.append(j)
    return label


def _strongly_connected(scores: np.ndarray, members: np.ndarray) -> bool:
    """True when every member beat (scored against) a path to every other: the MLE is finite."""
    sub = scores[np.ix_(members, members)] > 0
    reach = sub | np.eye(len(members), dtype=bool)
    for _ in range(int(math.ceil(math.log2(max(2, len(members))))) + 1):
        reach = reach | ((reach.astype(int) @ reach.astype(int)) > 0)
    return bool(reach.all())


def _fit(counts: np.ndarray, scores: np.ndarray, members: np.ndarray, tol: float,
         max_iter: int) -> np.ndarray:
    """Newton's method on the concave BT log-likelihood of one component; θ with mean 0."""
    n = len(members)
    theta = np.zeros(n)
    if n == 1:
        return theta
    N = counts[np.ix_(members, members)]
    W = scores[np.ix_(members, members)]

    def loglik(t: np.ndarray) -> float:
        d = t[:, None] - t[None, :]
        return float(np.sum(W * -np.logaddexp(0.0, -d)))

    current = loglik(theta)
    for _ in range(max_iter):
        p = 1.0 / (1.0 + np.exp(-(theta[:, None] - theta[None, :])))
        grad = (W - N * p).sum(axis=1)
        h = N * p * (1.0 - p)
        hessian = h - np.diag(h.sum(axis=1))  # negative semi-definite, null space = constants
        # θ is defined up to a shift: fix the first one, solve for the others.
        step = np.zeros(n)
        step[1:] = np.linalg.solve(hessian[1:, 1:], -grad[1:])
        scale = 1.0
        while True:  # step halving keeps every iterate an improvement
            candidate = theta + scale * step
            value = loglik(candidate)
            if value >= current - 1e-12 or scale < 1e-6:
                break
            scale /= 2.0
        theta, current = candidate, value
        if np.max(np.abs(scale * step)) < tol:
            break
    return theta - theta.mean()


def _rate(counts: np.ndarray, scores: np.ndarray, players: list[str], prior_draws: float,
          anchor: str | None, anchor_rating: float, tol: float, max_iter: int) -> np.ndarray:
    if prior_draws > 0:
        # Virtual draws between every pair that met: keeps a player who never lost
        # finite, and shrinks ratings from few games toward each other.
        met = counts > 0
        counts = counts + prior_draws * met
        scores = scores + 0.5 * prior_draws * met
    label = _components(counts)
    out = np.zeros(len(players))
    for c in range(label.max() + 1):
        members = np.nonzero(label == c)[0]
        if prior_draws <= 0 and not _strongly_connected(scores, members):
            names = ", ".join(players[i] for i in members)
            raise ValueError(f"no finite maximum-likelihood ratings for {names}: some player "
                             "won (or lost) every game against the rest; use prior_draws > 0")
        theta = _fit(counts, scores, members, tol, max_iter) * ELO_PER_LOGIT
        names = [players[i] for i in members]
        shift = anchor_rating - (theta[names.index(anchor)] if anchor in names else 0.0)
        out[members] = theta + shift
    return out


def bradley_terry(games: Iterable[tuple[str, str, float]], *, prior_draws: float = 1.0,
                  anchor: str | None = None, anchor_rating: float = INITIAL_RATING,
                  bootstrap: int = 0, level: float = 0.95, seed: int = 0,
                  players: Sequence[str] | None = None, tol: float = 1e-9,
                  max_iter: int = 100) -> Ratings:
    """Maximum-likelihood Bradley–Terry ratings on the Elo scale, draws as half wins.

    :param games: ``(player_a, player_b, score_a)``, score_a 1, 0.5 or 0 (any value
        in [0, 1] is taken as that fraction of a win).
    :param prior_draws: virtual draws added to every pair of players that met
        (default 1: a maximum a posteriori estimate that stays finite when a
        player won every game; 0: the plain MLE, which then raises ValueError).
    :param anchor: the player held at ``anchor_rating`` (e.g. ``'random'``); when
        absent from a component, that component's mean is held there instead.
    :param bootstrap: resamples of the games (with replacement, seeded by
        ``seed``) for the ``level`` percentile interval; 0 skips it.
    :param players: extra players to list even without games (rating = anchor).
    """
    games = [(str(a), str(b), float(s)) for a, b, s in games]
    for a, b, s in games:
        if not 0.0 <= s <= 1.0:
            raise ValueError(f"score of {a!r} against {b!r} must be in [0, 1], got {s}")
        if a == b:
            raise ValueError(f"player {a!r} cannot play itself in batch ratings")
    names = list(dict.fromkeys([*(players or ()), *(p for g in games for p in g[:2])]))
    index = {p: i for i, p in enumerate(names)}
    ia = np.array([index[a] for a, _, _ in games], dtype=int)
    ib = np.array([index[b] for _, b, _ in games], dtype=int)
    sa = np.array([s for _, _, s in games], dtype=float)
    counts, scores = _tables(ia, ib, sa, len(names))
    estimate = _rate(counts, scores, names, prior_draws, anchor, anchor_rating, tol, max_iter)
    label = _components(counts)
    result = Ratings(players=names, rating=dict(zip(names, map(float, estimate))),
                     component={p: int(c) for p, c in zip(names, label)},
                     anchor=f"{anchor} = {anchor_rating:g}" if anchor in names
                     else f"mean = {anchor_rating:g}")
    for p in names:
        mine = [(s if a == p else 1.0 - s) for a, b, s in games if p in (a, b)]
        result.games[p] = len(mine)
        result.wins[p] = sum(1 for s in mine if s > 0.5)
        result.draws[p] = sum(1 for s in mine if s == 0.5)
        result.losses[p] = sum(1 for s in mine if s < 0.5)
    nan = dict.fromkeys(names, math.nan)
    result.ci_low, result.ci_high = dict(nan), dict(nan)
    if bootstrap > 0 and games:
        rng = np.random.default_rng(seed)
        samples = np.empty((bootstrap, len(names)))
        for k in range(bootstrap):
            pick = rng.integers(len(games), size=len(games))
            counts_k, scores_k = _tables(ia[pick], ib[pick], sa[pick], len(names))
            # A resample can leave a player out: it then keeps the anchor rating of
            # its (empty) component, which widens its interval, as it should. A
            # resample can also lose every game a player lost: a tiny prior keeps
            # the plain MLE's resamples finite.
            samples[k] = _rate(counts_k, scores_k, names, max(prior_draws, 1e-3), anchor,
                               anchor_rating, tol, max_iter)
        tail = (1.0 - level) / 2.0 * 100.0
        low, high = np.percentile(samples, [tail, 100.0 - tail], axis=0)
        result.ci_low = dict(zip(names, map(float, low)))
        result.ci_high = dict(zip(names, map(float, high)))
    return result


def games_from_matches(matches: Iterable[dict]) -> list[tuple[str, str, float]]:
    """``(player_a, player_b, score_a)`` from rows of :meth:`Store.matches`."""
    score = {"a": 1.0, "b": 0.0, "draw": 0.5}
    return [(m["player_a"], m["player_b"], score[m["winner"]]) for m in matches]


# --- win rates --------------------------------------------------------------

def wilson_interval(successes: float, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a proportion ``successes / n`` (``(nan, nan)`` when n = 0)."""
    if n <= 0:
        return math.nan, math.nan
    from statistics import NormalDist

    z = NormalDist().inv_cdf(0.5 + level / 2.0)
    p = successes / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denominator
    # At p = 0 or 1 the bound is exactly 0 or 1; rounding would leave 1e-17 there.
    low = 0.0 if successes <= 0 else max(0.0, centre - half)
    high = 1.0 if successes >= n else min(1.0, centre + half)
    return low, high
