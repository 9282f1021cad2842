"""Reference results: archived runs kept with the code, addressable as ``ref:NAME``.

``reference/`` (beside the ``harness`` package in the repository; ``$HARNESS_REFERENCE``
elsewhere) holds one archive (:mod:`harness.run.archive`) per entry, in a folder named
``NAME``: ``random`` and ``heuristic`` on every task, variant and backend to begin with
(``scripts/make_reference.py`` makes them). An entry may also hold ``reference.json``, in
its manifest like every other file: the command that made it (``command``), the task's
ranking metrics when it was made (``ranking``), ``quoted`` (its numbers stand as quoted:
no run plays it to be rated) and what making it cost (``cost_s``). An archive written
into ``reference/NAME`` by hand (``harness archive RUN_ID --out reference/NAME``) is an
entry too, with the command of its archive.

Wherever a command takes a run id it takes ``ref:NAME``: the entry's run is read in place
(its ``run/`` folder: ``config.json``, ``final/``) and nothing is written into
``reference/``; a match against it is recorded in the user's store under the player
``ref:NAME``. :func:`load_run` is :func:`harness.run.results.load_run` that knows these
names; :func:`add_to_store` puts every entry's runs and matches into a store (a copy, or
one in memory) for a leaderboard that shows them.

What must not live here: anything particular to a task or an algorithm, and the making of
entries (that is ``scripts/make_reference.py``).
"""

from __future__ import annotations

import json
import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import harness
from harness.errors import UsageError
from harness.run import results as hresults
from harness.run.archive import MANIFEST, Archive, load_archive, reproduce_command

REFERENCE_ENV = "HARNESS_REFERENCE"
PREFIX = "ref:"
ENTRY_FILE = "reference.json"
"""Optional file of an entry: how it was made (see the module docstring)."""
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
"""An entry's name: it goes into ``ref:NAME``, a comma-separated option and a file name."""
RESULTS_FOLDER = "reference"
"""Where in a results directory what is made of an entry goes (``harness render ref:NAME``'s
GIF: ``RESULTS/reference/NAME/episode.gif``)."""
WIN_RATE = "win_rate_vs_random"
"""Headline key of the share of points won against ``random`` (draws count half)."""


class ReferenceWarning(UserWarning):
    """An entry of ``reference/`` that cannot be used (damaged, misnamed): it is skipped."""


def reference_dir() -> Path:
    """``$HARNESS_REFERENCE`` when set, else ``reference/`` at the root of the repository
    this ``harness`` package lives in (an installed wheel has none there: no entries)."""
    chosen = os.environ.get(REFERENCE_ENV)
    if chosen:
        return Path(chosen).expanduser().resolve()
    return Path(harness.__file__).resolve().parent.parent / "reference"


def is_reference(name: str) -> bool:
    """Whether a run id as given names a reference entry (``ref:NAME``)."""
    return isinstance(name, str) and name.startswith(PREFIX)


@dataclass
class Entry:
    """One entry of ``reference/``, read from its verified archive."""

    name: str
    path: Path
    """The archive folder, ``reference/NAME``."""
    run_id: str
    task: str
    algo: str
    variant: str
    backend: str
    seed: int
    setting: dict
    """The task and algorithm options that differ from their defaults, ``{"task.KEY": value,
    "ALGO.KEY": value}``."""
    steps_budget: int | None
    steps_done: int | None
    status: str
    headline: dict
    """The final evaluation's means of the task's ranking metrics, and
    :data:`WIN_RATE` where the entry played ``random``."""
    command: str
    """How the entry was made (``reference.json``), else the command that reproduces its
    run (``archive.json``)."""
    quoted: bool = False
    """Its numbers stand as quoted: finished runs are not rated against it."""
    archive: Archive | None = field(default=None, repr=False, compare=False)

    @property
    def player(self) -> str:
        """How commands name it: ``ref:NAME``."""
        return PREFIX + self.name

    @property
    def run_dir(self) -> Path:
        """The archived run directory (``config.json``, ``final/``), read in place."""
        return self.archive.run.run_dir

    def stored(self) -> hresults.StoredRun:
        """The entry's run as :func:`harness.run.results.load_run` gives a recorded one."""
        run = self.archive.run
        return hresults.StoredRun({**run.record, "run_dir": str(run.run_dir)}, run.run_dir,
                                  run.config)


def _ranking(task: str, registry, info: dict) -> list[str]:
    if registry is not None and task in registry.tasks:
        return [m.key for m in registry.tasks[task].ranking]
    return list(info.get("ranking") or [])


def headline(run, ranking: list[str]) -> dict:
    """The means of ``ranking``'s metrics in ``run``'s final evaluation of the standard
    protocol, and its share of points against ``random`` (:data:`WIN_RATE`, draws half)
    where it played that player. ``run`` is an :class:`~harness.run.archive.ArchivedRun`."""
    out: dict = {}
    standard = [e for e in run.evaluations if e.get("protocol", "standard") == "standard"]
    if standard:
        means = standard[-1]["summary"]["mean"]  # oldest first: the last is the final one
        out = {k: float("nan") if means[k] is None else means[k] for k in ranking if k in means}
    points = []
    for m in run.matches:
        if {m["player_a"], m["player_b"]} == {run.run_id, "random"}:
            side = "a" if m["player_a"] == run.run_id else "b"
            points.append(0.5 if m["winner"] == "draw" else float(m["winner"] == side))
    if points:
        out[WIN_RATE] = sum(points) / len(points)
    return out


