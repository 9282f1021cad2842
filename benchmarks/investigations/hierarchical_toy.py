"""hrl, hil and flat sparse PPO on the two-stage toy task of the tests (KeyCorridor), per seed.

    OMP_NUM_THREADS=1 python -m benchmarks.investigations.hierarchical_toy --seeds 0 1 2 --results /tmp/hier_toy

The same settings as ``tests/test_hierarchical.py``: sub-controllers (key, door) trained
as stage runs of 10,000 agent-steps each; ``hrl`` 10,000 high-level steps of 6-step
options (60,000 task steps); ``hil`` 40,000 agent-steps imitating the gathered
sub-controller demonstrations (discriminator D(s, a), learning rate 1e-3) with the
sparse reward; flat ``ppo`` with the sparse
reward 60,000 agent-steps. Prints evaluation success and episode length (20
deterministic episodes) per method and seed as a Markdown table.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))

import toy_task  # noqa: E402

from harness.run import RunSpec, open_store, run  # noqa: E402

SMALL = ["ppo.hidden_units=32", "ppo.buffer_size=512", "ppo.batch_size=64", "ppo.learning_rate=1e-3",
         "run.eval_episodes=20", "run.n_envs=4", "run.progress=false"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--results", default="results-hierarchical-toy")
    parser.add_argument("--hil-set", dest="hil_sets", action="append", default=[],
                        metavar="KEY=VALUE", help="one more --set for hil (e.g. "
                        "gail.use_actions=false: the state-only discriminator); repeatable")
    args = parser.parse_args()
    pm, registry = toy_task.corridor_plugins()
    rows = []
    for seed in args.seeds:
        def go(algo, steps, sets):
            t = time.time()
            r = run(RunSpec.from_sources(task="key_corridor", algo=algo, steps=steps, seed=seed,
                                         sets=SMALL + sets), results=args.results, pm=pm,
                    registry=registry)
            means = r.evaluation.mean() if r.evaluation else {}
            rows.append((algo, seed, steps, means.get("success", float("nan")),
                         means.get("length", float("nan")), time.time() - t))
            return r

        hrl = go("hrl", 10_000, ["hier.subcontroller_steps=10000", "hier.option_steps=6"])
        with open_store(args.results) as store:
            subs = ",".join(s["run_id"] for s in store.stages(hrl.run_id))
        go("hil", 40_000, [f"hier.subcontrollers={subs}", "gail.demo_episodes=10",
                           "gail.learning_rate=1e-3", "gail.use_actions=true", *args.hil_sets])
        go("ppo", 60_000, [])
    print("\n| method | seed | high-level agent-steps | success (20 episodes) | episode length | seconds |")
    print("|---|---|---|---|---|---|")
    for algo, seed, steps, success, length, seconds in rows:
        print(f"| {algo} | {seed} | {steps:,} | {success:.2f} | {length:.1f} | {seconds:.0f} |")


if __name__ == "__main__":
    main()
