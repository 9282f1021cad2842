"""Where Table 3.2's image reward pays 2.5: one robot just touching a food item and facing its
centre, from every side round it, with the item moved nearer and nearer the nest.

Usage (the repository's venv; a few seconds)::

    python scripts/image_reward_poses.py [--nest-view pixels|fov] [--camera 32] [--backend pymunk]

Food item 0 is placed at each distance from the nest centre (15 m is the ring; 5 m the nest's
rim), the other items out of the way in the arena's corners; robot 0 is put 0.02, 0.15 and
0.3 m from its rim on 36 sides, facing the item's centre, the other robot in a corner, and one
``STAY`` step is taken. Printed per distance: the share of those 108 poses paid 2.5, 1.5 and
0, and the sides paid 2.5 (degrees round the item, 0 = straight beyond it, away from the
nest). The task's docstring (tasks/collective_transport.py, "The same geometry") quotes it.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

DISTANCES = (15.0, 10.0, 7.5, 5.0, 2.5, 0.0)
SIDES = np.linspace(0.0, 2 * math.pi, 36, endpoint=False)
GAPS = (0.02, 0.15, 0.3)
BEARING = math.pi / 4   # the direction from the nest centre the item is moved along


def shares(nest_view: str, backend: str = "pymunk", camera: int = 32,
           distances=DISTANCES) -> list[dict]:
    """Per distance: ``{"distance", "2.5", "1.5", "0", "sides_2.5"}`` over the 108 poses."""
    from harness import plugins
    from tasks.collective_transport import (ARENA_HALF, FOOD_SIZE, NEST_CENTER, ROBOT_RADIUS, STAY,
                                            CollectiveTransport)

    registry = plugins.build(entry_points=False)[1]
    env = CollectiveTransport(backend=registry.backends[backend], variant="standard",
                              config=dict(reward="image", nest_view=nest_view, stay_action=True,
                                          n_robots=2, camera_width=camera, camera_height=camera))
    corners = np.array([[-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]]) * (ARENA_HALF - 4.0)
    reach = FOOD_SIZE / 2 + ROBOT_RADIUS
    out = []
    for d in distances:
        food = np.vstack([NEST_CENTER + d * np.array([math.cos(BEARING), math.sin(BEARING)]), corners])
        env._food_positions = lambda food=food: food.copy()   # the scene's items, placed
        paid, sides = [], []
        for side in SIDES:
            u = np.array([math.cos(side), math.sin(side)])
            for gap in GAPS:
                env.reset(seed=0)
                w = env.world
                pos = np.array([food[0] + u * (reach + gap), [ARENA_HALF - 2.0, ARENA_HALF - 2.0]])
                w.set_robot_poses(pos, np.array([math.atan2(-u[1], -u[0]), 0.0]))
                _, rewards, *_ = env.step({a: STAY for a in env.agents})
                paid.append(rewards["robot_0"])
                sides.append((math.degrees(side - BEARING) + 180.0) % 360.0 - 180.0)
        paid, sides = np.array(paid), np.array(sides)
        out.append({"distance": d, "2.5": float(np.mean(paid == 2.5)), "1.5": float(np.mean(paid == 1.5)),
                    "0": float(np.mean(paid == 0.0)),
                    "sides_2.5": sorted({round(float(s)) for s in sides[paid == 2.5]})})
    env.close()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nest-view", choices=("pixels", "fov"), default="pixels")
    ap.add_argument("--camera", type=int, default=32, help="image width and height, pixels "
                    "(the task's default 32; the thesis's 128)")
    ap.add_argument("--backend", default="pymunk")
    args = ap.parse_args(argv)
    print(f"nest_view={args.nest_view}, {args.camera}x{args.camera} camera, backend {args.backend}: "
          f"robot 0 touching food item 0 and facing its centre, {len(SIDES) * len(GAPS)} poses "
          "per distance")
    for row in shares(args.nest_view, args.backend, args.camera):
        s = row["sides_2.5"]
        where = f"sides {s[0]}..{s[-1]} deg" if s else "no side"
        if s and len(s) < len(SIDES) and min(map(abs, s)) > 10:
            where = f"sides ±{min(map(abs, s))}..{max(map(abs, s))} deg"
        print(f"  item {row['distance']:4.1f} m from the nest centre: 2.5 in {row['2.5']:.0%} of poses, "
              f"1.5 in {row['1.5']:.0%}, 0 in {row['0']:.0%}; 2.5 from {where}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
