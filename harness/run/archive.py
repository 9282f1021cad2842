"""Archives: one recorded run as a self-describing, checked folder that outlives its results
directory.

:func:`archive_run` writes it; :func:`load_archive` reads and verifies it without any
results directory (a leaderboard over reference archives reads it so);
:func:`import_archive` adds it to a results directory (its store rows and run directory,
as they were), and :func:`harness.run.lifecycle.resume_archive` imports an unfinished run
and continues it. Layout of format version :data:`FORMAT_VERSION`::

    ARCHIVE/
      manifest.json           format, format version, size and sha256 of every other file
      archive.json            run id, status, the command that reproduces the run, what
                              was left out and why (of a run imported from an archive:
                              that archive's too, :data:`EARLIER_LEFT_OUT`)
      provenance.json         what the run recorded of itself (harness version, times,
                              wall time, budget) and the code and machine that archived it
      store/run.json          the run's row in the results store (status, steps_done,
                              steps_budget, error, times, parent_run and stage, config)
      store/metrics.jsonl     its metric rows, one object per step, in the order recorded;
                              absent (version 2) where ``run/metrics.jsonl`` holds exactly
                              these rows in this order: a reader takes them from there
      store/evaluations.json  its evaluations (every protocol), episode by episode
      store/matches.json      the matches it played
      run/                    its run directory: config.json, metrics.jsonl, eval.json,
                              log.txt, final/, and for an unfinished run the checkpoint a
                              resume loads (checkpoints/latest and/or previous)
      stages/RUN_ID/          each stage run (a pipeline's expert, say): store/, run/,
                              stages/ as above

Text is JSON with an indent or JSON lines wherever it can be; binaries (a policy's
``model.zip``, a population's ``.npz``) are copied as the algorithm wrote them. A
``metrics.jsonl`` or ``individuals.jsonl`` over 1 MiB is gzipped (``metrics.jsonl.gz``,
deterministic: no name, no time; an import restores the plain file).
Left out: TensorBoard event files (``metrics.jsonl`` holds the curves), the lock, half-written
``*.tmp`` files, GIFs (``harness render`` makes them again), rejected checkpoints, and the
checkpoints of a finished run (``final/`` is its policy), and of a finished run the files its
algorithm declares only training reads (``Algorithm.training_only``: a self-play pool, a GAIL
discriminator, recorded demonstrations; known through the plugins' registry).

An archive of another format version, or one whose files do not match its manifest (a
changed byte, a missing file, an extra one), is refused with a UsageError naming the file.
What must not live here: anything particular to a task or an algorithm.
"""

from __future__ import annotations

import contextlib
import datetime
import fnmatch
import json
import os
import platform
import re
import secrets
import shlex
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import harness
from harness.errors import UsageError
from harness.run.results import (NO_MANIFEST, _sha256, check_writable, checkpoint_dir,
                                 load_run, one_writer, open_store, plain,
                                 previous_checkpoint_dir, reap_crashed, results_dir, run_dir_of,
                                 store_of_run, store_path, verify_checkpoint, write_json)

FORMAT = "harness-archive"
FORMAT_VERSION = 2
"""Version of the layout above, the one :func:`archive_run` writes. Version 2 differs from 1
only in leaving ``store/metrics.jsonl`` out where the run directory's ``metrics.jsonl`` holds
the same rows (they were the larger half of a 20 M-step run's archive)."""
READS = (1, 2)
"""The format versions :func:`load_archive` reads (a version-1 archive is read as written)."""
MANIFEST = "manifest.json"
DEFAULT_OUT = "archives"
"""Where ``harness archive RUN_ID`` writes without ``--out``: ``./archives/RUN_ID``."""
PACKAGES = ("numpy", "torch", "stable-baselines3", "gymnasium", "pettingzoo", "pymunk",
            "pybullet")
"""Versions recorded in the provenance (None where not installed)."""


COMPRESSED = ("metrics.jsonl", "individuals.jsonl")
"""Text files an archive gzips (``NAME.gz``) once they pass :data:`COMPRESS_OVER` bytes: a
20 M-step volleyball run's one row per episode is ~120 MB of JSON lines, ~10 % of that
gzipped. Everything else stays as it is, readable by a diff."""
COMPRESS_OVER = 1 << 20


