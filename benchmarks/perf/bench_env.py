"""Speed of key_to_door and its backend (pytest-benchmark; not part of the test suite).

    .venv/bin/python -m pytest benchmarks/perf/bench_env.py --benchmark-columns=mean,ops,rounds

``extra_info`` of each benchmark carries agent-steps/s or rays/s. Run it on an
otherwise idle machine: the figures in docs/notes/2026-12-speed.md came from this command.
"""

import math

import numpy as np
import pytest

from harness import plugins
from harness.sim.physics import ray_origins
from tasks.key_to_door import KeyToDoor

_, REGISTRY = plugins.build(entry_points=False)
BACKENDS = sorted(REGISTRY.backends)


def _env(backend, n_robots):
    env = KeyToDoor(backend=REGISTRY.backends[backend], config={"n_robots": n_robots, "max_steps": 10 ** 9})
    env.reset(seed=0)
    return env


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n_robots", [9, 36])
def test_env_step_random_actions(benchmark, backend, n_robots):
    """One full env step: physics, all sensors of all robots, rewards, observation dicts."""
    env = _env(backend, n_robots)
    rng = np.random.default_rng(0)
    actions = [{a: int(x) for a, x in zip(env.possible_agents, rng.integers(0, 7, n_robots))}
               for _ in range(256)]
    i = iter(range(10 ** 12))

    def step():
        env.step(actions[next(i) % 256])

    benchmark.pedantic(step, rounds=3000, warmup_rounds=50)
    benchmark.extra_info["agent_steps_per_s"] = n_robots / benchmark.stats.stats.mean


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n_robots", [9, 36])
def test_backend_step(benchmark, backend, n_robots):
    """The raw world step (commands + physics substeps), no sensors."""
    env = _env(backend, n_robots)
    w = env.world
    rng = np.random.default_rng(0)
    f, lat, turn = rng.uniform(-1, 1, (3, n_robots))

    def step():
        w.set_robot_commands(f, lat, turn)
        w.step()

    benchmark.pedantic(step, rounds=3000, warmup_rounds=50)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("method", ["vectorised", "engine"])
@pytest.mark.parametrize("n_robots", [9, 36])
def test_ray_cast_all_robots(benchmark, backend, method, n_robots):
    """12 distance sensors on each robot (108 rays for 9 robots) in one call."""
    env = _env(backend, n_robots)
    w = env.world
    pos, head, _ = w.robot_states()
    o, ang, owner = ray_origins(pos, head, 12, math.pi / 6, env.cfg.robot_radius)
    cast = w.ray_cast if method == "vectorised" else w.ray_cast_engine
    benchmark(cast, o, ang, 4.0, exclude_robot=owner)
    benchmark.extra_info["rays_per_s"] = len(o) / benchmark.stats.stats.mean


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n_robots,size", [(9, 128), (36, 32), (36, 128)])
def test_robot_cameras_fast_path(benchmark, backend, n_robots, size):
    """Every robot's egocentric RGB image in one call (the ray-cast renderer)."""
    from harness.sim.camera import CameraSpec

    env = _env(backend, n_robots)
    spec = CameraSpec(width=size, height=size)
    benchmark.pedantic(env.world.robot_cameras, args=(spec,), rounds=100, warmup_rounds=3)
    benchmark.extra_info["images_per_s"] = n_robots / benchmark.stats.stats.mean
