"""Record a volleyball trajectory, or compare two: did a change move only rounding?

    # the code before (another checkout) and after, the same seeded random actions:
    PYTHONPATH=/path/to/old .venv/bin/python benchmarks/checks/volleyball_trajectory.py record /tmp/old
    PYTHONPATH=. .venv/bin/python benchmarks/checks/volleyball_trajectory.py record /tmp/new
    .venv/bin/python benchmarks/checks/volleyball_trajectory.py compare /tmp/old /tmp/new

``record`` plays ``--episodes`` points (pymunk unless ``--backend``) with random actions
from a fixed generator, each episode reset with its own seed, and writes every step's ball
position and velocity, robot heights and positions, rewards and observations (``.npy``)
and the episode summaries (``.json``). ``compare`` prints the largest difference of each
and how many summaries agree. Made for issue #11's free-flight step (docs/notes/2026-12-speed.md).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

COLUMNS = {"ball position": slice(1, 4), "ball velocity": slice(4, 7), "robot heights": slice(7, 11),
           "robot positions": slice(11, 19), "rewards": slice(19, 23), "observations": slice(23, None)}


def record(out: str, episodes: int, backend: str) -> None:
    from harness import plugins

    _, registry = plugins.build(entry_points=False)
    env = registry.task("volleyball")(backend=registry.backends[backend])
    rng = np.random.default_rng(1)
    rows, summaries = [], []
    env.reset(seed=0)
    while True:
        if not env.agents:
            summaries.append(env.episode_summary())
            if len(summaries) == episodes:
                break
            env.reset(seed=len(summaries))
        a = rng.integers([3, 3, 3, 2], size=(4, 4))
        obs, rew, *_ = env.step({x: a[i] for i, x in enumerate(env.possible_agents)})
        p, v = env.world.ball_state()
        n_obs = env.observation_space("blue_0").shape[0]
        rows.append(np.concatenate([
            [len(summaries)], p, v, env.world.robot_heights(), env.world.robot_positions().ravel(),
            [rew.get(x, 0.0) for x in env.possible_agents],
            np.concatenate([obs[x] for x in env.possible_agents]) if obs else np.full(4 * n_obs, np.nan)]))
    np.save(out + ".npy", np.array(rows))
    Path(out + ".json").write_text(json.dumps(summaries))
    print(f"{len(rows)} steps, {len(summaries)} episodes -> {out}.npy, {out}.json")


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path + ".npy"), np.load(b_path + ".npy")
    if a.shape != b.shape:
        print(f"different lengths: {a.shape[0]} and {b.shape[0]} steps (a discrete event moved)")
        return 1
    d = np.abs(a - b)
    for name, cols in COLUMNS.items():
        print(f"{name}: largest difference {np.nanmax(d[:, cols]):.3g}")
    same_obs = int((np.nan_to_num(d[:, COLUMNS['observations']]).max(1) == 0).sum())
    print(f"steps: {len(a)}; observations bit-identical in {same_obs}")

    def close(x, y):
        if isinstance(x, float) and math.isnan(x):
            return isinstance(y, float) and math.isnan(y)
        return abs(x - y) <= 1e-9 if isinstance(x, float) else x == y

    sa, sb = json.loads(Path(a_path + ".json").read_text()), json.loads(Path(b_path + ".json").read_text())
    agree = sum(all(close(s[k], t[k]) for k in s) for s, t in zip(sa, sb))
    exact = sum(json.dumps(s) == json.dumps(t) for s, t in zip(sa, sb))
    print(f"episode summaries: {agree} of {len(sa)} equal within 1e-9 ({exact} bit-identical)")
    return 0 if agree == len(sa) == len(sb) else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record", help="play and write PATH.npy and PATH.json")
    r.add_argument("path")
    r.add_argument("--episodes", type=int, default=100)
    r.add_argument("--backend", default="pymunk")
    c = sub.add_parser("compare", help="compare two recordings")
    c.add_argument("a")
    c.add_argument("b")
    args = ap.parse_args()
    if args.cmd == "record":
        if args.episodes < 1:
            ap.error("--episodes must be at least 1")
        record(args.path, args.episodes, args.backend)
        return 0
    return compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
