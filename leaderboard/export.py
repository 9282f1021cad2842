"""Exports of the store for other tools: :func:`marl_eval` writes the raw-data JSON that
InstaDeep's marl-eval (``marl_eval.utils.data_processing_utils.data_process_pipeline``,
``create_matrices_for_rliable``, ``DiagnoseData``) reads as it is::

    {env: {task: {algorithm: {run: {"step_k": {"step_count": int, metric: [values]},
                                    "absolute_metrics": {metric: [values]}}}}}}

How the harness maps onto it:

- ``task`` is the harness task's setting: the variant, then the reward setting where
  the task has one, then the other task options whose values differ between the task's
  runs (``n_robots=12``), then the backend where the task was run on more than one
  (``door_opening_opendoor``), so no entry mixes settings; ``env`` is the harness task
  and its setting (``key_to_door_door_opening_opendoor``): marl-eval needs the same
  algorithms, runs and steps in every task of an env, which different settings seldom
  have, so each setting is an env of its own;
- ``algorithm`` is the harness algorithm; ``run`` is ``run_<seed>`` (a seed run twice
  counts with its newest run, as on the leaderboard); finished runs only. marl-eval
  needs **the same runs for every algorithm** of a task: only the seeds that every
  algorithm of the setting has are written (or those of ``seeds``), and what is left
  out is said in the notes (the command prints them on stderr);
- ``step_k``: **evaluations during training** (``run.eval_every``), on the grid of
  steps that every trained run of the setting has (k-th grid step, ``step_count`` the
  agent-steps done when it was made); a fixed policy (random, heuristic) is the same at
  every step, so its evaluation is written at each grid step with the grid's step
  count. Where the trained runs share no such evaluations (or the setting has none),
  one ``step_0`` holds each run's final evaluation, at its budget;
- ``absolute_metrics``: the episodes of the run's final (standard) evaluation;
- the same metrics in every step and in ``absolute_metrics`` (marl-eval's check): a
  metric that some evaluation of the setting lacks is left out of it, with a note.

Metric names as marl-eval's README uses them (:data:`MARL_EVAL_NAMES`): ``return_mean``
is ``return``, ``success`` is ``success_rate``, ``length`` is ``episode_length``; the
others keep their names; ``names`` overrides any (the command's ``--metric-names``).
"""

from __future__ import annotations

import math

from leaderboard.report import setting_of, varying_options
from leaderboard.store import STANDARD_PROTOCOL, TRAINING_PROTOCOL, Store

MARL_EVAL_NAMES = {"return_mean": "return", "success": "success_rate",
                   "length": "episode_length"}
FIXED = ("random", "heuristic")


def _finite(values) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(v)]


def _setting_name(run: dict, varying, several_backends: bool) -> str:
    variant, reward, options = setting_of(run, varying)
    name = variant + ("" if reward == "-" else f"_{reward}")
    name += f"_{options.replace(', ', '_')}" if options else ""
    return name + (f"_{run['backend']}" if several_backends else "")


def marl_eval(store: Store, tasks: list[str], metrics: dict[str, list[str]], *,
              seeds: list[int] | None = None, names: dict[str, str] | None = None
              ) -> tuple[dict, list[str]]:
    """(the marl-eval document of ``tasks``, notes on what was left out and why).
    ``metrics[task]`` names the episode values to export (a task's ranking metrics plus
    length and return, say); ``seeds``: only these run seeds; ``names``: metric names
    over :data:`MARL_EVAL_NAMES`."""
    rename = {**MARL_EVAL_NAMES, **(names or {})}
    out: dict = {}
    notes: list[str] = []
    for task in tasks:
        keys = list(dict.fromkeys(metrics.get(task, [])))
        runs = [r for r in store.runs(task=task) if r["status"] == "finished"]
        several_backends = len({r["backend"] for r in runs}) > 1
        varying = varying_options(store.runs(task=task))
        settings: dict[str, dict[str, dict[int, dict]]] = {}
        for run in runs:  # creation order: a newer run of the same seed replaces the older
            if store.latest_evaluation(run["run_id"]) is None:
                continue
            name = _setting_name(run, varying, several_backends)
            settings.setdefault(name, {}).setdefault(run["algo"], {})[int(run["seed"])] = run
        for name, by_algo in settings.items():
            doc, said = _setting(store, task, name, by_algo, keys, rename, seeds)
            notes += said
            if doc:
                out[f"{task}_{name}"] = {name: doc}
    return out, notes


