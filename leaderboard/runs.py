"""Every recorded run, whatever became of it: ``harness runs``.

:func:`run_rows` lists the runs of a store (optionally of one status or task) with their
progress, the options they changed and the command that continues an unfinished one;
:func:`format_runs` prints them as text or JSON. The leaderboard shows finished, evaluated
runs; this is where the others are found without SQL. What a run's options default to is
the caller's to say (``changed``): nothing here imports the harness.
"""

from __future__ import annotations

import json
from typing import Callable

from leaderboard.report import default_command, json_safe, pipeline_root, steps_text
from leaderboard.store import Store

FORMATS = ("text", "json")


def run_rows(store: Store, *, status: str | None = None, task: str | None = None,
             changed: Callable[[dict], dict | None] | None = None,
             command: Callable[[str, dict], str] = default_command) -> list[dict]:
    """The runs of ``store`` in the order they were made, of ``status`` and ``task`` where
    given. Each: ``run_id``, ``task``, ``algo``, ``backend``, ``variant``, ``seed``,
    ``status``, ``steps_done``, ``steps_budget``, ``setting`` (``changed(run)``: the options
    it set away from their defaults, ``{"task.n_robots": 4}``; None where they are not
    known), ``evaluated`` (it has a standard evaluation), ``resume`` (an unfinished run's
    resume command: its pipeline's, for a stage), ``error`` (first line), ``parent_run``,
    ``stage``, ``created_at``, ``updated_at`` and ``run_dir``."""
    rows = []
    for run in store.runs(task=task, status=status):
        error = (run.get("error") or "").strip().splitlines()
        rows.append({
            "run_id": run["run_id"], "task": run["task"], "algo": run["algo"],
            "backend": run["backend"], "variant": run["variant"], "seed": run["seed"],
            "status": run["status"], "steps_done": run["steps_done"],
            "steps_budget": run["steps_budget"],
            "setting": None if changed is None else changed(run),
            "evaluated": store.latest_evaluation(run["run_id"]) is not None,
            "resume": None if run["status"] == "finished"
            else command("resume", pipeline_root(store, run)),
            "error": error[0][:200] if error else None,
            "parent_run": run.get("parent_run"), "stage": run.get("stage"),
            "created_at": run["created_at"], "updated_at": run["updated_at"],
            "run_dir": run["run_dir"]})
    return rows


def _setting_text(setting: dict | None) -> str:
    if setting is None:
        return "? (defaults unknown: no plugin registers the task now)"
    return ", ".join(f"{k}={json.dumps(v) if isinstance(v, (dict, list)) else v}"
                     for k, v in setting.items()) or "defaults"


def format_runs(rows: list[dict], fmt: str) -> str:
    """``rows`` of :func:`run_rows` as ``'text'`` (a table, then the commands that resume
    the unfinished runs and why the failed ones failed) or ``'json'``."""
    if fmt == "json":
        return json.dumps(json_safe(rows), indent=2, allow_nan=False) + "\n"
    if fmt != "text":
        raise ValueError(f"unknown runs format {fmt!r}; valid: {', '.join(FORMATS)}")
    header = ["status", "run", "task", "algo", "variant", "seed", "steps", "setting"]
    body = []
    for r in rows:
        steps = steps_text(r).replace(" agent-steps", "")
        stage = f" (stage {r['stage']} of {r['parent_run']})" if r["parent_run"] else ""
        evaluated = "" if r["evaluated"] or r["status"] != "finished" else ", not evaluated"
        body.append([r["status"] + evaluated, r["run_id"] + stage, r["task"], r["algo"],
                     r["variant"], str(r["seed"]), steps, _setting_text(r["setting"])])
    widths = [max(len(line[i]) for line in [header, *body]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "  ".join(c.rjust(w) if i == 5 else c.ljust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    out = [line(header), "  ".join("-" * w for w in widths), *map(line, body)]
    unfinished = [r for r in rows if r["resume"]]
    if unfinished:
        out += ["", "resume:"]
        for r in unfinished:
            why = f" ({r['status']}: {r['error']})" if r["error"] else f" ({r['status']})"
            out.append(f"  {r['run_id']}{why}")
            out.append(f"      {r['resume']}")
    counts = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    out += ["", f"{len(rows)} run{'s' if len(rows) != 1 else ''}: "
            + ", ".join(f"{n} {s}" for s, n in counts.items())]
    return "\n".join(out) + "\n"