def _compress_large(folder: Path) -> None:
    """Gzip (deterministically: no name, no time) each :data:`COMPRESSED` file under
    ``folder`` that is larger than :data:`COMPRESS_OVER`."""
    import gzip

    for path in sorted(folder.rglob("*")):
        if path.name in COMPRESSED and path.is_file() and path.stat().st_size > COMPRESS_OVER:
            target = path.with_name(path.name + ".gz")
            with open(path, "rb") as src, open(target, "wb") as raw, \
                    gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as dst:
                shutil.copyfileobj(src, dst, 1 << 20)
            path.unlink()


def _decompress(folder: Path) -> None:
    """Undo :func:`_compress_large` in a run directory imported from an archive."""
    import gzip

    for path in sorted(folder.rglob("*.gz")):
        if path.name[:-3] in COMPRESSED:
            with gzip.open(path, "rb") as src, open(path.with_name(path.name[:-3]), "wb") as dst:
                shutil.copyfileobj(src, dst, 1 << 20)
            path.unlink()


def _read_text(path: Path) -> str:
    """``path``, or its gzipped ``path.gz`` where the archive compressed it."""
    import gzip

    if path.exists():
        return path.read_text(encoding="utf-8")
    return gzip.decompress(path.with_name(path.name + ".gz").read_bytes()).decode("utf-8")


# --- what of a run directory goes in -------------------------------------------------------

EARLIER_LEFT_OUT = "archive_left_out.json"
"""Written into a run directory by :func:`import_archive`: what the archive it came from had
left out, and why; an archive made of the run again lists those (they are not in the run
directory either) instead of holding the file."""


def _left_out(rel: Path) -> str | None:
    """Why a file of a run directory stays out of every archive (None: it goes in)."""
    if rel.parts[0] == "tensorboard":
        return "TensorBoard event files: metrics.jsonl holds the curves"
    if rel.as_posix() == "lock":
        return "the writer's lock"
    if rel.name.endswith(".tmp") or ".tmp." in rel.name:
        return "half-written"
    if rel.suffix == ".gif":
        return "a rendering: harness render / harness eval --render make it again"
    if rel.parts[:2] == ("checkpoints", "rejected"):
        return "a checkpoint that a resume could not use"
    return None


def _checkpoints_left_out(run_dir: Path, status: str) -> dict[str, str]:
    """The checkpoint directories (relative to ``run_dir``) that stay out, and why: all of a
    finished run's; of an unfinished one, all but what a resume would load: ``latest`` when
    it matches its manifest, else ``previous`` too (a ``latest`` without a manifest may be cut
    short, the resume falls back), ``previous`` alone when ``latest`` is corrupted."""
    latest, previous = checkpoint_dir(run_dir), previous_checkpoint_dir(run_dir)
    names = {d.name for d in (latest, previous) if d.is_dir()}
    if status == "finished":
        return {f"checkpoints/{n}": "the run is finished: final/ is its policy" for n in names}
    out = {}
    if latest.is_dir():
        problem = verify_checkpoint(latest)
        if problem is None and previous.is_dir():
            out["checkpoints/previous"] = "checkpoints/latest matches its manifest"
        elif problem not in (None, NO_MANIFEST):
            out["checkpoints/latest"] = f"corrupted: {problem}"
    return out


def _finished_left_out(rel: Path, status: str, training_only: dict[str, str]) -> str | None:
    """Why a file of a finished run stays out (None: it goes in): what its algorithm declares
    only training reads (:attr:`harness.api.Algorithm.training_only`, glob patterns relative to
    the run directory: a self-play pool, a discriminator, demonstrations recorded from experts:
    hil's at 3 M agent-steps were 170 MB). A finished run is never trained on again; an
    unfinished one keeps them to resume."""
    if status != "finished":
        return None
    path = rel.as_posix()
    return next((f"only training reads it: {why}" for pattern, why in training_only.items()
                 if fnmatch.fnmatchcase(path, pattern)), None)


def training_only_of(config: dict, registry) -> dict[str, str]:
    """The ``training_only`` files of the algorithm a run's ``config.json`` names; none without
    ``registry`` or for an algorithm it does not hold (the archive then keeps everything)."""
    if registry is None:
        return {}
    cls = registry.algorithms.get(config.get("algo"))
    return dict(getattr(cls, "training_only", {}) or {})


_EARLIER = "left out of the archive it was imported from: "


