"""Leaderboards computed from a :class:`~leaderboard.store.Store`.

:func:`leaderboard_rows` ranks the entries of one task by the task's ranking metrics, one
ranking per setting (variant, reward, and the task options that differ between the task's
runs). An entry is an algorithm on a backend with its options: runs whose algorithm options
differ (``sticky.stickiness=5`` against the default), or whose budgets differ, are rows of
their own, labelled with what sets them apart, and the reference runs (``harness
leaderboard`` records them beside the user's, :mod:`leaderboard.overlay`) are rows of their
own, marked. Every row carries a normalised score per metric, ``random`` = 0 and
``heuristic`` = 1 (Atari's human-normalised score), where both anchors are in its setting.
:func:`unranked_rows` names every run of the task that is not on the table (unfinished,
failed, not evaluated, replaced by a newer run of its seed) with the command that would put
it there; :func:`format_rows` prints rankings as a text table, CSV or JSON. The report
(HTML and Markdown, with intervals and curves) is :mod:`leaderboard.page`. Competitive tasks
are ranked instead by :func:`rating_rows`: batch Bradley–Terry ratings
(:mod:`leaderboard.ratings`) from every recorded match, ``random`` held at 1200, with
bootstrap intervals; :func:`format_rating_rows` prints them. The thesis's own figures are
quoted rows (:mod:`leaderboard.thesis`), never ranked.

Everything here only reads the store; which metrics rank a task comes from the caller (a
task's ``ranking``), never from here.
"""

from __future__ import annotations

import csv
import io
import json
import math
from typing import Callable, Mapping, Protocol

import numpy as np

from leaderboard.store import Store


class Metric(Protocol):
    """A ranking criterion as tasks declare it (``harness.api.Metric`` is one): the
    leaderboard reads these three attributes and imports nothing of the harness."""

    key: str
    higher_is_better: bool
    label: str

FORMATS = ("table", "csv", "json")
ANCHORS = ("random", "heuristic")
"""Fixed policies that anchor a ranking between chance (0) and a scripted solution (1)."""
REFERENCE_PLAYER = "ref:"
"""How a match names a reference player it was played against (``ref:NAME``)."""


def _run_means(store: Store, run: dict) -> tuple[int, dict[str, float | None]] | None:
    """(eval_id, per-key episode means) of the run's latest evaluation, or None."""
    evaluation = store.latest_evaluation(run["run_id"])
    if evaluation is None:
        return None
    return evaluation["eval_id"], evaluation["summary"].get("mean", {})


def _sections(run: dict) -> dict:
    sections = run.get("config", {}).get("sections", {})
    return sections if isinstance(sections, dict) else {}


DEFAULT_SETTING_OPTIONS = ("reward",)
"""The task options that make a setting of their own where a run's config names none
(``Task.setting_options``' default; runs from before tasks declared them)."""


def setting_options(run: dict) -> tuple[str, ...]:
    """The task options that make the run's setting besides its variant, as its task
    declared them (``setting_options`` in its config, else the reward alone)."""
    config = run.get("config") if isinstance(run.get("config"), dict) else {}
    return tuple(config.get("setting_options") or DEFAULT_SETTING_OPTIONS)


def setting_value(options: Mapping, names: tuple[str, ...] = DEFAULT_SETTING_OPTIONS) -> str:
    """The values of the setting options ``names`` among task ``options``, as the
    ``reward`` column shows them: the reward's value bare, any other as ``name=value``,
    joined by ``", "``; ``'-'`` where the task has none of them."""
    parts = [str(options[k]) if k == "reward" else f"{k}={_plain(options[k])}"
             for k in names if k in options and options[k] is not None]
    return ", ".join(parts) or "-"


def reward_of(run: dict) -> str:
    """The setting a run trained under beside its variant: its task's ``setting_options``
    (:func:`setting_value`; the ``task.reward`` option unless the task declared others), or
    ``'-'`` for a task without them. Runs of different settings never share a ranking."""
    task = _sections(run).get("task", {})
    return setting_value(task, setting_options(run)) if isinstance(task, dict) else "-"


