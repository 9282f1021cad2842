"""Learning curves of ``ppo.impl=lean`` against SB3's PPO on key_to_door door_opening.

    python -m benchmarks.checks.lean_ppo_curve --steps 300000 --seeds 0 1 2

runs, per implementation I (sb3, lean) and seed S,

    harness run --task key_to_door --algo ppo --variant door_opening --set task.reward=opendoor \\
        --set ppo.impl=I --steps N --seed S --set run.eval_episodes=K --results OUT

(Table 5.2 settings: ppo's defaults) and prints, per implementation, the training
episodes' mean length and success rate in bins of agent-steps (the seeds' mean, and
their lowest and highest), the final evaluation, and each run's wall time. "Matching"
means the lean curve lies within the spread of SB3's seeds; it is not SB3's run bit for
bit (different random draws, see plugins/lean_ppo.py).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def run(impl: str, seed: int, steps: int, episodes: int, out: Path) -> tuple[Path, float]:
    before = set((out / "runs").glob("*")) if (out / "runs").exists() else set()
    cmd = [sys.executable, "-m", "harness", "run", "--task", "key_to_door", "--algo", "ppo",
           "--variant", "door_opening", "--set", "task.reward=opendoor", "--set", f"ppo.impl={impl}",
           "--steps", str(steps), "--seed", str(seed), "--set", f"run.eval_episodes={episodes}",
           "--set", "run.progress=false", "--results", str(out)]
    print("+", " ".join(cmd[1:]), flush=True)
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    seconds = time.perf_counter() - start
    (run_dir,) = set((out / "runs").glob("*")) - before
    return run_dir, seconds


def curve(run_dir: Path, bins: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean length and success of the training episodes ending in each bin (nan: none)."""
    rows = [json.loads(line) for line in open(run_dir / "metrics.jsonl")]
    episodes = [(r["step"], r["length"], r["success"]) for r in rows if "length" in r]
    length, success = np.full(len(bins) - 1, np.nan), np.full(len(bins) - 1, np.nan)
    for b in range(len(bins) - 1):
        inside = [(l_, s) for step, l_, s in episodes if bins[b] < step <= bins[b + 1]]
        if inside:
            length[b] = np.mean([l_ for l_, _ in inside])
            success[b] = np.mean([s for _, s in inside])
    return length, success


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--bins", type=int, default=6, help="bins of agent-steps in the table")
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--out", default="results/bench_lean_ppo_curve")
    args = ap.parse_args()
    out = Path(args.out)
    bins = np.linspace(0, args.steps, args.bins + 1)
    table = {}
    for impl in ("sb3", "lean"):
        for seed in args.seeds:
            run_dir, seconds = run(impl, seed, args.steps, args.eval_episodes, out)
            ev = json.load(open(run_dir / "eval.json"))["mean"]
            table[impl, seed] = (*curve(run_dir, bins), ev, seconds)
    print(f"\ntraining episodes (mean over seeds {args.seeds}; [lowest, highest] seed); "
          f"Table 5.2 settings, {args.steps:,} agent-steps\n")
    print("| agent-steps | sb3 mean length | lean mean length | sb3 success | lean success |")
    print("|---|---|---|---|---|")

    def cell(values):
        v = np.array(values, float)
        if np.isnan(v).all():
            return "no episode ended"
        return f"{np.nanmean(v):.0f} [{np.nanmin(v):.0f}, {np.nanmax(v):.0f}]"

    def frac(values):
        v = np.array(values, float)
        return "–" if np.isnan(v).all() else f"{np.nanmean(v):.2f}"

    for b in range(args.bins):
        lengths = {i: [table[i, s][0][b] for s in args.seeds] for i in ("sb3", "lean")}
        success = {i: [table[i, s][1][b] for s in args.seeds] for i in ("sb3", "lean")}
        print(f"| {bins[b]:,.0f}–{bins[b + 1]:,.0f} | {cell(lengths['sb3'])} | {cell(lengths['lean'])} "
              f"| {frac(success['sb3'])} | {frac(success['lean'])} |")
    print("\n| impl | seed | evaluation success | evaluation mean length | wall time (s) |")
    print("|---|---|---|---|---|")
    for (impl, seed), (_, _, ev, seconds) in table.items():
        print(f"| {impl} | {seed} | {ev['success']:.2f} | {ev['length']:.0f} | {seconds:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
