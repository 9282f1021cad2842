"""A short learning check: PPO with the dense reward and self-play on volleyball, Table 4.3's
options, then 200 games against ``random``; prints the training curve.

    python -m benchmarks.investigations.volleyball_dense_check --steps 200000 --games 200

is, besides the curve, the same as

    harness run --task volleyball --algo ppo --set task.reward=dense --steps 200000 --seed 0 \\
        --set ppo.buffer_size=20480 --set ppo.batch_size=2048 --set ppo.learning_rate=2e-4 \\
        --set ppo.gamma=0.96 --set ppo.clip_range=0.15 --set run.progress=false --results OUT
    harness match RUN random --games 200 --results OUT

The curve reads the run's metrics.jsonl (one row per finished training episode, both teams the
learner or a snapshot of it): per window of agent-steps the mean episode length, touches and
balls sent over the net per episode (the dense reward's event, both teams), and the learner's
Elo against its snapshots. The thesis's PPO-dense episodes grow from about 20 steps to about
180 and its Elo to about 1450 over millions of steps; at a budget of minutes, look for the
direction. The thesis's experiment itself (PPO dense by self-play, then matches against
``random`` and ``heuristic``) is suites/chapter4.toml's grid ``sim1_ppo``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

# Table 4.3's PPO options; train, _newest_run and HARNESS came from the former
# benchmarks/volleyball_selfplay.py (now suites/chapter4.toml), unchanged.
TABLE_4_3 = ["ppo.buffer_size=20480", "ppo.batch_size=2048", "ppo.learning_rate=2e-4",
             "ppo.gamma=0.96", "ppo.clip_range=0.15"]


def _newest_run(out: str) -> str:
    from leaderboard.store import Store

    with Store(Path(out) / "leaderboard.sqlite") as store:
        runs = store.runs(task="volleyball")
    if not runs:
        raise SystemExit(f"no volleyball run recorded in {out}")
    return runs[-1]["run_id"]


HARNESS = [sys.executable, "-m", "harness"]


def train(args) -> int:
    """PPO dense self-play with Table 4.3's options (``args``: steps, seed, sets, out);
    the command's exit code."""
    cmd = HARNESS + ["run", "--task", "volleyball", "--algo", "ppo", "--steps", str(args.steps),
                     "--seed", str(args.seed), "--set", "task.reward=dense",
                     "--set", "run.progress=false", "--results", args.out]
    for option in TABLE_4_3 + args.sets:
        cmd += ["--set", option]
    print("+", " ".join(cmd), flush=True)
    return subprocess.call(cmd)

AGENTS = ("blue_0", "blue_1", "purple_0", "purple_1")


def curve(metrics_file: Path, windows: int) -> None:
    rows = [json.loads(line) for line in metrics_file.read_text().splitlines() if line.strip()]
    episodes = [r for r in rows if "length" in r]
    if not episodes:
        print("no finished training episode recorded")
        return
    last = max(r["step"] for r in episodes)
    edges = np.linspace(0, last, windows + 1)
    print("| agent-steps | episodes | mean length | touches / episode | over the net / episode | Elo |")
    print("|---|---|---|---|---|---|")
    for lo, hi in zip(edges[:-1], edges[1:]):
        win = [r for r in episodes if lo < r["step"] <= hi or (lo == 0 and r["step"] == 0)]
        if not win:
            continue
        over = [sum(r.get(f"attacks_{a}", 0.0) for a in AGENTS) for r in win]
        elo = [r["elo"] for r in win if "elo" in r]
        print(f"| {int(lo):,}–{int(hi):,} | {len(win)} | {np.mean([r['length'] for r in win]):.1f} | "
              f"{np.mean([r.get('hits', 0.0) for r in win]):.2f} | {np.mean(over):.3f} | "
              f"{f'{elo[-1]:.0f}' if elo else ''} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=200_000, help="training budget, learner agent-steps")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--games", type=int, default=200, help="games against random")
    ap.add_argument("--windows", type=int, default=5, help="rows of the training curve")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="extra option for the run; repeatable")
    ap.add_argument("--out", default="results/bench_volleyball_dense_check")
    ap.add_argument("--no-train", action="store_true", help="skip training; use --run")
    ap.add_argument("--run", help="run id (default: the newest volleyball run in --out)")
    args = ap.parse_args()
    harness = HARNESS
    if not args.no_train and train(args) != 0:
        return 1
    run_id = args.run or _newest_run(args.out)
    curve(Path(args.out) / "runs" / run_id / "metrics.jsonl", args.windows)
    cmd = harness + ["match", run_id, "random", "--games", str(args.games), "--seed", str(args.seed),
                     "--results", args.out]
    print("+", " ".join(cmd), flush=True)
    return subprocess.call(cmd)


if __name__ == "__main__":
    sys.exit(main())
