"""A PPO run alone and beside competing CPU-bound processes (issue #11, item 1 and its target).

    python -m benchmarks.perf.bench_competing                    # 1 competitor, threads auto and 2
    python -m benchmarks.perf.bench_competing --competitors 1 --threads 0 2 --steps 20000

Runs the same short ``harness run`` (PPO on key_to_door door_opening, Table 5.2 settings,
one evaluation episode) first alone, then while ``--competitors`` processes spin a core each
(a Python busy loop: the "other CPU-bound job"), once per ``run.threads`` value given
(0: the CLI's default policy, ``harness.run.lifecycle.apply_threads``; 2: torch's own default
on this 2-core machine, one thread per core). Prints the wall time of each and its ratio to
the run alone at the same threads. The target (issue #11): with one competing process a run
takes at most 1.5 times its time alone. The machine should be otherwise idle: the script
prints the load average it started at.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time


def _spin(stop) -> None:
    while not stop.is_set():
        for _ in range(100_000):
            pass


def timed_run(steps: int, threads: int, results: str) -> float:
    cmd = [sys.executable, "-m", "harness", "run", "--task", "key_to_door", "--variant", "door_opening",
           "--algo", "ppo", "--steps", str(steps), "--set", "task.reward=opendoor",
           "--set", f"run.threads={threads}", "--set", "run.eval_episodes=1", "--set", "run.progress=false",
           "--results", results]
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    start = time.perf_counter()
    done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"the run failed (exit {done.returncode}): {done.stderr[-2000:]}")
    return wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--competitors", type=int, default=1)
    ap.add_argument("--threads", type=int, nargs="+", default=[0, 2])
    args = ap.parse_args()
    print(f"{os.cpu_count()} CPUs; load average at the start {os.getloadavg()[0]:.2f}; "
          f"{args.steps:,} agent-steps per run; {args.competitors} competing process(es)", flush=True)
    print("| run.threads | alone (s) | beside competitors (s) | ratio |")
    print("|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for threads in args.threads:
            alone = timed_run(args.steps, threads, os.path.join(tmp, f"a{threads}"))
            stop = multiprocessing.Event()
            spinners = [multiprocessing.Process(target=_spin, args=(stop,), daemon=True)
                        for _ in range(args.competitors)]
            for p in spinners:
                p.start()
            try:
                beside = timed_run(args.steps, threads, os.path.join(tmp, f"b{threads}"))
            finally:
                stop.set()
                for p in spinners:
                    p.join()
            print(f"| {threads} ({'auto' if threads == 0 else 'fixed'}) | {alone:.1f} | {beside:.1f} | "
                  f"{beside / alone:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
