"""Leaderboards computed from a :class:`~leaderboard.store.Store`.

:func:`leaderboard_rows` ranks the (algorithm, backend) entries of one task by the
task's ranking metrics, one ranking per setting (variant, reward, and the task
options that differ between the task's runs); :func:`format_rows` prints them as a
text table, CSV or JSON. The report (HTML and Markdown, with intervals and curves) is
:mod:`leaderboard.page`. Competitive tasks are ranked instead by :func:`rating_rows`:
batch Bradley–Terry ratings (:mod:`leaderboard.ratings`) from every recorded match,
``random`` held at 1200, with bootstrap intervals; :func:`format_rating_rows`
prints them. Everything here only reads the store; which metrics rank a task comes
from the caller (a task's ``ranking``), never from here.
"""

from __future__ import annotations

import csv
import io
import json
import math
from typing import Protocol

import numpy as np

from leaderboard.store import Store


class Metric(Protocol):
    """A ranking criterion as tasks declare it (``harness.api.Metric`` is one): the
    leaderboard reads these three attributes and imports nothing of the harness."""

    key: str
    higher_is_better: bool
    label: str

FORMATS = ("table", "csv", "json")


def _run_means(store: Store, run: dict) -> tuple[int, dict[str, float | None]] | None:
    """(eval_id, per-key episode means) of the run's latest evaluation, or None."""
    evaluation = store.latest_evaluation(run["run_id"])
    if evaluation is None:
        return None
    return evaluation["eval_id"], evaluation["summary"].get("mean", {})


def reward_of(run: dict) -> str:
    """The reward setting a run trained under (its ``task.reward`` option), or ``'-'`` for
    a task without one. Runs of different reward settings never share a ranking."""
    sections = run.get("config", {}).get("sections", {})
    reward = sections.get("task", {}).get("reward") if isinstance(sections, dict) else None
    return "-" if reward is None else str(reward)


def _task_options(run: dict) -> dict:
    sections = run.get("config", {}).get("sections", {})
    task = sections.get("task", {}) if isinstance(sections, dict) else {}
    return {k: v for k, v in task.items() if k != "reward"} if isinstance(task, dict) else {}


def varying_options(runs: list[dict]) -> tuple[str, ...]:
    """The task options (reward aside) whose values differ between ``runs`` of one task:
    runs that differ in one of them (a shorter episode, fewer robots) do not compare."""
    values: dict[str, set] = {}
    for run in runs:
        for key, value in _task_options(run).items():
            values.setdefault(key, set()).add(json.dumps(value, sort_keys=True, default=str))
    counted = [_task_options(run) for run in runs if _task_options(run)]
    # An option some runs lack (a run from before it existed) also sets them apart.
    return tuple(sorted(k for k, v in values.items()
                        if len(v) > 1 or any(k not in options for options in counted)))


def setting_of(run: dict, varying: tuple[str, ...] = ()) -> tuple[str, str, str]:
    """``(variant, reward, options)``: what a ranking holds fixed; ``options`` names the
    values of the ``varying`` task options (:func:`varying_options`), '' for none."""
    options = _task_options(run)
    note = ", ".join(f"{k}={options.get(k, '-')}" for k in varying)
    return str(run["variant"]), reward_of(run), note


def setting_key(row: dict) -> tuple[str, str, str]:
    return row["variant"], row["reward"], row.get("options", "")


