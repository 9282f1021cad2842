"""Experiment suites: a grid of runs from one TOML file, run on local workers or Ray.

A **suite** is a TOML file::

    [suite]
    name = "chapter3"             # required; letters, digits, - _ .
    description = "..."           # optional
    seeds = [0, 1, 2]             # or an int N meaning 0..N-1 (default [0])
    steps = 200_000               # default budget; an int, or a table {algo = steps}
    backend = "pymunk"            # optional (default: the first that fits each task)
    sets = ["run.eval_episodes=50"]   # --set pairs applied to every run

    [[grid]]                      # one or more blocks; each is a product
    name = "transport"            # optional; presets patch blocks by name
    tasks = ["collective_transport"]
    variants = ["default"]        # optional (default: each task's first)
    algos = ["ppo", "dne"]
    seeds = 3                     # optional: replaces [suite] seeds
    steps = {ppo = 500_000, dne = 300_000}   # optional: replaces [suite] steps
    sets = ["task.n_robots=4"]    # appended to [suite] sets
    algo_sets = {ppo = ["ppo.n_steps=256"]}  # --set pairs for one algorithm only
    overrides = {base = [], big = ["task.n_robots=8"]}  # an axis of --set sets
                                  # (a table name -> pairs, or a list of lists)

    [[eval]]                      # follow-up: an evaluation protocol on finished runs
    protocol = "scalability"
    trials = 20                   # optional (default: the protocol's)
    tasks = ["collective_transport"]  # optional filters: tasks, variants, algos
    algos = ["ppo"]

    [[match]]                     # follow-up: a round-robin tournament on a competitive task
    task = "volleyball"
    games = 20                    # per pair
    players = ["heuristic", "random"]  # fixed players who join the suite's runs
    algos = ["ppo"]               # optional filter

    [report]                      # follow-up: `harness report` over the results
    out = "report/chapter3"       # relative to the results directory
    tasks = ["collective_transport"]  # optional

    [[claim]]                     # a thesis claim checked on the results (harness/experiments/claims.py)
    id = "5.1-exp3"
    text = "HRL solves; episode length about 500"
    thesis = "≈500"
    select = {task = "key_to_door", algo = "hrl", where = {"task.button" = "fixed"}}
    metric = "length"
    op = "<="
    value = 1000

    [preset.full]                 # `--preset full`: keys replacing [suite] keys
    seeds = 10
    steps = {ppo = 10_000_000}
    [preset.full.grid.transport]  # and keys replacing those of grid block "transport"
    overrides = {base = []}
    [[preset.full.match]]         # [[eval]], [[match]], [report] of a preset replace the
    task = "volleyball"           # suite's whole
    games = 100

The points of the grid are tasks × variants × algorithms × seeds × override sets;
each becomes a :class:`~harness.run.RunSpec` and is resolved (the same gate as
``harness run``) *before anything starts*: one bad point refuses the whole suite
with exit 2, naming the point. Every run of a sweep gets ``run.threads=1`` unless
the suite sets ``run.threads`` (N workers share the cores; a torch that spins on
two threads beside other jobs is many times slower, see :func:`apply_threads`).

**The key of a point** is the first 16 hex digits of the sha256 of its resolved
configuration (``config.json`` without ``harness_version``): every option typed and
defaulted, so two spellings of the same run share a key, and changing any option
(a new default in a new harness included) makes a new point. The store already
holds each run's configuration, so a sweep finds a point's runs by recomputing
their keys: a finished run is skipped, an interrupted or failed one (a killed
worker is reaped as failed, ``crashed``) is resumed with :func:`harness.run.resume`,
a live one (its lock held by another process) is left alone, and a point with no
run starts one. A sweep that left points to a live process is not done: it names them
and the pids that hold them, runs the rest, and exits :data:`EXIT_LIVE` (3), not 0,
until a later sweep finds them finished. ``sweep.jsonl`` in the results directory logs
each point's key, labels and run id as the sweep learns them, for people and scripts.

**Workers.** Locally each run is one process started with ``spawn`` (a fresh
interpreter: no forked torch or SQLite state), at most ``--workers`` at a time.
A run that fails, or whose process dies, is recorded as failed and the others go
on. **Workers die with the sweep** (:func:`_die_with_parent`): each leaves the sweep's
session, so a terminal's Ctrl-C reaches the sweep alone, which passes SIGINT (or the
SIGTERM it got) on to each worker once: the run saves a checkpoint and records itself
interrupted. When the sweep dies without passing anything on (``kill -9``, an OOM
kill), Linux sends each worker SIGTERM (``prctl(PR_SET_PDEATHSIG)``) with the same
effect; on other platforms (macOS, the BSDs) a thread in each worker sees within a
second that its parent is gone and sends itself that SIGTERM. A worker still alive
:data:`DEATH_GRACE` seconds later gets a second SIGTERM (its run aborts without saving
and resumes from its last checkpoint), then SIGKILL. (Windows is not supported: the
run locks are ``flock``.)

With ``--ray [ADDRESS]`` each run is a Ray task (``num_cpus=1``, no retries)
on a local instance, or on the cluster at ADDRESS. **Every worker writes its run
directory and the SQLite store under the same results path**: on a cluster that
path must be a shared filesystem (NFS and the like) mounted at the same place on
every node, with harness and its plugins installed there too. Nothing is shipped
back: the store is the result.

**A suite can name code.** A task ``pettingzoo:MODULE:CALLABLE``
(:mod:`plugins.pettingzoo_adapter`) imports MODULE and calls CALLABLE while the suite is
checked, as a Hydra ``_target_`` does (``pettingzoo:os:system`` with
``task.command=...`` runs a shell command). A suite file may come from someone else, so
:func:`sweep` refuses one that names such a task anywhere (grid, match, claims, any
preset) with exit 2, before importing anything, unless ``trust_suite=True``
(``harness sweep --trust-suite``). Tasks of installed plugins are names, not code, and
need no trust.

The follow-ups run in this process after the grid: an ``[[eval]]`` of a run is
skipped when ``sweep.jsonl`` says it completed (protocol and trials alike; the run's
own final evaluation is a ``standard`` one too, so the store cannot tell), a
``[[match]]`` pair plays only the games that the store lacks, so a re-run sweep adds
only what is missing; ``[report]`` is rewritten each time, with a "Thesis claims" section when the suite has
``[[claim]]`` blocks (checked on the whole store, not only on this sweep's runs; a preset
keeps the suite's claims).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import multiprocessing
import os
import re
import signal
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from harness.config import ConfigError, read_toml
from harness.errors import UsageError

SUITE_KEYS = {"name", "description", "seeds", "steps", "backend", "sets"}
GRID_KEYS = {"name", "tasks", "variants", "algos", "seeds", "steps", "backend", "sets",
             "algo_sets", "overrides"}
EVAL_KEYS = {"protocol", "trials", "tasks", "variants", "algos", "seed"}
MATCH_KEYS = {"task", "games", "players", "algos", "seed"}
REPORT_KEYS = {"out", "tasks", "bootstrap"}
TOP_KEYS = {"suite", "grid", "eval", "match", "report", "preset", "claim"}
LOG_NAME = "sweep.jsonl"
KEY_DIGITS = 16
EXIT_LIVE = 3
"""Exit code of a sweep that left points to another live process: not done, run it again later."""
DEATH_GRACE = 30.0
"""Seconds a worker whose sweep died may take to save its checkpoint before it is stopped
harder (a second SIGTERM, then SIGKILL)."""
ADAPTER_PREFIX = "pettingzoo:"  # plugins.pettingzoo_adapter.PREFIX, without importing gymnasium


class SuiteError(UsageError):
    """A suite file that cannot be run (exit 2); the message names the file and the point."""


@dataclass
class Point:
    """One run of the grid: its labels, the spec asked for, its key once resolved."""

    label: str
    task: str
    algo: str
    variant: str | None
    seed: int
    steps: int | None
    backend: str | None
    sets: list[str]
    override: str
    key: str = ""

    def spec(self):
        from harness.run import RunSpec

        return RunSpec.from_sources(task=self.task, algo=self.algo, variant=self.variant,
                                    seed=self.seed, steps=self.steps, backend=self.backend,
                                    sets=self.sets)

    def spec_dict(self) -> dict:
        return dataclasses.asdict(self.spec())


@dataclass
class Suite:
    name: str
    path: Path
    points: list[Point]
    evals: list[dict] = field(default_factory=list)
    matches: list[dict] = field(default_factory=list)
    report: dict | None = None
    description: str = ""
    claims: list = field(default_factory=list)
    """The suite's ``[[claim]]`` blocks (:mod:`harness.experiments.claims`)."""
    code_names: list[tuple[str, str]] = field(default_factory=list)
    """(where, name) of every ``pettingzoo:MODULE:CALLABLE`` string in the file, presets
    included: names that import and call code (see :func:`refuse_untrusted`)."""


