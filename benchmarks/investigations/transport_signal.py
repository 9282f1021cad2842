"""What R_transport pays on key_to_door's transport sub-task, and for what (issue #31, queue
item 2: why the PPO transport sub-controller plateaus).

For a policy (``random``, ``heuristic``, ``greedy`` or a recorded run's directory) it plays episodes of
the transport variant under ``task.reward=transport`` and counts, per episode:

- the return per robot (R_transport summed over the episode, averaged over the robots) and
  the steps on which any robot is paid (positive and negative);
- how many robots touch one food item at once (the step's largest crowd on one item) and
  the share of steps with at least ``food_robots_needed`` (4) on one item — the only steps on
  which food can move;
- (``greedy``: the heuristic's swarm pushing each item straight along d_FtoG, the direction
  R_transport pays, instead of by its waypoints through the door; ``east``: every robot
  drives east, +x, the simplest policy a compass allows)
- how far the food moved in all and toward the goal (along d_FtoG), how much of it ends
  against the inner wall beside the door (x > 6.4, outside the doorway's y span), and what
  was delivered.

    OMP_NUM_THREADS=1 python -m benchmarks.investigations.transport_signal random heuristic \
        --episodes 5 [--backend pymunk] [--set KEY=VALUE ...]
    python -m benchmarks.investigations.transport_signal --layouts 300

The goal area is x >= 7.5, 1.5 <= y <= 4.5 behind the inner wall at x = 7, whose door spans
2.25 <= y <= 3.75 (tasks/key_to_door.py); d_FtoG points from the food to the goal's centre
(8.75, 3.0), so for food below y = 2.25 or above 3.75 the straight line runs into the wall.
"""

from __future__ import annotations

import argparse

import numpy as np

from harness import plugins
import tasks.key_to_door_heuristic as h
from tasks.key_to_door import DOOR_WIDTH, DOOR_Y, GOAL_CENTER, INNER_WALL_X, KeyToDoor


_THROUGH_THE_DOOR = h._push_direction


def _policy(name, registry):
    if name == "random":
        return None
    if name in ("heuristic", "greedy", "east"):
        return name
    import json
    from pathlib import Path

    from harness.run.matches import policy_of_run_dir
    run_dir, _, mode = name.partition(":")
    config = json.loads((Path(run_dir) / "config.json").read_text())
    if mode:   # RUN_DIR:sampled or RUN_DIR:greedy
        config["sections"].setdefault(config["algo"], {})["deterministic"] = mode == "greedy"
    policy, _ = policy_of_run_dir(run_dir, registry, config=config)
    return policy