def _task_options(run: dict) -> dict:
    """The run's task options that make its setting: its setting options aside (a setting
    of their own, :func:`reward_of`), and those its task declared not to change the results
    (``same_results_options`` in its config: how rays are cast, say) left out."""
    task = _sections(run).get("task", {})
    config = run.get("config") if isinstance(run.get("config"), dict) else {}
    left_out = set(config.get("same_results_options") or ()) | set(setting_options(run))
    return ({k: v for k, v in task.items() if k not in left_out}
            if isinstance(task, dict) else {})


def algo_options(run: dict) -> dict:
    """The options of the run's algorithm (its config section named after it)."""
    options = _sections(run).get(run["algo"], {})
    return options if isinstance(options, dict) else {}


def _varying(all_options: list[dict]) -> tuple[str, ...]:
    values: dict[str, set] = {}
    for options in all_options:
        for key, value in options.items():
            values.setdefault(key, set()).add(json.dumps(value, sort_keys=True, default=str))
    counted = [options for options in all_options if options]
    # An option some runs lack (a run from before it existed) also sets them apart.
    return tuple(sorted(k for k, v in values.items()
                        if len(v) > 1 or any(k not in options for options in counted)))


def varying_options(runs: list[dict]) -> tuple[str, ...]:
    """The task options (reward aside) whose values differ between ``runs`` of one task:
    runs that differ in one of them (a shorter episode, fewer robots) do not compare."""
    return _varying([_task_options(run) for run in runs])


def varying_algo_options(runs: list[dict]) -> dict[str, tuple[str, ...]]:
    """Per algorithm, its options whose values differ between those of ``runs`` that ran it:
    runs that differ in one are separate entries of a ranking."""
    by_algo: dict[str, list[dict]] = {}
    for run in runs:
        by_algo.setdefault(run["algo"], []).append(algo_options(run))
    return {algo: _varying(options) for algo, options in by_algo.items()}


def setting_of(run: dict, varying: tuple[str, ...] = ()) -> tuple[str, str, str]:
    """``(variant, reward, options)``: what a ranking holds fixed; ``options`` names the
    values of the ``varying`` task options (:func:`varying_options`), '' for none."""
    options = _task_options(run)
    note = ", ".join(f"{k}={options.get(k, '-')}" for k in varying)
    return str(run["variant"]), reward_of(run), note


def algo_label(run: dict, varying: Mapping[str, tuple[str, ...]]) -> str:
    """The run's values of its algorithm's varying options, as ``--set`` spells them
    (``sticky.stickiness=5``); '' when none varies."""
    options = algo_options(run)
    return ", ".join(f"{run['algo']}.{k}={_plain(options.get(k, '-'))}"
                     for k in varying.get(run["algo"], ()))