# --- reading and validating a suite ------------------------------------------------------

def config_key(config: dict) -> str:
    """The key of a resolved run configuration (``Resolved.to_config()`` / ``config.json``)."""
    body = {k: v for k, v in config.items() if k != "harness_version"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:KEY_DIGITS]


def _unknown(where: str, table: dict, valid: set) -> None:
    extra = sorted(set(table) - valid)
    if extra:
        raise SuiteError(f"{where}: unknown key(s) {', '.join(map(repr, extra))}; valid keys: "
                         f"{', '.join(sorted(valid))}")


def _str_list(where: str, value, key: str) -> list[str]:
    if isinstance(value, str):
        return [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise SuiteError(f"{where}: {key} must be a string or a list of strings, got {value!r}")
    return list(value)


def _seeds(where: str, value) -> list[int]:
    if isinstance(value, bool):
        raise SuiteError(f"{where}: seeds must be an int N (0..N-1) or a list of ints")
    if isinstance(value, int):
        if value < 1:
            raise SuiteError(f"{where}: seeds = {value}: need at least one seed")
        return list(range(value))
    if (isinstance(value, list) and value
            and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in value)):
        if len(set(value)) != len(value):
            raise SuiteError(f"{where}: seeds {value} repeat a seed")
        return list(value)
    raise SuiteError(f"{where}: seeds must be an int N (0..N-1) or a list of ints >= 0, "
                     f"got {value!r}")


def _steps(where: str, value, algo: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, dict):
        value = value.get(algo)
        if value is None:
            return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise SuiteError(f"{where}: steps must be a positive int or a table {{algo = int}}, "
                         f"got {value!r}")
    return value


