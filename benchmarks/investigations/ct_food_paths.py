"""Where a collective_transport policy moves the food: plays a recorded run's policy (DNE's
elite, say) on evaluation seeds and prints, per food item, its distance from the nest at the
start and the end, the metres it moved toward the nest and away from it (sums of the
per-step decreases and increases of that distance), the episode's return summed over robots
(DNE's fitness) and the robot-steps paid the +2 nestward-push reward, split by where the
paid robot stood: behind the item it touches (on its far side from the nest: the
robot-to-item direction within 90° of the item-to-nest one, so its push points nestward)
or on the item's nest side (pressing outward, paid while the item moves nestward anyway:
it rebounds, or others push it).

    OMP_NUM_THREADS=1 python -m benchmarks.investigations.ct_food_paths RUN_DIR [--seeds 10000 10001]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

from harness import plugins  # noqa: E402
from harness.run.matches import policy_of_run_dir  # noqa: E402
from tasks.collective_transport import NEST_CENTER  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir")
    p.add_argument("--seeds", type=int, nargs="+", default=[10000, 10001])
    args = p.parse_args()
    policy, resolved = policy_of_run_dir(args.run_dir, plugins.get()[1])
    print("| seed | steps | return (sum over robots) | robot-steps paid +2 | distance start → end (m) "
          "| moved toward the nest (m) | moved away (m) | paid +2 from behind / from the nest side |")
    print("|---|---|---|---|---|---|---|---|")
    for seed in args.seeds:
        env = resolved.make_env(seed)
        obs, _ = env.reset(seed=seed)
        food, paid, total, steps = [env.world.body_positions().copy()], 0, 0.0, 0
        behind = nest_side = 0
        while env.agents:
            obs, rewards, *_ = env.step(policy.act(env, obs))
            r = np.fromiter(rewards.values(), float)
            paid_now = r > 1.0               # only the +2 push lifts a step's reward above 1
            paid += int(paid_now.sum())
            if paid_now.any():
                w = env.world
                fp, rp = w.body_positions(), w.robot_positions()
                touch = w.robot_body_contacts()[paid_now]                # (paid, food)
                rel = fp[None, :, :] - rp[paid_now][:, None, :]          # robot -> item
                out = NEST_CENTER - fp                                    # item -> nest
                from_behind = ((np.einsum("pfk,fk->pf", rel, out) > 0) & touch).any(axis=1)
                behind += int(from_behind.sum())
                nest_side += int((~from_behind).sum())
            total += float(r.sum())
            steps += 1
            food.append(env.world.body_positions().copy())
        d = np.linalg.norm(np.array(food) - NEST_CENTER, axis=2)
        dd = np.diff(d, axis=0)
        fmt = lambda v: ", ".join(f"{x:.1f}" for x in v)  # noqa: E731
        print(f"| {seed} | {steps} | {total:.0f} | {paid} | {fmt(d[0])} → {fmt(d[-1])} | "
              f"{fmt((-dd).clip(min=0).sum(0))} | {fmt(dd.clip(min=0).sum(0))} | {behind} / {nest_side} |")
        env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
