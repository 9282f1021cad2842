"""Timings of the results store's hot paths: metric writes during training and
building a leaderboard afterwards.

Run with ``python -m pytest benchmarks/perf/bench_store.py`` (pytest-benchmark).
A training run reports once per finished episode, so one ``add_metrics`` call
(one transaction) must stay far below an episode's duration.
"""

from __future__ import annotations

import itertools

import pytest

from harness.api import Metric
from leaderboard.report import leaderboard_rows
from leaderboard.store import Store

EPISODE_SUMMARY = {"length": 250.0, "success": 1.0, "return_mean": 3.5}


@pytest.fixture
def store(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        store.create_run("r0", task="key_to_door", algo="ppo", backend="pymunk",
                         variant="default", seed=0, config={}, run_dir=None, steps_budget=10**6)
        yield store


def test_add_metrics_one_episode(benchmark, store):
    steps = itertools.count()
    benchmark(lambda: store.add_metrics("r0", next(steps), EPISODE_SUMMARY))


def test_add_metrics_many_1000_rows(benchmark, store):
    rows = [(s, "loss", s * 0.001) for s in range(1000)]
    benchmark(store.add_metrics_many, "r0", rows)


def test_leaderboard_20_entries_5_seeds(benchmark, store):
    for entry, seed in itertools.product(range(20), range(5)):
        run_id = f"a{entry}s{seed}"
        store.create_run(run_id, task="key_to_door", algo=f"a{entry}", backend="pymunk",
                         variant="default", seed=seed, config={}, run_dir=None, steps_budget=1)
        store.set_status(run_id, "finished")
        store.add_evaluation(run_id, [dict(EPISODE_SUMMARY, success=entry / 20)] * 10)
    ranking = (Metric("success", True), Metric("length", False))
    rows = benchmark(leaderboard_rows, store, "key_to_door", ranking)
    assert len(rows) == 20
