"""The experiments wing's reading of results: the leaderboard's rows, the report's
assembly, and the claims a suite makes, for the command line and for sweeps.

Above the run layer (:mod:`harness.run`) and the leaderboard (:mod:`leaderboard`, which
imports nothing from here: it gets tables as data). :class:`Reading` is the results as
``harness leaderboard`` and ``harness report`` read them (an in-memory copy of the store
with the reference entries beside the user's runs); :func:`task_rows` one task's rows;
:func:`write_report` the HTML/Markdown/JSON report; :func:`suite_claims` the claims tables
of suites, as the report's "Thesis claims" section takes them.
What must not live here: argument parsing (:mod:`harness.cli`), anything particular to a
task or an algorithm.
"""

from __future__ import annotations

import dataclasses
import shlex
import sys


def _err(message: str) -> None:
    print(message, file=sys.stderr)


def reference_runs(store, *, curves: bool = True) -> dict[str, str]:
    """Record the reference entries (harness.run.reference) into ``store``, an in-memory
    copy (their training curves only where ``curves``); returns run id -> entry name, their
    stage runs (an expert, sub-controllers) included. Reference results are an extra: what
    cannot be read is named on stderr and left out, never a reason to fail."""
    import warnings

    try:
        from harness.run import reference
    except ImportError:  # a harness without reference results
        return {}
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", reference.ReferenceWarning)
            named = dict(reference.add_to_store(store, curves=curves))
        for warning in caught:
            _err(f"harness: {warning.message}")
    except Exception as exc:
        _err(f"harness: reference runs left out: {type(exc).__name__}: {exc}")
        return {}
    todo = list(named)
    while todo:  # a stage run belongs to its pipeline's entry
        parent = todo.pop()
        for child in store.stages(parent):
            if child["run_id"] not in named:
                named[child["run_id"]] = named[parent]
                todo.append(child["run_id"])
    return named


class Reading:
    """The results as ``leaderboard`` and ``report`` read them: an in-memory copy of the
    store (leaderboard.overlay; the file is only read, beyond recording runs whose process
    is gone as failed, as every command does) with the reference entries' runs recorded
    beside the user's unless ``reference`` is False (with their training curves where
    ``curves``: a report draws them, a leaderboard's tables do not read them)."""

    def __init__(self, results, *, reference: bool, curves: bool = True):
        from harness import run as runner
        from harness.run.results import reap_crashed
        from leaderboard.overlay import StoreCopy

        self.root = runner.results_dir(results)
        if runner.store_path(results).exists():
            with runner.open_store(results) as user:
                for run_id in reap_crashed(user, self.root):
                    _err(f"harness: run {run_id} was left running by a process that is gone; "
                         f"recorded as failed (crashed), resumable with --resume")
                self.store = StoreCopy(user)
        else:
            self.store = StoreCopy(None, root=self.root)
        self.mine = {r["task"] for r in self.store.runs()} | {
            m["task"] for m in self.store.matches()}
        self.reference = reference_runs(self.store, curves=curves) if reference else {}
        self.with_reference = reference
        self.flag = "" if self.root == runner.results_dir(None) else \
            f" --results {shlex.quote(str(self.root))}"

    def command(self, action: str, run: dict) -> str:
        """What puts ``run`` on the table (leaderboard.report.default_command), with
        ``--results`` where this is not the default results directory; a reference run's
        from its archive."""
        from pathlib import Path

        from leaderboard.report import default_command

        name = self.reference.get(run["run_id"])
        if name is not None:  # read in place from its archive, reference/NAME/run
            if action == "resume" and run.get("run_dir"):
                archive = shlex.quote(str(Path(run["run_dir"]).parent))
                return f"harness run --resume {archive}{self.flag}"
            return default_command(action, {**run, "run_id": f"ref:{name}"}) + self.flag
        return default_command(action, run) + self.flag

    def tasks(self) -> list[str]:
        """Tasks of the user's runs and matches first, then those of reference runs only."""
        found = [*(r["task"] for r in self.store.runs()), *(m["task"] for m in
                                                           self.store.matches())]
        return sorted(dict.fromkeys(found), key=lambda t: t not in self.mine)

    def close(self) -> None:
        self.store.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def task_rows(reading: Reading, registry, task: str, fmt: str,
               intervals: bool = False) -> tuple[list[dict], str]:
    """(every row of ``task``'s leaderboard: ranked or rated, quoted, unranked; its text in
    ``fmt``: table or csv). ``intervals``: each ranked row gains ``intervals[metric]``,
    rliable's mean and IQM over its runs with stratified-bootstrap intervals
    (:func:`leaderboard.stats.aggregate`)."""
    from leaderboard import report, thesis

    store, reference = reading.store, reading.reference
    task_cls = registry.tasks[task]
    ranking = task_cls.ranking
    rows = report.leaderboard_rows(store, task, ranking, reference=reference)
    if intervals:
        from leaderboard.page import row_intervals

        for row in rows:
            row["intervals"] = row_intervals(store, row["run_ids"], ranking)
    text = report.format_rows(rows, ranking, fmt)
    shown: set[str] = {r for row in rows for r in row["run_ids"]}
    rated = None
    if task_cls.competitive:  # ranked by ratings from head-to-head games
        rated = report.rating_rows(store, task, reference=reference,
                                   without_reference=not reading.with_reference)
        if rated:
            rows, text = rated, report.format_rating_rows(rated, fmt)
            shown = {r["player"] for r in rated}
        elif fmt == "table":
            text = (f"no matches recorded: rate players with `harness match RUN_A RUN_B`; "
                    f"evaluations of the runs:\n{text}")
    quoted = thesis.quoted_rows(task) if reading.with_reference else []
    unranked = report.unranked_rows(store, task, shown, reference=reference,
                                    rated=bool(rated), command=reading.command)
    if fmt == "table":
        notes = [report.anchors_note(rows) if not rated else "",
                 report.format_quoted(quoted), report.format_unranked(unranked)]
        text = "\n".join([text.rstrip("\n"), *(n.rstrip("\n") for n in notes if n)]) + "\n"
    return [*rows, *quoted, *unranked], text




