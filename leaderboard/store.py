"""The results store: one SQLite file holding runs, their training metrics,
evaluations and head-to-head matches.

:class:`Store` is the only thing here. It is written to by the runner while
training (several runs may share one file, each in its own process) and read
by :mod:`leaderboard.report`. Nothing here knows about tasks, algorithms or
how a leaderboard is ranked.

Concurrency: the file is opened in WAL mode with a 30 s busy timeout, and
every write is one short ``BEGIN IMMEDIATE`` transaction, so writers queue on
the lock instead of failing and no row is lost. A connection must not cross a
``fork``; open one :class:`Store` per process.

Non-finite numbers: a NaN or infinite metric, episode value or match score is
stored as SQL NULL (read back as ``nan``) rather than rejected, so one
diverged loss cannot crash a long training run, and the file never holds a
value that other SQLite readers would misread. Summaries skip such values.
"""

from __future__ import annotations

import json
import math
import numbers
import os
import random
import sqlite3
import time
import warnings
from pathlib import Path
from typing import Any, Callable, Iterable, TypeVar

import numpy as np

# The schema version a store records in ``PRAGMA user_version`` (and, for older code,
# in its ``schema_version`` table). Opening a store of an older version migrates it
# (:data:`_MIGRATIONS`); a newer one is refused before anything is written to it.
SCHEMA_VERSION = 2
RUN_STATUSES = ("running", "finished", "interrupted", "failed")
MATCH_WINNERS = ("a", "b", "draw")

_T = TypeVar("_T")

# busy_timeout already makes SQLite wait for the lock; these retries cover the
# few cases where SQLite reports "locked"/"busy" without consulting the busy
# handler (WAL recovery after a crash, a journal-mode switch by another opener).
_LOCK_RETRIES = 6
_LOCK_BACKOFF_S = 0.05

_SCHEMA = """
CREATE TABLE IF NOT EXISTS schema_version (
    version INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    run_id       TEXT PRIMARY KEY,
    task         TEXT NOT NULL,
    algo         TEXT NOT NULL,
    backend      TEXT NOT NULL,
    variant      TEXT NOT NULL,
    seed         INTEGER NOT NULL,
    status       TEXT NOT NULL
                 CHECK (status IN ('running', 'finished', 'interrupted', 'failed')),
    error        TEXT,
    config_json  TEXT NOT NULL,
    run_dir      TEXT,
    steps_budget INTEGER,
    steps_done   INTEGER NOT NULL DEFAULT 0,
    created_at   REAL NOT NULL,
    updated_at   REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS runs_task ON runs (task, status);
CREATE TABLE IF NOT EXISTS metrics (
    run_id TEXT NOT NULL REFERENCES runs (run_id) ON DELETE CASCADE,
    step   INTEGER NOT NULL,
    key    TEXT NOT NULL,
    value  REAL
);
CREATE INDEX IF NOT EXISTS metrics_run_key_step ON metrics (run_id, key, step);
CREATE TABLE IF NOT EXISTS evaluations (
    eval_id      INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id       TEXT NOT NULL REFERENCES runs (run_id) ON DELETE CASCADE,
    created_at   REAL NOT NULL,
    n_episodes   INTEGER NOT NULL,
    summary_json TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS evaluations_run ON evaluations (run_id, eval_id);
CREATE TABLE IF NOT EXISTS eval_episodes (
    eval_id INTEGER NOT NULL REFERENCES evaluations (eval_id) ON DELETE CASCADE,
    episode INTEGER NOT NULL,
    seed    INTEGER,
    key     TEXT NOT NULL,
    value   REAL
);
CREATE INDEX IF NOT EXISTS eval_episodes_eval ON eval_episodes (eval_id, episode);
CREATE TABLE IF NOT EXISTS matches (
    match_id   INTEGER PRIMARY KEY AUTOINCREMENT,
    task       TEXT NOT NULL,
    player_a   TEXT NOT NULL,
    player_b   TEXT NOT NULL,
    side_a     TEXT,
    winner     TEXT NOT NULL CHECK (winner IN ('a', 'b', 'draw')),
    score_a    REAL,
    score_b    REAL,
    length     INTEGER,
    seed       INTEGER,
    created_at REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS matches_task ON matches (task, match_id);
"""