def _overrides(where: str, value) -> list[tuple[str, list[str]]]:
    if value is None:
        return [("", [])]
    if isinstance(value, dict):
        items = list(value.items())
    elif isinstance(value, list):
        items = [(str(i), v) for i, v in enumerate(value)]
    else:
        raise SuiteError(f"{where}: overrides must be a table name -> [pairs] or a list of lists")
    if not items:
        raise SuiteError(f"{where}: overrides is empty; leave it out for no override axis")
    return [(name, _str_list(f"{where}: overrides {name!r}", sets, "each override set"))
            for name, sets in items]


def _patch(base: dict, patch: dict) -> dict:
    return {**base, **patch}


def _code_names(value, where: str = "") -> list[tuple[str, str]]:
    """(where, string) of each string in the parsed file that is a ``pettingzoo:`` task name,
    wherever it sits (``grid #1.tasks``, ``preset.full.grid.walk.tasks``,
    ``claim #2.select.task``): the whole file is read, not only the keys that name tasks
    today."""
    if isinstance(value, str):
        return [(where, value)] if value.startswith(ADAPTER_PREFIX) else []
    if isinstance(value, dict):
        return [found for k, v in value.items()
                for found in _code_names(v, f"{where}.{k}" if where else str(k))]
    if isinstance(value, list):  # a table's number, as the file's readers count blocks
        return [found for i, v in enumerate(value)
                for found in _code_names(v, f"{where} #{i + 1}" if isinstance(v, dict) else where)]
    return []


def refuse_untrusted(suite: Suite) -> None:
    """SuiteError when the suite names a ``pettingzoo:MODULE:CALLABLE`` task: running it
    would import and call code that the file's author chose. Call it before :func:`validate`,
    which resolves the points and so makes the calls."""
    if not suite.code_names:
        return
    named = ", ".join(f"{name!r} ({where})" for where, name in suite.code_names[:3])
    more = len(suite.code_names) - 3
    raise SuiteError(
        f"{suite.path}: names {named}{f' and {more} more' if more > 0 else ''}: a task "
        "pettingzoo:MODULE:CALLABLE imports MODULE and calls CALLABLE, so running this suite "
        "runs code its author chose; if you trust the file, run it with --trust-suite")


def load_suite(path: str | os.PathLike, *, preset: str | None = None) -> Suite:
    """Read a suite file into its points (not yet resolved: see :func:`validate`)."""
    path = Path(path)
    data = read_toml(path, "suite file", missing=SuiteError, invalid=SuiteError)
    where = str(path)
    code_names = _code_names(data)
    _unknown(where, data, TOP_KEYS)
    suite = data.get("suite")
    if not isinstance(suite, dict) or "name" not in suite:
        raise SuiteError(f"{where}: needs a [suite] table with a name")
    presets = data.get("preset", {})
    grid = data.get("grid")
    if not isinstance(grid, list) or not grid:
        raise SuiteError(f"{where}: needs at least one [[grid]] block")
    if preset is not None:
        if preset not in presets:
            raise SuiteError(f"{where}: unknown preset {preset!r}; presets of this suite: "
                             f"{', '.join(presets) or '(none)'}")
        patch = dict(presets[preset])
        grid_patches = patch.pop("grid", {})
        for key in ("eval", "match", "report"):  # follow-ups: replaced whole
            if key in patch:
                data = {**data, key: patch.pop(key)}
        _unknown(f"{where} [preset.{preset}]", patch, SUITE_KEYS - {"name"})
        suite = _patch(suite, patch)
        names = [b.get("name") for b in grid]
        for name, block_patch in grid_patches.items():
            if name not in names:
                raise SuiteError(f"{where} [preset.{preset}.grid.{name}]: no grid block is named "
                                 f"{name!r}; named blocks: {', '.join(n for n in names if n)}")
            _unknown(f"{where} [preset.{preset}.grid.{name}]", block_patch, GRID_KEYS - {"name"})
        grid = [_patch(b, grid_patches.get(b.get("name"), {})) for b in grid]
    _unknown(f"{where} [suite]", suite, SUITE_KEYS)
    name = suite["name"]
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise SuiteError(f"{where}: suite name {name!r} must be letters, digits, '-', '_', '.'")
    suite_sets = _str_list(f"{where} [suite]", suite.get("sets", []), "sets")

    points: list[Point] = []
    for i, block in enumerate(grid):
        bwhere = f"{where} [[grid]] #{i + 1}" + (f" ({block['name']})" if "name" in block else "")
        _unknown(bwhere, block, GRID_KEYS)
        for key in ("tasks", "algos"):
            if key not in block:
                raise SuiteError(f"{bwhere}: needs {key}")
        tasks = _str_list(bwhere, block["tasks"], "tasks")
        algos = _str_list(bwhere, block["algos"], "algos")
        variants = _str_list(bwhere, block["variants"], "variants") if "variants" in block else [None]
        seeds = _seeds(bwhere, block.get("seeds", suite.get("seeds", [0])))
        steps = block.get("steps", suite.get("steps"))
        backend = block.get("backend", suite.get("backend"))
        sets = suite_sets + _str_list(bwhere, block.get("sets", []), "sets")
        algo_sets = block.get("algo_sets", {})
        if not isinstance(algo_sets, dict):
            raise SuiteError(f"{bwhere}: algo_sets must be a table algo -> [pairs]")
        for algo in algo_sets:
            if algo not in algos:
                raise SuiteError(f"{bwhere}: algo_sets names {algo!r}, which is not among this "
                                 f"block's algos ({', '.join(algos)})")
        for task, variant, algo, override, seed in itertools.product(
                tasks, variants, algos, _overrides(bwhere, block.get("overrides")), seeds):
            oname, osets = override
            point_sets = [*sets, *_str_list(bwhere, algo_sets.get(algo, []), "algo_sets"),
                          *osets]
            if not any(s.split("=", 1)[0].strip() == "run.threads" for s in point_sets):
                point_sets = ["run.threads=1", *point_sets]
            label = "/".join(x for x in (task, variant, algo, oname, f"s{seed}") if x)
            points.append(Point(label=label, task=task, algo=algo, variant=variant, seed=seed,
                                steps=_steps(bwhere, steps, algo), backend=backend,
                                sets=point_sets, override=oname))

    evals = []
    for i, e in enumerate(data.get("eval", [])):
        ewhere = f"{where} [[eval]] #{i + 1}"
        _unknown(ewhere, e, EVAL_KEYS)
        if "protocol" not in e:
            raise SuiteError(f"{ewhere}: needs a protocol")
        evals.append(dict(e))
    matches = []
    for i, m in enumerate(data.get("match", [])):
        mwhere = f"{where} [[match]] #{i + 1}"
        _unknown(mwhere, m, MATCH_KEYS)
        if "task" not in m:
            raise SuiteError(f"{mwhere}: needs a task")
        matches.append(dict(m))
    report = data.get("report")
    if report is not None:
        _unknown(f"{where} [report]", report, REPORT_KEYS)
    from harness.experiments.claims import ClaimError, parse_claims

    try:
        claims = parse_claims(where, data.get("claim", []))
    except ClaimError as exc:
        raise SuiteError(str(exc)) from None
    return Suite(name=name, path=path, points=points, evals=evals, matches=matches,
                 report=report, description=suite.get("description", ""), claims=claims,
                 code_names=code_names)