def _plain(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return ",".join(_plain(v) for v in value)
    return str(value)


def setting_key(row: dict) -> tuple[str, str, str]:
    return row["variant"], row["reward"], row.get("options", "")


def source_of(run_id: str, reference: Mapping[str, str]) -> str:
    """``reference`` for a reference run (or a ``ref:NAME`` player), else ``runs``."""
    return "reference" if run_id in reference or run_id.startswith(REFERENCE_PLAYER) \
        else "runs"


class _Entries:
    """Which entry of a ranking each run of one task belongs to."""

    def __init__(self, runs: list[dict], reference: Mapping[str, str]):
        self.varying = varying_options(runs)
        self.varying_algo = varying_algo_options(runs)
        self.reference = reference

    def key(self, run: dict) -> tuple:
        variant, reward, options = setting_of(run, self.varying)
        # A fixed policy's budget says nothing (it does not train).
        budget = None if run["algo"] in ANCHORS else run.get("steps_budget")
        return (variant, reward, options, run["algo"], run["backend"],
                algo_label(run, self.varying_algo), budget,
                source_of(run["run_id"], self.reference))


def leaderboard_rows(store: Store, task: str, ranking: tuple[Metric, ...], *,
                     include_status: tuple[str, ...] = ("finished",),
                     reference: Mapping[str, str] | None = None) -> list[dict]:
    """One row per entry of ``task``, ranked within each setting.

    A setting is a variant, a reward and the values of the other task options that differ
    between the task's runs (:func:`setting_of`): rows of one setting are ranked against
    each other only, the rank starting at 1 in each, and the settings follow one another in
    the order their first run was made. An entry is an algorithm on a backend with the
    values of its varying options (``algo_options``, :func:`algo_label`), its budget in
    agent-steps (``steps_budget``; None for ``random`` and ``heuristic``), and its
    ``source``: ``runs`` (the user's) or ``reference`` (runs named in ``reference``, run id
    -> reference name; their names in ``reference``). Each run contributes the episode
    means of its latest standard evaluation; a row holds, per ranking metric,
    ``metrics[key] = {"mean", "std"}`` over its seeds (population std, 0 for one seed; both
    None when no seed has the key), ``normalized[key]`` (:func:`normalise`), ``anchors``,
    and ``kind`` (``ranked``), ``reward``, ``n_seeds``, ``seeds``, ``run_ids`` and a 1-based
    ``rank``. Entries of one setting that tie on every ranking metric share a rank. Runs
    without an evaluation, or whose status is not in ``include_status``, are left out
    (:func:`unranked_rows` names them).
    """
    reference = reference or {}
    groups: dict[tuple, dict[int, tuple[int, dict, str]]] = {}
    runs = store.runs(task=task)
    entries = _Entries(runs, reference)
    for run in runs:
        if run["status"] not in include_status:
            continue
        found = _run_means(store, run)
        if found is None:
            continue
        eval_id, means = found
        by_seed = groups.setdefault(entries.key(run), {})
        # A seed that was run twice counts once, with its most recent
        # evaluation, so a rerun replaces a result rather than weighting it double.
        previous = by_seed.get(run["seed"])
        if previous is None or eval_id > previous[0]:
            by_seed[run["seed"]] = (eval_id, means, run["run_id"])

    settings = list(dict.fromkeys(key[:3] for key in groups))
    rows = []
    for key, by_seed in groups.items():
        variant, reward, options, algo, backend, label, budget, source = key
        seeds = sorted(by_seed)
        metrics = {}
        for metric in ranking:
            values = [by_seed[s][1].get(metric.key) for s in seeds]
            values = [v for v in values if v is not None and math.isfinite(v)]
            metrics[metric.key] = ({"mean": float(np.mean(values)), "std": float(np.std(values))}
                                   if values else {"mean": None, "std": None})
        run_ids = [by_seed[s][2] for s in seeds]
        rows.append({"kind": "ranked", "rank": 0, "source": source, "algo": algo,
                     "backend": backend, "variant": variant, "reward": reward,
                     "options": options, "algo_options": label, "steps_budget": budget,
                     "metrics": metrics, "normalized": {}, "anchors": None,
                     "n_seeds": len(seeds), "seeds": seeds, "run_ids": run_ids,
                     "reference": sorted({reference[r] for r in run_ids if r in reference})})

    def order(row: dict) -> tuple:
        key: list = [settings.index(setting_key(row))]
        for metric in ranking:
            mean = row["metrics"][metric.key]["mean"]
            # A missing metric sorts after every value, whatever the direction.
            key.append((1, 0.0) if mean is None
                       else (0, -mean if metric.higher_is_better else mean))
        # Name order last, only so that equal rows always print the same way.
        return (*key, row["algo"], row["backend"], row["algo_options"],
                -1 if row["steps_budget"] is None else row["steps_budget"], row["source"])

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
    normalise(rows, [m.key for m in ranking])
    return rows


def _anchor_row(rows: list[dict], algo: str, backend: str) -> dict | None:
    """The row that anchors ``algo`` for a row on ``backend`` in one setting: one on the
    same backend before one on another, then the user's own before a reference one, then
    one without algorithm options, then the one of most seeds."""
    found = [r for r in rows if r["algo"] == algo and r.get("kind", "ranked") == "ranked"]
    found.sort(key=lambda r: (r["backend"] != backend, r["source"] != "runs",
                              bool(r.get("algo_options")), -r["n_seeds"]))
    return found[0] if found else None


def normalise(rows: list[dict], keys: list[str]) -> None:
    """Give each ranked row ``normalized[key] = (x - random) / (heuristic - random)`` for
    each metric ``key`` (so 0 is the ``random`` anchor's mean and 1 the ``heuristic``'s,
    whatever the metric's direction: 1.2 on episode length is 20 % of the way past the
    heuristic), and ``anchors``: the ``source``, ``backend``, ``run_ids`` and ``reference``
    names of the two rows used (:func:`_anchor_row`: of its setting, its backend where
    there is one), or None where its setting lacks one of them (its normalised scores are
    None then, as where the anchors' means are equal or missing)."""
    by_setting: dict[tuple, list[dict]] = {}
    by_scene: dict[tuple, list[dict]] = {}   # the same variant and options, any reward
    for row in rows:
        by_setting.setdefault(setting_key(row), []).append(row)
        by_scene.setdefault((row["variant"], row.get("options", "")), []).append(row)
    for members in by_setting.values():
        for row in members:
            # A fixed policy does not learn from the reward: its episodes, and so the
            # ranking metrics, are the same under every reward setting. Where a setting has
            # no anchor of its own, the one of the same scene under another reward serves.
            anchors = {a: _anchor_row(members, a, row["backend"])
                       or _anchor_row(by_scene[(row["variant"], row.get("options", ""))], a,
                                      row["backend"]) for a in ANCHORS}
            used = None
            if all(anchors.values()):
                used = {a: {"source": r["source"], "backend": r["backend"],
                            "run_ids": r["run_ids"], "reference": r["reference"],
                            **({"reward": r["reward"]} if r["reward"] != row["reward"] else {})}
                        for a, r in anchors.items()}
            row["anchors"] = used
            row["normalized"] = {}
            for key in keys:
                row["normalized"][key] = None
                if used is None:
                    continue
                low = anchors["random"]["metrics"].get(key, {}).get("mean")
                high = anchors["heuristic"]["metrics"].get(key, {}).get("mean")
                value = row["metrics"].get(key, {}).get("mean")
                if None not in (low, high, value) and \
                        abs(high - low) > 1e-9 * max(1.0, abs(low), abs(high)):
                    row["normalized"][key] = (value - low) / (high - low) + 0.0  # no -0.0


def _anchor_text(algo: str, used: dict) -> str:
    where = ("your runs" if used["source"] == "runs"
             else "reference " + ", ".join(used["reference"]))
    reward = (f", reward {used['reward']}: a fixed policy plays the same episodes under any "
              "reward" if used.get("reward") else "")
    return f"{algo} from {where} ({used['backend']}{reward})"


def anchors_note(rows: list[dict]) -> str:
    """One sentence on the normalised scores of ``rows``: which anchors each setting used,
    or that it had not both."""
    parts = []
    for setting in dict.fromkeys(setting_key(r) for r in rows if r.get("kind") == "ranked"):
        members = [r for r in rows if setting_key(r) == setting and r.get("kind") == "ranked"]
        where = "/".join(p for p in setting if p and p != "-")
        used = list(dict.fromkeys(_anchor_text(a, u) for r in members if r["anchors"]
                                  for a, u in r["anchors"].items()))
        parts.append(f"{where}: " + (", ".join(used) if used else
                                     "none (a random and a heuristic run of this setting "
                                     "give it one)"))
    return ("normalised: random = 0, heuristic = 1 (Atari's human-normalised score); "
            "anchors " + "; ".join(parts)) if parts else ""


def pipeline_root(store: Store, run: dict) -> dict:
    """The run a resume must start from: the pipeline that ``run`` is a stage of, if any."""
    seen = {run["run_id"]}
    while run.get("parent_run") and run["parent_run"] not in seen:
        try:
            parent = store.get_run(run["parent_run"])
        except KeyError:
            break
        seen.add(parent["run_id"])
        run = parent
    return run


def default_command(action: str, run: dict) -> str:
    """The command that puts ``run`` on a leaderboard: ``resume`` an unfinished run,
    ``eval`` a finished one without a standard evaluation, ``match`` one that played no
    game of a competitive task. The command line adds ``--results DIR`` where needed."""
    run_id = run["run_id"]
    return {"resume": f"harness run --resume {run_id}", "eval": f"harness eval {run_id}",
            "match": f"harness match {run_id} random"}[action]


def steps_text(run: dict) -> str:
    done, budget = int(run.get("steps_done") or 0), run.get("steps_budget")
    return f"{done:,} of {budget:,} agent-steps" if budget else f"{done:,} agent-steps"


def unranked_rows(store: Store, task: str, shown: set[str] | list[str], *,
                  reference: Mapping[str, str] | None = None, rated: bool = False,
                  command: Callable[[str, dict], str] = default_command) -> list[dict]:
    """Every run of ``task`` that is not on its leaderboard (``shown``: the run ids there;
    for a competitive task, ``rated``, the players with games, ``random`` and ``heuristic``
    standing for their runs), in the order they were made, each with why and what would put
    it there. A row: ``kind`` (``unranked``), ``rank`` (None), ``source``, ``reference``
    (its name in a list, or ``[]``), ``run_id``, ``algo``, ``backend``, ``variant``, ``reward``,
    ``options``, ``algo_options``, ``seed``, ``status``, ``steps_done``, ``steps_budget``,
    ``why`` (a sentence), ``resume`` (an unfinished run's resume command: that of the
    pipeline it is a stage of, if it is one), ``command`` (what to run next: the resume, an
    evaluation, a match; None for a run replaced by a newer run of its seed), ``error``
    (a failed run's, first line), ``parent_run`` and ``stage``."""
    reference = reference or {}
    shown = set(shown)
    runs = store.runs(task=task)
    entries = _Entries(runs, reference)
    seat = {(entries.key(r), r["seed"]): r["run_id"] for r in runs if r["run_id"] in shown}
    rows = []
    for run in runs:
        run_id, status = run["run_id"], run["status"]
        if run_id in shown or (rated and run["algo"] in ANCHORS and run["algo"] in shown
                               and status == "finished"):
            continue
        resume = next_step = None
        if status != "finished":
            root = pipeline_root(store, run)
            resume = next_step = command("resume", root)
            why = {"running": f"running: {steps_text(run)} so far (to resume once its process "
                              "is gone)",
                   "interrupted": f"interrupted at {steps_text(run)}",
                   "failed": f"failed at {steps_text(run)}"}[status]
            if root is not run:
                why += f" (stage {run.get('stage')} of run {root['run_id']}, which resumes it)"
        elif rated:
            why = "finished; no recorded game, so no rating"
            next_step = command("match", run)
        elif store.latest_evaluation(run_id) is None:
            why = "finished, without a standard evaluation"
            next_step = command("eval", run)
        else:
            newer = seat.get((entries.key(run), run["seed"]))
            why = (f"finished; seed {run['seed']} counts with its newer run {newer}" if newer
                   else "finished; not in this ranking")
        error = (run.get("error") or "").strip().splitlines()
        variant, reward, options = setting_of(run, entries.varying)
        rows.append({"kind": "unranked", "rank": None,
                     "source": source_of(run_id, reference),
                     "reference": [reference[run_id]] if run_id in reference else [],
                     "run_id": run_id, "algo": run["algo"], "backend": run["backend"],
                     "variant": variant, "reward": reward, "options": options,
                     "algo_options": algo_label(run, entries.varying_algo), "seed": run["seed"],
                     "status": status, "steps_done": run.get("steps_done"),
                     "steps_budget": run.get("steps_budget"), "why": why, "resume": resume,
                     "command": next_step, "error": error[0][:200] if error else None,
                     "parent_run": run.get("parent_run"), "stage": run.get("stage")})
    return rows


def format_unranked(rows: list[dict]) -> str:
    """The runs of :func:`unranked_rows` as text: one line each, then its command."""
    if not rows:
        return ""
    out = [f"not ranked ({len(rows)} run{'s' if len(rows) > 1 else ''}):"]
    for r in rows:
        what = ", ".join(p for p in (r["algo"], r["variant"], r["options"], r["algo_options"],
                                     f"seed {r['seed']}") if p)
        mark = f" [reference {', '.join(r['reference'])}]" if r["reference"] else ""
        out.append(f"  {r['run_id']} ({what}){mark}: {r['why']}"
                   + (f": {r['error']}" if r["error"] else ""))
        if r["command"]:
            out.append(f"      {'resume' if r['resume'] else 'next'}: {r['command']}")
    return "\n".join(out) + "\n"


def format_quoted(rows: list[dict]) -> str:
    """Quoted rows (:func:`leaderboard.thesis.quoted_rows`) as text, under a ranking."""
    if not rows:
        return ""
    cells = [[r["algo"], "/".join(p for p in (r["variant"], r["reward"], r["options"])
                                  if p and p != "-"),
              r["label"], r["where"] + (f"; claim {r['claim']}" if r.get("claim") else "")]
             for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(3)]
    out = ["the thesis's figures (quoted, not ranked: another simulator, its own steps):"]
    out += ["  " + "  ".join(c.ljust(w) for c, w in zip(cell[:3], widths)) + "  " + cell[3]
            for cell in cells]
    return "\n".join(out) + "\n"


def number(value: float | None) -> str:
    """A measured number as every table here writes it (the leaderboard, the report, the
    claims): three significant figures, but whole numbers from 100 up to 10^7 in full with
    thousands separators (episode lengths, budgets); ``-`` for none or a non-finite value."""
    if value is None or not math.isfinite(value):
        return "-"
    if abs(value) >= 100 and abs(value) < 1e7:
        return f"{value:,.0f}"
    return f"{value:.3g}"


def _metric_cell(row: dict, key: str) -> str:
    cell = row["metrics"].get(key, {"mean": None, "std": None})
    if cell["mean"] is None:
        return "-"
    return f"{number(cell['mean'])} ± {number(cell['std'])}"


def _normalized_cell(row: dict, key: str) -> str:
    value = (row.get("normalized") or {}).get(key)
    return "-" if value is None else f"{value:.2f}"


def source_label(row: dict) -> str:
    """``reference NAME, ...`` for a reference row, ``yours`` for the user's own."""
    if row.get("source") == "reference":
        names = row.get("reference") or []
        return "reference" + (f" {', '.join(names)}" if names else "")
    return "thesis" if row.get("source") == "thesis" else "yours"


def _budget(value) -> str:
    return "-" if value is None else f"{value:,}"


def _table(rows: list[dict], ranking: tuple[Metric, ...]) -> str:
    header = ["rank", "algo", "backend", "variant", "reward",
              *[m.label or m.key for m in ranking], "n_seeds"]
    body = [[str(r["rank"]), r["algo"], r["backend"], r["variant"], r["reward"],
             *[_metric_cell(r, m.key) for m in ranking], str(r["n_seeds"])] for r in rows]
    numeric = {0, *range(5, 6 + len(ranking))}  # rank, metrics, n_seeds

    def column(name: str, cell, is_numeric: bool = False) -> None:
        if is_numeric:
            numeric.add(len(header))
        header.append(name)
        for cells, r in zip(body, rows):
            cells.append(cell(r))

    for m in ranking:  # random = 0, heuristic = 1, where the setting has both
        if any((r.get("normalized") or {}).get(m.key) is not None for r in rows):
            column(f"{m.key} norm", lambda r, k=m.key: _normalized_cell(r, k), True)
    if len({r.get("steps_budget") for r in rows if r.get("steps_budget") is not None}) > 1:
        column("budget", lambda r: _budget(r.get("steps_budget")), True)
    if any(r.get("algo_options") for r in rows):  # runs whose algorithm options differ
        column("algo options", lambda r: r.get("algo_options") or "")
    if any(r.get("source") == "reference" for r in rows):
        column("source", source_label)
    if any(r.get("options") for r in rows):  # runs whose task options differ
        column("options", lambda r: r.get("options", ""))
    widths = [max(len(line[i]) for line in [header, *body]) for i in range(len(header))]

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
                     "n_seeds", "seeds", "run_ids", "options", "algo_options", "steps_budget",
                     "source", "reference", *[f"{m.key}_normalized" for m in ranking]])
    for r in rows:
        stats = []
        for m in ranking:
            cell = r["metrics"].get(m.key, {"mean": None, "std": None})
            stats += ["" if cell[s] is None else repr(cell[s]) for s in ("mean", "std")]
        normalized = [(r.get("normalized") or {}).get(m.key) for m in ranking]
        # Lists joined with ';' so that each stays one CSV field.
        writer.writerow([r["rank"], r["algo"], r["backend"], r["variant"], r["reward"], *stats,
                         r["n_seeds"], ";".join(map(str, r["seeds"])), ";".join(r["run_ids"]),
                         r.get("options", ""), r.get("algo_options", ""),
                         "" if r.get("steps_budget") is None else r["steps_budget"],
                         r.get("source", "runs"), ";".join(r.get("reference") or []),
                         *["" if v is None else repr(v) for v in normalized]])
    return buffer.getvalue()