def leaderboard_rows(store: Store, task: str, ranking: tuple[Metric, ...], *,
                     include_status: tuple[str, ...] = ("finished",)) -> list[dict]:
    """One row per (algo, backend, variant, reward) of ``task``, ranked within each setting.

    A setting is a variant, a reward and the values of the other task options that differ
    between the task's runs (:func:`setting_of`): rows of one setting are
    ranked against each other only, the rank starting at 1 in each, and the settings
    follow one another in the order their first run was made. Each run contributes the
    episode means of its latest standard evaluation; a row holds, per ranking metric,
    ``metrics[key] = {"mean", "std"}`` over its seeds (population std, 0 for one seed;
    both None when no seed has the key), and ``reward``, ``n_seeds``, ``seeds``,
    ``run_ids`` and a 1-based ``rank``. Entries of one setting that tie on every
    ranking metric share a rank. Runs without an evaluation, or whose status is not in
    ``include_status``, are left out.
    """
    groups: dict[tuple[str, str, str, str, str], dict[int, tuple[int, dict, str]]] = {}
    runs = store.runs(task=task)
    varying = varying_options(runs)
    for run in runs:
        if run["status"] not in include_status:
            continue
        found = _run_means(store, run)
        if found is None:
            continue
        eval_id, means = found
        variant, reward, options = setting_of(run, varying)
        by_seed = groups.setdefault((variant, reward, options, run["algo"], run["backend"]), {})
        # A seed that was run twice counts once, with its most recent
        # evaluation, so a rerun replaces a result rather than weighting it double.
        previous = by_seed.get(run["seed"])
        if previous is None or eval_id > previous[0]:
            by_seed[run["seed"]] = (eval_id, means, run["run_id"])

    settings = list(dict.fromkeys((v, r, o) for v, r, o, _, _ in groups))
    rows = []
    for (variant, reward, options, algo, backend), by_seed in groups.items():
        seeds = sorted(by_seed)
        metrics = {}
        for metric in ranking:
            values = [by_seed[s][1].get(metric.key) for s in seeds]
            values = [v for v in values if v is not None and math.isfinite(v)]
            metrics[metric.key] = ({"mean": float(np.mean(values)), "std": float(np.std(values))}
                                   if values else {"mean": None, "std": None})
        rows.append({"rank": 0, "algo": algo, "backend": backend, "variant": variant,
                     "reward": reward, "options": options, "metrics": metrics,
                     "n_seeds": len(seeds),
                     "seeds": seeds, "run_ids": [by_seed[s][2] for s in seeds]})

    def order(row: dict) -> tuple:
        key: list = [settings.index(setting_key(row))]
        for metric in ranking:
            mean = row["metrics"][metric.key]["mean"]
            # A missing metric sorts after every value, whatever the direction.
            key.append((1, 0.0) if mean is None
                       else (0, -mean if metric.higher_is_better else mean))
        # Name order last, only so that equal rows always print the same way.
        return (*key, row["algo"], row["backend"])

    rows.sort(key=order)
    first = 0  # index of the first row of the current setting
    for i, row in enumerate(rows):
        means = [row["metrics"][m.key]["mean"] for m in ranking]
        if i == 0 or setting_key(rows[i - 1]) != setting_key(row):
            first, row["rank"] = i, 1
        elif means == [rows[i - 1]["metrics"][m.key]["mean"] for m in ranking]:
            row["rank"] = rows[i - 1]["rank"]
        else:
            row["rank"] = i - first + 1
    return rows


def _number(value: float | None) -> str:
    """Three significant figures, but whole numbers up to 10^6 in full (episode lengths)."""
    if value is None:
        return "-"
    if abs(value) >= 100 and abs(value) < 1e6:
        return f"{value:.0f}"
    return f"{value:.3g}"


def _metric_cell(row: dict, key: str) -> str:
    cell = row["metrics"].get(key, {"mean": None, "std": None})
    if cell["mean"] is None:
        return "-"
    return f"{_number(cell['mean'])} ± {_number(cell['std'])}"


