"""Where results go, and reading back what a run recorded.

Results layout, under the results directory (``--results`` > ``$HARNESS_RESULTS``
> ``./results``)::

    leaderboard.sqlite            every run, metric row and evaluation
    runs/<run_id>/config.json     everything resolved, defaults included
    runs/<run_id>/log.txt         the run's log, tracebacks included
    runs/<run_id>/metrics.jsonl   one JSON object per report: step + metrics
    runs/<run_id>/checkpoints/latest/   what Algorithm.save wrote last while training
    runs/<run_id>/checkpoints/previous/ the checkpoint before it (kept for a fall-back)
    runs/<run_id>/checkpoints/*/manifest.json   its files, sizes and sha256, once complete
    runs/<run_id>/final/          the trained policy
    runs/<run_id>/eval.json       the final evaluation, one summary per episode
    runs/<run_id>/lock            locked by the process writing the run, holds its pid

Every path of that layout is built here and nowhere else.
"""

from __future__ import annotations

import datetime
import fcntl
import hashlib
import json
import math
import os
import re
import secrets
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from harness.errors import UsageError

RESULTS_ENV = "HARNESS_RESULTS"
STORE_NAME = "leaderboard.sqlite"


def results_dir(path: str | os.PathLike | None = None) -> Path:
    """The results directory: ``path`` if given, else ``$HARNESS_RESULTS``, else ``./results``."""
    chosen = path if path else (os.environ.get(RESULTS_ENV) or "results")
    return Path(chosen).expanduser().resolve()


def store_path(results: str | os.PathLike | None = None) -> Path:
    return results_dir(results) / STORE_NAME


def check_writable(root: Path) -> None:
    """UsageError unless a run can be recorded under ``root``: a directory, or one that can
    be created, where files can be written. Checked before anything is written."""
    if root.exists() and not root.is_dir():
        raise UsageError(f"results directory {root} is a file, not a directory; "
                         "pass --results DIR with a directory")
    existing = root
    while not existing.exists():  # the directory that the missing ones would be made in
        existing = existing.parent
    if not existing.is_dir():
        raise UsageError(f"results directory {root} cannot be created: {existing} is a file")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as exc:
        where = "" if existing == root else f" (in {existing}, where it would be created)"
        raise UsageError(f"results directory {root} is not writable{where}: "
                         f"{exc.strerror or exc}") from None


def open_store(results: str | os.PathLike | None = None):
    """The results store of a results directory (created when missing); a UsageError when
    the file is not a results store (not SQLite, another schema, not readable)."""
    import sqlite3  # imported here: `harness list` needs no SQLite

    from leaderboard.store import SchemaVersionError, Store

    path = store_path(results)
    try:
        return Store(path)
    except SchemaVersionError as exc:  # it names the store already
        raise UsageError(str(exc)) from None
    except (sqlite3.Error, RuntimeError, OSError) as exc:
        raise UsageError(f"cannot use the results store {path}: {exc}") from None


def new_run_id(task: str, algo: str, backend: str, seed: int) -> str:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    # A PettingZoo task's name holds ':' (pettingzoo:MODULE:CALLABLE): not in a directory name.
    task = re.sub(r"[^A-Za-z0-9_.-]", "_", task)
    return f"{task}-{algo}-{backend}-s{seed}-{stamp}-{secrets.token_hex(2)}"



def run_dir_of(root: Path, run_id: str) -> Path:
    return root / "runs" / run_id


def lock_path(run_dir: str | os.PathLike) -> Path:
    """The file a run's writer holds locked while it runs (it holds the writer's pid)."""
    return Path(run_dir) / "lock"


def checkpoint_dir(run_dir: str | os.PathLike) -> Path:
    """Where ``Algorithm.save`` writes the checkpoint a run resumes from."""
    return Path(run_dir) / "checkpoints" / "latest"


def previous_checkpoint_dir(run_dir: str | os.PathLike) -> Path:
    """The checkpoint before ``latest``, which a resume falls back to when ``latest`` is
    incomplete or corrupted."""
    return Path(run_dir) / "checkpoints" / "previous"


def rejected_checkpoint_dir(run_dir: str | os.PathLike) -> Path:
    """Where a resume moves a ``latest`` that it could not use (kept for a look)."""
    return Path(run_dir) / "checkpoints" / "rejected"


MANIFEST = "manifest.json"
NO_MANIFEST = "it has no manifest"


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_manifest(checkpoint: Path) -> None:
    """Record every file of the (complete) checkpoint directory: its size and sha256."""
    files = {str(p.relative_to(checkpoint)): {"size": p.stat().st_size, "sha256": _sha256(p)}
             for p in sorted(checkpoint.rglob("*"))
             if p.is_file() and p.name != MANIFEST and not p.name.endswith(".tmp")}
    write_json(checkpoint / MANIFEST, {"files": files})


