"""DNE against DQN on collective_transport with the distance reward (thesis Fig. 3.x; SPEC task 1).

    python -m benchmarks.investigations.dne_vs_dqn --steps 17280000 --seeds 0 1 --eval-episodes 10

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


def _finish(algo: str, seed: int, proc: subprocess.Popen, runs: dict, out: str) -> bool:
    """Wait for one run; record its directory; False (and why, on stderr) if it did not finish."""
    stdout, _ = proc.communicate()
    sys.stdout.write(stdout)
    run_id = run_id_of(stdout)
    if proc.returncode != 0 or run_id is None:
        print(f"{algo} seed {seed} did not finish (exit {proc.returncode})", file=sys.stderr)
        return False
    runs[algo].append(Path(out) / "runs" / run_id)
    return True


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
    ap.add_argument("--steps-for", action="append", default=[], metavar="ALGO=N",
                    help="this algorithm's budget instead of --steps (e.g. dqn=9360000: equal wall time "
                         "rather than equal agent-steps)")
    ap.add_argument("--parallel", action="store_true",
                    help="start every run at once (one process each; give each one core, e.g. "
                         "--set dne.workers=1) instead of one after another")
    ap.add_argument("--runs", nargs="+", type=Path, metavar="RUN_DIR",
                    help="train nothing: print the tables of these recorded runs (their algorithm and "
                         "budget from each run's config.json; e.g. runs of one wall-time budget made apart)")
    args = ap.parse_args()
    if args.runs:
        return report(args, *recorded(args.runs))
    budget = {a: args.steps for a in args.algos}
    for pair in args.steps_for:
        algo, _, n = pair.partition("=")
        if algo not in budget or not n.isdigit():
            ap.error(f"--steps-for takes ALGO=N with ALGO one of {', '.join(args.algos)}, not {pair!r}")
        budget[algo] = int(n)

    harness = [sys.executable, "-m", "harness"]
    runs: dict[str, list[Path]] = {a: [] for a in args.algos}
    started = []
    for algo in args.algos:
        for seed in args.seeds:
            cmd = harness + ["run", "--task", args.task, "--algo", algo, "--set", f"task.reward={args.reward}",
                             "--steps", str(budget[algo]), "--seed", str(seed),
                             "--set", f"run.eval_episodes={args.eval_episodes}", "--set", "run.progress=false",
                             "--results", args.out]
            for pair in args.sets:
                section = pair.split(".", 1)[0]
                if section == algo or section not in args.algos:
                    cmd += ["--set", pair]
            print("+", " ".join(cmd), flush=True)
            if args.dry_run:
                continue
            started.append((algo, seed, subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)))
            if not args.parallel:
                if not _finish(*started[-1], runs, args.out):
                    return 1
    if args.dry_run:
        return 0
    if args.parallel and not all([_finish(*s, runs, args.out) for s in started]):
        return 1

    return report(args, runs, budget)


def recorded(dirs: list[Path]) -> tuple[dict[str, list[Path]], dict[str, int]]:
    """The runs of ``--runs`` by algorithm, and each algorithm's largest budget."""
    runs: dict[str, list[Path]] = {}
    budget: dict[str, int] = {}
    for d in dirs:
        config = json.loads((d / "config.json").read_text())
        runs.setdefault(config["algo"], []).append(d)
        budget[config["algo"]] = max(budget.get(config["algo"], 0), int(config["steps"]))
    return runs, budget


def report(args, runs: dict[str, list[Path]], budget: dict[str, int]) -> int:
    """The learning-curve table, DNE's generations, then the leaderboard of the runs' store."""
    harness = [sys.executable, "-m", "harness"]
    metrics = {a: [read_metrics(d) for d in dirs] for a, dirs in runs.items()}
    steps = max(budget.values())
    columns = []
    if "dne" in metrics:
        columns += [("dne elite", binned(metrics["dne"], args.metric, steps, args.bins)),
                    ("dne population", binned(metrics["dne"], f"population_mean_{args.metric}", steps,
                                              args.bins))]
    for algo in [a for a in runs if a != "dne"]:
        columns.append((f"{algo} episodes", binned(metrics[algo], args.metric, steps, args.bins)))
    seeds = sorted({json.loads((d / "config.json").read_text())["seed"] for ds in runs.values() for d in ds})
    print(f"\n{args.metric} over agent-steps (mean over seeds {', '.join(map(str, seeds))}; "
          "each row: reports up to that step since the previous row)")
    print(f"{'agent-steps':>14}" + "".join(f"{name:>18}" for name, _ in columns))
    for b in range(args.bins):
        step = math.ceil((b + 1) * steps / args.bins)
        print(f"{step:>14,}" + "".join(f"{values[b]:>18.3f}" for _, values in columns))
    if "dne" in metrics:
        print("\nDNE per generation (seed, generation, agent-steps, fitness best / mean, "
              f"elite {args.metric}, population mean {args.metric}):")
        for d, rows in zip(runs["dne"], metrics["dne"]):
            seed = json.loads((d / "config.json").read_text())["seed"]
            for r in rows:
                print(f"  s{seed} g{r.get('generation')} {r['step']:>12,} {r.get('fitness_best', math.nan):10.4g} "
                      f"{r.get('fitness_mean', math.nan):10.4g} {r.get(args.metric, math.nan):8.3f} "
                      f"{r.get(f'population_mean_{args.metric}', math.nan):8.3f}")
    print(flush=True)
    stores = sorted({d.parent.parent for ds in runs.values() for d in ds})
    return max(subprocess.call(harness + ["leaderboard", "--task", args.task, "--results", str(root)])
               for root in stores)


if __name__ == "__main__":
    sys.exit(main())