def validate(suite: Suite, registry) -> None:
    """Resolve every point (fills ``Point.key``) and check the follow-ups; SuiteError naming
    the first bad point. Nothing is written."""
    from harness.run import resolve
    from harness.run.matches import FIXED_PLAYERS
    from harness.run.protocols import PROTOCOLS

    seen: dict[str, str] = {}
    for point in suite.points:
        try:
            resolved = resolve(point.spec(), registry)
        except (UsageError, ConfigError) as exc:
            raise SuiteError(f"{suite.path}: point {point.label}: {exc}") from None
        point.key = config_key(resolved.to_config())
        if point.key in seen:
            raise SuiteError(f"{suite.path}: points {seen[point.key]} and {point.label} are the "
                             f"same run (key {point.key}); drop one")
        seen[point.key] = point.label
    tasks = {p.task for p in suite.points}
    for i, e in enumerate(suite.evals):
        if e["protocol"] not in PROTOCOLS:
            raise SuiteError(f"{suite.path} [[eval]] #{i + 1}: unknown protocol "
                             f"{e['protocol']!r}; valid: {', '.join(PROTOCOLS)}")
        trials = e.get("trials", 1)
        if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
            raise SuiteError(f"{suite.path} [[eval]] #{i + 1}: trials must be a positive int")
    for i, m in enumerate(suite.matches):
        where = f"{suite.path} [[match]] #{i + 1}"
        task_cls = registry.tasks.get(m["task"])
        if task_cls is None or m["task"] not in tasks:
            raise SuiteError(f"{where}: task {m['task']!r} is not a task of this suite's grid "
                             f"({', '.join(sorted(tasks))})")
        if not task_cls.competitive:
            raise SuiteError(f"{where}: task {m['task']!r} is not competitive; matches need "
                             "two teams")
        for player in _str_list(where, m.get("players", []), "players"):
            if player not in FIXED_PLAYERS:
                raise SuiteError(f"{where}: unknown fixed player {player!r}; valid: "
                                 f"{', '.join(FIXED_PLAYERS)}")
        games = m.get("games", 10)
        if isinstance(games, bool) or not isinstance(games, int) or games < 1:
            raise SuiteError(f"{where}: games must be a positive int")
    validate_suite_claims(suite, registry)


def validate_suite_claims(suite: Suite, registry) -> None:
    """The suite's claims checked against the plugins (SuiteError naming the claim)."""
    from harness.experiments.claims import ClaimError, validate_claims

    try:
        validate_claims(str(suite.path), suite.claims, registry)
    except ClaimError as exc:
        raise SuiteError(str(exc)) from None


def load_claim_suites(paths, registry) -> list[Suite]:
    """The suites of ``paths`` (:func:`load_suite`), each with claims checked against
    ``registry`` (:func:`validate_suite_claims`); a UsageError for a suite without claims."""
    suites = []
    for path in paths:
        suite = load_suite(path)
        if not suite.claims:
            raise UsageError(f"suite {path!r} has no [[claim]] blocks")
        validate_suite_claims(suite, registry)
        suites.append(suite)
    return suites


# --- which points need what --------------------------------------------------------------


def _holder(run_dir: Path) -> str | None:
    """The pid of the live process that holds the run's lock (it is writing the run right
    now; ``"?"`` when it has not written its pid yet), or None when no process does."""
    import fcntl

    from harness.run.results import lock_path

    path = lock_path(run_dir)
    if not path.exists():
        return None
    fd = os.open(path, os.O_RDWR)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def runs_by_key(store) -> dict[str, list[dict]]:
    """The store's top-level runs (not stages of another run), grouped by key."""
    out: dict[str, list[dict]] = {}
    for record in store.runs():
        if record.get("parent_run"):
            continue
        out.setdefault(config_key(record["config"]), []).append(record)
    return out


