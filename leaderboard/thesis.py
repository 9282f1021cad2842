"""The thesis's own figures, as quoted rows of a leaderboard: never ranked, never normalised.

One :class:`Figure` per number the thesis gives for a trained controller (SPEC.md beside
the thesis distils them; ``seed/thesis.txt`` is the text). Each names where the thesis
says it and the chapter suite's ``[[claim]]`` that checks a run against it
(``suites/chapter*.toml``; ``tests/test_visibility.py`` holds the two together: every
claim id here exists and its ``thesis`` text holds this number). A figure without a
single number ("stays low", "does not move foods 1 and 4") is not here; the claims
check those as comparisons.

Why they are never ranked: the thesis ran Unity3D (ML-Agents; Chainer for chapter 3)
with its own robots and steps, so its episode lengths are Unity decision steps and its
Elo is ML-Agents' training Elo against the learner's own snapshots, not the
Bradley-Terry rating of the leaderboard. They are read beside a setting, as a target.

What must not live here: anything computed from a store.
"""

from __future__ import annotations

from dataclasses import dataclass, field

UNITY = "Unity ML-Agents"
UNITY_CHAINER = "Unity3D, Chainer"
METRIC_NAMES = {"length": "episode length", "food_nest_distance": "food–nest distance",
                "rating": "training Elo"}
"""How a quoted row names its metric: the thesis's Elo is ML-Agents' training Elo."""


@dataclass(frozen=True)
class Figure:
    """One number the thesis reports for one trained controller."""

    task: str
    algo: str
    """The harness algorithm that stands for the thesis's method."""
    variant: str
    metric: str
    """The key of the leaderboard metric it is read against (``rating``: competitive)."""
    value: float
    setting: dict = field(default_factory=dict)
    """The options that select it, as ``--set`` spells them (``task.reward``: ``sparse``)."""
    approx: bool = True
    """The thesis says "about" (read off a training curve)."""
    source: str = ""
    """Where the thesis says it: section, table, figure, experiment."""
    simulator: str = UNITY
    budget: str = "budget not stated"
    claim: str | None = None
    """The id of the chapter suite's ``[[claim]]`` that checks a run against it."""
    note: str = ""

    def label(self) -> str:
        """``thesis (Unity ML-Agents, 90 M steps): episode length ≈ 500``."""
        return (f"thesis ({self.simulator}, {self.budget}): "
                f"{METRIC_NAMES.get(self.metric, self.metric)} "
                f"{'≈' if self.approx else '='} {self.value:g}")


_CH3 = dict(task="collective_transport", metric="food_nest_distance", simulator=UNITY_CHAINER,
            budget="to the end of training")
_CH4 = dict(task="volleyball", variant="point", budget="budget not stated")
_CH5 = dict(task="key_to_door", variant="full", metric="length", budget="90 M steps")
_SIM1 = {"task.n_rays": 0}

