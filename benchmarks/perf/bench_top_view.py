"""The top view's cost per frame (``render_mode="rgb_array"``, what ``human`` shows), per
task and backend: what a live window at the tasks' 10 frames a second needs (< 100 ms).

    .venv/bin/python benchmarks/perf/bench_top_view.py [--frames 20]

Each row: the median milliseconds of one ``env.render()`` over ``--frames`` frames of
an episode played with random actions (default options; collective_transport also
with its ``obstacles`` variant). The script only calls the tasks' public API, so the
same file measures an older checkout (``PYTHONPATH=/path/to/old/checkout``).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
if not os.environ.get("PYTHONPATH"):
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

CASES = [("key_to_door", {}), ("volleyball", {}), ("collective_transport", {}),
         ("collective_transport", {"variant": "obstacles"})]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--backends", default="pymunk,pybullet")
    args = parser.parse_args(argv)
    print(f"{'task':<34} {'backend':<9} {'frame':>11} {'ms/frame':>9}")
    for task, kwargs in CASES:
        module = importlib.import_module(f"tasks.{task}")
        for backend in args.backends.split(","):
            env = module.parallel_env(backend=backend, render_mode="rgb_array", **kwargs)
            env.reset(seed=0)
            for i, a in enumerate(env.possible_agents):
                env.action_space(a).seed(i)
            times = []
            for _ in range(args.frames):
                env.step({a: env.action_space(a).sample() for a in env.agents})
                start = time.perf_counter()
                frame = env.render()
                times.append(time.perf_counter() - start)
            name = task + (f" ({kwargs['variant']})" if kwargs else "")
            shape = "x".join(map(str, frame.shape[:2]))
            print(f"{name:<34} {backend:<9} {shape:>11} {1000 * np.median(times):>9.1f}",
                  flush=True)
            env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