# The statements that take a store from version N to N + 1, run after the tables of
# :data:`_SCHEMA` (those of version 1) are created where missing; a new file goes
# through them all. Version 0 is a store from before ``user_version`` was set; its
# tables are those of version 1, so nothing changes. Version 2 records under which
# evaluation protocol (``harness eval --protocol``) and setting (the task options
# it changed, as JSON) an evaluation was made (the evaluations before it are all
# of the standard protocol); that a run may be a stage of another (``parent_run``,
# ``stage``: ppo_gail's expert, say); and the demonstration files with their source.
_MIGRATIONS: dict[int, tuple[str, ...]] = {
    0: (),
    1: ("ALTER TABLE evaluations ADD COLUMN protocol TEXT NOT NULL DEFAULT 'standard'",
        "ALTER TABLE evaluations ADD COLUMN setting_json TEXT NOT NULL DEFAULT '{}'",
        "CREATE INDEX IF NOT EXISTS evaluations_protocol ON evaluations (run_id, protocol, "
        "eval_id)",
        "ALTER TABLE runs ADD COLUMN parent_run TEXT",
        "ALTER TABLE runs ADD COLUMN stage TEXT",
        """CREATE TABLE IF NOT EXISTS demos (
            demo_id     INTEGER PRIMARY KEY AUTOINCREMENT,
            path        TEXT NOT NULL,
            task        TEXT NOT NULL,
            variant     TEXT,
            backend     TEXT,
            source      TEXT NOT NULL,
            source_run  TEXT,
            episodes    INTEGER NOT NULL,
            agent_steps INTEGER NOT NULL,
            sha256      TEXT NOT NULL,
            created_at  REAL NOT NULL
        )""",
        "CREATE INDEX IF NOT EXISTS demos_task ON demos (task, demo_id)"),
}
STANDARD_PROTOCOL = "standard"
TRAINING_PROTOCOL = "training"
"""Evaluations of the current policy during training (``run.eval_every``); their setting is
``{"step": grid step, "agent_steps": steps done when it was made}``."""
"""The protocol of the evaluation a run makes when it finishes; the leaderboard ranks by it."""


class SchemaVersionError(RuntimeError):
    """The store was written by newer code (a schema version this code does not know)."""


_RUN_COLUMNS = ("run_id", "task", "algo", "backend", "variant", "seed", "status", "error",
                "config_json", "run_dir", "steps_budget", "steps_done", "created_at",
                "updated_at", "parent_run", "stage")
_DEMO_COLUMNS = ("demo_id", "path", "task", "variant", "backend", "source", "source_run",
                 "episodes", "agent_steps", "sha256", "created_at")
_MATCH_COLUMNS = ("match_id", "task", "player_a", "player_b", "side_a", "winner", "score_a",
                  "score_b", "length", "seed", "created_at")


def _is_locked(exc: sqlite3.OperationalError) -> bool:
    message = str(exc).lower()
    return "locked" in message or "busy" in message


def _retry_locked(fn: Callable[[], _T]) -> _T:
    """Call ``fn``, again with growing, jittered pauses while the file is locked."""
    for attempt in range(_LOCK_RETRIES):
        try:
            return fn()
        except sqlite3.OperationalError as exc:
            if not _is_locked(exc) or attempt == _LOCK_RETRIES - 1:
                raise
            # Jitter so that processes that collided once do not collide again.
            time.sleep(_LOCK_BACKOFF_S * 2 ** attempt * (0.5 + random.random()))
    raise AssertionError("unreachable")


_SKIP = object()


def _number(value: Any) -> float | None | object:
    """A value as stored: float, None for NaN/inf, or ``_SKIP`` if it is not a number."""
    if isinstance(value, (bool, np.bool_)):
        return float(bool(value))
    if isinstance(value, numbers.Real):
        value = float(value)
        return value if math.isfinite(value) else None
    return _SKIP


def _as_float(value: float | None) -> float:
    return math.nan if value is None else float(value)


