"""A catalogue of bad inputs, each run through the real command line; writes docs/RELIABILITY.md.

    python -m benchmarks.checks.bad_inputs [--out docs/RELIABILITY.md]

Every case is a fresh process in a fresh results directory. Most use the toy
plugins of tests/toy_task.py (a command line that registers only them and the PettingZoo
adapter: it starts in a fraction of a second); the cases marked "built-in" run
``python -m harness``
with the built-in tasks. The table records the exit code and the first line the
command wrote on stderr (stdout if stderr was empty), with the temporary
directory shown as ``<tmp>``. The script exits 1 if a case crashed (a traceback,
or an exit code other than the one expected).
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

REPO = Path(__file__).resolve().parents[2]
TESTS = REPO / "tests"

DRIVER = f"""
import sys
sys.path.insert(0, {str(TESTS)!r})
import toy_task
from harness import plugins
from harness.cli import main
# the toy plugins, and the PettingZoo adapter (the plugin that resolves pettingzoo: names)
sys.exit(main(sys.argv[1:], plugins=plugins.build(builtin=("plugins.pettingzoo_adapter",),
                                                  entry_points=False,
                                                  extra=[("toy", toy_task)])))
"""

TIMEOUT_S = 60
SPREAD = "pettingzoo:mpe2.simple_spread_v3:parallel_env"
TOY = ("--task", "toy_walk", "--algo", "toy_learner", "--steps", "40", "--set",
       "run.eval_episodes=1", "--set", "run.progress=false")


@dataclass
class Case:
    name: str
    argv: tuple[str, ...]  # after `harness`; {results} and {tmp} are filled in
    expect: int = 2
    setup: Callable[[Path, Path], None] | None = None  # (tmp, results) -> None
    builtin: bool = False
    results: bool = True  # add --results {results} to run/match/leaderboard
    notes: list[str] = field(default_factory=list)


def _untrusted_suite(tmp: Path, results: Path) -> None:
    (tmp / "code.toml").write_text('[suite]\nname = "code"\n\n[[grid]]\n'
                                   'tasks = ["pettingzoo:os:system"]\nalgos = ["toy_random"]\n'
                                   'sets = ["task.command=touch ran"]\n')


def _file_as_results(tmp: Path, results: Path) -> None:
    results.write_text("notes\n")


def _not_a_database(tmp: Path, results: Path) -> None:
    results.mkdir()
    (results / "leaderboard.sqlite").write_text("these are my notes, not SQLite\n")


def _newer_store(tmp: Path, results: Path) -> None:
    from leaderboard.store import SCHEMA_VERSION, Store

    Store(results / "leaderboard.sqlite").close()
    with sqlite3.connect(results / "leaderboard.sqlite") as conn:
        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")


def _a_finished_run(tmp: Path, results: Path) -> None:
    _harness(tmp, ("run", *TOY, "--results", str(results)), builtin=False)
    run_id = next((results / "runs").iterdir()).name
    (tmp / "run_id").write_text(run_id)


def _bad_toml(tmp: Path, results: Path) -> None:
    (tmp / "bad.toml").write_text("[run\neval_episodes = 3\n")


def _unknown_key_toml(tmp: Path, results: Path) -> None:
    (tmp / "typo.toml").write_text("[run]\neval_episode = 3\n")


def _truncated_demos(tmp: Path, results: Path) -> None:
    (tmp / "demos.npz").write_bytes(b"PK\x03\x04 half of a zip")


CASES = [
    Case("unknown command", ("train",), results=False),
    Case("unknown task", ("run", "--task", "nope", "--algo", "toy_random")),
    Case("unknown algorithm", ("run", "--task", "toy_walk", "--algo", "nope")),
    Case("unknown backend", ("run", "--task", "toy_walk", "--algo", "toy_random",
                             "--backend", "nope")),
    Case("unknown variant", ("run", "--task", "toy_walk", "--algo", "toy_random",
                             "--variant", "nope")),
    Case("algorithm that does not fit the task", ("run", "--task", "toy_walk", "--algo",
                                                  "toy_continuous_only")),
    Case("task needing a feature no backend has", ("run", "--task", "toy_needs_3d", "--algo",
                                                   "toy_random")),
    Case("no --task", ("run", "--algo", "toy_random")),
    Case("unknown section", ("run", *TOY, "--set", "nosuch.key=1")),
    Case("unknown key", ("run", *TOY, "--set", "run.eval_episode=3")),
    Case("--set without '='", ("run", *TOY, "--set", "run.eval_episodes")),
    Case("NaN", ("run", *TOY, "--set", "toy_learner.learn_rate=nan")),
    Case("inf", ("run", *TOY, "--set", "toy_learner.learn_rate=inf")),
    Case("negative count", ("run", *TOY, "--set", "run.eval_episodes=-1")),
    Case("zero checkpoint interval", ("run", *TOY, "--set", "run.checkpoint_every=0")),
    Case("zero evaluation episodes", ("run", *TOY, "--set", "run.eval_episodes=0")),
    Case("wrong type (text for an int)", ("run", *TOY, "--set", "run.eval_episodes=abc")),
    Case("wrong type (float for an int)", ("run", *TOY, "--set", "run.eval_episodes=2.5")),
    Case("wrong type (text for a bool)", ("run", *TOY, "--set", "run.progress=perhaps")),
    Case("negative threads", ("run", *TOY, "--set", "run.threads=-2")),
    Case("task option out of range", ("run", *TOY, "--set", "task.n_walkers=0")),
    Case("--steps negative", ("run", "--task", "toy_walk", "--algo", "toy_learner",
                              "--steps", "-5")),
    Case("--steps abc", ("run", "--task", "toy_walk", "--algo", "toy_learner",
                         "--steps", "abc")),
    Case("--seed abc", ("run", "--task", "toy_walk", "--algo", "toy_random", "--seed", "abc")),
    Case("--seed negative", ("run", "--task", "toy_walk", "--algo", "toy_random",
                             "--seed", "-1")),
    Case("--seed past every library's range", ("run", "--task", "toy_walk", "--algo",
                                                "toy_random", "--seed", "99999999999999999999")),
    Case("--seed 2**32 (numpy's legacy seeding refuses it)",
         ("run", "--task", "toy_walk", "--algo", "toy_random", "--seed", "4294967296")),
    Case("--steps past SQLite's integer", ("run", "--task", "toy_walk", "--algo", "toy_learner",
                                           "--steps", "99999999999999999999")),
    Case("run.n_envs=100000", ("run", *TOY, "--set", "run.n_envs=100000")),
    Case("run.eval_seed past the seed range", ("run", *TOY, "--set", "run.eval_seed=4294967296")),
    Case("match --seed past the seed range", ("match", "random", "heuristic", "--task",
                                              "toy_walk", "--seed", "99999999999")),
    Case("built-in: PPO batch_size larger than buffer_size",
         ("run", "--task", "key_to_door", "--algo", "ppo", "--set", "ppo.batch_size=4096"),
         builtin=True),
    Case("built-in: DQN batch_size larger than buffer_size",
         ("run", "--task", "key_to_door", "--algo", "dqn", "--set", "dqn.buffer_size=16"),
         builtin=True),
    Case("--config missing", ("run", *TOY, "--config", "{tmp}/missing.toml")),
    Case("--config not TOML", ("run", *TOY, "--config", "{tmp}/bad.toml"), setup=_bad_toml),
    Case("--config unknown key", ("run", *TOY, "--config", "{tmp}/typo.toml"),
         setup=_unknown_key_toml),
    Case("--results is a file", ("run", *TOY), setup=_file_as_results),
    Case("--results under /proc", ("run", *TOY, "--results", "/proc/harness-results"),
         results=False),
    Case("store is not a database", ("run", *TOY), setup=_not_a_database),
    Case("store of a newer schema version", ("run", *TOY), setup=_newer_store),
    Case("leaderboard of a store that is not a database", ("leaderboard",),
         setup=_not_a_database),
    Case("resume of an unknown run", ("run", "--resume", "no-such-run"), setup=_a_finished_run),
    Case("resume with no store", ("run", "--resume", "no-such-run")),
    Case("resume of a finished run", ("run", "--resume", "{run_id}"), setup=_a_finished_run),
    Case("resume with --task", ("run", "--resume", "{run_id}", "--task", "toy_walk"),
         setup=_a_finished_run),
    Case("match with an unknown run", ("match", "no-such-run", "random")),
    Case("match with zero games", ("match", "random", "heuristic", "--task", "toy_walk",
                                   "--games", "0")),
    Case("built-in: match on a cooperative task", ("match", "random", "heuristic", "--task",
                                                   "key_to_door", "--games", "2"), builtin=True),
    Case("leaderboard of an unknown task", ("leaderboard", "--task", "nope"),
         setup=_a_finished_run),
    Case("leaderboard --format xml", ("leaderboard", "--format", "xml")),
    Case("options of an unknown name", ("options", "nope"), results=False),
    Case("list of an unknown kind", ("list", "nope"), results=False),
    Case("conformance of an unknown backend", ("conformance", "nope"), results=False),
    Case("built-in: unknown algorithm", ("run", "--task", "key_to_door", "--algo", "nope"),
         builtin=True),
    Case("built-in: bad PPO option", ("run", "--task", "key_to_door", "--algo", "ppo",
                                      "--set", "ppo.learning_rate=-1"), builtin=True),
    Case("built-in: unknown variant", ("run", "--task", "key_to_door", "--algo", "heuristic",
                                       "--variant", "nope"), builtin=True),
    Case("--render on a task that cannot draw", ("run", *TOY, "--render", "human")),
    Case("eval of an unknown run", ("eval", "no-such-run"), setup=_a_finished_run),
    Case("PettingZoo env: malformed name", ("run", "--task", "pettingzoo:mpe2", "--algo",
                                            "toy_random")),
    Case("PettingZoo env: module not installed", ("run", "--task",
                                                  "pettingzoo:no_such_pkg.env_v0:parallel_env",
                                                  "--algo", "toy_random")),
    Case("PettingZoo env: a callable that returns no env",
         ("run", "--task", "pettingzoo:os:system", "--algo", "toy_random", "--set",
          "task.command=true")),
    Case("PettingZoo env: an AEC env whose agents take turns",
         ("run", "--task", "pettingzoo:pettingzoo.classic.tictactoe_v3:env", "--algo",
          "toy_random")),
    Case("sweep: a suite naming a pettingzoo: task, untrusted", ("sweep", "{tmp}/code.toml"),
         setup=_untrusted_suite),
    Case("PettingZoo env: unknown option", ("run", "--task", SPREAD, "--algo", "toy_random",
                                            "--set", "task.max_cycle=5")),
    Case("PettingZoo env: wrong type", ("run", "--task", SPREAD, "--algo", "toy_random",
                                        "--set", "task.N=three")),
    Case("PettingZoo env: a value the env refuses", ("run", "--task", SPREAD, "--algo",
                                                     "toy_random", "--set", "task.local_ratio=2")),
    Case("PettingZoo env: teams that leave agents out", ("run", "--task", SPREAD, "--algo",
                                                         "toy_random", "--set",
                                                         "task.teams=a=agent_0")),
    Case("PettingZoo env: another backend", ("run", "--task", SPREAD, "--algo", "toy_random",
                                             "--backend", "toy_flat")),
    Case("built-in: a truncated demonstration file", ("demo", "show", "{tmp}/demos.npz"),
         setup=_truncated_demos, builtin=True, results=False),
    Case("built-in: ppo_gail on a demonstration file that is not there",
         ("run", "--task", "volleyball", "--algo", "ppo_gail", "--set",
          "gail.demos={tmp}/missing.npz"), builtin=True),
    Case("built-in: hrl on a task without sub-tasks",
         ("run", "--task", "collective_transport", "--algo", "hrl"), builtin=True),
    Case("built-in: demonstrations of a fixed policy without --task",
         ("demo", "record", "heuristic"), builtin=True, results=False),
    Case("built-in: PettingZoo env whose agents differ, for a shared network",
         ("run", "--task", "pettingzoo:mpe2.simple_tag_v3:parallel_env", "--algo", "ppo"),
         builtin=True),
]


def _harness(tmp: Path, argv, *, builtin: bool) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
           "OMP_NUM_THREADS": "1", "HARNESS_RESULTS": str(tmp / "env-results")}
    if builtin:
        command = [sys.executable, "-m", "harness", *argv]
    else:
        driver = tmp / "toy_harness.py"
        if not driver.exists():
            driver.write_text(DRIVER)
        command = [sys.executable, str(driver), *argv]
    return subprocess.run(command, cwd=tmp, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT_S)


def run_case(case: Case) -> tuple[str, int, str, bool]:
    """(shown command, exit code, first line, as expected)."""
    with tempfile.TemporaryDirectory(prefix="bad-input-") as name:
        tmp = Path(name)
        results = tmp / "results"
        if case.setup is not None:
            case.setup(tmp, results)
        run_id = (tmp / "run_id").read_text() if (tmp / "run_id").exists() else "RUN_ID"
        argv = [a.format(tmp=tmp, results=results, run_id=run_id) for a in case.argv]
        if case.results and argv and argv[0] in ("run", "match", "leaderboard", "eval") \
                and "--results" not in argv:
            argv += ["--results", str(results)]
        try:
            done = _harness(tmp, argv, builtin=case.builtin)
        except subprocess.TimeoutExpired:
            shown = " ".join(argv).replace(str(tmp), "<tmp>")
            return f"harness {shown}", -1, f"(no answer within {TIMEOUT_S} s)", False
        text = done.stderr.strip() or done.stdout.strip()
        first = text.splitlines()[0] if text else ""
        ok = done.returncode == case.expect and "Traceback" not in done.stderr
        shown = " ".join(argv).replace(str(tmp), "<tmp>").replace(run_id, "RUN_ID")
        first = first.replace(str(tmp), "<tmp>").replace(run_id, "RUN_ID")
        return f"harness {shown}", done.returncode, first, ok


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("`", "'")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPO / "docs" / "RELIABILITY.md"))
    args = parser.parse_args(argv)
    sys.path.insert(0, str(REPO))
    rows, bad = [], []
    for case in CASES:
        command, code, first, ok = run_case(case)
        mark = "" if ok else " **(unexpected)**"
        print(f"{code:>3} {case.name}: {first}", flush=True)
        rows.append(f"| {_cell(case.name)}{mark} | `{_cell(command)}` | {code} | {_cell(first)} |")
        if not ok:
            bad.append(case.name)
    lines = [
        "# Reliability: how the command line answers bad input",
        "",
        "Generated by `python -m benchmarks.checks.bad_inputs` (do not edit by hand; run it again",
        "after changing a message). Each case is a fresh process in a fresh results",
        "directory; `harness` here is the command line with the toy plugins of",
        "`tests/toy_task.py` (task `toy_walk`, algorithms `toy_random`, `toy_learner`),",
        "except the cases marked built-in, which run `python -m harness`. `<tmp>` is the",
        "case's temporary directory. Exit codes: 0 ok, 1 a run failed, 2 a usage or",
        "configuration error (nothing is written), 130 interrupted.",
        "",
        f"{len(CASES)} cases, {len(CASES) - len(bad)} answered as expected"
        + (f"; unexpected: {', '.join(bad)}" if bad else "") + ".",
        "",
        "| case | command | exit | first line of the message |",
        "|---|---|---|---|",
        *rows,
        "",
    ]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines))
    print(f"wrote {args.out}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