def verify_checkpoint(checkpoint: Path) -> str | None:
    """None when the checkpoint matches its manifest; else what is wrong, in words
    (:data:`NO_MANIFEST` when it has none: a save that may not have ended)."""
    manifest = checkpoint / MANIFEST
    if not manifest.exists():
        return NO_MANIFEST
    try:
        files = json.loads(manifest.read_text(encoding="utf-8"))["files"]
    except (ValueError, KeyError, TypeError, OSError) as exc:
        return f"its {MANIFEST} cannot be read ({exc})"
    for name, entry in files.items():
        path = checkpoint / name
        if not path.is_file():
            return f"{name} is missing"
        size = path.stat().st_size
        if size != entry["size"]:
            return f"{name} has {size} bytes, its manifest says {entry['size']}"
        if _sha256(path) != entry["sha256"]:
            return f"{name} does not match the sha256 of its manifest"
    return None


def final_dir(run_dir: str | os.PathLike) -> Path:
    """Where the trained policy of a finished run is saved."""
    return Path(run_dir) / "final"


def plain(value: Any) -> Any:
    """A JSON-safe copy: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def metrics_path(run_dir: str | os.PathLike) -> Path:
    """The run's training reports, one JSON object per line."""
    return Path(run_dir) / "metrics.jsonl"


def drop_metrics_after(run_dir: str | os.PathLike, step: int) -> int:
    """Keep the rows of the run's ``metrics.jsonl`` up to ``step``; returns how many went.

    A line that does not parse (the half-written last line of a killed process) goes too.
    """
    path = metrics_path(run_dir)
    if not path.exists():
        return 0
    kept, dropped = [], 0
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            keep = int(json.loads(line)["step"]) <= step
        except (ValueError, KeyError, TypeError):
            keep = False
        if keep:
            kept.append(line + "\n")
        else:
            dropped += 1
    if dropped:
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text("".join(kept), encoding="utf-8")
        tmp.replace(path)
    return dropped


def write_json(path: Path, data: Any) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(plain(data), indent=2, sort_keys=False) + "\n")
    tmp.replace(path)



@dataclass
class StoredRun:
    """A run as recorded: its store row, its directory and its ``config.json``."""

    record: dict
    run_dir: Path
    config: dict


def store_of_run(results: str | os.PathLike | None, run_id: str, *, note: str = "") -> Path:
    """The results directory that should hold run ``run_id``; a UsageError when it has no
    store (none is made for a run that is not there). ``note`` ends the sentence's
    parenthesis (what else the caller would accept)."""
    root = results_dir(results)
    if not store_path(root).exists():
        raise UsageError(f"no run {run_id!r} in {store_path(root)}: the file does not exist "
                         f"(pass --results DIR where the run was recorded{note})")
    return root


def load_run(store, run_id: str, root: Path, *, note: str = "") -> StoredRun:
    """The recorded run ``run_id``; a UsageError naming the latest runs when there is none
    (``note`` is added to that sentence, e.g. what else the caller would accept)."""
    try:
        record = store.get_run(run_id)
    except KeyError:
        known = [r["run_id"] for r in store.runs()][-5:]
        hint = f"; latest runs: {', '.join(known)}" if known else ""
        raise UsageError(f"no run {run_id!r} in {store_path(root)}{note}{hint}") from None
    run_dir = Path(record["run_dir"] or "")
    if not run_dir.is_dir():
        run_dir = run_dir_of(root, run_id)
    config_file = run_dir / "config.json"
    config = json.loads(config_file.read_text()) if config_file.exists() else record["config"]
    return StoredRun(record, run_dir, config)


# --- one writer a run, and runs whose writer is gone ---------------------------------------

@contextmanager
def one_writer(run_dir: Path, run_id: str) -> Iterator[None]:
    """Hold the run's lock file for as long as this process writes the run.

    ``flock`` ties the lock to this process's open file, so the kernel drops it
    when the process dies however it dies (kill -9 included): a lock left by a
    dead process is simply taken. A live holder is named by the pid it wrote.
    """
    path = lock_path(run_dir)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise UsageError(f"run {run_id!r} is being written by process {pid}, which is still "
                             f"alive (it holds {path}); wait for it to end, or stop it "
                             f"(kill -INT {pid}: it saves a checkpoint) and resume then") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        try:
            yield
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


CRASHED = "crashed: its process ended without recording how the run went"


def reap_crashed(store, root: Path) -> list[str]:
    """Record the runs that say ``running`` but whose process is gone as failed, crashed.

    A live writer holds its run's lock (:func:`one_writer`); the kernel drops it when
    the process dies, however it dies (kill -9, a native abort in an engine). A run
    whose lock can be taken is therefore not being written: it becomes ``failed`` with
    the error :data:`CRASHED` and the last lines of its log, and stays resumable with
    ``--resume``. A run without a lock file (none yet, or from before locks) is left
    as it is. Returns the run ids recorded.
    """
    reaped = []
    for record in store.runs(status="running"):
        run_dir = Path(record["run_dir"] or run_dir_of(root, record["run_id"]))
        path = lock_path(run_dir)
        if not path.exists():
            continue
        fd = os.open(path, os.O_RDWR)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue  # a live writer
            try:
                current = store.get_run(record["run_id"])
                if current["status"] != "running":
                    continue  # it ended between the two reads
                log = run_dir / "log.txt"
                tail = log.read_text(errors="replace").splitlines()[-3:] if log.exists() else []
                error = CRASHED + (f"; last log lines: {' | '.join(tail)}" if tail else "")
                store.set_status(record["run_id"], "failed", error=error,
                                 steps_done=current["steps_done"])
                reaped.append(record["run_id"])
            finally:
                fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)
    return reaped
