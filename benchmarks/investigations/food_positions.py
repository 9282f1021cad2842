"""Where a key_to_door policy leaves the food: plays a recorded run's policy on evaluation
seeds and prints the food positions at the start, after 500 and 2000 steps and at the end,
and the robots' mean position (a probe of what a transport controller does).

    OMP_NUM_THREADS=1 python -m benchmarks.investigations.food_positions RUN_DIR [--seeds 10000 10001 10002]

The goal area is x ≥ 7.5, 1.5 ≤ y ≤ 4.5, behind the inner wall at x = 7 whose door spans
2.25 ≤ y ≤ 3.75 (tasks/key_to_door.py).
"""

from __future__ import annotations

import argparse

import numpy as np

from harness import plugins
from harness.run.matches import policy_of_run_dir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir")
    parser.add_argument("--seeds", type=int, nargs="+", default=[10000, 10001, 10002])
    args = parser.parse_args()
    policy, resolved = policy_of_run_dir(args.run_dir, plugins.get()[1])
    for seed in args.seeds:
        env = resolved.make_env(seed)
        obs, _ = env.reset(seed=seed)
        food = lambda: np.round(env.world.body_positions(), 2).tolist()  # noqa: E731
        print(f"seed {seed}: start food {food()}")
        t = 0
        while env.agents:
            obs, *_ = env.step(policy.act(env, obs))
            t += 1
            if t in (500, 2000):
                print(f"  step {t}: food {food()}")
        print(f"  end (step {t}): food {food()}, robots' mean position "
              f"{np.round(env.world.robot_positions().mean(0), 2).tolist()}")
        env.close()


if __name__ == "__main__":
    main()
