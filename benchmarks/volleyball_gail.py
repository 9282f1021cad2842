"""Thesis Simulation 1 (SPEC ch. 4, Table 4.2) at a stated budget: PPO sparse, PPO dense
(the expert), PPO-GAIL sparse imitating it, and PPO-GAIL imitating the scripted heuristic.

    OMP_NUM_THREADS=1 python benchmarks/volleyball_gail.py --steps 500000 --games 200 \
        --results /tmp/vg

Each training run is a normal ``harness run`` (Table 4.3 settings, self-play); the
``ppo_gail`` run trains its PPO-dense expert as a stage run of ``--steps`` first. Then
``harness match`` games: every policy against ``random``, PPO-GAIL against its expert.
Prints, per policy: Elo at the end of training (ML-Agents' sequential self-play Elo),
mean training episode length over the first and the last 10 % of episodes, evaluation
passes per 100 rounds, and the win rates, as one Markdown table (docs/RESULTS.md).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from harness.run import RunSpec, match, open_store, run


def _series(store, run_id, key):
    return [v for _, v in store.metric_series(run_id, key)]


def _describe(store, run_id):
    lengths = _series(store, run_id, "length")
    elo = _series(store, run_id, "elo")
    k = max(1, len(lengths) // 10)
    evaluation = store.latest_evaluation(run_id) or {"episodes": []}
    passes = [e.get("passes", np.nan) for e in evaluation["episodes"]]
    hits = [e.get("hits", np.nan) for e in evaluation["episodes"]]
    return {"elo_end": elo[-1] if elo else float("nan"),
            "length_first": float(np.mean(lengths[:k])) if lengths else float("nan"),
            "length_last": float(np.mean(lengths[-k:])) if lengths else float("nan"),
            "episodes": len(lengths),
            "eval_passes_per_100": 100 * float(np.nanmean(passes)) if passes else float("nan"),
            "eval_hits": float(np.nanmean(hits)) if hits else float("nan")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=500_000)
    parser.add_argument("--games", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--results", default="results-volleyball-gail")
    args = parser.parse_args()
    common = ["run.eval_episodes=20"]
    plan = {
        "ppo_gail": ("ppo_gail", [f"gail.expert_steps={args.steps}"]),
        "ppo_sparse": ("ppo", ["task.reward=sparse"]),
        "ppo_gail_heuristic": ("ppo_gail", ["gail.expert=heuristic"]),
    }
    runs: dict[str, str] = {}
    started = time.time()
    for label, (algo, sets) in plan.items():
        t = time.time()
        result = run(RunSpec.from_sources(task="volleyball", algo=algo, steps=args.steps,
                                          seed=args.seed, sets=common + sets), results=args.results)
        runs[label] = result.run_id
        print(json.dumps({"label": label, "run": result.run_id, "status": result.status,
                          "seconds": round(time.time() - t)}), flush=True)
    with open_store(args.results) as store:
        expert = [s for s in store.stages(runs["ppo_gail"]) if s["stage"] == "expert"]
        runs = {"ppo_dense (expert)": expert[0]["run_id"], **runs}
    rows = {}
    for label, run_id in runs.items():
        games = match(run_id, "random", games=args.games, seed=args.seed, results=args.results)
        rows[label] = {"run": run_id, "vs_random": games.count("a") / len(games.games)}
    head = match(runs["ppo_gail"], runs["ppo_dense (expert)"], games=args.games, seed=args.seed,
                 results=args.results)
    rows["ppo_gail"]["vs_expert"] = head.count("a") / len(head.games)
    with open_store(args.results) as store:
        for label, row in rows.items():
            row.update(_describe(store, row["run"]))
    print(f"\nvolleyball Simulation 1, {args.steps:,} agent-steps per training run, seed {args.seed}, "
          f"{args.games} games per match; {time.time() - started:.0f} s\n")
    print("| policy | Elo at end | episode length first → last 10 % | eval passes / 100 rounds "
          "| win rate vs random | vs PPO-dense expert |")
    print("|---|---|---|---|---|---|")
    for label, r in rows.items():
        print(f"| {label} | {r['elo_end']:.0f} | {r['length_first']:.1f} → {r['length_last']:.1f} "
              f"({r['episodes']} episodes) | {r['eval_passes_per_100']:.1f} | {r['vs_random']:.1%} "
              f"| {r.get('vs_expert', float('nan')):.1%} |")
    print(json.dumps(rows, indent=1, default=str))


if __name__ == "__main__":
    main()