def _table(rows: list[dict], ranking: tuple[Metric, ...]) -> str:
    header = ["rank", "algo", "backend", "variant", "reward",
              *[m.label or m.key for m in ranking], "n_seeds"]
    body = [[str(r["rank"]), r["algo"], r["backend"], r["variant"], r["reward"],
             *[_metric_cell(r, m.key) for m in ranking], str(r["n_seeds"])] for r in rows]
    if any(r.get("options") for r in rows):  # runs whose task options differ
        header.append("options")
        for cells, r in zip(body, rows):
            cells.append(r.get("options", ""))
    widths = [max(len(line[i]) for line in [header, *body]) for i in range(len(header))]
    numeric = {0, 5 + len(ranking), *range(5, 5 + len(ranking))}  # rank, metrics, n_seeds

    def line(cells: list[str]) -> str:
        return "  ".join(c.rjust(w) if i in numeric else c.ljust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    out = [line(header), "  ".join("-" * w for w in widths)]
    for i, cells in enumerate(body):
        if i and setting_key(rows[i]) != setting_key(rows[i - 1]):
            out.append("")  # a new setting: a new ranking
        out.append(line(cells))
    return "\n".join(out) + "\n"


def _csv(rows: list[dict], ranking: tuple[Metric, ...]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["rank", "algo", "backend", "variant", "reward",
                     *[f"{m.key}_{stat}" for m in ranking for stat in ("mean", "std")],
                     "n_seeds", "seeds", "run_ids", "options"])
    for r in rows:
        stats = []
        for m in ranking:
            cell = r["metrics"].get(m.key, {"mean": None, "std": None})
            stats += ["" if cell[s] is None else repr(cell[s]) for s in ("mean", "std")]
        # Lists joined with ';' so that each stays one CSV field.
        writer.writerow([r["rank"], r["algo"], r["backend"], r["variant"], r["reward"], *stats,
                         r["n_seeds"], ";".join(map(str, r["seeds"])), ";".join(r["run_ids"]),
                         r.get("options", "")])
    return buffer.getvalue()


def format_rows(rows: list[dict], ranking: tuple[Metric, ...], fmt: str) -> str:
    """``rows`` from :func:`leaderboard_rows` as ``'table'``, ``'csv'`` or ``'json'``."""
    if fmt == "table":
        return _table(rows, ranking)
    if fmt == "csv":
        return _csv(rows, ranking)
    if fmt == "json":
        return json.dumps(rows, indent=2, allow_nan=False) + "\n"
    raise ValueError(f"unknown leaderboard format {fmt!r}; valid: {', '.join(FORMATS)}")


RATING_ANCHOR = "random"
"""The player held at the initial rating (1200) when it has played; else the mean is."""


def rating_rows(store: Store, task: str, *, bootstrap: int = 1000, seed: int = 0,
                level: float = 0.95) -> list[dict]:
    """One row per player of ``task``'s recorded matches, best first.

    Each row: ``rank``, ``player`` (run id, ``random`` or ``heuristic``),
    ``algo``, ``rating`` and ``ci_low``/``ci_high`` (Elo scale, ``random`` =
    1200; a ``level`` bootstrap interval over ``bootstrap`` resamples of the
    games), ``games``, ``wins``, ``draws``, ``losses`` and ``component``
    (players in different components never met, even through others; their
    ratings do not compare). Empty when no match is recorded.
    """
    from leaderboard.ratings import INITIAL_RATING, bradley_terry, games_from_matches

    games = games_from_matches(store.matches(task))
    if not games:
        return []
    r = bradley_terry(games, anchor=RATING_ANCHOR, anchor_rating=INITIAL_RATING,
                      bootstrap=bootstrap, seed=seed, level=level)

    def algo_of(player: str) -> str:
        try:
            return store.get_run(player)["algo"]
        except KeyError:
            return player

    rows = []
    for i, player in enumerate(r.ranked()):
        rows.append({"rank": i + 1, "player": player, "algo": algo_of(player),
                     "rating": r.rating[player], "ci_low": r.ci_low[player],
                     "ci_high": r.ci_high[player], "games": r.games[player],
                     "wins": r.wins[player], "draws": r.draws[player],
                     "losses": r.losses[player], "component": r.component[player]})
    return rows


def format_rating_rows(rows: list[dict], fmt: str) -> str:
    """``rows`` from :func:`rating_rows` as ``'table'``, ``'csv'`` or ``'json'``."""
    if fmt == "json":
        clean = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                  for k, v in row.items()} for row in rows]
        return json.dumps(clean, indent=2, allow_nan=False) + "\n"
    columns = ["rank", "player", "algo", "rating", "ci_low", "ci_high", "games", "wins",
               "draws", "losses", "component"]
    if fmt == "csv":
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(columns)
        for row in rows:
            writer.writerow([repr(row[c]) if isinstance(row[c], float) else row[c] for c in columns])
        return buffer.getvalue()
    if fmt != "table":
        raise ValueError(f"unknown leaderboard format {fmt!r}; valid: {', '.join(FORMATS)}")
    several = len({row["component"] for row in rows}) > 1
    header = ["rank", "player", "algo", "rating", "95% CI", "games", "W-D-L"]
    header += ["group"] if several else []
    body = []
    for row in rows:
        ci = ("-" if not math.isfinite(row["ci_low"])
              else f"{row['ci_low']:.0f} to {row['ci_high']:.0f}")
        cells = [str(row["rank"]), row["player"], row["algo"], f"{row['rating']:.0f}", ci,
                 str(row["games"]), f"{row['wins']}-{row['draws']}-{row['losses']}"]
        body.append(cells + ([str(row["component"])] if several else []))
    widths = [max(len(line[i]) for line in [header, *body]) for i in range(len(header))]
    numeric = {0, 3, 4, 5, 6}

    def line(cells: list[str]) -> str:
        return "  ".join(c.rjust(w) if i in numeric else c.ljust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    out = [line(header), "  ".join("-" * w for w in widths), *map(line, body)]
    anchor = ("random = 1200" if any(row["player"] == RATING_ANCHOR for row in rows)
              else "mean = 1200")
    note = (f"ratings: Bradley-Terry from {sum(r['games'] for r in rows) // 2} games, "
            f"Elo scale, {anchor}")
    if several:
        note += "; players in different groups never met, their ratings do not compare"
    return "\n".join(out) + "\n" + note + "\n"
