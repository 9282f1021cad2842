"""What setting glibc's malloc (harness/run/allocator.py) changes, beside its peer.

    python -m benchmarks.perf.allocator_cost [--repeats 2] [--steps 30000] [--episodes 4]
    python -m benchmarks.perf.allocator_cost -- --task volleyball --algo ppo --steps 20000

The same short ``harness run`` twice a round, in fresh processes on this core: once as every
``harness`` command now runs (tune_allocator: no block gets its own mmap, the heap keeps up to
256 MB free at its top), once with ``HARNESS_MALLOC=default`` (glibc as it starts: the peer),
alternated, into scratch results directories. Per peer it prints the median wall time and the
child's CPU time, split into user and system (where page faults are paid), minor page faults
and peak memory; then the ratios tuned / default, and whether the two runs' evaluations agree
(they must: the allocator moves no number). The default run: DQN on collective transport at the
thesis's size (36 robots, 4 env copies of 32 x 32 cameras, task.ray_casts=compiled where numba
is there), ``--steps`` agent-steps of training, then ``--episodes`` evaluation episodes of 300
steps played at once, the step pattern where the kernel's share was largest (a 20-episode
evaluation of ref:collective_transport-standard-pymunk-dqn-s0, all 20 in flight: 5 min 44 s of
system time in 13 min untuned; ``--episodes 20`` plays that many). Anything after ``--``
replaces the run's arguments (``--results`` and ``run.threads=1`` are added). Run it on a core
of its own; beside other work, the wall times say less than the system time and the faults,
which do not depend on the neighbours.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _default_args(steps: int, episodes: int) -> list[str]:
    args = ["--task", "collective_transport", "--algo", "dqn", "--steps", str(steps), "--seed", "0",
            "--set", f"run.eval_episodes={episodes}", "--set", "task.max_steps=300"]
    from harness.sim import compiled

    if compiled.available():
        args += ["--set", "task.ray_casts=compiled"]
    return args


def _one(run_args: list[str], tuned: bool) -> dict:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    for name in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_"):
        env.pop(name, None)
    env["HARNESS_MALLOC"] = "on" if tuned else "default"
    with tempfile.TemporaryDirectory(prefix="allocator_cost-") as scratch:
        command = [sys.executable, "-m", "harness.cli", "run", *run_args, "--set", "run.threads=1",
                   "--set", "run.progress=false", "--results", scratch]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        done = subprocess.run(command, env=env, cwd=REPO, capture_output=True, text=True)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(command)} failed ({done.returncode}):\n"
                             f"{done.stderr[-2000:]}")
        evals = sorted(Path(scratch).glob("runs/*/eval.json"))
        summary = json.loads(evals[0].read_text()).get("mean", {}) if evals else {}
    return {"wall": wall, "user": after.ru_utime - before.ru_utime,
            "sys": after.ru_stime - before.ru_stime, "faults": after.ru_minflt - before.ru_minflt,
            # ru_maxrss of RUSAGE_CHILDREN is the largest child's so far: this peer's own
            # only when it is at least the earlier ones'
            "rss_mb": after.ru_maxrss / 1024, "eval": summary}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    own, run_args = argv, []
    if "--" in argv:
        own, run_args = argv[:argv.index("--")], argv[argv.index("--") + 1:]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=2, help="rounds of the two peers (median)")
    ap.add_argument("--steps", type=int, default=30000,
                    help="training agent-steps of the default run")
    ap.add_argument("--episodes", type=int, default=4,
                    help="evaluation episodes of the default run (played at once)")
    args = ap.parse_args(own)
    run_args = run_args or _default_args(args.steps, args.episodes)
    print(f"harness run {' '.join(run_args)}: {args.repeats} round(s), alternated, one thread")
    results: dict[str, list[dict]] = {"tuned": [], "default": []}
    for _ in range(args.repeats):
        for name in ("default", "tuned"):
            results[name].append(_one(run_args, name == "tuned"))
    keys = ("wall", "user", "sys", "faults")
    med = {name: {k: statistics.median(r[k] for r in rows) for k in keys}
           | {"rss_mb": max(r["rss_mb"] for r in rows)}
           for name, rows in results.items()}
    print("\n| malloc | wall (s) | user (s) | system (s) | minor faults | peak RSS (MB) |")
    print("|---|---|---|---|---|---|")
    for name in ("default", "tuned"):
        m = med[name]
        print(f"| {name} | {m['wall']:.1f} | {m['user']:.1f} | {m['sys']:.2f} | {m['faults']:,.0f} "
              f"| {m['rss_mb']:.0f} |")
    ratio = {k: med["tuned"][k] / med["default"][k] if med["default"][k] else float("nan")
             for k in ("wall", "sys", "faults")}
    print(f"\ntuned / default: wall {ratio['wall']:.2f}, system time {ratio['sys']:.2f}, "
          f"minor faults {ratio['faults']:.3f}")
    first = results["default"][0]["eval"]
    same = all(r["eval"] == first for rows in results.values() for r in rows)
    print("evaluations: " + ("the same in every run" if same else
                             f"DIFFER: {[r['eval'] for rows in results.values() for r in rows]}"))
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
