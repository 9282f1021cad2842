"""PPO with the dense reward and self-play on volleyball, then matches against the anchors.

    python benchmarks/volleyball_selfplay.py --steps 1000000 --seed 0 --games 200

is the same as

    harness run --task volleyball --algo ppo --set task.reward=dense --steps 1000000 --seed 0 \\
        --set ppo.buffer_size=20480 --set ppo.batch_size=2048 --set ppo.learning_rate=2e-4 \\
        --set ppo.gamma=0.96 --set ppo.clip_range=0.15 --set run.progress=false --results OUT
    harness match RUN random --games 200 --results OUT
    harness match RUN heuristic --games 200 --results OUT
    harness leaderboard --task volleyball --results OUT

with RUN the new run's id. PPO's options are Table 4.3's (256 units, 2 layers are
ppo's defaults); self-play's are Table 4.1's (ppo.selfplay_* defaults). The
learner's Elo against its snapshots is the run's ``elo`` metric; the matches
rate it against ``random`` (held at 1200) and the scripted ``heuristic``.
``--set`` adds options (``--set task.n_rays=20 --set ppo.attention=true`` is
Sim. 2 with attention); ``--no-train --run RUN`` only plays the matches.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

TABLE_4_3 = ["ppo.buffer_size=20480", "ppo.batch_size=2048", "ppo.learning_rate=2e-4",
             "ppo.gamma=0.96", "ppo.clip_range=0.15"]


def _newest_run(out: str) -> str:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1_000_000, help="training budget, learner agent-steps")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--games", type=int, default=200, help="games against each anchor")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="extra option for the run; repeatable")
    ap.add_argument("--out", default="results/bench_volleyball_selfplay")
    ap.add_argument("--no-train", action="store_true", help="skip training; play the matches of --run")
    ap.add_argument("--run", help="run id to play (default: the newest volleyball run in --out)")
    args = ap.parse_args()
    harness = HARNESS
    if not args.no_train and train(args) != 0:
        return 1
    run_id = args.run or _newest_run(args.out)
    for anchor in ("random", "heuristic"):
        cmd = harness + ["match", run_id, anchor, "--games", str(args.games), "--seed", str(args.seed),
                         "--results", args.out]
        print("+", " ".join(cmd), flush=True)
        if subprocess.call(cmd) != 0:
            return 1
    return subprocess.call(harness + ["leaderboard", "--task", "volleyball", "--results", args.out])


if __name__ == "__main__":
    sys.exit(main())
