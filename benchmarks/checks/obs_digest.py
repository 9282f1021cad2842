"""Byte-identity check for the sensors and cameras: one sha256 per task and backend of every
observation, reward and camera label image over seeded random-action steps.

    .venv/bin/python -m benchmarks.checks.obs_digest [BACKEND ...] > before.txt   # default: pymunk pybullet
    # ... change the code ...
    .venv/bin/python -m benchmarks.checks.obs_digest [BACKEND ...] > after.txt
    diff before.txt after.txt && echo identical

``check_identical.py`` compares whole runs at tiny sizes; this one steps the tasks at their own
sizes (collective_transport's 36 camera robots, also at an odd camera shape with obstacles), so a
change to the ray casts or the renderer that moves one pixel or one sensor reading shows here.
Takes about a minute. ``--compiled`` prints collective_transport's and key_to_door's rows again with
``task.ray_casts=compiled`` (harness.sim.compiled): the same hashes when their images, labels,
sensors and rewards are numpy's to the bit.
"""

from __future__ import annotations

import hashlib
import sys

import numpy as np

from harness import plugins

CASES = (  # (task, variant, config, steps)
    ("collective_transport", None, {}, 150),
    ("collective_transport", "obstacles", {"camera_width": 24, "camera_height": 40}, 80),
    ("key_to_door", None, {}, 300),
    ("volleyball", None, {}, 300),
)


def digest(backend: str, task: str, variant: str | None, config: dict, steps: int) -> str:
    registry = plugins.get()[1]
    kwargs = {"variant": variant} if variant else {}
    env = registry.task(task)(backend=registry.backends[backend], config=dict(config), **kwargs)
    h = hashlib.sha256()
    rng = np.random.default_rng(1)
    env.reset(seed=3)
    space = env.action_space(env.possible_agents[0])
    for _ in range(steps):
        if not env.agents:
            env.reset()
        acts = {a: rng.integers(space.nvec) if hasattr(space, "nvec") else int(rng.integers(space.n))
                for a in env.agents}
        obs, rewards, *_ = env.step(acts)
        for a in sorted(obs):
            parts = obs[a] if isinstance(obs[a], dict) else {"": obs[a]}
            for key in sorted(parts):
                h.update(np.ascontiguousarray(parts[key]).tobytes())
            h.update(np.float64(rewards[a]).tobytes())
        labels = getattr(env, "_labels", None)   # collective_transport's camera labels
        if labels is not None:
            h.update(np.ascontiguousarray(labels).tobytes())
    env.close()
    return h.hexdigest()[:16]


def main() -> int:
    args = sys.argv[1:]
    compiled = "--compiled" in args
    for backend in [a for a in args if a != "--compiled"] or ["pymunk", "pybullet"]:
        for task, variant, config, steps in CASES:
            if compiled and task == "volleyball":   # (no ray_casts option)
                continue
            if compiled:   # the compiled ray casts: the same hash as the numpy row when bit-equal
                config = {**config, "ray_casts": "compiled"}
            print(backend, task, variant or "-", config or "-", digest(backend, task, variant, config, steps),
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
