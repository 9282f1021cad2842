"""Thesis Simulation 2 (SPEC ch. 4, Table 4.6) at a stated budget: PPO-GAIL with 6 / 20 /
100 front IR sensors, without and with the entity attention layer.

    OMP_NUM_THREADS=1 python benchmarks/volleyball_sim2.py --steps 200000 --games 200 \
        --results /tmp/vs2

Each training run is a normal ``harness run --algo ppo_gail`` with the sparse reward by
self-play (Table 4.3 settings from the volleyball preset), ``task.n_rays=N`` and
``ppo.attention`` off or on (the layer then sits in front of the actor, the critic and
the discriminator). The expert is the scripted heuristic (``gail.expert=heuristic``,
50 demonstration episodes recorded by each run with its own sensors), not a PPO-dense
controller as in the thesis: at the budgets affordable here PPO-dense learns nothing
(docs/RESULTS.md, Simulation 1), so it would be no expert.

Then ``harness match`` games: every policy against ``random``, and the thesis's head to
head, 100 IR sensors with attention against 100 without (thesis: 167 of 200, 83.5 %).
Prints per configuration: the learner's self-play Elo at the end of training (ML-Agents'
sequential Elo, as Table 4.6), the mean training episode length over the first and the
last 10 % of episodes, the win rate against random, and the head-to-head, as Markdown.
"""

from __future__ import annotations

import argparse
import json
import os
import time

from benchmarks.volleyball_gail import _describe
from harness.run import RunSpec, match, open_store, run

THESIS = {"ir6": "6 IR, no attention", "ir20": "20 IR: lower than 6 without attention",
          "ir100": "100 IR: lower still", "ir6_att": "6 IR: attention does not help",
          "ir20_att": "20 IR: attention raises Elo", "ir100_att": "100 IR: attention raises Elo"}


def _finished(results, n_rays, attention, steps):
    """The newest finished ppo_gail run in ``results`` with these sensors, attention, steps."""
    if not os.path.exists(os.path.join(results, "leaderboard.sqlite")):
        return None
    with open_store(results) as store:
        for r in reversed(store.runs(task="volleyball", status="finished")):
            sections = r["config"]["sections"]
            if (r["algo"] == "ppo_gail" and not r.get("parent_run") and r["steps_budget"] == steps
                    and sections["task"].get("n_rays") == n_rays
                    and bool(sections.get("ppo_gail", {}).get("attention")) == attention):
                return r["run_id"]
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--games", type=int, default=200)
    parser.add_argument("--random-games", type=int, default=100)
    parser.add_argument("--rays", default="6,20,100")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--results", default="results-volleyball-sim2")
    parser.add_argument("--only", default="",
                        help="comma-separated configurations to train (e.g. ir6,ir6_att; default all)")
    parser.add_argument("--reuse", action="store_true",
                        help="use a finished run of a configuration (same rays, attention and "
                             "steps) already in --results instead of training it again")
    args = parser.parse_args()
    common = ["run.eval_episodes=20", "run.progress=false", "task.reward=sparse",
              "gail.expert=heuristic"]
    runs: dict[str, str] = {}
    started = time.time()
    only = {x for x in args.only.split(",") if x}
    for n in [int(x) for x in args.rays.split(",")]:
        for attention in (False, True):
            label = f"ir{n}" + ("_att" if attention else "")
            if only and label not in only:
                continue
            if args.reuse:
                found = _finished(args.results, n, attention, args.steps)
                if found:
                    runs[label] = found
                    print(json.dumps({"label": label, "run": found, "status": "reused"}), flush=True)
                    continue
            t = time.time()
            result = run(RunSpec.from_sources(
                task="volleyball", algo="ppo_gail", steps=args.steps, seed=args.seed,
                sets=common + [f"task.n_rays={n}", f"ppo.attention={str(attention).lower()}"]),
                results=args.results)
            runs[label] = result.run_id
            print(json.dumps({"label": label, "run": result.run_id, "status": result.status,
                              "seconds": round(time.time() - t)}), flush=True)
    rows = {}
    for label, run_id in runs.items():
        games = match(run_id, "random", games=args.random_games, seed=args.seed, results=args.results)
        rows[label] = {"run": run_id, "vs_random": games.count("a") / len(games.games)}
    for label in list(rows):  # with attention against without, the same sensors
        if label.endswith("_att") and label[:-4] in runs:
            head = match(runs[label], runs[label[:-4]], games=args.games, seed=args.seed,
                         results=args.results)
            rows[label]["vs_plain"] = head.count("a") / len(head.games)
            rows[label]["vs_plain_games"] = len(head.games)
    with open_store(args.results) as store:
        for label, row in rows.items():
            row.update(_describe(store, row["run"]))
    print(f"\nvolleyball Simulation 2, PPO-GAIL (heuristic expert), {args.steps:,} agent-steps per "
          f"run, seed {args.seed}; {time.time() - started:.0f} s\n")
    print("| configuration | Elo at end | episode length first → last 10 % | win rate vs random "
          f"({args.random_games} games) | with attention vs without (same sensors) | thesis |")
    print("|---|---|---|---|---|---|")
    for label, r in rows.items():
        head = (f"{r['vs_plain']:.1%} of {r['vs_plain_games']}" if "vs_plain" in r else "")
        print(f"| {label} | {r['elo_end']:.0f} | {r['length_first']:.1f} → {r['length_last']:.1f} "
              f"({r['episodes']} episodes) | {r['vs_random']:.1%} | {head} | {THESIS.get(label, '')} |")
    print(json.dumps(rows, indent=1, default=str))


if __name__ == "__main__":
    main()