class Store:
    """Runs, metrics, evaluations and matches in one SQLite file.

    ``Store(path)`` creates the file (and its parent directory) and the schema
    when they are missing, and leaves existing rows as they are.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = str(path)
        if self.path != ":memory:":
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self._pid = os.getpid()
        # isolation_level="IMMEDIATE": the implicit transaction that `with conn:`
        # commits starts with BEGIN IMMEDIATE, so a writer takes the write lock up
        # front (waiting via busy_timeout) instead of failing on a lock upgrade.
        self._conn: sqlite3.Connection | None = sqlite3.connect(
            self.path, timeout=30.0, isolation_level="IMMEDIATE")
        self._conn.row_factory = sqlite3.Row
        try:
            self._conn.execute("PRAGMA busy_timeout = 30000")
            self._conn.execute("PRAGMA foreign_keys = ON")
            # Before the journal mode (a write): a newer store is left exactly as it is.
            self._refuse_newer(_retry_locked(self._found_version))
            mode = _retry_locked(
                lambda: self.conn.execute("PRAGMA journal_mode = WAL").fetchone()[0])
            if mode.lower() != "wal" and self.path != ":memory:":
                # Some network file systems cannot do WAL; the busy timeout still
                # serialises writers, only more slowly, so this is not fatal.
                warnings.warn(f"results store {self.path}: journal mode is {mode!r}, not WAL; "
                              "concurrent writers will wait longer", RuntimeWarning,
                              stacklevel=2)
            _retry_locked(self._create_schema)
        except BaseException:
            self.close()
            raise

    def _found_version(self) -> int:
        """The schema version of the file as it is: ``PRAGMA user_version``, or for a store
        from before it was set (version 0), the ``schema_version`` row when there is one."""
        conn = self.conn
        version = conn.execute("PRAGMA user_version").fetchone()[0]
        has_table = conn.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND "
                                 "name = 'schema_version'").fetchone()
        if has_table:
            row = conn.execute("SELECT max(version) FROM schema_version").fetchone()
            if row[0] is not None and row[0] != version:
                # A store of version 0 says 1 in its table (today's schema); one of
                # another version in its table alone was not written by this code.
                if not (version == 0 and row[0] == 1):
                    version = max(version, row[0])
        return version

    def _refuse_newer(self, version: int) -> None:
        if version > SCHEMA_VERSION:
            raise SchemaVersionError(
                f"results store {self.path} has schema version {version}, newer than this "
                f"code's version {SCHEMA_VERSION}; upgrade the harness to use it (nothing "
                "was written to it)")

    def _create_schema(self) -> None:
        """Create the tables of a new file, or migrate an older store to
        :data:`SCHEMA_VERSION` (:data:`_MIGRATIONS`), in one transaction."""
        conn = self.conn
        # One transaction, so two processes opening a fresh file at once cannot
        # both insert the version row. (executescript would commit the open
        # transaction first, hence the statements one by one.)
        conn.execute("BEGIN IMMEDIATE")
        try:
            version = self._found_version()  # again, now that the file is ours
            self._refuse_newer(version)
            if version < SCHEMA_VERSION:
                for statement in _SCHEMA.split(";"):
                    if statement.strip():
                        conn.execute(statement)
                for step in range(version, SCHEMA_VERSION):
                    for statement in _MIGRATIONS.get(step, ()):
                        conn.execute(statement)
                conn.execute("DELETE FROM schema_version")
                conn.execute("INSERT INTO schema_version (version) VALUES (?)",
                             (SCHEMA_VERSION,))
                conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION:d}")
            conn.commit()
        except BaseException:
            conn.rollback()
            raise

    @property
    def conn(self) -> sqlite3.Connection:
        if self._conn is None:
            raise sqlite3.ProgrammingError(f"results store {self.path} is closed")
        if os.getpid() != self._pid:
            # SQLite's locks are per process; a connection used from a forked
            # child can corrupt the file, so refuse rather than try.
            raise RuntimeError(f"results store {self.path} was opened in process {self._pid}; "
                               "open a new Store in this process")
        return self._conn

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def _write(self, fn: Callable[[sqlite3.Connection], _T]) -> _T:
        """Run ``fn(conn)`` as one short transaction, retried while the file is locked."""
        conn = self.conn

        def attempt() -> _T:
            with conn:
                return fn(conn)

        return _retry_locked(attempt)

    def _read(self, sql: str, params: Iterable[Any] = ()) -> list[sqlite3.Row]:
        conn = self.conn
        return _retry_locked(lambda: conn.execute(sql, tuple(params)).fetchall())

    # --- runs -------------------------------------------------------------

    def create_run(self, run_id: str, *, task: str, algo: str, backend: str, variant: str,
                   seed: int, config: dict, run_dir: str | os.PathLike | None,
                   steps_budget: int | None, parent_run: str | None = None,
                   stage: str | None = None) -> None:
        """Record a new run with status ``running``; ``ValueError`` if ``run_id`` exists.

        A run that is a stage of another (the expert of a ``ppo_gail`` run, say) names that
        run in ``parent_run`` and its role in ``stage``.

        ``config`` is stored as JSON; values JSON cannot hold (paths, enums) are
        stored as their ``str``.
        """
        config_json = json.dumps(config, sort_keys=True, default=str)
        now = time.time()
        row = (run_id, task, algo, backend, variant, int(seed), "running", None, config_json,
               self._stored_path(run_dir),
               None if steps_budget is None else int(steps_budget), 0, now, now, parent_run, stage)

        def insert(conn: sqlite3.Connection) -> None:
            conn.execute(f"INSERT INTO runs ({', '.join(_RUN_COLUMNS)}) "
                         f"VALUES ({', '.join('?' * len(_RUN_COLUMNS))})", row)

        try:
            self._write(insert)
        except sqlite3.IntegrityError as exc:
            if "UNIQUE" in str(exc) or "PRIMARY KEY" in str(exc):
                raise ValueError(f"run {run_id!r} already exists in {self.path}") from None
            raise

    def set_status(self, run_id: str, status: str, *, error: str | None = None,
                   steps_done: int | None = None) -> None:
        """Change a run's status; ``error`` replaces the stored one (None clears it).

        ``steps_done`` is updated only when given.
        """
        if status not in RUN_STATUSES:
            raise ValueError(f"unknown run status {status!r}; valid: {', '.join(RUN_STATUSES)}")

        def update(conn: sqlite3.Connection) -> int:
            if steps_done is None:
                cur = conn.execute(
                    "UPDATE runs SET status = ?, error = ?, updated_at = ? WHERE run_id = ?",
                    (status, error, time.time(), run_id))
            else:
                cur = conn.execute(
                    "UPDATE runs SET status = ?, error = ?, steps_done = ?, updated_at = ? "
                    "WHERE run_id = ?", (status, error, int(steps_done), time.time(), run_id))
            return cur.rowcount

        if self._write(update) == 0:
            raise KeyError(f"unknown run {run_id!r}")

    def set_steps_done(self, run_id: str, steps_done: int) -> None:
        """Record a run's progress (its status and error stay as they are)."""
        def update(conn: sqlite3.Connection) -> int:
            return conn.execute("UPDATE runs SET steps_done = ?, updated_at = ? WHERE run_id = ?",
                                (int(steps_done), time.time(), run_id)).rowcount

        if self._write(update) == 0:
            raise KeyError(f"unknown run {run_id!r}")

    # --- paths ------------------------------------------------------------
    # Every path in the store is kept relative to the store's own directory (the results
    # directory), so a copied, moved or renamed results directory is self-contained: what
    # is read from it is under it. Readers get absolute paths of where the store is now.

    def _root(self) -> Path | None:
        return None if self.path == ":memory:" else Path(self.path).resolve().parent

    def _stored_path(self, path: str | os.PathLike | None) -> str | None:
        """``path`` as stored: relative to the results directory when it is under it
        (always, for what the harness writes), else absolute as given."""
        if path is None:
            return None
        root = self._root()
        absolute = Path(path).expanduser()
        absolute = absolute.resolve() if absolute.is_absolute() or root is None else \
            (root / absolute).resolve()
        if root is not None:
            try:
                return absolute.relative_to(root).as_posix()
            except ValueError:
                pass
        return str(absolute)

    def _read_path(self, stored: str | None, run_id: str | None = None) -> str | None:
        """A stored path made absolute against where the store is now. An absolute one
        from a store written before paths were relative: the run's directory under this
        results directory wins where it exists (a copied store must not reach back into
        the original)."""
        if stored is None:
            return None
        root = self._root()
        path = Path(stored)
        if not path.is_absolute():
            return str(root / path) if root is not None else stored
        if root is not None and run_id is not None:
            here = root / "runs" / run_id
            if here.is_dir():
                return str(here)
        if root is not None and not path.exists():
            # the same relative place under this directory (an old store, moved)
            for anchor in ("runs", "demos"):
                if anchor in path.parts:
                    candidate = root.joinpath(*path.parts[path.parts.index(anchor):])
                    if candidate.exists():
                        return str(candidate)
        return stored

    def _run_dict(self, row: sqlite3.Row) -> dict:
        run = dict(row)
        run["config"] = json.loads(run.pop("config_json"))
        run["run_dir"] = self._read_path(run["run_dir"], run["run_id"])
        return run

    def get_run(self, run_id: str) -> dict:
        rows = self._read(f"SELECT {', '.join(_RUN_COLUMNS)} FROM runs WHERE run_id = ?",
                          (run_id,))
        if not rows:
            raise KeyError(f"unknown run {run_id!r}")
        return self._run_dict(rows[0])

    def runs(self, task: str | None = None, status: str | None = None) -> list[dict]:
        """Runs in creation order, optionally only those of one task and/or status."""
        if status is not None and status not in RUN_STATUSES:
            raise ValueError(f"unknown run status {status!r}; valid: {', '.join(RUN_STATUSES)}")
        where, params = [], []
        if task is not None:
            where.append("task = ?")
            params.append(task)
        if status is not None:
            where.append("status = ?")
            params.append(status)
        sql = f"SELECT {', '.join(_RUN_COLUMNS)} FROM runs"
        if where:
            sql += " WHERE " + " AND ".join(where)
        return [self._run_dict(r) for r in self._read(sql + " ORDER BY created_at, rowid",
                                                        params)]

    def stages(self, parent_run: str) -> list[dict]:
        """The runs that are stages of run ``parent_run``, in creation order."""
        rows = self._read(f"SELECT {', '.join(_RUN_COLUMNS)} FROM runs WHERE parent_run = ? "
                          "ORDER BY created_at, rowid", (parent_run,))
        return [self._run_dict(r) for r in rows]

    # --- demonstrations ---------------------------------------------------

    def add_demos(self, *, path: str, task: str, variant: str | None, backend: str | None,
                  source: str, source_run: str | None, episodes: int, agent_steps: int,
                  sha256: str) -> int:
        """List a demonstration file written at ``path``; returns its ``demo_id``."""
        row = (self._stored_path(path), task, variant, backend, source, source_run, int(episodes),
               int(agent_steps), sha256, time.time())

        def insert(conn: sqlite3.Connection) -> int:
            return conn.execute(f"INSERT INTO demos ({', '.join(_DEMO_COLUMNS[1:])}) "
                                f"VALUES ({', '.join('?' * (len(_DEMO_COLUMNS) - 1))})",
                                row).lastrowid

        return self._write(insert)

    def demos(self, task: str | None = None) -> list[dict]:
        """Listed demonstration files in the order they were recorded, optionally of one task."""
        sql, params = f"SELECT {', '.join(_DEMO_COLUMNS)} FROM demos", ()
        if task is not None:
            sql, params = sql + " WHERE task = ?", (task,)
        return [{**dict(r), "path": self._read_path(r["path"])}
                for r in self._read(sql + " ORDER BY demo_id", params)]

    # --- training metrics -------------------------------------------------

    def _insert_metrics(self, run_id: str, rows: list[tuple[int, str, float | None]]) -> None:
        def insert(conn: sqlite3.Connection) -> None:
            conn.executemany("INSERT INTO metrics (run_id, step, key, value) VALUES (?, ?, ?, ?)",
                             [(run_id, step, key, value) for step, key, value in rows])

        try:
            self._write(insert)
        except sqlite3.IntegrityError as exc:
            if "FOREIGN KEY" in str(exc):
                raise KeyError(f"unknown run {run_id!r}") from None
            raise

    def add_metrics(self, run_id: str, step: int, values: dict[str, float]) -> None:
        """Record ``values`` at ``step``; non-numeric values are skipped, bools become 0/1."""
        self.add_metrics_many(run_id, [(step, key, value) for key, value in values.items()])

    def add_metrics_many(self, run_id: str, rows: list[tuple[int, str, float]]) -> None:
        """Record ``(step, key, value)`` rows in one transaction (same rules as ``add_metrics``)."""
        stored = []
        for step, key, value in rows:
            number = _number(value)
            if number is not _SKIP:
                stored.append((int(step), str(key), number))
        if stored:
            self._insert_metrics(run_id, stored)

    def drop_metrics_after(self, run_id: str, step: int) -> int:
        """Delete ``run_id``'s metric rows past ``step``; returns how many went. A run resumed
        from a checkpoint at ``step`` records those steps again."""
        def delete(conn: sqlite3.Connection) -> int:
            return conn.execute("DELETE FROM metrics WHERE run_id = ? AND step > ?",
                                (run_id, int(step))).rowcount

        return self._write(delete)

    def drop_evaluations_after(self, run_id: str, protocol: str, step: int) -> int:
        """Delete ``run_id``'s ``protocol`` evaluations whose setting's ``step`` is past
        ``step`` (evaluations during training, :data:`TRAINING_PROTOCOL`); returns how
        many went. A run resumed from a checkpoint at ``step`` makes them again."""
        rows = self._read("SELECT eval_id, setting_json FROM evaluations WHERE run_id = ? "
                          "AND protocol = ?", (run_id, str(protocol)))
        gone = [r["eval_id"] for r in rows
                if int(json.loads(r["setting_json"] or "{}").get("step", -1)) > int(step)]

        def delete(conn: sqlite3.Connection) -> int:
            for eval_id in gone:
                conn.execute("DELETE FROM eval_episodes WHERE eval_id = ?", (eval_id,))
                conn.execute("DELETE FROM evaluations WHERE eval_id = ?", (eval_id,))
            return len(gone)

        return self._write(delete) if gone else 0

    def metric_series(self, run_id: str, key: str) -> list[tuple[int, float]]:
        """``(step, value)`` of one metric, by step (then by insertion); NULL reads as nan."""
        rows = self._read("SELECT step, value FROM metrics WHERE run_id = ? AND key = ? "
                          "ORDER BY step, rowid", (run_id, key))
        return [(int(r["step"]), _as_float(r["value"])) for r in rows]

    def metric_keys(self, run_id: str) -> list[str]:
        rows = self._read("SELECT DISTINCT key FROM metrics WHERE run_id = ? ORDER BY key",
                          (run_id,))
        return [r["key"] for r in rows]

    # --- evaluations ------------------------------------------------------

    def add_evaluation(self, run_id: str, episodes: list[dict[str, float]],
                       seeds: list[int] | None = None, *, protocol: str = STANDARD_PROTOCOL,
                       setting: dict | None = None) -> int:
        """Record one evaluation of ``run_id``'s policy; returns its ``eval_id``.

        ``protocol`` names how it was made (``standard``: the run's own task options;
        else ``harness eval --protocol``'s name) and ``setting`` the task options that
        protocol changed (stored as JSON, ``{}`` for none).

        Each episode's numeric values are stored (non-numeric ones skipped,
        bools as 0/1, NaN/inf as NULL). The summary holds ``n`` (episodes) and,
        per key, ``mean`` and ``std`` (population) over the episodes where the
        value is finite, or None where it never is.
        """
        if not episodes:
            raise ValueError(f"evaluation of run {run_id!r} has no episodes")
        if seeds is not None and len(seeds) != len(episodes):
            raise ValueError(f"evaluation of run {run_id!r}: {len(seeds)} seeds for "
                             f"{len(episodes)} episodes")
        rows: list[tuple[int, int | None, str, float | None]] = []
        finite: dict[str, list[float]] = {}
        for i, episode in enumerate(episodes):
            seed = None if seeds is None else int(seeds[i])
            for key, value in episode.items():
                number = _number(value)
                if number is _SKIP:
                    continue
                rows.append((i, seed, str(key), number))
                finite.setdefault(str(key), [])
                if number is not None:
                    finite[str(key)].append(number)
        summary = {
            "n": len(episodes),
            "mean": {k: float(np.mean(v)) if v else None for k, v in sorted(finite.items())},
            "std": {k: float(np.std(v)) if v else None for k, v in sorted(finite.items())},
        }
        summary_json = json.dumps(summary, allow_nan=False)
        setting_json = json.dumps(setting or {}, sort_keys=True, default=str)

        def insert(conn: sqlite3.Connection) -> int:
            cur = conn.execute("INSERT INTO evaluations (run_id, created_at, n_episodes, "
                               "summary_json, protocol, setting_json) VALUES (?, ?, ?, ?, ?, ?)",
                               (run_id, time.time(), len(episodes), summary_json, str(protocol),
                                setting_json))
            eval_id = cur.lastrowid
            conn.executemany("INSERT INTO eval_episodes (eval_id, episode, seed, key, value) "
                             "VALUES (?, ?, ?, ?, ?)", [(eval_id, *r) for r in rows])
            return eval_id

        try:
            return self._write(insert)
        except sqlite3.IntegrityError as exc:
            if "FOREIGN KEY" in str(exc):
                raise KeyError(f"unknown run {run_id!r}") from None
            raise

    def _evaluations(self, run_id: str, latest_only: bool, protocol: str | None) -> list[dict]:
        sql = ("SELECT eval_id, created_at, n_episodes, summary_json, protocol, setting_json "
               "FROM evaluations WHERE run_id = ?")
        params: tuple = (run_id,)
        if protocol is not None:
            sql += " AND protocol = ?"
            params += (protocol,)
        sql += " ORDER BY eval_id"
        if latest_only:
            sql += " DESC LIMIT 1"
        out = []
        for ev in self._read(sql, params):
            n = int(ev["n_episodes"])
            # Built from n_episodes, so an episode with no numeric value still
            # appears (as an empty dict) and the list lines up with the seeds.
            episodes: list[dict[str, float]] = [{} for _ in range(n)]
            seeds: list[int | None] = [None] * n
            for r in self._read("SELECT episode, seed, key, value FROM eval_episodes "
                                "WHERE eval_id = ? ORDER BY episode, rowid", (ev["eval_id"],)):
                episodes[r["episode"]][r["key"]] = _as_float(r["value"])
                seeds[r["episode"]] = r["seed"]
            out.append({"eval_id": ev["eval_id"], "run_id": run_id,
                        "created_at": ev["created_at"], "n_episodes": n,
                        "summary": json.loads(ev["summary_json"]),
                        "episodes": episodes, "seeds": seeds, "protocol": ev["protocol"],
                        "setting": json.loads(ev["setting_json"])})
        return out

    def evaluations(self, run_id: str, protocol: str | None = None) -> list[dict]:
        """Evaluations of a run, oldest first, of every protocol or only ``protocol``:
        ``eval_id``, ``created_at``, ``n_episodes``, ``summary``, ``episodes`` (one dict
        of values each), ``seeds``, ``protocol`` and ``setting``."""
        return self._evaluations(run_id, latest_only=False, protocol=protocol)

    def latest_evaluation(self, run_id: str,
                          protocol: str | None = STANDARD_PROTOCOL) -> dict | None:
        """The run's newest evaluation of ``protocol`` (standard: the one the leaderboard
        ranks by; None: of any protocol), or None."""
        found = self._evaluations(run_id, latest_only=True, protocol=protocol)
        return found[0] if found else None

    # --- matches ----------------------------------------------------------

    def add_match(self, *, task: str, player_a: str, player_b: str, side_a: str | None,
                  winner: str, score_a: float, score_b: float, length: int,
                  seed: int | None) -> int:
        """Record one head-to-head game between two players; returns its ``match_id``.

        ``winner`` is ``'a'``, ``'b'`` or ``'draw'``; non-finite scores are stored as NULL.
        """
        if winner not in MATCH_WINNERS:
            raise ValueError(f"unknown match winner {winner!r}; valid: {', '.join(MATCH_WINNERS)}")
        scores = []
        for name, score in (("score_a", score_a), ("score_b", score_b)):
            number = _number(score)
            if number is _SKIP:
                raise TypeError(f"match {name} must be a number, not {score!r}")
            scores.append(number)
        row = (task, player_a, player_b, side_a, winner, *scores, int(length),
               None if seed is None else int(seed), time.time())

        def insert(conn: sqlite3.Connection) -> int:
            cur = conn.execute(f"INSERT INTO matches ({', '.join(_MATCH_COLUMNS[1:])}) "
                               f"VALUES ({', '.join('?' * (len(_MATCH_COLUMNS) - 1))})", row)
            return cur.lastrowid

        return self._write(insert)

    def matches(self, task: str | None = None) -> list[dict]:
        """Matches in the order they were recorded, optionally of one task only."""
        sql = f"SELECT {', '.join(_MATCH_COLUMNS)} FROM matches"
        params: tuple = ()
        if task is not None:
            sql += " WHERE task = ?"
            params = (task,)
        out = []
        for r in self._read(sql + " ORDER BY match_id", params):
            match = dict(r)
            match["score_a"] = _as_float(match["score_a"])
            match["score_b"] = _as_float(match["score_b"])
            out.append(match)
        return out

    # --- archives (harness.run.archive) ------------------------------------

    def export_run(self, run_id: str) -> dict:
        """What the store holds of one run, for an archive: ``record`` (as :meth:`get_run`
        gives it), ``metrics`` (``(step, key, value)`` in the order recorded), ``evaluations``
        (as :meth:`evaluations`) and ``matches`` (those it played, as :meth:`matches`)."""
        record = self.get_run(run_id)
        metrics = [(int(r["step"]), r["key"], _as_float(r["value"])) for r in self._read(
            "SELECT step, key, value FROM metrics WHERE run_id = ? ORDER BY rowid", (run_id,))]
        matches = []
        for r in self._read(f"SELECT {', '.join(_MATCH_COLUMNS)} FROM matches WHERE player_a = ? "
                            "OR player_b = ? ORDER BY match_id", (run_id, run_id)):
            match = dict(r)
            match["score_a"] = _as_float(match["score_a"])
            match["score_b"] = _as_float(match["score_b"])
            matches.append(match)
        return {"record": record, "metrics": metrics, "evaluations": self.evaluations(run_id),
                "matches": matches}

    def import_runs(self, runs: list[tuple[dict, str | os.PathLike | None]]) -> int:
        """Record runs as :meth:`export_run` gave them, each with the run directory it now has,
        in one transaction: the row as it was (status, steps, times, stage), its metric rows,
        evaluations and matches. A match already recorded (every column but its id equal: the
        other player's archive brought it) is not recorded twice. ``ValueError`` naming the run
        if one of the run ids exists (nothing is written then). Returns the matches added."""
        def number(value: Any) -> float | None | object:  # null in an archive: NaN, NULL here
            return None if value is None else _number(value)

        def insert(conn: sqlite3.Connection) -> int:
            added = 0
            for exported, run_dir in runs:
                r = exported["record"]
                row = {**{k: r.get(k) for k in _RUN_COLUMNS},
                       "config_json": json.dumps(r["config"], sort_keys=True, default=str),
                       "run_dir": self._stored_path(run_dir)}
                try:
                    conn.execute(f"INSERT INTO runs ({', '.join(_RUN_COLUMNS)}) VALUES "
                                 f"({', '.join('?' * len(_RUN_COLUMNS))})",
                                 [row[k] for k in _RUN_COLUMNS])
                except sqlite3.IntegrityError as exc:
                    if "UNIQUE" in str(exc) or "PRIMARY KEY" in str(exc):
                        raise ValueError(f"run {r['run_id']!r} already exists in {self.path}") \
                            from None
                    raise
                conn.executemany("INSERT INTO metrics (run_id, step, key, value) VALUES "
                                 "(?, ?, ?, ?)", [(r["run_id"], int(step), str(key), number(value))
                                                  for step, key, value in exported["metrics"]
                                                  if number(value) is not _SKIP])
                for ev in exported["evaluations"]:
                    eval_id = conn.execute(
                        "INSERT INTO evaluations (run_id, created_at, n_episodes, summary_json, "
                        "protocol, setting_json) VALUES (?, ?, ?, ?, ?, ?)",
                        (r["run_id"], ev["created_at"], int(ev["n_episodes"]),
                         json.dumps(ev["summary"], allow_nan=False), ev["protocol"],
                         json.dumps(ev["setting"], sort_keys=True, default=str))).lastrowid
                    seeds = ev.get("seeds") or [None] * len(ev["episodes"])
                    conn.executemany(
                        "INSERT INTO eval_episodes (eval_id, episode, seed, key, value) "
                        "VALUES (?, ?, ?, ?, ?)",
                        [(eval_id, i, seed, str(k), number(v))
                         for i, (episode, seed) in enumerate(zip(ev["episodes"], seeds))
                         for k, v in episode.items() if number(v) is not _SKIP])
                for m in exported["matches"]:
                    values = [m[k] for k in _MATCH_COLUMNS[1:]]
                    values[5:7] = [number(v) for v in values[5:7]]  # score_a, score_b: nan -> NULL
                    same = " AND ".join(f"{k} IS ?" for k in _MATCH_COLUMNS[1:])
                    if conn.execute(f"SELECT 1 FROM matches WHERE {same}", values).fetchone():
                        continue
                    conn.execute(f"INSERT INTO matches ({', '.join(_MATCH_COLUMNS[1:])}) "
                                 f"VALUES ({', '.join('?' * (len(_MATCH_COLUMNS) - 1))})", values)
                    added += 1
            return added

        return self._write(insert)
