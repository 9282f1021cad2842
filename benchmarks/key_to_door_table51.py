"""Thesis Table 5.1 (SPEC ch. 5) at a stated budget: the six key-to-door experiments.

    OMP_NUM_THREADS=1 python benchmarks/key_to_door_table51.py --sub-steps 500000 \
        --steps 500000 --results /tmp/t51
    # sub-controllers (and flat PPO runs) already recorded in --results: pass their ids
    OMP_NUM_THREADS=1 python benchmarks/key_to_door_table51.py --steps 600000 --results /tmp/t51 \
        --subcontrollers OPENDOOR_RUN,TRANSPORT_RUN --flat SPARSE_RUN,DENSE_RUN

1. PPO, R_sparse; 2. PPO, R_dense; 3. HRL; 4. HIL (fixed button); 5. HRL and
6. HIL with ``task.button=random`` for the high-level controller. The two
sub-controllers (opendoor on door_opening, transport on transport, fixed button)
are trained once, as the stages of experiment 3, and passed to 4-6 with
``hier.subcontrollers``. Every run uses Table 5.2's PPO settings (the key_to_door
preset). Prints per experiment: evaluation success and mean episode length (the
thesis's measure: 4000 = the limit, PPO fails; ≈500 HRL/HIL; ≈1500 HIL and ≈3500
HRL with the random button), and the mean length of the first and last 10 % of
training episodes, as a Markdown table.
"""

from __future__ import annotations

import argparse
import time
from types import SimpleNamespace

import numpy as np

from harness.run import RunSpec, open_store, run

THESIS = {"ppo sparse": "fails (4000)", "ppo dense": "fails, camps on the button (4000)",
          "hrl": "≈500", "hil": "≈500", "hrl, random button": "≈3500",
          "hil, random button": "≈1500"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sub-steps", type=int, default=500_000)
    parser.add_argument("--steps", type=int, default=500_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--results", default="results-table51")
    parser.add_argument("--subcontrollers", default="",
                        help="recorded opendoor,transport runs to use instead of training them")
    parser.add_argument("--table-only", action="store_true",
                        help="train nothing: print the table of the newest finished runs in "
                             "--results that match each experiment (with --subcontrollers)")
    parser.add_argument("--flat", default="",
                        help="recorded PPO sparse,dense runs (the same --steps) to report instead "
                             "of training them")
    args = parser.parse_args()
    common = [f"run.eval_episodes={args.eval_episodes}", "run.progress=false"]
    out = {}

    def go(label, algo, sets):
        t = time.time()
        r = run(RunSpec.from_sources(task="key_to_door", algo=algo, steps=args.steps, seed=args.seed,
                                     sets=common + sets), results=args.results)
        out[label] = (r, time.time() - t)
        print(f"{label}: {r.run_id} {r.status} in {time.time() - t:.0f} s", flush=True)
        return r

    def given_stages():
        with open_store(args.results) as store:
            return [{**store.get_run(r), "stage": name} for name, r in
                    zip(("opendoor", "transport"), args.subcontrollers.split(","))]

    stages = given_stages() if args.subcontrollers else []
    if args.table_only:  # the newest finished run of each experiment at --steps
        want = {"hrl": ("hrl", "fixed", "sparse"), "hil": ("hil", "fixed", "sparse"),
                "hrl, random button": ("hrl", "random", "sparse"),
                "hil, random button": ("hil", "random", "sparse"),
                "ppo sparse": ("ppo", "fixed", "sparse"), "ppo dense": ("ppo", "fixed", "dense")}
        with open_store(args.results) as store:
            runs = [r for r in store.runs(task="key_to_door", status="finished")
                    if not r.get("parent_run") and r["variant"] == "full"
                    and r["steps_budget"] == args.steps]
        for label, (algo, button, reward) in want.items():
            match = [r for r in runs if r["algo"] == algo
                     and r["config"]["sections"]["task"].get("button", "fixed") == button
                     and r["config"]["sections"]["task"].get("reward", "sparse") == reward]
            if match:
                out[label] = (SimpleNamespace(run_id=match[-1]["run_id"]), 0.0)
    else:
        if args.subcontrollers:
            subs = args.subcontrollers
            go("hrl", "hrl", [f"hier.subcontrollers={subs}"])
        else:
            hrl = go("hrl", "hrl", [f"hier.subcontroller_steps={args.sub_steps}"])
            with open_store(args.results) as store:
                stages = store.stages(hrl.run_id)
            subs = ",".join(s["run_id"] for s in stages)
        go("hil", "hil", [f"hier.subcontrollers={subs}"])
        go("hrl, random button", "hrl", [f"hier.subcontrollers={subs}", "task.button=random"])
        go("hil, random button", "hil", [f"hier.subcontrollers={subs}", "task.button=random"])
        if args.flat:
            for label, r in zip(("ppo sparse", "ppo dense"), args.flat.split(",")):
                out[label] = (SimpleNamespace(run_id=r), 0.0)
        else:
            go("ppo sparse", "ppo", ["task.reward=sparse"])
            go("ppo dense", "ppo", ["task.reward=dense"])
    subs_text = ("given (their rows)" if args.subcontrollers
                 else f"{args.sub_steps:,} agent-steps each")
    print(f"\nkey_to_door Table 5.1, seed {args.seed}: sub-controllers {subs_text}, high level / "
          f"flat {args.steps:,} agent-steps\n")
    print("| experiment | evaluation success | evaluation length | training length first → last 10 % "
          "| training: door opened, first → last 10 % | training: food delivered, first → last 10 % "
          "| thesis (length) |")
    print("|---|---|---|---|---|---|---|")
    with open_store(args.results) as store:
        for stage in stages:
            ev = store.latest_evaluation(stage["run_id"])
            succ = np.mean([e.get("success", np.nan) for e in ev["episodes"]]) if ev else np.nan
            print(f"| sub-controller {stage['stage']} ({stage['variant']}, "
                  f"{stage.get('steps_done', 0):,} agent-steps) | {succ:.2f} | "
                  f"{np.mean([e.get('length', np.nan) for e in ev['episodes']]) if ev else np.nan:.0f} "
                  f"| | | | |")
        for label, (r, _) in out.items():
            lengths = [v for _, v in store.metric_series(r.run_id, "length")]
            k = max(1, len(lengths) // 10)
            ev = store.latest_evaluation(r.run_id)
            means = ({k: np.mean([e.get(k, np.nan) for e in ev["episodes"]]) for k in ("success", "length")}
                     if ev else {})
            first = np.mean(lengths[:k]) if lengths else np.nan
            last = np.mean(lengths[-k:]) if lengths else np.nan
            ends = []
            for key in ("door_open", "food_delivered"):
                v = [x for _, x in store.metric_series(r.run_id, key)]
                ends.append(f"{np.mean(v[:k]):.2f} → {np.mean(v[-k:]):.2f}" if v else "–")
            print(f"| {label} | {means.get('success', np.nan):.2f} | {means.get('length', np.nan):.0f} "
                  f"| {first:.0f} → {last:.0f} ({len(lengths)} episodes) | {ends[0]} | {ends[1]} "
                  f"| {THESIS[label]} |")


if __name__ == "__main__":
    main()