def _setting(store: Store, task: str, name: str, by_algo: dict[str, dict[int, dict]],
             keys: list[str], rename: dict[str, str], wanted: list[int] | None):
    where = f"{task}/{name}"
    notes = []
    shared = set.intersection(*(set(s) for s in by_algo.values()))
    if wanted is not None:
        missing = {a: sorted(set(wanted) - set(s)) for a, s in by_algo.items()
                   if set(wanted) - set(s)}
        if missing:
            notes.append(f"{where}: left out, as --seeds {','.join(map(str, wanted))} are not "
                         "all finished for " + "; ".join(
                             f"{a} (no seed {', '.join(map(str, m))})" for a, m in missing.items()))
            return None, notes
        shared = set(wanted)
    if not shared:
        notes.append(f"{where}: left out: no seed is finished for every algorithm ("
                     + "; ".join(f"{a}: {', '.join(map(str, sorted(s)))}"
                                 for a, s in by_algo.items()) + ")")
        return None, notes
    dropped = {a: sorted(set(s) - shared) for a, s in by_algo.items() if set(s) - shared}
    if dropped:
        notes.append(f"{where}: only seeds {', '.join(map(str, sorted(shared)))}, which every "
                     "algorithm has (marl-eval needs the same runs for all); left out: "
                     + "; ".join(f"{a} seed {', '.join(map(str, d))}" for a, d in dropped.items()))
    chosen = {a: {s: by_algo[a][s] for s in sorted(shared)} for a in by_algo}
    trained = [r for a, rs in chosen.items() if a not in FIXED for r in rs.values()]
    during = {r["run_id"]: {int(e["setting"]["step"]): e
                            for e in store.evaluations(r["run_id"], protocol=TRAINING_PROTOCOL)
                            if "step" in e["setting"]}
              for r in trained}
    grid = sorted(set.intersection(*(set(d) for d in during.values()))) if trained else []
    if trained and not grid:
        notes.append(f"{where}: the trained runs share no evaluation during training "
                     "(run.eval_every): one step, each run's final evaluation at its budget")
    elif trained and any(set(d) != set(grid) for d in during.values()):
        notes.append(f"{where}: only the grid steps every trained run evaluated at "
                     f"({len(grid)} of them)")

    final = {r["run_id"]: store.latest_evaluation(r["run_id"], protocol=STANDARD_PROTOCOL)
             for rs in chosen.values() for r in rs.values()}
    used = [ev["episodes"] for ev in final.values()]
    used += [during[r["run_id"]][step]["episodes"] for r in trained for step in grid]
    kept = [k for k in keys if all(_finite(e.get(k) for e in eps) for eps in used)]
    lacking = [k for k in keys if k not in kept]
    if lacking and any(_finite(e.get(k) for eps in used for e in eps) for k in lacking):
        notes.append(f"{where}: left out {', '.join(lacking)}: not in every evaluation (marl-eval "
                     "needs the same metrics in every step)")

    def values(episodes) -> dict[str, list[float]]:
        return {rename.get(k, k): _finite(e.get(k) for e in episodes) for k in kept}

    budget = max((int(r["steps_done"]) for r in trained), default=0)
    doc: dict = {}
    for algo, rs in chosen.items():
        for seed, run in rs.items():
            episodes = final[run["run_id"]]["episodes"]
            entry = {"absolute_metrics": values(episodes)}
            if grid:
                for k, step in enumerate(grid):
                    if algo in FIXED:   # the same policy at every step: its one evaluation
                        entry[f"step_{k}"] = {"step_count": int(step), **values(episodes)}
                    else:
                        ev = during[run["run_id"]][step]
                        entry[f"step_{k}"] = {"step_count": int(ev["setting"]["agent_steps"]),
                                              **values(ev["episodes"])}
            else:
                entry["step_0"] = {"step_count": int(run["steps_done"]) if algo not in FIXED
                                   else budget, **values(episodes)}
            doc.setdefault(algo, {})[f"run_{seed}"] = entry
    return doc, notes
