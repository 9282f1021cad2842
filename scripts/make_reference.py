"""Make the reference entries of reference/: ``random`` and ``heuristic`` on every task,
variant and backend, each evaluated over 100 episodes (and, on a competitive task, rated by
100 games against each other and against ``random``), archived as ``reference/NAME`` with
``NAME = TASK-VARIANT-BACKEND-ALGO`` (harness/run/reference.py reads them).

Usage (the repository's venv; run it on an idle core: ``taskset -c 1 env OMP_NUM_THREADS=1``)::

    python scripts/make_reference.py --list                 # every group, made or not
    python scripts/make_reference.py --only volleyball-point-pymunk   # one group
    python scripts/make_reference.py                        # every group not made yet
    python scripts/make_reference.py --run RUN_ID --name NAME [--results DIR]
                                                            # any recorded run as an entry
    python scripts/make_reference.py --upgrade              # entries of an older archive
                                                            # format rewritten in place, and
                                                            # finished runs' training-only
                                                            # files dropped

A group (TASK-VARIANT-BACKEND) is made in a scratch results directory, as these commands
would make it (``reference.json`` of each entry records them with their run ids, the
command above that made it, the task's ranking metrics and the seconds each step took)::

    harness run --task T --variant V --backend B --algo random --seed 0 \\
        --set run.eval_episodes=100 --set run.progress=false --set run.rating_games=0
    harness run ... --algo heuristic ...
    harness match HEURISTIC_RUN RANDOM_RUN --games 100 --seed 0    # competitive tasks only
    harness match HEURISTIC_RUN random --games 100 --seed 0
    harness match RANDOM_RUN random --games 100 --seed 0
    harness archive RUN --out reference/T-V-B-ALGO

A group whose entries exist is skipped; remove its folders to make it again. What the
made ones cost, in wall seconds with CPU seconds in brackets, on one core of the shared
2-core development machine (another job ran on the other core and others shared this one,
so wall is an upper bound). Each entry's ``reference.json`` holds these figures in
``cost_s``, step by step::

    group                              random          heuristic       matches
    volleyball-point-pymunk            8               497             22 + 21 + 6
                                       (wall only: made before the script recorded CPU)
    key_to_door-door_opening-pymunk    245 (174)       8 (6)           -
    key_to_door-full-pymunk            400 (219)       552 (267)       -
    volleyball-point-pybullet          16 (16)         463 (291)       32 + 29 + 15
    key_to_door-transport-pymunk       402 (232)       481 (173)       -
    collective_transport-standard-pymunk   460 (402)   136 (134)       -
    collective_transport-obstacles-pymunk  555 (542)   576 (556)       -
                                       (both with task.ray_casts=compiled, below)
    key_to_door-door_opening-pybullet  1536 (657)      52 (18)         -
    key_to_door-transport-pybullet     1254 (647)      1250 (727)      -
    key_to_door-full-pybullet          968 (848)       1197 (715)      -
                                       (the pybullet ones while the test suite and a
                                       training shared the machine: wall is 1.5-2x CPU)
    collective_transport-standard-pybullet 1118 (911)  345 (341)       -
    collective_transport-obstacles-pybullet 2040 (1515) 1656 (1405)    -
                                       (task.ray_casts=compiled; a training on the other core,
                                       the test suite or other work on this one)

Every group is made (2026-12-24). To make one again, remove its folders and run::

    python scripts/make_reference.py --only GROUP     # e.g. collective_transport-standard-pybullet

(or ``python scripts/make_reference.py`` to make every group that is not made yet)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from harness import run as runner
from harness.api import RunConfig
from harness.errors import UsageError
from harness.run import reference
from harness.run.archive import (archive_run, archive_size, prune_archive, upgrade_archive,
                                 write_archive_manifest)

FIXED = ("random", "heuristic")
EPISODES = 100
GAMES = 100


@dataclass
class Group:
    """One task, variant and backend: its random and heuristic entries are made together."""

    task: str
    variant: str
    backend: str

    @property
    def name(self) -> str:
        return f"{self.task}-{self.variant}-{self.backend}"

    def entry(self, algo: str) -> str:
        return f"{self.name}-{algo}"


def groups(registry) -> list[Group]:
    """Every task (the PettingZoo adapter's aside) x variant x fitting backend where both
    fixed policies play, in registry order."""
    out = []
    for name, cls in registry.tasks.items():
        if not all(a in registry.algorithms and registry.algorithms[a].supports(cls) is None
                   for a in FIXED):
            continue
        for variant in (list(getattr(cls, "variants", {}) or {}) or ["default"]):
            out += [Group(name, variant, b) for b in registry.fitting_backends(cls)]
    return out


def _clock() -> tuple[float, float]:
    return time.monotonic(), time.process_time()


def _since(began: tuple[float, float]) -> dict[str, float]:
    """Wall and CPU seconds since ``began`` (on a shared core they differ: CPU is the cost)."""
    wall, cpu = _clock()
    return {"wall": round(wall - began[0], 1), "cpu": round(cpu - began[1], 1)}


def _run_sets(episodes: int) -> list[str]:
    sets = [f"run.eval_episodes={episodes}", "run.progress=false"]
    if "rating_games" in {f.name for f in dataclasses.fields(RunConfig)}:
        sets.append("run.rating_games=0")  # the matches below rate it, with more games
    return sets


def _same_results_sets(task_cls) -> list[str]:
    """The faster value of options that do not change a task's results
    (``Task.same_results_options``): collective_transport's rays cast by the compiled
    kernels (2.6 times the steps a second, the same images and rewards), where numba is
    installed. The leaderboard puts such runs in the setting of the default value."""
    if "ray_casts" not in getattr(task_cls, "same_results_options", ()):
        return []
    try:
        import numba  # noqa: F401
    except ImportError:
        return []
    return ["task.ray_casts=compiled"]


def _finish_entry(archived: Path, target: Path, info: dict) -> None:
    """``reference.json`` into the archive, its manifest again, then the folder into place
    whole (copied beside the target, then renamed)."""
    (archived / reference.ENTRY_FILE).write_text(json.dumps(info, indent=2) + "\n")
    write_archive_manifest(archived)
    partial = target.parent / f".{target.name}.partial"
    shutil.rmtree(partial, ignore_errors=True)
    shutil.copytree(archived, partial)
    partial.rename(target)


def make_group(group: Group, out: Path, *, pm, registry, episodes: int = EPISODES,
               games: int = GAMES, log=print) -> list[Path]:
    """Make the group's entries into ``out`` (see the module docstring); returns their
    folders. A UsageError when some of them exist already (remove them to make it again)."""
    targets = {algo: out / group.entry(algo) for algo in FIXED}
    there = [t.name for t in targets.values() if t.exists()]
    if there:
        raise UsageError(f"{', '.join(there)} exist(s) in {out}; remove to make it again")
    made_by = shlex.join(["python", "scripts/make_reference.py", "--only", group.name]
                         + ([] if episodes == EPISODES else ["--episodes", str(episodes)])
                         + ([] if games == GAMES else ["--games", str(games)]))
    task_cls = registry.task(group.task)
    with tempfile.TemporaryDirectory(prefix="make_reference-") as scratch:
        results = Path(scratch) / "results"
        ids, steps, cost = {}, {a: [] for a in FIXED}, {a: {} for a in FIXED}
        for algo in FIXED:
            sets = _run_sets(episodes) + _same_results_sets(task_cls)
            log(f"{group.entry(algo)}: {episodes} episodes")
            began = _clock()
            done = runner.run(runner.RunSpec.from_sources(
                task=group.task, algo=algo, variant=group.variant, backend=group.backend,
                seed=0, sets=sets), results=results, pm=pm, registry=registry)
            if done.status != "finished":
                raise RuntimeError(f"{group.entry(algo)}: run {done.run_id} {done.status}")
            ids[algo] = done.run_id
            cost[algo]["run"] = _since(began)
            steps[algo].append(shlex.join(
                ["harness", "run", "--task", group.task, "--variant", group.variant,
                 "--backend", group.backend, "--algo", algo, "--seed", "0",
                 *[a for s in sets for a in ("--set", s)]]))
        if task_cls.competitive:
            for a, b in ((ids["heuristic"], ids["random"]), (ids["heuristic"], "random"),
                         (ids["random"], "random")):
                log(f"{group.name}: {games} games, {a} against {b}")
                began = _clock()
                played = runner.match(a, b, games=games, seed=0, results=results,
                                      registry=registry)
                if not played.complete:
                    raise RuntimeError(f"{group.name}: the match {a} against {b} was stopped")
                took = _since(began)
                command = shlex.join(["harness", "match", a, b, "--games", str(games),
                                      "--seed", "0"])
                for algo in FIXED:
                    if ids[algo] in (a, b):
                        steps[algo].append(command)
                        cost[algo][f"match against {b if ids[algo] == a else a}"] = took
        folders = []
        for algo in FIXED:
            name = group.entry(algo)
            archived = archive_run(ids[algo], out=Path(scratch) / "archives" / name,
                                   results=results, registry=registry)
            _finish_entry(archived, targets[algo], {
                "name": name, "command": made_by,
                "steps": steps[algo] + [shlex.join(["harness", "archive", ids[algo], "--out",
                                                    f"reference/{name}"])],
                "ranking": [m.key for m in task_cls.ranking], "quoted": False,
                "cost_s": cost[algo]})
            folders.append(targets[algo])
            log(f"{targets[algo]}: {archive_size(targets[algo]) / 1e3:.0f} kB")
    return folders


def add_run(run_id: str, name: str, out: Path, *, results=None, registry) -> Path:
    """Any recorded run as the entry ``out/NAME`` (a trained policy, say); its command is
    the one that reproduces the run."""
    if not reference.NAME.fullmatch(name):
        raise UsageError(f"entry name {name!r}: letters, digits, '_', '.', '-' only")
    target = out / name
    if target.exists():
        raise UsageError(f"{target} exists; remove it, or pick another --name")
    with tempfile.TemporaryDirectory(prefix="make_reference-") as scratch:
        archived = archive_run(run_id, out=Path(scratch) / name, results=results,
                               registry=registry)
        info = json.loads((archived / "archive.json").read_text())
        task = json.loads((archived / "store" / "run.json").read_text())["task"]
        ranking = [m.key for m in registry.task(task).ranking] if task in registry.tasks else []
        _finish_entry(archived, target, {
            "name": name, "command": info["command"],
            "steps": [info["command"], shlex.join(["harness", "archive", run_id, "--out",
                                                   f"reference/{name}"])],
            "ranking": ranking, "quoted": False})
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--list", action="store_true", help="list the groups and stop")
    parser.add_argument("--only", action="append", metavar="GROUP",
                        help="make only this group, TASK-VARIANT-BACKEND (repeatable)")
    parser.add_argument("--episodes", type=int, default=EPISODES)
    parser.add_argument("--games", type=int, default=GAMES)
    parser.add_argument("--out", type=Path, help="default: reference/ ($HARNESS_REFERENCE)")
    parser.add_argument("--run", metavar="RUN_ID", help="instead: archive this recorded run")
    parser.add_argument("--name", help="the entry name of --run")
    parser.add_argument("--results", help="the results directory of --run")
    parser.add_argument("--upgrade", action="store_true",
                        help="instead: rewrite every entry of an older archive format version "
                             "as the current one, and drop the files a finished run's algorithm "
                             "declares only training reads, in place "
                             "(harness.run.archive.upgrade_archive, prune_archive)")
    args = parser.parse_args(argv)
    from harness import plugins

    pm, registry = plugins.get()
    out = (args.out or reference.reference_dir()).resolve()
    out.mkdir(parents=True, exist_ok=True)
    try:
        if args.upgrade:
            for entry in sorted(p for p in out.iterdir() if (p / "manifest.json").is_file()):
                before = archive_size(entry)
                if upgrade_archive(entry) | bool(prune_archive(entry, registry)):
                    print(f"{entry.name}: {before / 1e6:.1f} MB -> "
                          f"{archive_size(entry) / 1e6:.1f} MB")
            return 0
        if args.run:
            if not args.name:
                raise UsageError("--run needs --name NAME")
            print(add_run(args.run, args.name, out, results=args.results, registry=registry))
            return 0
        known = {g.name: g for g in groups(registry)}
        if args.list:
            for g in known.values():
                made = [a for a in FIXED if (out / g.entry(a)).exists()]
                print(f"{g.name:<42} {'made' if len(made) == len(FIXED) else 'not made'}")
            return 0
        for name in args.only or []:
            if name not in known:
                raise UsageError(f"no group {name!r}; valid: {', '.join(known)}")
        chosen = [known[n] for n in args.only] if args.only else [
            g for g in known.values() if not any((out / g.entry(a)).exists() for a in FIXED)]
        for group in chosen:
            began = time.monotonic()
            make_group(group, out, pm=pm, registry=registry, episodes=args.episodes,
                       games=args.games, log=lambda m: print(m, file=sys.stderr, flush=True))
            print(f"{group.name}: made in {time.monotonic() - began:.0f} s", flush=True)
    except UsageError as exc:
        print(f"make_reference: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
