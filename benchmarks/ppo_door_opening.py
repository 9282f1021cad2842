"""PPO on key_to_door's door-opening sub-task with R_opendoor (issue 2's learning check).

    python benchmarks/ppo_door_opening.py --steps 2000000 --seeds 0 1 --eval-episodes 20

is the same as, per seed S,

    harness run --task key_to_door --algo ppo --variant door_opening \\
        --set task.reward=opendoor --steps N --seed S --set run.eval_episodes=K --results OUT

followed by ``harness leaderboard --task key_to_door --results OUT``. Prints each
seed's evaluation success rate and mean episode length (random opens the door
in none of 20 episodes; the heuristic in all, in about 60 steps).
"""

from __future__ import annotations

import argparse
import subprocess
import sys


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2_000_000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--eval-episodes", type=int, default=20)
    ap.add_argument("--out", default="results/bench_ppo_door_opening")
    args = ap.parse_args()
    harness = [sys.executable, "-m", "harness"]
    for seed in args.seeds:
        cmd = harness + ["run", "--task", "key_to_door", "--algo", "ppo", "--variant", "door_opening",
                         "--set", "task.reward=opendoor", "--steps", str(args.steps), "--seed", str(seed),
                         "--set", f"run.eval_episodes={args.eval_episodes}", "--set", "run.progress=false",
                         "--results", args.out]
        print("+", " ".join(cmd), flush=True)
        if subprocess.call(cmd) != 0:
            return 1
    return subprocess.call(harness + ["leaderboard", "--task", "key_to_door", "--results", args.out])


if __name__ == "__main__":
    sys.exit(main())