def json_safe(value):
    """JSON has no NaN: None in its place, in nested rows too."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [json_safe(v) for v in value]
    return value


def format_rows(rows: list[dict], ranking: tuple[Metric, ...], fmt: str) -> str:
    """``rows`` from :func:`leaderboard_rows` as ``'table'``, ``'csv'`` or ``'json'``."""
    if fmt == "table":
        return _table(rows, ranking)
    if fmt == "csv":
        return _csv(rows, ranking)
    if fmt == "json":
        return json.dumps(json_safe(rows), indent=2, allow_nan=False) + "\n"
    raise ValueError(f"unknown leaderboard format {fmt!r}; valid: {', '.join(FORMATS)}")


RATING_ANCHOR = "random"
"""The player held at the initial rating (1200) when it has played; else the mean is."""


def is_reference_player(player: str, reference: Mapping[str, str]) -> bool:
    return player in reference or player.startswith(REFERENCE_PLAYER)


def reference_aliases(reference: Mapping[str, str] | None) -> dict[str, str]:
    """``ref:NAME`` -> run id, for ``reference`` (run id -> name): how a game a match
    recorded against a reference player is counted as that reference run's."""
    return {f"{REFERENCE_PLAYER}{name}": run_id for run_id, name in (reference or {}).items()}