def play(policy, env, seed, rng):
    obs, _ = env.reset(seed=seed)
    c = env.cfg
    heuristic = env.heuristic(env) if policy in ("heuristic", "greedy") else None
    if policy == "greedy":
        # The heuristic's swarm, pushing every item straight along d_FtoG (toward the goal's
        # centre, walls or not) instead of by its waypoints through the door: what R_transport's
        # own direction asks for.
        straight = lambda f, aligned: (np.asarray(GOAL_CENTER) - f) / (  # noqa: E731
            np.linalg.norm(np.asarray(GOAL_CENTER) - f) + 1e-9)
        h._push_direction = straight
    else:
        h._push_direction = _THROUGH_THE_DOOR
    start = env.world.body_positions().copy()
    n = c.n_robots
    ret = np.zeros(n)
    paid_pos = paid_neg = 0
    crowd_hist = np.zeros(c.n_robots + 1, int)
    toward = 0.0
    t = 0
    while env.agents:
        if policy is None:
            acts = {a: int(rng.integers(7)) for a in env.agents}
        elif policy == "east":
            want = np.tile([1.0, 0.0], (n, 1))
            steer = h._steer(want, env.world.robot_headings())
            acts = {a: int(steer[i]) for i, a in enumerate(env.agents)}
        elif heuristic is not None:
            acts = heuristic.act(env, obs)
        else:
            acts = policy.act(env, obs)
        before = env.world.body_positions().copy()
        obs, rew, *_ = env.step(acts)
        r = np.array([rew[a] for a in sorted(rew, key=lambda s: int(s.split("_")[-1]))])
        ret += r
        paid_pos += int((r > 0).any())
        paid_neg += int((r < 0).any())
        touching = env._touching  # (robots, food) bool
        crowd_hist[int(touching.sum(axis=0).max())] += 1
        after = env.world.body_positions()
        d = np.asarray(GOAL_CENTER) - before
        d /= np.linalg.norm(d, axis=1, keepdims=True) + 1e-9
        toward += float(np.einsum("fk,fk->f", after - before, d).sum())
        t += 1
    end = env.world.body_positions()
    lo, hi = DOOR_Y - DOOR_WIDTH / 2, DOOR_Y + DOOR_WIDTH / 2
    at_wall = int(((end[:, 0] > INNER_WALL_X - 0.6) & ((end[:, 1] < lo) | (end[:, 1] > hi))).sum())
    return {
        "length": t, "return_per_robot": float(ret.mean()), "paid_steps+": paid_pos,
        "paid_steps-": paid_neg,
        "crowd>=need": float(crowd_hist[c.food_robots_needed:].sum() / t),
        "max_crowd": int(np.flatnonzero(crowd_hist).max()),
        "moved_m": float(np.linalg.norm(end - start, axis=1).sum()),
        "toward_goal_m": toward, "at_wall": at_wall, "delivered": int(env.delivered.sum()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--layouts", type=int, metavar="N",
                        help="instead: the share of food items, over seeds 0..N-1, whose straight "
                        "line to the goal's centre does not clear the doorway by half its width")
    parser.add_argument("policies", nargs="*", help="random, heuristic, greedy or a run directory "
                        "(RUN_DIR:sampled or RUN_DIR:greedy to choose how its actions are drawn)")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--backend", default="pymunk")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a task option (without 'task.'), e.g. food_robots_needed=1")
    args = parser.parse_args()
    _, registry = plugins.build(entry_points=False)
    if args.layouts:
        env = KeyToDoor(backend=registry.backends[args.backend], variant="transport")
        lo, hi = DOOR_Y - DOOR_WIDTH / 2, DOOR_Y + DOOR_WIDTH / 2
        half, g = env.cfg.food_size / 2, np.asarray(GOAL_CENTER)
        blocked = total = 0
        for seed in range(args.layouts):
            env.reset(seed=seed)
            for f in env.world.body_positions():
                y = f[1] + (INNER_WALL_X - f[0]) / (g[0] - f[0]) * (g[1] - f[1])
                total += 1
                blocked += not (lo + half <= y <= hi - half)
        print(f"{blocked} of {total} food items ({blocked / total:.0%}) on seeds 0-{args.layouts - 1}: "
              f"the straight line to the goal's centre does not clear the doorway")
        return
    cfg = {"reward": "transport", "button": "fixed"}
    for kv in args.set:
        k, v = kv.split("=", 1)
        default = getattr(KeyToDoor.Config(), k)
        cfg[k] = (v.lower() in ("1", "true")) if isinstance(default, bool) else type(default)(v)
    for name in args.policies:
        policy = _policy(name, registry)
        rows = []
        for k in range(args.episodes):
            env = KeyToDoor(backend=registry.backends[args.backend], variant="transport", config=cfg)
            rows.append(play(policy, env, 10000 + k, np.random.default_rng(k)))
            env.close()
            print(name, 10000 + k, {key: round(v, 3) if isinstance(v, float) else v
                                    for key, v in rows[-1].items()}, flush=True)
        mean = {key: round(float(np.mean([r[key] for r in rows])), 3) for key in rows[0]}
        print(f"{name} mean over {args.episodes}: {mean}", flush=True)


if __name__ == "__main__":
    main()