def _run_files(run_dir: Path, status: str, training_only: dict[str, str] | None = None
               ) -> tuple[list[Path], dict[str, str]]:
    """(files of ``run_dir`` that go in, relative; what stays out -> why, by file or folder);
    ``training_only``: the run's algorithm's (:func:`training_only_of`)."""
    skipped_dirs = _checkpoints_left_out(run_dir, status)
    kept, left = [], {}
    for path in sorted(run_dir.rglob("*")):
        if not path.is_file():
            continue
        rel = path.relative_to(run_dir)
        if rel.as_posix() == EARLIER_LEFT_OUT:
            continue
        folder = next((d for d in skipped_dirs if rel.as_posix().startswith(d + "/")), None)
        why = skipped_dirs[folder] if folder else (
            _left_out(rel) or _finished_left_out(rel, status, training_only or {}))
        if why is None:
            kept.append(rel)
        else:
            key = folder or ("tensorboard/" if rel.parts[0] == "tensorboard" else rel.as_posix())
            left[key] = why
    earlier = run_dir / EARLIER_LEFT_OUT
    if earlier.is_file():
        for key, why in json.loads(earlier.read_text(encoding="utf-8")).items():
            if key not in left and not (run_dir / key).exists():
                left[key] = why if why.startswith(_EARLIER) else f"{_EARLIER}{why}"
    return kept, dict(sorted(left.items()))


# --- writing -------------------------------------------------------------------------------

def _dump(path: Path, data) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, data)


def _rows_of_jsonl(text: str) -> list[tuple[int, str, float]]:
    """The ``(step, key, value)`` rows of a ``metrics.jsonl`` in the order written, as the
    store exports them (floats; NaN where the file has null)."""
    rows = []
    for line in text.splitlines():
        row = json.loads(line)
        step = int(row.pop("step"))
        rows += [(step, key, float("nan") if value is None else float(value))
                 for key, value in row.items()]
    return rows


def _same_rows(a: list[tuple[int, str, float]], b: list[tuple[int, str, float]]) -> bool:
    """Whether two lists of metric rows are equal, NaN equal to NaN."""
    def key(rows):
        return [(s, k, None if v != v else v) for s, k, v in rows]
    return len(a) == len(b) and key(a) == key(b)


def _jsonl_by_step(rows: list[tuple[int, str, float]]) -> str:
    """Metric rows as ``metrics.jsonl`` writes them, one object per step; a key met again at
    the same step starts a new line, so the rows read back in the order recorded."""
    lines: list[dict] = []
    for step, key, value in rows:
        if not lines or lines[-1]["step"] != step or key in lines[-1]:
            lines.append({"step": step})
        lines[-1][key] = value
    return "".join(json.dumps(plain(line)) + "\n" for line in lines)


def _write_run(store, run_id: str, root: Path, dest: Path, registry=None) -> dict:
    """One run's folder (store/, run/, stages/) into ``dest``; returns its summary for
    ``archive.json`` (run id, status, stage, what was left out, its stages'). ``registry``:
    the plugins, for what each run's algorithm declares only training reads."""
    exported = store.export_run(run_id)
    stored = load_run(store, run_id, root)
    if not stored.run_dir.is_dir():
        raise UsageError(f"run {run_id!r} has no directory any more ({stored.run_dir}); "
                         "there is nothing to archive")
    record = {k: v for k, v in exported["record"].items() if k != "run_dir"}
    _dump(dest / "store" / "run.json", record)
    run_metrics = stored.run_dir / "metrics.jsonl"
    if not (run_metrics.is_file() and _same_rows(
            _rows_of_jsonl(run_metrics.read_text(encoding="utf-8")), exported["metrics"])):
        (dest / "store" / "metrics.jsonl").write_text(_jsonl_by_step(exported["metrics"]),
                                                      encoding="utf-8")
    _dump(dest / "store" / "evaluations.json",
          [{k: v for k, v in ev.items() if k not in ("eval_id", "run_id")}
           for ev in exported["evaluations"]])
    _dump(dest / "store" / "matches.json",
          [{k: v for k, v in m.items() if k != "match_id"} for m in exported["matches"]])
    kept, left = _run_files(stored.run_dir, record["status"],
                            training_only_of(stored.config, registry))
    for rel in kept:
        target = dest / "run" / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(stored.run_dir / rel, target)
    _compress_large(dest / "store")
    _compress_large(dest / "run")
    stages = [_write_run(store, child["run_id"], root, dest / "stages" / child["run_id"],
                         registry)
              for child in store.stages(run_id)]
    return {"run_id": run_id, "status": record["status"], "stage": record.get("stage"),
            "left_out": left, "stages": stages}