def rating_rows(store: Store, task: str, *, bootstrap: int = 1000, seed: int = 0,
                level: float = 0.95, reference: Mapping[str, str] | None = None,
                without_reference: bool = False) -> list[dict]:
    """One row per player of ``task``'s recorded matches, best first.

    Each row: ``kind`` (``rated``), ``rank``, ``player`` (run id, ``random`` or
    ``heuristic``), ``algo``, ``rating`` and ``ci_low``/``ci_high`` (Elo scale, ``random`` =
    1200; a ``level`` bootstrap interval over ``bootstrap`` resamples of the games),
    ``games``, ``wins``, ``draws``, ``losses``, ``component`` (players in different
    components never met, even through others; their ratings do not compare), ``source``
    (``runs``, ``reference`` or ``fixed``: random and heuristic), ``reference`` (its
    reference name in a list, or ``[]``), ``normalized`` (``{"rating": (R - R_random) /
    (R_heuristic - R_random)}`` where both fixed players are rated in its component, else
    None) and
    ``anchors``. A reference player a match names ``ref:NAME`` is the reference run of that
    name when ``reference`` (run id -> name) holds it. ``without_reference``: only the
    games between the user's own players and the fixed ones. Empty when no game is left.
    """
    from leaderboard.ratings import INITIAL_RATING, bradley_terry, games_from_matches

    reference = reference or {}
    alias = reference_aliases(reference)
    games = []
    for a, b, score in games_from_matches(store.matches(task)):
        if without_reference and (is_reference_player(a, reference)
                                  or is_reference_player(b, reference)):
            continue
        a, b = alias.get(a, a), alias.get(b, b)
        if a != b:  # a run against its own reference copy says nothing
            games.append((a, b, score))
    if not games:
        return []
    r = bradley_terry(games, anchor=RATING_ANCHOR, anchor_rating=INITIAL_RATING,
                      bootstrap=bootstrap, seed=seed, level=level)

    def algo_of(player: str) -> str:
        try:
            return store.get_run(player)["algo"]
        except KeyError:
            return player

    def source(player: str) -> str:
        return "fixed" if player in ANCHORS else source_of(player, reference)

    rows = []
    for i, player in enumerate(r.ranked()):
        name = reference.get(player) or (player[len(REFERENCE_PLAYER):]
                                         if player.startswith(REFERENCE_PLAYER) else None)
        rows.append({"kind": "rated", "rank": i + 1, "player": player, "algo": algo_of(player),
                     "rating": r.rating[player], "ci_low": r.ci_low[player],
                     "ci_high": r.ci_high[player], "games": r.games[player],
                     "wins": r.wins[player], "draws": r.draws[player],
                     "losses": r.losses[player], "component": r.component[player],
                     "source": source(player), "reference": [name] if name else [],
                     "normalized": {"rating": None}, "anchors": None})
    for row in rows:
        low, high = (next((x for x in rows if x["player"] == a
                           and x["component"] == row["component"]), None) for a in ANCHORS)
        # Anchors less than a rating point apart (two fixed players that never met rate
        # alike) give no scale: the score would be noise over nothing.
        if low is not None and high is not None and abs(high["rating"] - low["rating"]) >= 1.0:
            row["normalized"]["rating"] = ((row["rating"] - low["rating"])
                                           / (high["rating"] - low["rating"])) + 0.0
            row["anchors"] = {a: {"source": "fixed", "player": a} for a in ANCHORS}
    return rows