def plan(suite: Suite, store, root: Path) -> list[tuple[Point, str, str | None]]:
    """(point, action, run id) for every point: action is ``skip`` (finished), ``live``
    (another process is writing it: :func:`live_holders` names it), ``resume`` or ``start``."""
    from harness.run.results import reap_crashed
    from harness.run.results import run_dir_of

    reap_crashed(store, root)
    found = runs_by_key(store)
    out = []
    for point in suite.points:
        records = found.get(point.key, [])
        finished = [r for r in records if r["status"] == "finished"]
        if finished:
            out.append((point, "skip", finished[-1]["run_id"]))
            continue
        live = [r for r in records if r["status"] == "running"
                and _holder(Path(r["run_dir"] or run_dir_of(root, r["run_id"])))]
        if live:
            out.append((point, "live", live[-1]["run_id"]))
            continue
        resumable = [r for r in records if Path(r["run_dir"] or run_dir_of(root, r["run_id"])).is_dir()]
        if resumable:
            out.append((point, "resume", resumable[-1]["run_id"]))
        else:
            out.append((point, "start", None))
    return out


def live_holders(store, root: Path, todo) -> list[tuple[Point, str, str | None]]:
    """(point, run id, pid) of the points that :func:`plan` left to a live process (pid None:
    the process let go of the run since)."""
    from harness.run.results import run_dir_of

    out = []
    for point, action, run_id in todo:
        if action == "live":
            record = store.get_run(run_id)
            pid = _holder(Path(record["run_dir"] or run_dir_of(root, run_id)))
            out.append((point, run_id, pid))
    return out


# --- workers --------------------------------------------------------------------------------

def _worker(action: str, payload, results: str, plugins_factory) -> dict:
    """One run, in a worker process: start it from a spec dict or resume a run id."""
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(name, "1")
    from harness import run as runner

    if plugins_factory is None:
        from harness import plugins

        pm, registry = plugins.get()
    else:
        pm, registry = plugins_factory()
    if action == "resume":
        result = runner.resume(payload, results=results, pm=pm, registry=registry)
    else:
        result = runner.run(runner.RunSpec(**payload), results=results, pm=pm, registry=registry)
    return {"run_id": result.run_id, "status": result.status, "exit_code": result.exit_code,
            "error": result.record.get("error")}


PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _die_with_parent(parent: int) -> None:
    """Tie this worker to the sweep's process ``parent``; see "Workers" in the module docstring.

    The order matters: leave the session first (from here on, only the sweep passes a
    Ctrl-C on, once: a second signal would abort the run without its checkpoint), ask the
    kernel for SIGTERM at the parent's death, then check the parent is still there (it may
    have died before the request, which is then never answered).
    """
    try:
        os.setsid()
    except OSError:  # already a session leader: nothing to leave
        pass
    pdeathsig = False
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            pdeathsig = libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) == 0
        except (OSError, AttributeError):  # a libc without prctl: the thread below does it
            pass
    if os.getppid() != parent:
        sys.exit(130)  # harness.run.EXIT_INTERRUPTED, before importing it: nothing ran

    def watch() -> None:
        while os.getppid() == parent:  # an orphan is adopted by init or a subreaper
            time.sleep(1.0)
        if not pdeathsig:
            os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(DEATH_GRACE)
        os.kill(os.getpid(), signal.SIGTERM)  # the second: the run aborts, recorded
        time.sleep(5.0)
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="harness-sweep-parent", daemon=True).start()


def _process_main(action, payload, results, plugins_factory, parent: int) -> None:
    _die_with_parent(parent)
    try:
        out = _worker(action, payload, results, plugins_factory)
    except (UsageError, ConfigError) as exc:
        print(f"harness: error: {exc}", file=sys.stderr)
        sys.exit(2)
    sys.exit(out["exit_code"])


class _LocalPool:
    """At most ``workers`` spawn processes, one per run: a run whose process dies takes
    nothing else with it (a shared pool breaks for every pending run when one dies)."""

    def __init__(self, workers: int, results: str, plugins_factory):
        self.workers, self.results, self.factory = workers, results, plugins_factory
        self.ctx = multiprocessing.get_context("spawn")
        self.running: dict[Any, multiprocessing.Process] = {}

    def free(self) -> int:
        return self.workers - len(self.running)

    def submit(self, tag, action, payload) -> None:
        proc = self.ctx.Process(target=_process_main, name=f"harness-sweep-{tag}",
                                args=(action, payload, self.results, self.factory, os.getpid()))
        proc.start()
        self.running[tag] = proc

    def interrupt(self, signum: int) -> None:
        """Pass a signal on to every running worker (they are in sessions of their own)."""
        for proc in self.running.values():
            if proc.exitcode is None:
                try:
                    os.kill(proc.pid, signum)
                except ProcessLookupError:
                    pass

    def done(self, timeout: float) -> list[tuple[Any, int]]:
        from multiprocessing.connection import wait

        if self.running:
            wait([p.sentinel for p in self.running.values()], timeout)
        out = []
        for tag, proc in list(self.running.items()):
            if proc.exitcode is not None:
                proc.join()
                out.append((tag, proc.exitcode))
                del self.running[tag]
        return out

    def close(self) -> None:
        for proc in self.running.values():
            proc.join()