def _runs_of(store, run_id: str) -> Iterator[str]:
    yield run_id
    for child in store.stages(run_id):
        yield from _runs_of(store, child["run_id"])


def archive_run(run_id: str, *, out: str | os.PathLike | None = None,
                results: str | os.PathLike | None = None, registry=None) -> Path:
    """Write run ``run_id`` (and its stage runs) as an archive folder at ``out`` (default
    ``./archives/RUN_ID``); returns its path. ``registry`` (the plugins) lets the command in
    ``archive.json`` be checked to reproduce the run's config, and a finished run's archive
    leave out what its algorithm declares only training reads; without it, the command is
    unchecked and every such file kept.

    UsageError when there is no such run, ``out`` exists, or the run is being written by a
    live process. The folder appears whole or not at all (written beside it, then renamed).
    """
    root = store_of_run(results, run_id)
    target = Path(out) if out else Path(DEFAULT_OUT) / run_id
    target = target.expanduser().resolve()
    if target.exists():
        raise UsageError(f"{target} exists already; pass another --out DIR, or remove it")
    check_writable(target.parent)
    with open_store(root) as store:
        reap_crashed(store, root)
        load_run(store, run_id, root)  # no such run: named, with the latest ones
        partial = target.parent / f".{target.name}.partial-{secrets.token_hex(3)}"
        partial.mkdir(parents=True)
        try:
            # Every run of the archive stays still while it is copied: its writer's lock.
            with contextlib.ExitStack() as locks:
                for rid in _runs_of(store, run_id):
                    locks.enter_context(one_writer(load_run(store, rid, root).run_dir, rid))
                summary = _write_run(store, run_id, root, partial, registry)
                stored = load_run(store, run_id, root)
            argv, checked = reproduce_command(stored.config, registry)
            status = summary["status"]
            _dump(partial / "archive.json", {
                "format": FORMAT, "format_version": FORMAT_VERSION, "run_id": run_id,
                "status": status,
                "archived_at": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
                "command": shlex.join(argv), "argv": argv, "command_checked": checked,
                "resume": None if status == "finished" else "harness run --resume ARCHIVE",
                "runs": summary})
            _dump(partial / "provenance.json", provenance(stored.record, stored.config,
                                                          stored.run_dir))
            write_archive_manifest(partial)
            partial.rename(target)
        except BaseException:
            shutil.rmtree(partial, ignore_errors=True)
            raise
    return target


def upgrade_archive(path: str | os.PathLike) -> bool:
    """Rewrite the version-1 archive folder ``path`` as version 2, in place, once it verifies:
    each run's ``store/metrics.jsonl`` goes where its run directory's ``metrics.jsonl`` holds
    the same rows; every other byte stays. Returns whether anything changed (False for an
    archive of version 2 already)."""
    path = Path(path).expanduser().resolve()
    manifest = verify_archive(path)
    if manifest["format_version"] == FORMAT_VERSION:
        return False
    info = _read_json(path / "archive.json", path)
    folders = [path, *sorted(p.parent for p in path.glob("**/stages/*/store"))]
    for folder in folders:
        store_metrics = folder / "store" / "metrics.jsonl"
        stored = next((p for p in (store_metrics, store_metrics.with_name("metrics.jsonl.gz"))
                       if p.exists()), None)
        run_metrics = folder / "run" / "metrics.jsonl"
        if stored is None or not (run_metrics.exists()
                                  or run_metrics.with_name("metrics.jsonl.gz").exists()):
            continue
        if _same_rows(_rows_of_jsonl(_read_text(run_metrics)),
                      _rows_of_jsonl(_read_text(store_metrics))):
            stored.unlink()
    _dump(path / "archive.json", {**info, "format_version": FORMAT_VERSION})
    write_archive_manifest(path)
    return True