def format_rating_rows(rows: list[dict], fmt: str) -> str:
    """``rows`` from :func:`rating_rows` as ``'table'``, ``'csv'`` or ``'json'``."""
    if fmt == "json":
        return json.dumps(json_safe(rows), indent=2, allow_nan=False) + "\n"
    columns = ["rank", "player", "algo", "rating", "ci_low", "ci_high", "games", "wins",
               "draws", "losses", "component"]
    if fmt == "csv":
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow([*columns, "source", "reference", "rating_normalized"])
        for row in rows:
            normalized = (row.get("normalized") or {}).get("rating")
            writer.writerow([repr(row[c]) if isinstance(row[c], float) else row[c]
                             for c in columns]
                            + [row.get("source", ""), ";".join(row.get("reference") or []),
                               "" if normalized is None else repr(normalized)])
        return buffer.getvalue()
    if fmt != "table":
        raise ValueError(f"unknown leaderboard format {fmt!r}; valid: {', '.join(FORMATS)}")
    several = len({row["component"] for row in rows}) > 1
    normalized = any((row.get("normalized") or {}).get("rating") is not None for row in rows)
    marked = any(row.get("source") == "reference" for row in rows)
    header = ["rank", "player", "algo", "rating", "95% CI", "games", "W-D-L"]
    header += ["norm"] if normalized else []
    header += ["group"] if several else []
    header += ["source"] if marked else []
    body = []
    for row in rows:
        ci = ("-" if not math.isfinite(row["ci_low"])
              else f"{row['ci_low']:.0f} to {row['ci_high']:.0f}")
        cells = [str(row["rank"]), row["player"], row["algo"], f"{row['rating']:.0f}", ci,
                 str(row["games"]), f"{row['wins']}-{row['draws']}-{row['losses']}"]
        if normalized:
            cells.append(_normalized_cell(row, "rating"))
        if several:
            cells.append(str(row["component"]))
        if marked:
            cells.append(source_label(row) if row.get("source") != "fixed" else "fixed")
        body.append(cells)
    widths = [max(len(line[i]) for line in [header, *body]) for i in range(len(header))]
    numeric = {0, 3, 4, 5, 6, *([7] if normalized else [])}

    def line(cells: list[str]) -> str:
        return "  ".join(c.rjust(w) if i in numeric else c.ljust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    out = [line(header), "  ".join("-" * w for w in widths), *map(line, body)]
    anchor = ("random = 1200" if any(row["player"] == RATING_ANCHOR for row in rows)
              else "mean = 1200")
    note = (f"ratings: Bradley-Terry from {sum(r['games'] for r in rows) // 2} games, "
            f"Elo scale, {anchor}")
    if normalized:
        note += "; norm: random = 0, heuristic = 1"
    if several:
        note += "; players in different groups never met, their ratings do not compare"
    return "\n".join(out) + "\n" + note + "\n"
