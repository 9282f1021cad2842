"""DNE against DQN on collective_transport with the distance reward (thesis Fig. 3.x; SPEC task 1).

    python benchmarks/dne_vs_dqn.py --steps 17280000 --seeds 0 1 --eval-episodes 10

is the same as, per algorithm A in (dne, dqn) and seed S,

    harness run --task collective_transport --algo A --set task.reward=distance \\
        --steps N --seed S --set run.eval_episodes=K --set run.progress=false --results OUT

followed by ``harness leaderboard --task collective_transport --results OUT``. It then
prints both learning curves — the mean food-nest distance over agent-steps, lower is
better, ≈4 means all food in the nest — read from each run's ``metrics.jsonl``: for DNE
the elite's episode and the population's mean each generation, for DQN every training
episode (ε-greedy), both averaged over seeds within equal bins of agent-steps.

Budget: the default 17,280,000 agent-steps is 10 DNE generations at the defaults (24
individuals × 2000 steps × 36 robots) and, for DQN with run.n_envs=4, 60 episodes per
env copy. The thesis's DNE ran hundreds of generations. Extra ``--set`` pairs go to
both runs, those of an algorithm's section to its runs only (e.g. ``--set
task.n_robots=12 --set dne.workers=8 --set dqn.buffer_size=20000``).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

def run_id_of(stdout: str) -> str | None:
    """The run id from the runner's last line, ``<run_id>: finished; ...``."""
    for line in reversed(stdout.splitlines()):
        if ": finished;" in line:
            return line.split(":", 1)[0].strip()
    return None


def read_metrics(run_dir: Path) -> list[dict]:
    path = run_dir / "metrics.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


def binned(rows_per_seed: list[list[dict]], key: str, budget: int, bins: int) -> list[float]:
    """Mean of ``key`` per bin of agent-steps, over all rows of all seeds (nan where empty)."""
    sums, counts = [0.0] * bins, [0] * bins
    for rows in rows_per_seed:
        for row in rows:
            value = row.get(key)
            if value is None or not math.isfinite(value):
                continue
            b = min(bins - 1, max(0, math.ceil(row["step"] * bins / max(1, budget)) - 1))
            sums[b] += value
            counts[b] += 1
    return [s / c if c else math.nan for s, c in zip(sums, counts)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="collective_transport")
    ap.add_argument("--steps", type=int, default=17_280_000, help="agent-steps per run (both algorithms)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--reward", default="distance", help="task.reward (thesis: distance or image)")
    ap.add_argument("--algos", nargs="+", default=["dne", "dqn"])
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--metric", default="food_nest_distance", help="summary key of the learning curve")
    ap.add_argument("--bins", type=int, default=10, help="rows of the learning-curve table")
    ap.add_argument("--set", action="append", default=[], dest="sets", metavar="SECTION.KEY=VALUE")
    ap.add_argument("--out", default="results/bench_dne_vs_dqn")
    ap.add_argument("--dry-run", action="store_true", help="print the commands only")
    args = ap.parse_args()

    harness = [sys.executable, "-m", "harness"]
    runs: dict[str, list[Path]] = {a: [] for a in args.algos}
    for algo in args.algos:
        for seed in args.seeds:
            cmd = harness + ["run", "--task", args.task, "--algo", algo, "--set", f"task.reward={args.reward}",
                             "--steps", str(args.steps), "--seed", str(seed),
                             "--set", f"run.eval_episodes={args.eval_episodes}", "--set", "run.progress=false",
                             "--results", args.out]
            for pair in args.sets:
                section = pair.split(".", 1)[0]
                if section == algo or section not in args.algos:
                    cmd += ["--set", pair]
            print("+", " ".join(cmd), flush=True)
            if args.dry_run:
                continue
            done = subprocess.run(cmd, stdout=subprocess.PIPE, text=True)
            sys.stdout.write(done.stdout)
            run_id = run_id_of(done.stdout)
            if done.returncode != 0 or run_id is None:
                print(f"{algo} seed {seed} did not finish (exit {done.returncode})", file=sys.stderr)
                return 1
            runs[algo].append(Path(args.out) / "runs" / run_id)
    if args.dry_run:
        return 0

    metrics = {a: [read_metrics(d) for d in dirs] for a, dirs in runs.items()}
    columns = []
    if "dne" in metrics:
        columns += [("dne elite", binned(metrics["dne"], args.metric, args.steps, args.bins)),
                    ("dne population", binned(metrics["dne"], f"population_mean_{args.metric}", args.steps,
                                              args.bins))]
    for algo in [a for a in args.algos if a != "dne"]:
        columns.append((f"{algo} episodes", binned(metrics[algo], args.metric, args.steps, args.bins)))
    print(f"\n{args.metric} over agent-steps (mean over seeds {', '.join(map(str, args.seeds))}; "
          "each row: reports up to that step since the previous row)")
    print(f"{'agent-steps':>14}" + "".join(f"{name:>18}" for name, _ in columns))
    for b in range(args.bins):
        step = math.ceil((b + 1) * args.steps / args.bins)
        print(f"{step:>14,}" + "".join(f"{values[b]:>18.3f}" for _, values in columns))
    if "dne" in metrics:
        print("\nDNE per generation (seed, generation, agent-steps, fitness best / mean, "
              f"elite {args.metric}, population mean {args.metric}):")
        for seed, rows in zip(args.seeds, metrics["dne"]):
            for r in rows:
                print(f"  s{seed} g{r.get('generation')} {r['step']:>12,} {r.get('fitness_best', math.nan):10.4g} "
                      f"{r.get('fitness_mean', math.nan):10.4g} {r.get(args.metric, math.nan):8.3f} "
                      f"{r.get(f'population_mean_{args.metric}', math.nan):8.3f}")
    print(flush=True)
    return subprocess.call(harness + ["leaderboard", "--task", args.task, "--results", args.out])


if __name__ == "__main__":
    sys.exit(main())
