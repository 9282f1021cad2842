"""Every built-in algorithm runs, end to end through the runner, on every task it says it
supports (STYLE guideline 12): a tiny budget, a shortened task, then an evaluation.

This is the check that catches an algorithm whose ``supports`` says yes to a task whose
spaces it cannot actually take (Dict camera observations, MultiDiscrete actions, ...).
"""

import pytest

from harness import plugins
from harness.run import RunSpec, run

_, REGISTRY = plugins.build(entry_points=False)

SMALL_TASK = {
    "key_to_door": ["task.n_robots=4", "task.max_steps=25"],
    "collective_transport": ["task.n_robots=6", "task.max_steps=25"],
    "volleyball": ["task.max_steps=25"],
}
SMALL_ALGO = {
    "ppo": ["ppo.buffer_size=64", "ppo.batch_size=32", "ppo.hidden_units=16"],
    "dne": ["dne.population_size=3", "dne.workers=1", "dne.hidden_units=16"],
    "dqn": ["dqn.buffer_size=500", "dqn.learning_starts=50", "dqn.hidden_units=16",
            "dqn.target_update_interval=100"],
    # the pipelines: their stages small too (sub-controllers take ppo's own defaults)
    "ppo_gail": ["ppo.buffer_size=64", "ppo.batch_size=32", "ppo.hidden_units=16",
                 "gail.hidden_units=16", "gail.expert_steps=64", "gail.demo_episodes=1"],
    "hrl": ["ppo.buffer_size=64", "ppo.batch_size=32", "ppo.hidden_units=16",
            "hier.subcontroller_steps=64"],
    "hil": ["ppo.buffer_size=64", "ppo.batch_size=32", "ppo.hidden_units=16",
            "gail.hidden_units=16", "hier.subcontroller_steps=64", "gail.demo_episodes=1"],
}
PAIRS = [(t, a) for t in sorted(REGISTRY.tasks) for a in sorted(REGISTRY.algorithms)
         if REGISTRY.algorithms[a].supports(REGISTRY.tasks[t]) is None]


def test_every_builtin_task_has_a_small_setting():
    assert set(REGISTRY.tasks) <= set(SMALL_TASK)


@pytest.mark.parametrize("task,algo", PAIRS)
def test_algorithm_runs_on_task(task, algo, tmp_path):
    sets = SMALL_TASK[task] + SMALL_ALGO.get(algo, []) + [
        "run.n_envs=1", "run.eval_episodes=1", "run.progress=false", "run.checkpoint_every=100"]
    spec = RunSpec.from_sources(sets=sets, task=task, algo=algo, seed=0, steps=300)
    result = run(spec, results=tmp_path)
    assert result.status == "finished", (result.run_dir / "log.txt").read_text()[-2000:]
    assert result.evaluation is not None and len(result.evaluation.episodes) == 1
