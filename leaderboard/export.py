"""Exports of the store for other tools: :func:`marl_eval` writes the raw-data JSON that
InstaDeep's marl-eval (``marl_eval.utils.data_processing_utils.data_process_pipeline``)
reads::

    {env: {task: {algorithm: {run: {"step_k": {"step_count": int, metric: [values]},
                                    "absolute_metrics": {metric: [values]}}}}}}

How the harness maps onto it:

- ``env`` is the harness task (``key_to_door``); ``task`` its setting: the variant,
  then the reward setting where the task has one, then the other task options whose
  values differ between the task's runs (``n_robots=12``), then the backend where the
  task was run on more than one (``door_opening_opendoor``), so no entry mixes settings;
- ``algorithm`` is the harness algorithm; ``run`` is ``run_<seed>`` (a seed run twice
  counts with its newest run, as on the leaderboard); finished runs only;
- ``absolute_metrics``: the episodes of the run's latest standard evaluation;
- ``step_k``: the training episodes the run reported, in :data:`STEP_BINS` windows
  holding equally many report steps, ``step_count`` the window's last agent-step. A
  fixed policy (random, heuristic) has one ``step_0`` holding its evaluation episodes. These are training
  episodes, not separate evaluations: marl-eval's sample-efficiency curves then show
  training performance.

Metric names: ``return_mean`` is written as ``episode_return`` (marl-eval's usual name,
to normalise), ``length`` as ``episode_length``; the others keep their names.
"""

from __future__ import annotations

import math

import numpy as np

from leaderboard.report import setting_of, varying_options
from leaderboard.store import Store

STEP_BINS = 20
RENAMED = {"return_mean": "episode_return", "length": "episode_length"}


def _metric_name(key: str) -> str:
    return RENAMED.get(key, key)


def _finite(values) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(v)]


def marl_eval(store: Store, tasks: list[str], metrics: dict[str, list[str]]) -> dict:
    """The marl-eval document of ``tasks``; ``metrics[task]`` names the episode values to
    export (a task's ranking metrics plus length and return, say)."""
    out: dict = {}
    for task in tasks:
        keys = list(dict.fromkeys(metrics.get(task, [])))
        runs = [r for r in store.runs(task=task) if r["status"] == "finished"]
        several_backends = len({r["backend"] for r in runs}) > 1
        varying = varying_options(store.runs(task=task))
        for run in runs:  # creation order: a newer run of the same seed replaces the older
            evaluation = store.latest_evaluation(run["run_id"])
            if evaluation is None:
                continue
            variant, reward, options = setting_of(run, varying)
            name = variant + ("" if reward == "-" else f"_{reward}")
            name += f"_{options.replace(', ', '_')}" if options else ""
            name += f"_{run['backend']}" if several_backends else ""
            entry = {"absolute_metrics": {
                _metric_name(k): _finite(e.get(k) for e in evaluation["episodes"])
                for k in keys}}
            series = {k: store.metric_series(run["run_id"], k) for k in keys}
            steps = sorted({s for points in series.values() for s, _ in points})
            if not steps:
                entry["step_0"] = {"step_count": int(run["steps_done"]),
                                   **entry["absolute_metrics"]}
            else:
                # Windows of equal report counts, so that none is empty.
                for b, window in enumerate(np.array_split(np.array(steps), min(STEP_BINS,
                                                                               len(steps)))):
                    lo, hi = window[0], window[-1]
                    entry[f"step_{b}"] = {"step_count": int(hi), **{
                        _metric_name(k): _finite(v for s, v in series[k] if lo <= s <= hi)
                        for k in keys}}
            (out.setdefault(task, {}).setdefault(name, {}).setdefault(run["algo"], {})
             [f"run_{run['seed']}"]) = entry
    return out