FIGURES: tuple[Figure, ...] = (
    # Chapter 3 (SPEC Task 1): mean food-nest distance at the end of an episode; ≈4 is
    # every food in the nest.
    Figure(algo="dne", variant="standard", value=4, setting={"task.reward": "distance"},
           source="§3.4, Fig. 3.4 (distance reward)", claim="3.6-distance-dne", **_CH3),
    Figure(algo="dqn", variant="standard", value=12, setting={"task.reward": "distance"},
           source="§3.4, Fig. 3.4 (distance reward)", claim="3.6-distance-dqn", **_CH3),
    Figure(algo="dne", variant="standard", value=4, setting={"task.reward": "image"},
           source="§3.4, Fig. 3.5 (image reward)", claim="3.7-image-dne", **_CH3),
    Figure(algo="dqn", variant="standard", value=4, setting={"task.reward": "image"},
           source="§3.4, Fig. 3.5 (image reward)", claim="3.7-image-dqn",
           note="worse again after about 200 generations", **_CH3),
    Figure(algo="dne", variant="obstacles", value=4, setting={"task.reward": "image"},
           source="§3.5.1, Figs. 3.7-3.8 (with obstacles)", claim="3.9-obstacles-dne",
           note="after about 900 generations; the thesis used the image reward here, the "
                "chapter suite the distance reward", **_CH3),
    # Chapter 4 (SPEC Task 2), Simulation 1 (no IR sensors), Table 4.2.
    Figure(algo="ppo", metric="length", value=20, setting={"task.reward": "sparse", **_SIM1},
           source="§4.4.2, Fig. 4.7 (Exp. 1)", claim="4.2-length-ppo-sparse",
           note="never hits the ball", **_CH4),
    Figure(algo="ppo", metric="length", value=180, setting={"task.reward": "dense", **_SIM1},
           source="§4.4.2, Fig. 4.7 (Exp. 2)", claim="4.2-length-ppo-dense", **_CH4),
    Figure(algo="ppo_gail", metric="length", value=60,
           setting={"task.reward": "sparse", **_SIM1}, source="§4.4.2, Fig. 4.7 (Exp. 3)",
           claim="4.2-length-ppo-gail", note="PPO-dense controller as the expert", **_CH4),
    Figure(algo="ppo", metric="rating", value=1450, setting={"task.reward": "dense", **_SIM1},
           source="§4.4.2, Fig. 4.8 (Exp. 2)", claim="4.2-elo-dense-over-sparse",
           note="ML-Agents' training Elo (start 1200), not a rating against random", **_CH4),
    Figure(algo="ppo_gail", metric="rating", value=1600,
           setting={"task.reward": "sparse", **_SIM1}, source="§4.4.2, Fig. 4.8 (Exp. 3)",
           claim="4.2-elo-gail-over-dense",
           note="ML-Agents' training Elo (start 1200), not a rating against random", **_CH4),
    # Chapter 5 (SPEC Task 3), Table 5.1: episode length, limit 4000 steps.
    Figure(algo="ppo", value=4000, approx=False,
           setting={"task.reward": "sparse", "task.button": "fixed"},
           source="§5.5, Table 5.1, Fig. 5.9a (Exp. 1)", claim="5.1-exp1-ppo-sparse",
           note="fails: the episode limit; robots follow the walls", **_CH5),
    Figure(algo="ppo", value=4000, approx=False,
           setting={"task.reward": "dense", "task.button": "fixed"},
           source="§5.5, Table 5.1, Fig. 5.9b (Exp. 2)", claim="5.1-exp2-ppo-dense",
           note="fails: the episode limit; robots camp on the button", **_CH5),
    Figure(algo="hrl", value=500, setting={"task.reward": "sparse", "task.button": "fixed"},
           source="§5.5, Table 5.1, Fig. 5.9c (Exp. 3)", claim="5.1-exp3-hrl", **_CH5),
    Figure(algo="hil", value=500, setting={"task.reward": "sparse", "task.button": "fixed"},
           source="§5.5, Table 5.1, Fig. 5.9c (Exp. 4)", claim="5.1-exp4-hil", **_CH5),
    Figure(algo="hrl", value=3500, setting={"task.reward": "sparse", "task.button": "random"},
           source="§5.5, Table 5.1, Fig. 5.9d (Exp. 5)", claim="5.1-exp5-hrl-random",
           note="button fixed for the sub-controllers, random for the high level", **_CH5),
    Figure(algo="hil", value=1500, setting={"task.reward": "sparse", "task.button": "random"},
           source="§5.5, Table 5.1, Fig. 5.9d (Exp. 6)", claim="5.1-exp6-hil-random",
           note="learns by about 15 M steps; button as in Exp. 5", **_CH5),
)


def figures(task: str) -> list[Figure]:
    return [f for f in FIGURES if f.task == task]


def quoted_rows(task: str) -> list[dict]:
    """The thesis's figures of ``task`` as leaderboard rows (``kind`` ``quoted``, no rank):
    ``algo``, ``variant``, ``reward`` and ``options`` (the other options that select it),
    ``metrics`` (that one metric's value, std None), ``metric``, ``value``, ``approx``,
    ``label``, ``source``, ``simulator``, ``budget``, ``claim`` and ``note``."""
    rows = []
    for f in figures(task):
        others = {k: v for k, v in f.setting.items() if k != "task.reward"}
        rows.append({
            "kind": "quoted", "rank": None, "source": "thesis", "algo": f.algo,
            "variant": f.variant, "reward": str(f.setting.get("task.reward", "-")),
            "options": ", ".join(f"{k.split('.', 1)[-1] if k.startswith('task.') else k}={v}"
                                 for k, v in others.items()),
            "metrics": {f.metric: {"mean": float(f.value), "std": None}},
            "metric": f.metric, "value": float(f.value), "approx": f.approx,
            "label": f.label(), "where": f.source, "simulator": f.simulator,
            "budget": f.budget, "claim": f.claim, "note": f.note})
    return rows
