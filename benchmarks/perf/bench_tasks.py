"""Speed of collective_transport (cameras) and volleyball, and of one DNE generation.

    .venv/bin/python -m pytest benchmarks/perf/bench_tasks.py --benchmark-columns=median,mean,ops,rounds

Parametrised over every registered backend that can serve the task.
"""

import numpy as np
import pytest

from harness import plugins

_, REGISTRY = plugins.build(entry_points=False)


def _backends(task):
    need = REGISTRY.task(task).required_features
    return sorted(n for n, b in REGISTRY.backends.items() if need <= set(b.features))


def _stepper(env, rng):
    actions = [{a: env.action_space(a).sample() for a in env.possible_agents} for _ in range(64)]
    for space_agent in env.possible_agents:
        env.action_space(space_agent).seed(int(rng.integers(1 << 31)))
    state = {"i": 0}

    def step():
        if not env.agents:
            env.reset()
        env.step(actions[state["i"] % 64])
        state["i"] += 1
    return step


@pytest.mark.parametrize("backend", _backends("collective_transport"))
def test_collective_transport_step_36_robots_cameras(benchmark, backend):
    """36 robots, 32×32 cameras (4 frames stacked), 8 IR sensors, distance reward."""
    env = REGISTRY.task("collective_transport")(backend=REGISTRY.backends[backend])
    env.reset(seed=0)
    benchmark.pedantic(_stepper(env, np.random.default_rng(0)), rounds=200, warmup_rounds=5)
    benchmark.extra_info["agent_steps_per_s"] = 36 / benchmark.stats.stats.mean


@pytest.mark.parametrize("backend", _backends("volleyball"))
def test_volleyball_step(benchmark, backend):
    env = REGISTRY.task("volleyball")(backend=REGISTRY.backends[backend])
    env.reset(seed=0)
    benchmark.pedantic(_stepper(env, np.random.default_rng(0)), rounds=2000, warmup_rounds=20)
    benchmark.extra_info["env_steps_per_s"] = 1 / benchmark.stats.stats.mean


def test_dne_generation(benchmark, tmp_path):
    """One DNE generation, population 24, in-process, on a shortened collective_transport
    (6 robots, 100-step episodes, 32×32 cameras): 24 × 100 × 6 = 14,400 agent-steps."""
    from harness.run import RunSpec, run

    spec = RunSpec.from_sources(
        sets=["task.n_robots=6", "task.max_steps=100", "dne.workers=1", "run.eval_episodes=1",
              "run.progress=false"],
        task="collective_transport", algo="dne", seed=0, steps=14_400)
    benchmark.pedantic(run, args=(spec,), kwargs={"results": tmp_path}, rounds=1, iterations=1)
