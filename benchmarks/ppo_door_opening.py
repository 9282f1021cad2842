"""PPO on the door-opening sub-task of key_to_door with R_opendoor; prints the success rate.

    python benchmarks/ppo_door_opening.py --steps 2000000 --seed 0 --n-envs 4 --eval-episodes 20

Uses the harness runner (so the run is recorded in the leaderboard under
``--out``), the same as::

    harness run --task key_to_door --algo ppo --variant door_opening \\
        --set task.reward=opendoor --steps N --seed S \\
        --set run.n_envs=E --set run.eval_episodes=K --results OUT

Without ``harness.runner`` it trains and evaluates in-process instead.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys

import numpy as np

TASK, ALGO, VARIANT, REWARD = "key_to_door", "ppo", "door_opening", "opendoor"


def with_runner(args) -> float:
    from harness.runner import RunSpec, run

    sets = [f"task.reward={REWARD}", f"run.n_envs={args.n_envs}", f"run.eval_episodes={args.eval_episodes}"]
    spec = RunSpec.from_sources(sets=sets, task=TASK, algo=ALGO, variant=VARIANT, seed=args.seed, steps=args.steps)
    result = run(spec, results=args.out)
    if result.evaluation is None:
        sys.exit(f"run {result.run_id} ended {result.status}; see {result.run_dir / 'log.txt'}")
    return result.evaluation.mean()["success"]


def in_process(args) -> float:
    from harness import plugins
    from harness.api import RunContext
    from harness.config import build

    registry = plugins.get()[1]
    task_cls, algo_cls = registry.task(TASK), registry.algorithm(ALGO)
    task_config = build(task_cls.Config, {"reward": REWARD}, "task")

    def make_env(seed):
        return task_cls(variant=VARIANT, config=task_config)

    class Context(RunContext):
        run_dir, seed, total_steps, n_envs = args.out, args.seed, args.steps, args.n_envs

        def report(self, step, metrics):
            pass

        def progress(self, step):
            pass

        def should_stop(self):
            return False

        def checkpoint_due(self, step):
            return False

        def log(self, message):
            print(message, file=sys.stderr)

    algo = algo_cls(build(algo_cls.Config, {}, ALGO), make_env, args.seed)
    algo.learn(Context())
    env, successes = make_env(0), []
    for k in range(args.eval_episodes):
        obs, _ = env.reset(seed=10_000 + k)
        while env.agents:
            obs, *_ = env.step(algo.act(env, obs))
        successes.append(env.episode_summary()["success"])
    return float(np.mean(successes))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=1_000_000, help="training budget in agent-steps")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=int, default=4, help="environment copies stepped together")
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--out", default=os.path.join("results", "bench-ppo-door-opening"),
                        help="results directory")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    success = with_runner(args) if importlib.util.find_spec("harness.runner") else in_process(args)
    print(f"ppo on {TASK}/{VARIANT} (reward {REWARD}), {args.steps:,} agent-steps, seed {args.seed}: "
          f"success rate {success:.2f} over {args.eval_episodes} evaluation episodes")


if __name__ == "__main__":
    main()