class _RayPool:
    """Each run a Ray task (one CPU, no retries) on a local instance or the cluster at
    ``address``; every node must see ``results`` at the same path."""

    def __init__(self, workers: int, results: str, plugins_factory, address: str | None):
        try:
            import ray
        except ImportError:
            raise UsageError("--ray needs Ray: pip install 'harness-marl[ray]' (or pip install "
                             "'ray>=2.9')") from None
        self.ray, self.results, self.factory = ray, results, plugins_factory
        env = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        if address is None:  # a local instance: the workers import what this process does
            env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
        if not ray.is_initialized():
            kwargs = dict(address=address, include_dashboard=False, log_to_driver=False,
                          runtime_env={"env_vars": env})
            if address is None:
                kwargs["num_cpus"] = workers
            ray.init(**kwargs)
            self.owns = True
        else:
            self.owns = False
        self.remote = ray.remote(num_cpus=1, max_retries=0)(_worker)
        self.workers = workers if address is None else max(
            workers, int(ray.cluster_resources().get("CPU", workers)))
        self.running: dict[Any, Any] = {}

    def free(self) -> int:
        return self.workers - len(self.running)

    def submit(self, tag, action, payload) -> None:
        self.running[tag] = self.remote.remote(action, payload, self.results, self.factory)

    def interrupt(self, signum: int) -> None:
        """SIGKILL cancels the running tasks by force; other signals do nothing (Ray owns its
        workers' processes and their signals)."""
        if signum == signal.SIGKILL:
            for ref in self.running.values():
                self.ray.cancel(ref, force=True)

    def done(self, timeout: float) -> list[tuple[Any, int]]:
        if not self.running:
            time.sleep(timeout)
            return []
        refs = {ref: tag for tag, ref in self.running.items()}
        ready, _ = self.ray.wait(list(refs), num_returns=len(refs), timeout=timeout)
        out = []
        for ref in ready:
            tag = refs[ref]
            del self.running[tag]
            try:
                code = self.ray.get(ref)["exit_code"]
            except (UsageError, ConfigError):
                code = 2
            except Exception:  # noqa: BLE001 - a dead worker, an error in the task
                code = 1
            out.append((tag, code))
        return out

    def close(self) -> None:
        if self.running:
            self.ray.wait(list(self.running.values()), num_returns=len(self.running))
        if self.owns:
            self.ray.shutdown()


# --- the sweep ----------------------------------------------------------------------------

@dataclass
class SweepResult:
    suite: str
    runs: dict[str, str | None]  # key -> run id (None: it never got one)
    counts: dict[str, int]       # skipped, started, resumed, finished, failed, live
    exit_code: int


def _log(root: Path, entry: dict) -> None:
    with (root / LOG_NAME).open("a") as f:
        f.write(json.dumps({"time": time.time(), **entry}) + "\n")


def _read_log(root: Path) -> list[dict]:
    path = root / LOG_NAME
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:  # a line torn by a kill
            continue
    return out


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def sweep(path: str | os.PathLike, *, workers: int = 1, results: str | os.PathLike | None = None,
          ray: bool = False, ray_address: str | None = None, preset: str | None = None,
          pm=None, registry=None, plugins_factory: Callable | None = None,
          progress_every: float = 30.0, follow_ups: bool = True,
          trust_suite: bool = False) -> SweepResult:
    """Run the suite at ``path``; see the module docstring.

    ``plugins_factory`` is a picklable no-argument callable returning (pm, registry) that
    each worker calls (default: the installed plugins); ``pm``/``registry`` are this
    process's, for validation and the follow-ups. ``workers`` 0 runs every point in this
    process, one after another. ``trust_suite`` allows a suite that names
    ``pettingzoo:MODULE:CALLABLE`` tasks (code; else SuiteError, exit 2). Exit code: 0 all
    finished, 1 some run failed, :data:`EXIT_LIVE` (3) some points are still being run by
    another live process, 130 interrupted (Ctrl-C or SIGTERM: the runs record themselves as
    interrupted and resume next time).
    """
    from harness import run as runner

    if pm is None or registry is None:
        if plugins_factory is not None:
            pm, registry = plugins_factory()
        else:
            from harness import plugins

            pm, registry = plugins.get()
    if isinstance(workers, bool) or workers < 0:
        raise UsageError(f"--workers must be 0 or more, got {workers}")
    if ray:
        try:
            import ray as _ray  # noqa: F401
        except ImportError:
            raise UsageError("--ray needs Ray: pip install 'harness-marl[ray]' (or pip install "
                             "'ray>=2.9')") from None
    suite = load_suite(path, preset=preset)
    if not trust_suite:
        refuse_untrusted(suite)
    validate(suite, registry)
    root = runner.results_dir(results)
    root.mkdir(parents=True, exist_ok=True)
    with runner.open_store(root) as store:
        todo = plan(suite, store, root)
        held = live_holders(store, root, todo)
    pids = {point.key: pid for point, _, pid in held}
    counts = dict.fromkeys(("skipped", "started", "resumed", "finished", "failed", "interrupted",
                            "live"), 0)
    runs: dict[str, str | None] = {}
    for point, action, run_id in todo:
        runs[point.key] = run_id
        if action == "skip":
            counts["skipped"] += 1
        elif action == "live":
            counts["live"] += 1
        _log(root, {"suite": suite.name, "key": point.key, "point": point.label,
                    "action": action, "run_id": run_id,
                    **({"pid": pids[point.key]} if point.key in pids else {})})
    pending = [(p, a, r) for p, a, r in todo if a in ("start", "resume")]
    total = len(todo)
    _say(f"sweep {suite.name}: {total} runs, {counts['skipped']} finished already, "
         f"{sum(a == 'resume' for _, a, _ in pending)} to resume, "
         f"{sum(a == 'start' for _, a, _ in pending)} to start"
         + (f", {counts['live']} being run by another process" if counts["live"] else "")
         + (f"; results in {root}" ))
    interrupted = False
    if pending:
        interrupted = _run_points(suite, pending, counts, runs, root, workers=workers, ray=ray,
                                  ray_address=ray_address, pm=pm, registry=registry,
                                  plugins_factory=plugins_factory, progress_every=progress_every,
                                  total=total)
    _say(_progress_line(suite.name, total, counts, running=0))
    if follow_ups and not interrupted:
        _follow_ups(suite, root, pm, registry)
    if held:
        _say(_held_line(suite.name, held))
    code = (runner.EXIT_INTERRUPTED if interrupted else runner.EXIT_FAILED if counts["failed"]
            else EXIT_LIVE if held else runner.EXIT_OK)
    return SweepResult(suite.name, runs, counts, code)