def _setting(info: dict, config: dict, registry) -> dict:
    """The task and algorithm options of ``config`` that differ from their defaults: those
    the archive's checked command sets (``--set``), else those :func:`reproduce_command`
    finds with ``registry`` (every option, without one)."""
    argv = info["argv"] if info.get("command_checked") else reproduce_command(config,
                                                                              registry)[0]
    sections = config["sections"]
    out = {}
    for flag, value in zip(argv, argv[1:]):
        if flag != "--set":
            continue
        section, key = value.split("=", 1)[0].split(".", 1)
        if section in ("task", config["algo"]):
            out[f"{section}.{key}"] = sections[section][key]
    return out


def _entry(path: Path, registry=None) -> Entry:
    if not NAME.fullmatch(path.name):
        raise UsageError("its name is not one that ref:NAME can spell (letters, digits, "
                         "'_', '.', '-'; no comma, no space)")
    archive = load_archive(path)
    extra = {}
    if (path / ENTRY_FILE).is_file():
        extra = json.loads((path / ENTRY_FILE).read_text(encoding="utf-8"))
    run, info = archive.run, archive.info
    record, config = run.record, run.config
    return Entry(name=path.name, path=archive.path, run_id=run.run_id, task=record["task"],
                 algo=record["algo"], variant=record["variant"], backend=record["backend"],
                 seed=record["seed"], setting=_setting(info, config, registry),
                 steps_budget=record.get("steps_budget"), steps_done=record.get("steps_done"),
                 status=record["status"],
                 headline=headline(run, _ranking(record["task"], registry, extra)),
                 command=extra.get("command") or info["command"],
                 quoted=bool(extra.get("quoted", False)), archive=archive)


def _folder(root) -> Path:
    return Path(root).expanduser().resolve() if root is not None else reference_dir()


def entries(root: str | os.PathLike | None = None, *, registry=None) -> list[Entry]:
    """Every entry under ``root`` (default :func:`reference_dir`), by name: each folder that
    holds a ``manifest.json``, verified. A broken one (a changed byte, a name ``ref:`` cannot
    spell) is skipped with a :class:`ReferenceWarning` naming it. With ``registry`` the
    headline takes the task's ranking metrics from its plugin, else from ``reference.json``."""
    folder = _folder(root)
    if not folder.is_dir():
        return []
    out = []
    for path in sorted(folder.iterdir()):
        if not (path / MANIFEST).is_file():
            continue
        try:
            out.append(_entry(path, registry))
        except (UsageError, OSError, ValueError, KeyError, TypeError) as exc:
            warnings.warn(f"reference entry {path.name!r} ({path}) is skipped: {exc}",
                          ReferenceWarning, stacklevel=2)
    return out


def resolve(name: str, root: str | os.PathLike | None = None, *, registry=None) -> Entry:
    """The entry ``NAME`` or ``ref:NAME``; a UsageError (exit 2) listing the valid names when
    there is none, or naming what is wrong with a broken one."""
    bare = name[len(PREFIX):] if is_reference(name) else name
    folder = _folder(root)
    path = folder / bare
    if NAME.fullmatch(bare) and (path / MANIFEST).is_file():
        try:
            return _entry(path, registry)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise UsageError(f"reference entry {bare!r} ({path}) cannot be read: {exc}") from None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReferenceWarning)
        known = [e.name for e in entries(folder)]
    listed = (f"valid: {', '.join(known)}" if known else
              f"it holds none (docs/guide/reference-results.md; ${REFERENCE_ENV} points elsewhere)")
    raise UsageError(f"no reference entry {bare!r} in {folder}; {listed}")


def load_run(store, run_id: str, root: Path, *, note: str = "") -> hresults.StoredRun:
    """:func:`harness.run.results.load_run`, where ``ref:NAME`` is the entry's run read in
    place from its archive (``store`` and ``root`` unused then)."""
    if is_reference(run_id):
        return resolve(run_id).stored()
    return hresults.load_run(store, run_id, root, note=note)


def import_entry(name: str, results: str | os.PathLike | None = None):
    """Add the entry's runs to the results directory ``results`` as
    :func:`harness.run.archive.import_archive` does (its run directory copied to
    ``runs/RUN_ID``; nothing when it is there already): for what records under its run id,
    such as ``harness eval ref:NAME``. Returns the :class:`~harness.run.archive.Imported`."""
    from harness.run.archive import import_archive

    return import_archive(resolve(name).archive, results)


def add_to_store(store, root: str | os.PathLike | None = None, *,
                 curves: bool = True) -> dict[str, str]:
    """Record every entry's runs (stage runs included) and their matches in ``store``
    (``Store(":memory:")``, or a copy of a results store), each run's directory read in place
    in its archive; returns ``{run_id: NAME}`` of the entries' runs. A run the store holds
    already (an entry imported before, say) is left as it is; a match two entries share
    (they played each other) is recorded once. ``curves=False`` leaves out their metric
    rows (training curves), which rankings and ratings do not read: a leaderboard over
    ``reference/`` then records thousands of rows instead of millions."""
    named = {}
    for entry in entries(root):
        missing = []
        for run in entry.archive.runs():
            try:
                store.get_run(run.run_id)
            except KeyError:
                missing.append(run)
        if missing:
            store.import_runs([(r.exported(curves=curves), r.run_dir) for r in missing])
        named[entry.run_id] = entry.name
    return named


__all__ = ["ENTRY_FILE", "PREFIX", "REFERENCE_ENV", "WIN_RATE", "Entry", "ReferenceWarning",
           "add_to_store", "entries", "headline", "import_entry", "is_reference", "load_run",
           "reference_dir", "resolve"]
