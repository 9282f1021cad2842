"""A short DNE learning check on collective_transport: does the food–nest distance fall over
generations? (issue #16; thesis Fig. 3.4, distance reward)

    python -m benchmarks.investigations.dne_check --generations 6 --set task.max_steps=1000 \\
        --set task.camera_width=16 --set task.camera_height=16

is the same as

    harness run --task collective_transport --algo dne --set task.reward=distance \\
        --steps <generations × 24 × n_robots × max_steps> --seed S --set dne.max_generations=G \\
        --set dne.workers=1 --set run.eval_episodes=K --set run.progress=false --results OUT [--set ...]

then prints, per generation, the fitness (best, mean over the population) and the mean
food-nest distance at the end of the episode (m, lower is better; ≈4: all food in the nest,
≈15.5 where it starts): of the elite (the fittest individual, what DNE keeps), the
population's mean and its best (smallest), and the elite's food items in the nest. Every
individual of a generation plays the same episode seed (``dne.common_episodes``), a fresh
one each generation. Results: docs/notes/2026-12-learning-signal.md, "collective_transport: the cause, and the fix".

Extra ``--set`` pairs go to the run (``task.*``, ``dne.*``, ``run.*``).
"""

from __future__ import annotations

import argparse
import math
import re
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

from benchmarks.investigations.dne_vs_dqn import read_metrics, run_id_of  # noqa: E402

METRIC = "food_nest_distance"


def _option(sets: list[str], key: str, default: int) -> int:
    for pair in reversed(sets):
        k, _, v = pair.partition("=")
        if k == key:
            return int(v)
    return default


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--generations", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--eval-episodes", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], dest="sets", metavar="SECTION.KEY=VALUE")
    ap.add_argument("--out", default="results/bench_dne_check")
    args = ap.parse_args()

    robots = _option(args.sets, "task.n_robots", 36)
    steps = _option(args.sets, "task.max_steps", 2000)
    population = _option(args.sets, "dne.population_size", 24)
    budget = args.generations * population * robots * steps
    cmd = [sys.executable, "-m", "harness", "run", "--task", "collective_transport", "--algo", "dne",
           "--set", "task.reward=distance", "--steps", str(budget), "--seed", str(args.seed),
           "--set", f"dne.max_generations={args.generations}", "--set", "dne.workers=1",
           "--set", f"run.eval_episodes={args.eval_episodes}", "--set", "run.progress=false",
           "--results", args.out]
    for pair in args.sets:
        cmd += ["--set", pair]
    print("+", " ".join(cmd), flush=True)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, stdout=subprocess.PIPE, text=True)
    sys.stdout.write(done.stdout)
    run_id = run_id_of(done.stdout)
    if done.returncode != 0 or run_id is None:
        print(f"the run did not finish (exit {done.returncode})", file=sys.stderr)
        return 1
    rows = [r for r in read_metrics(Path(args.out) / "runs" / run_id) if "generation" in r]
    # Wall seconds per generation: from the run's log (not the metrics, which stay byte-identical
    # for a seed).
    log = (Path(args.out) / "runs" / run_id / "log.txt").read_text()
    seconds = {int(g): float(t) for g, t in re.findall(r"dne: generation (\d+):.*evaluated in ([0-9.]+) s", log)}
    print(f"\n{time.perf_counter() - t0:.0f} s; {len(rows)} generations of {population}; "
          f"{robots} robots, {steps} steps; seed {args.seed}\n")
    print("| generation | fitness best | fitness mean | distance: elite | population mean | population best |"
          " elite: food in the nest | evaluated in (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['generation']} | {r['fitness_best']:.0f} | {r['fitness_mean']:.0f} | {r[METRIC]:.2f} | "
              f"{r[f'population_mean_{METRIC}']:.2f} | {r.get(f'population_min_{METRIC}', math.nan):.2f} | "
              f"{r.get('food_in_nest', math.nan):.0f} | {seconds.get(r['generation'], math.nan):.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