def prune_archive(path: str | os.PathLike, registry) -> list[str]:
    """Remove from the archive folder ``path``, in place once it verifies, the files of its
    finished runs (stage runs included) that their algorithms declare only training reads
    (:func:`training_only_of`), as :func:`archive_run` leaves them out now: for archives
    written before a declaration. Each removal is added to its run's ``left_out`` in
    ``archive.json``. Returns the removed paths (relative to ``path``), [] when none."""
    path = Path(path).expanduser().resolve()
    verify_archive(path)
    info = _read_json(path / "archive.json", path)
    removed: list[str] = []

    def prune(folder: Path, summary: dict) -> None:
        run_dir = folder / "run"
        config = _read_json(run_dir / "config.json", path) if (run_dir / "config.json").is_file() \
            else {}
        patterns = training_only_of(config, registry)
        for file in sorted(p for p in run_dir.rglob("*") if p.is_file()):
            rel = file.relative_to(run_dir)
            why = _finished_left_out(rel, summary.get("status"), patterns)
            if why is not None:
                file.unlink()
                summary.setdefault("left_out", {})[rel.as_posix()] = why
                removed.append(file.relative_to(path).as_posix())
        if summary.get("left_out"):
            summary["left_out"] = dict(sorted(summary["left_out"].items()))
        for child in summary.get("stages", []):
            prune(folder / "stages" / child["run_id"], child)

    prune(path, info["runs"])
    if removed:
        _dump(path / "archive.json", info)
        write_archive_manifest(path)
    return removed


def write_archive_manifest(folder: Path) -> None:
    """``manifest.json``: the format, its version and every other file's size and sha256."""
    files = {p.relative_to(folder).as_posix(): {"size": p.stat().st_size, "sha256": _sha256(p)}
             for p in sorted(folder.rglob("*")) if p.is_file() and p != folder / MANIFEST}
    _dump(folder / MANIFEST, {"format": FORMAT, "format_version": FORMAT_VERSION,
                              "files": files})


# --- the command that reproduces a run -----------------------------------------------------

def _flag_value(value) -> str:
    """A config value as ``--set`` reads it back (harness.config.coerce)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "none"
    if isinstance(value, (list, tuple)):
        return ",".join(_flag_value(v) for v in value)
    if isinstance(value, float):
        return repr(value)
    return str(value)


def reproduce_command(config: dict, registry=None) -> tuple[list[str], bool | None]:
    """``harness run --task ... --algo ... --set ...`` that rebuilds ``config`` (a run's
    ``config.json``), and whether that was checked: with ``registry``, only the options that
    differ from today's defaults when that gives the same config, else every option (False
    when even that does not: a value ``--set`` cannot spell); without one, every option,
    unchecked (None)."""
    from harness.run.spec import RunSpec, resolve

    head = ["harness", "run", "--task", config["task"], "--algo", config["algo"],
            "--backend", config["backend"], "--variant", config["variant"],
            "--seed", str(config["seed"]), "--steps", str(config["steps"])]
    names = {k: config[k] for k in ("task", "algo", "backend", "variant", "seed", "steps")}
    wanted = plain(config["sections"])
    every = [f"{s}.{k}={_flag_value(v)}" for s, kv in wanted.items() for k, v in kv.items()]

    def argv(sets: list[str]) -> list[str]:
        return head + [a for s in sets for a in ("--set", s)]

    if registry is None:
        return argv(every), None

    def sections(sets: list[str]) -> dict | None:
        try:
            spec = RunSpec.from_sources(sets=sets, **names)
            return plain(resolve(spec, registry).to_config()["sections"])
        except Exception:  # a task no plugin registers now, a value --set cannot spell
            return None

    def known(got: dict | None) -> dict | None:
        """``got`` on the options ``wanted`` has: an option added since the run was made
        did not exist for it (the run went as its default goes)."""
        if got is None:
            return None
        return {s: {k: v for k, v in got.get(s, {}).items() if k in kv}
                for s, kv in wanted.items()}

    defaults = sections([]) or {}
    changed = [f"{s}.{k}={_flag_value(v)}" for s, kv in wanted.items() for k, v in kv.items()
               if defaults.get(s, {}).get(k, object()) != v]
    for sets in (changed, every):
        if known(sections(sets)) == wanted:
            return argv(sets), True
    return argv(every), False


# --- provenance ----------------------------------------------------------------------------

def _git(*args: str) -> str | None:
    repo = Path(harness.__file__).resolve().parent.parent
    try:
        done = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True,
                              timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(package: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


_LOG_TIME = re.compile(r"^(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) ")


def wall_time(log: str, run_id: str) -> float | None:
    """Seconds the run's processes ran, from its ``log.txt``: each process's first to last
    line (a run starts with ``run ID:``, a resume with ``resuming ID``), summed, so the
    time between an interruption and its resume does not count. None without a log."""
    spans: list[list[datetime.datetime]] = []
    for line in log.splitlines():
        found = _LOG_TIME.match(line)
        if not found:
            continue
        when = datetime.datetime.strptime(found.group(1), "%Y-%m-%d %H:%M:%S,%f")
        message = line[found.end():].split(" ", 1)[-1]
        if not spans or message.startswith((f"run {run_id}:", f"resuming {run_id} ")):
            spans.append([when, when])
        spans[-1][1] = when
    return round(sum((b - a).total_seconds() for a, b in spans), 3) if spans else None


def machine() -> dict:
    """This machine and the software versions here (for a provenance)."""
    return {"python": platform.python_version(), "harness_version": harness.__version__,
            "packages": {p: _version(p) for p in PACKAGES},
            "cpu": _cpu_model(), "cores": os.cpu_count(), "platform": platform.platform(),
            "arch": platform.machine()}


def provenance(record: dict, config: dict, run_dir: Path) -> dict:
    """``provenance.json``: ``run``, what the run recorded of itself (the harness version in
    its config, when it was created and last updated, its wall time from its log, budget and
    progress); ``archived_with``, the code (git commit, whether the checkout had uncommitted
    changes) and machine that wrote the archive. A run does not record the commit or
    machine it trained on; they are the archiving one's, which is not always the same."""
    log = run_dir / "log.txt"

    def when(t: float | None) -> str | None:
        if t is None:
            return None
        return datetime.datetime.fromtimestamp(t).astimezone().isoformat(timespec="seconds")

    status = _git("status", "--porcelain", "--untracked-files=no")
    return {
        "run": {"harness_version": config.get("harness_version"),
                "created_at": when(record.get("created_at")),
                "updated_at": when(record.get("updated_at")),
                "wall_time_s": wall_time(log.read_text(errors="replace"), record["run_id"])
                if log.exists() else None,
                "steps_budget": record.get("steps_budget"),
                "steps_done": record.get("steps_done"), "status": record.get("status")},
        "archived_with": {"git_commit": _git("rev-parse", "HEAD"),
                          "git_uncommitted_changes": None if status is None else bool(status),
                          **machine()},
    }