def _held_line(name: str, held: list[tuple[Point, str, str | None]]) -> str:
    """The sentence of a sweep that left points to other live processes (its last line)."""
    listed = "; ".join(f"{point.label} (run {run_id}, "
                       + (f"pid {pid})" if pid else "whose process let go of it just now)")
                       for point, run_id, pid in held)
    pids = [pid for _, _, pid in held if pid and pid != "?"]
    stop = f" (kill -INT {' '.join(pids)}: a run saves a checkpoint)" if pids else ""
    many = len(held) > 1
    return (f"sweep {name}: not done: {len(held)} point{'s are' if many else ' is'} still being "
            f"run by another process: {listed}; wait for {'them' if many else 'it'} to end, or "
            f"stop {'them' if many else 'it'}{stop}, and run the sweep again")


def _progress_line(name: str, total: int, counts: dict, running: int) -> str:
    done = counts["skipped"] + counts["finished"]
    waiting = total - done - counts["failed"] - counts["interrupted"] - running - counts["live"]
    stopped = f", {counts['interrupted']} interrupted" if counts["interrupted"] else ""
    held = f", {counts['live']} held by another process" if counts["live"] else ""
    return (f"sweep {name}: {done}/{total} done ({counts['skipped']} skipped), {running} "
            f"running, {counts['failed']} failed{stopped}{held}, {waiting} waiting")


def _record_of(store, point: Point, run_id: str | None) -> dict | None:
    if run_id is not None:
        try:
            return store.get_run(run_id)
        except KeyError:
            pass
    records = runs_by_key(store).get(point.key, [])
    return records[-1] if records else None


@contextmanager
def _signals_interrupt():
    """SIGINT and SIGTERM raise KeyboardInterrupt here, in the sweep, so that it passes the
    signal on to its workers and waits for them (a plain SIGTERM would end the sweep at
    once). Yields the list of signal numbers received. A signal that is ignored (SIGINT of
    a job started with ``&`` by a script) stays ignored; outside the main thread, where
    Python cannot take signals, nothing changes."""
    caught: list[int] = []

    def handler(signum, frame):
        caught.append(signum)
        raise KeyboardInterrupt

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(signum) is not signal.SIG_IGN:
                previous[signum] = signal.signal(signum, handler)
    try:
        yield caught
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)


def _run_points(suite, pending, counts, runs, root: Path, *, workers, ray, ray_address, pm,
                registry, plugins_factory, progress_every, total) -> bool:
    """Run the pending points; returns whether the sweep was interrupted."""
    from harness import run as runner
    from harness.run.results import reap_crashed

    def finish(point, action, code):
        with runner.open_store(root) as store:
            reap_crashed(store, root)  # a killed worker: its run becomes failed (crashed)
            record = _record_of(store, point, runs.get(point.key))
        counts["resumed" if action == "resume" else "started"] += 1
        status = record["status"] if record else "failed"
        if status == "finished":
            counts["finished"] += 1
        else:
            counts["interrupted" if status == "interrupted" else "failed"] += 1
            why = (record or {}).get("error") or f"worker exit code {code}"
            _say(f"sweep {suite.name}: {point.label} {status}: {why}")
        runs[point.key] = record["run_id"] if record else None
        _log(root, {"suite": suite.name, "key": point.key, "point": point.label,
                    "action": "done", "run_id": runs[point.key], "status": status,
                    "exit_code": code})

    with _signals_interrupt() as caught:
        if workers == 0 and not ray:
            return _run_here(suite, pending, counts, runs, finish, root=root, pm=pm,
                             registry=registry, total=total)
        pool = (_RayPool(max(1, workers), str(root), plugins_factory, ray_address) if ray
                else _LocalPool(max(1, workers), str(root), plugins_factory))
        return _run_pool(suite, pool, pending, counts, finish, caught,
                         progress_every=progress_every, total=total)


