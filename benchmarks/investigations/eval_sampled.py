"""A recorded run's policy evaluated twice: greedy (the most probable action, SB3's
convention and the project's default) and sampled (``<algo>.deterministic=false``: actions
drawn from the policy, as ML-Agents' inference does). Nothing is recorded.

    python -m benchmarks.investigations.eval_sampled RUN_ID [RUN_ID ...] --results DIR --episodes 20

Prints per run and mode: successes, mean episode length and each episode's length, on the
run's own evaluation seeds (``run.eval_seed`` on).
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", metavar="RUN_ID")
    p.add_argument("--results", default=None, help="results directory (default: $HARNESS_RESULTS, else ./results)")
    p.add_argument("--episodes", type=int, default=20)
    args = p.parse_args()

    from harness import plugins
    from harness.run.evaluation import evaluate
    from harness.run.matches import policy_of_run_dir
    from harness.run.results import load_run, open_store, store_of_run
    from harness.run.lifecycle import apply_threads

    apply_threads(1, 1)
    registry = plugins.get()[1]
    print("| run | actions | success | mean length | episode lengths | wall (s) |")
    print("|---|---|---|---|---|---|")
    for run_id in args.runs:
        root = store_of_run(args.results, run_id)
        with open_store(root) as store:
            stored = load_run(store, run_id, root)
        for mode in ("greedy", "sampled"):
            config = copy.deepcopy(stored.config)
            section = config["sections"].setdefault(config["algo"], {})
            section["deterministic"] = mode == "greedy"
            policy, resolved = policy_of_run_dir(stored.run_dir, registry, config=config, name=run_id)
            t = time.time()
            ev = evaluate(policy, resolved.make_env, episodes=args.episodes, seed=resolved.run_config.eval_seed)
            lengths = [int(e["length"]) for e in ev.episodes]
            wins = sum(bool(e.get("success")) for e in ev.episodes)
            print(f"| {run_id} | {mode} | {wins}/{len(lengths)} | {sum(lengths) / len(lengths):.1f} | "
                  f"{json.dumps(lengths)} | {time.time() - t:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