def changed_options(registry):
    """``changed(run)``: the options of a recorded run that differ from what the same
    task, algorithm, backend and variant resolve to today (``{"task.n_robots": 4}``), or
    None where that cannot be resolved (a task no plugin registers now)."""
    from harness.run.results import plain
    from harness.run.spec import RunSpec, resolve

    defaults: dict[tuple, dict | None] = {}

    def changed(run: dict) -> dict | None:
        config = run.get("config") or {}
        steps = config.get("steps", run.get("steps_budget"))
        key = (run["task"], run["algo"], run["backend"], run["variant"], steps)
        if key not in defaults:
            try:
                spec = RunSpec.from_sources(task=run["task"], algo=run["algo"],
                                            backend=run["backend"], variant=run["variant"],
                                            seed=run["seed"], steps=steps)
                defaults[key] = plain(resolve(spec, registry).to_config()["sections"])
            except Exception:  # unregistered now, or refused by today's checks
                defaults[key] = None
        base = defaults[key]
        if base is None:
            return None
        missing = object()
        return {f"{section}.{k}": v
                for section, options in plain(config.get("sections") or {}).items()
                if isinstance(options, dict)
                for k, v in options.items() if base.get(section, {}).get(k, missing) != v}

    return changed




def task_info(registry, name: str):
    """A :class:`leaderboard.page.TaskInfo` of a registered task (its default setting
    from its options' defaults)."""
    from harness import config as hconfig
    from harness.registry import config_class
    from leaderboard.page import TaskInfo

    from leaderboard.report import setting_value

    cls = registry.task(name)
    try:
        defaults = dataclasses.asdict(hconfig.build(config_class(cls), {}, "task"))
    except Exception:  # a task whose options need values: no default setting
        defaults = {}
    variants = list(getattr(cls, "variants", {}) or {})
    return TaskInfo(name=cls.name, ranking=tuple(cls.ranking), competitive=bool(cls.competitive),
                    description=getattr(cls, "description", ""),
                    default_setting=(variants[0] if variants else "default",
                                     setting_value(defaults, tuple(cls.setting_options))))


def write_report(store, registry, tasks: list[str], out, *, reps: int = 2000,
                 claims: list | None = None, reference: Reading | None = None) -> None:
    """The report of ``tasks`` (:func:`leaderboard.page.build_report`) into ``out``, with a
    progress bar; ``claims`` as :func:`suite_claims` gives them; ``reference`` the
    :class:`Reading` whose reference runs ``store`` holds."""
    from harness.run.progress import Progress
    from leaderboard.page import build_report

    infos = [task_info(registry, t) for t in tasks]
    extra = {} if reference is None else {
        "reference": reference.reference, "command": reference.command,
        "thesis": reference.with_reference,
        "source": str(reference.root / "leaderboard.sqlite")}
    with Progress(len(infos), "report", unit="task") as bar:
        paths = build_report(store, infos, out, reps=reps, claims=claims,
                             progress=lambda done, total, what: bar.update(done, what), **extra)
    _err(f"harness: report written to {paths['html']} (Markdown: {paths['markdown']})")


def suite_claims(store, suites, *, reference: dict[str, str] | None = None) -> list[dict]:
    """Each suite's claims checked on ``store`` as the report's "Thesis claims" section and
    ``harness report --format md`` take them (:func:`harness.experiments.claims.section`);
    ``reference``: run id -> name of the reference runs in ``store``."""
    from harness.experiments.claims import check_claims, section

    return [section(s.name, s.description, check_claims(store, s.claims, reference=reference))
            for s in suites]