def _run_here(suite, pending, counts, runs, finish, *, root, pm, registry, total) -> bool:
    """Every pending point in this process, one after another (``--workers 0``)."""
    from harness import run as runner

    for point, action, run_id in pending:
        try:
            if action == "resume":
                result = runner.resume(run_id, results=root, pm=pm, registry=registry)
            else:
                result = runner.run(point.spec(), results=root, pm=pm, registry=registry)
        except KeyboardInterrupt:
            return True
        runs[point.key] = result.run_id
        finish(point, action, result.exit_code)
        if result.exit_code == runner.EXIT_INTERRUPTED:
            return True
        _say(_progress_line(suite.name, total, counts, running=0))
    return False


def _run_pool(suite, pool, pending, counts, finish, caught, *, progress_every, total) -> bool:
    from harness import run as runner

    queue = list(pending)
    by_tag = {}
    last = time.monotonic()
    interrupted = False
    try:
        while queue or pool.running:
            while queue and pool.free() > 0 and not interrupted:
                point, action, run_id = queue.pop(0)
                by_tag[point.key] = (point, action)
                pool.submit(point.key, action,
                            run_id if action == "resume" else point.spec_dict())
            for tag, code in pool.done(timeout=min(1.0, progress_every)):
                point, action = by_tag.pop(tag)
                if code == runner.EXIT_INTERRUPTED:
                    interrupted = True
                finish(point, action, code)
            if interrupted:
                queue.clear()
            if time.monotonic() - last >= progress_every:
                _say(_progress_line(suite.name, total, counts, running=len(pool.running)))
                last = time.monotonic()
    except KeyboardInterrupt:
        # The workers are in sessions of their own (_die_with_parent): only this process got
        # the signal. Pass it on once, so each run saves a checkpoint and records itself
        # interrupted, and wait; a second signal is passed on too (the runs abort without
        # saving), a third kills them.
        signum = caught[-1] if caught else signal.SIGINT
        pool.interrupt(signum)
        while True:
            try:
                pool.close()
                break
            except KeyboardInterrupt:
                pool.interrupt(signum if len(caught) < 3 else signal.SIGKILL)
        for point, action in by_tag.values():  # what was running when the signal came
            finish(point, action, runner.EXIT_INTERRUPTED)
        return True
    pool.close()
    return interrupted


# --- follow-ups ---------------------------------------------------------------------------

def _suite_runs(suite: Suite, root: Path, *, tasks=None, algos=None,
                variants=None) -> list[dict]:
    """The finished runs of the suite's points, optionally only of some tasks, algorithms
    and variants (a point without a variant is the task's first, as its run says)."""
    from harness import run as runner

    keys = {p.key: p for p in suite.points
            if (tasks is None or p.task in tasks) and (algos is None or p.algo in algos)}
    with runner.open_store(root) as store:
        found = runs_by_key(store)
    out = []
    for key in keys:
        finished = [r for r in found.get(key, []) if r["status"] == "finished"]
        if finished and (variants is None or finished[-1]["variant"] in variants):
            out.append(finished[-1])
    return out


def _follow_ups(suite: Suite, root: Path, pm, registry) -> None:
    from harness import run as runner
    from harness.run.protocols import DEFAULT_TRIALS, run_protocol

    logged = [{k: e.get(k) for k in ("action", "run_id", "protocol", "trials")}
              for e in _read_log(root) if e.get("action") == "eval"]
    for e in suite.evals:
        tasks = e.get("tasks")
        algos = e.get("algos")
        trials = e.get("trials", DEFAULT_TRIALS)
        for record in _suite_runs(suite, root, tasks=tasks, algos=algos,
                                  variants=e.get("variants")):
            done = {"action": "eval", "run_id": record["run_id"], "protocol": e["protocol"],
                    "trials": trials}
            if done in logged:
                continue
            _say(f"sweep {suite.name}: eval {record['run_id']} --protocol {e['protocol']}")
            try:
                result = run_protocol(record["run_id"], e["protocol"], trials=trials,
                                      seed=e.get("seed"), results=root, registry=registry,
                                      progress=False)
                if result.complete:
                    _log(root, {"suite": suite.name, **done})
            except (UsageError, ConfigError) as exc:
                _say(f"sweep {suite.name}: eval {record['run_id']} skipped: {exc}")
    for m in suite.matches:
        players = [r["run_id"] for r in _suite_runs(suite, root, tasks=[m["task"]],
                                                     algos=m.get("algos"))]
        players += _str_list("match", m.get("players", []), "players")
        games = m.get("games", 10)
        with runner.open_store(root) as store:
            played = store.matches(m["task"])
        for a, b in itertools.combinations(players, 2):
            had = sum({g["player_a"], g["player_b"]} == {a, b} for g in played)
            if had >= games:
                continue
            _say(f"sweep {suite.name}: match {a} vs {b}, {games - had} games")
            runner.match(a, b, games=games - had, seed=m.get("seed", 0) + had, task=m["task"],
                         results=root, registry=registry)
    if suite.report is not None:
        from harness.experiments.report import suite_claims, write_report

        out = root / suite.report.get("out", f"report/{suite.name}")
        with runner.open_store(root) as store:
            tasks = suite.report.get("tasks") or list(dict.fromkeys(
                [*(p.task for p in suite.points), *(m["task"] for m in suite.matches)]))
            claims = suite_claims(store, [suite]) if suite.claims else None
            write_report(store, registry, tasks, out, reps=suite.report.get("bootstrap", 2000),
                         claims=claims)
        _say(f"sweep {suite.name}: report in {out}")