# --- reading -------------------------------------------------------------------------------

@dataclass
class ArchivedRun:
    """One run of an archive, as recorded: its store rows and its folder."""

    folder: Path
    record: dict
    """The run's store row: status, steps_done, steps_budget, error, created_at, updated_at,
    parent_run, stage, config (no run_dir: it is ``run_dir`` below once read)."""
    metrics_file: Path
    """Where its metric rows are (``.gz`` beside it where compressed): read on first use of
    :attr:`metrics` (a 20 M-step volleyball run holds 3 M rows; a leaderboard needs none)."""
    evaluations: list[dict]
    matches: list[dict]
    stages: list[ArchivedRun] = field(default_factory=list)
    _metrics: list | None = field(default=None, repr=False, compare=False)

    @property
    def metrics(self) -> list[tuple[int, str, float | None]]:
        """The ``(step, key, value)`` rows of its curves, in the order recorded."""
        if self._metrics is None:
            try:
                self._metrics = _rows_of_jsonl(_read_text(self.metrics_file))
            except (OSError, ValueError, KeyError, TypeError) as exc:
                _refuse(self.folder, f"its metric rows cannot be read "
                                     f"({type(exc).__name__}: {exc})")
        return self._metrics

    @property
    def run_id(self) -> str:
        return self.record["run_id"]

    @property
    def status(self) -> str:
        return self.record["status"]

    @property
    def run_dir(self) -> Path:
        """The archived run directory (config.json, final/, ...), read in place."""
        return self.folder / "run"

    @property
    def config(self) -> dict:
        path = self.run_dir / "config.json"
        return json.loads(path.read_text()) if path.exists() else self.record["config"]

    def runs(self) -> Iterator[ArchivedRun]:
        """This run, then its stage runs (depth first)."""
        yield self
        for stage in self.stages:
            yield from stage.runs()

    def exported(self, *, curves: bool = True) -> dict:
        """As :meth:`leaderboard.store.Store.export_run` gives it (for ``import_runs``);
        without its metric rows where ``curves`` is False."""
        return {"record": self.record, "metrics": self.metrics if curves else [],
                "evaluations": self.evaluations, "matches": self.matches}


@dataclass
class Archive:
    """A verified archive (:func:`load_archive`)."""

    path: Path
    info: dict
    """``archive.json``."""
    provenance: dict
    run: ArchivedRun

    @property
    def run_id(self) -> str:
        return self.run.run_id

    def runs(self) -> list[ArchivedRun]:
        return list(self.run.runs())

    def add_to_store(self, store, run_dirs: dict[str, Path] | None = None) -> int:
        """Record the archive's runs in ``store`` (one transaction), each with its directory
        in ``run_dirs`` or, by default, read in place in the archive (a leaderboard of
        reference archives over an in-memory store, say). Returns the matches added."""
        run_dirs = run_dirs or {}
        return store.import_runs([(r.exported(), run_dirs.get(r.run_id, r.run_dir))
                                  for r in self.runs()])


def _refuse(path: Path, why: str):
    raise UsageError(f"archive {path} is refused: {why}")


def _read_json(path: Path, folder: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        _refuse(folder, f"{path.relative_to(folder)} cannot be read ({exc})")


def verify_archive(path: Path) -> dict:
    """The manifest of the archive folder ``path`` once every file matches it; a UsageError
    naming the file otherwise (changed, cut short, missing, or not in the manifest), or
    naming the version when the archive is of another format version."""
    if not path.is_dir():
        raise UsageError(f"no archive at {path}: it is not a directory")
    if not (path / MANIFEST).is_file():
        raise UsageError(f"{path} is not a harness archive: it has no {MANIFEST}")
    manifest = _read_json(path / MANIFEST, path)
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        _refuse(path, f"its {MANIFEST} is not that of a {FORMAT}")
    version = manifest.get("format_version")
    if version not in READS:
        _refuse(path, f"it is of archive format version {version}, and this harness "
                      f"({harness.__version__}) reads versions "
                      f"{', '.join(map(str, READS))} only")
    files = manifest.get("files")
    if not isinstance(files, dict):
        _refuse(path, f"its {MANIFEST} lists no files")
    for name, entry in files.items():
        file = path / name
        if Path(name).is_absolute() or ".." in Path(name).parts:
            _refuse(path, f"its {MANIFEST} names {name}, outside the archive")
        if not isinstance(entry, dict) or not {"size", "sha256"} <= set(entry):
            _refuse(path, f"its {MANIFEST} gives no size and sha256 for {name}")
        if not file.is_file():
            _refuse(path, f"{name} is missing")
        size = file.stat().st_size
        if size != entry["size"]:
            _refuse(path, f"{name} has {size} bytes, its manifest says {entry['size']}")
        if _sha256(file) != entry["sha256"]:
            _refuse(path, f"{name} does not match its sha256 in {MANIFEST} (changed)")
    for file in sorted(path.rglob("*")):
        name = file.relative_to(path).as_posix()
        if file.is_file() and name != MANIFEST and name not in files:
            _refuse(path, f"{name} is not in its manifest (added after the archive was written)")
    return manifest


def _read_run(folder: Path, path: Path) -> ArchivedRun:
    store_metrics = folder / "store" / "metrics.jsonl"
    there = store_metrics.exists() or store_metrics.with_name("metrics.jsonl.gz").exists()
    metrics = store_metrics if there else folder / "run" / "metrics.jsonl"
    evaluations = _read_json(folder / "store" / "evaluations.json", path)
    for ev in evaluations:  # null in JSON: a value that was not finite
        ev["episodes"] = [{k: float("nan") if v is None else v for k, v in e.items()}
                          for e in ev["episodes"]]
    matches = _read_json(folder / "store" / "matches.json", path)
    for m in matches:
        for key in ("score_a", "score_b"):
            m[key] = float("nan") if m[key] is None else m[key]
    stages = sorted((folder / "stages").iterdir()) if (folder / "stages").is_dir() else []
    return ArchivedRun(folder=folder, record=_read_json(folder / "store" / "run.json", path),
                       metrics_file=metrics,
                       evaluations=evaluations, matches=matches,
                       stages=[_read_run(d, path) for d in stages])


def load_archive(path: str | os.PathLike) -> Archive:
    """Read the archive folder ``path`` once :func:`verify_archive` has passed it; no
    results directory is needed."""
    path = Path(path).expanduser().resolve()
    verify_archive(path)
    info = _read_json(path / "archive.json", path)
    manifest_version = json.loads((path / MANIFEST).read_text())["format_version"]
    if info.get("format_version") != manifest_version:
        _refuse(path, f"its archive.json says format version {info.get('format_version')}, "
                      f"its manifest {manifest_version}")
    try:
        run = _read_run(path, path)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        _refuse(path, f"its run cannot be read ({type(exc).__name__}: {exc})")
    return Archive(path=path, info=info,
                   provenance=_read_json(path / "provenance.json", path), run=run)


# --- importing and resuming ----------------------------------------------------------------

SAME_RUN = ("task", "algo", "backend", "variant", "seed", "status", "error", "config",
            "steps_budget", "steps_done", "created_at", "parent_run", "stage")
"""What a run already in a store must share with the archived one to be the same run (its
directory and last update aside): an import of it changes nothing."""


@dataclass
class Imported:
    archive: Archive
    root: Path
    added: list[str]
    """Run ids recorded by the import; empty when the store held them all already."""


def import_archive(path: str | os.PathLike | Archive,
                   results: str | os.PathLike | None = None) -> Imported:
    """Add the archive's runs to the results directory ``results`` (its store is created
    when missing): each run's row, metric rows, evaluations and matches, and its directory as
    ``runs/RUN_ID``. A run the store holds already is fine when it is the same run (every
    :data:`SAME_RUN` field equal: nothing is written for it); any other run of that id is a
    UsageError, as is a ``runs/RUN_ID`` the store does not know. Nothing is written then.
    ``path`` may be an :class:`Archive` already loaded."""
    archive = path if isinstance(path, Archive) else load_archive(path)
    root = results_dir(results)
    check_writable(root)
    with open_store(root) as store:
        missing = []
        for run in archive.runs():
            try:
                there = store.get_run(run.run_id)
            except KeyError:
                if run_dir_of(root, run.run_id).exists():
                    raise UsageError(f"{run_dir_of(root, run.run_id)} exists, but "
                                     f"{store_path(root)} records no run {run.run_id!r}; move "
                                     "it away, or import into another --results DIR") from None
                missing.append(run)
                continue
            differ = [k for k in SAME_RUN if plain(there.get(k)) != plain(run.record.get(k))]
            if differ:
                raise UsageError(
                    f"{store_path(root)} holds run {run.run_id!r} already, and not as archived "
                    f"(its {', '.join(differ)} differ); import into another --results DIR, or "
                    f"continue the run there with `harness run --resume {run.run_id}`")
        left_out = _left_out_by_run(archive.info.get("runs") or {})
        copied = []
        try:
            for run in missing:
                target = run_dir_of(root, run.run_id)
                partial = target.parent / f".{target.name}.partial-{secrets.token_hex(3)}"
                if run.run_dir.is_dir():
                    shutil.copytree(run.run_dir, partial)
                    _decompress(partial)
                else:  # an archive of a run whose directory held nothing it keeps
                    partial.mkdir(parents=True)
                if left_out.get(run.run_id):
                    _dump(partial / EARLIER_LEFT_OUT, left_out[run.run_id])
                partial.rename(target)
                copied.append(target)
            if missing:
                store.import_runs([(r.exported(), run_dir_of(root, r.run_id)) for r in missing])
        except BaseException:
            for target in copied:
                shutil.rmtree(target, ignore_errors=True)
            raise
    return Imported(archive, root, [r.run_id for r in missing])


def _left_out_by_run(summary: dict) -> dict[str, dict[str, str]]:
    """Run id -> what the archive left out of its directory (``archive.json``'s ``runs``)."""
    out = {summary["run_id"]: dict(summary.get("left_out") or {})} if "run_id" in summary else {}
    for stage in summary.get("stages") or []:
        out.update(_left_out_by_run(stage))
    return out


def is_archive_path(value: str) -> bool:
    """Whether ``harness run --resume VALUE`` names an archive folder rather than a run id:
    a path (a run id never holds a separator), or a folder here with a manifest."""
    return "/" in value or os.sep in value or (Path(value) / MANIFEST).is_file()


def archive_size(path: Path) -> int:
    return sum(p.stat().st_size for p in Path(path).rglob("*") if p.is_file())


__all__ = ["FORMAT", "FORMAT_VERSION", "READS", "Archive", "ArchivedRun", "Imported",
           "archive_run", "archive_size", "import_archive", "is_archive_path", "load_archive",
           "provenance", "reproduce_command", "upgrade_archive", "verify_archive", "wall_time"]
