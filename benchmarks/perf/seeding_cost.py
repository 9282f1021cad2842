"""What seeding a sampled action costs: ``seed_draws`` (plugins/sb3/base.py: the CPU generator
alone) against ``torch.manual_seed`` (the peer, which also queues a seed for every accelerator
torch knows, each recording a stack trace while that accelerator is not initialised).

    python -m benchmarks.perf.seeding_cost [--calls 2000] [--repeats 3]

With ``ppo.deterministic=false`` (Simulation 2's matches and rating games) every SB3 policy's
``act_batch`` seeds torch's generator from the algorithm's own stream once a step, so this
cost is paid once per step of every sampled game. The first table times the seeding call
alone, the second one ``act_batch`` step of a PPO policy (Table 4.3's 2 x 256, volleyball's
4 agents, 6 rays) with each seeding in its place, alternated, on one torch thread; both give
the same draws (tests/test_sampled_acting.py). The call stack it runs from is shallow here;
a match's stack is deeper, and ``traceback.format_stack`` costs in proportion to it.
"""

from __future__ import annotations

import argparse
from unittest import mock

import numpy as np
import torch

from benchmarks.perf.attention_cost import _alternated


def _policy():
    """A PPO policy on volleyball (Table 4.3's network, 6 rays, sampled acting) after one
    rollout of learning, and the first observations of a game."""
    import tempfile

    from benchmarks.perf.bench_throughput import quiet_context
    from harness import plugins
    from harness.run import RunSpec, resolve

    steps = 256
    resolved = resolve(RunSpec.from_sources(
        task="volleyball", algo="ppo", steps=steps, seed=0,
        sets=["task.n_rays=6", "ppo.deterministic=false", f"ppo.buffer_size={steps}",
              f"ppo.batch_size={steps}", "ppo.n_epochs=1"]), plugins.get()[1])
    algo = resolved.algo_cls(resolved.algo_config, resolved.make_env, 0)
    with tempfile.TemporaryDirectory() as tmp:
        algo.learn(quiet_context(resolved, steps, tmp))
    env = resolved.make_env()
    obs, _ = env.reset(seed=0)
    return algo, env, obs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=2000, help="calls per timing")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    from plugins.sb3 import base
    from plugins.sb3.base import seed_draws

    cpu = torch.device("cpu")
    seeds = np.random.default_rng(0).integers(2 ** 63, size=args.calls)

    def calls(fn):
        def run():
            for s in seeds:
                fn(int(s))
        return run

    new, old = _alternated(calls(lambda s: seed_draws(cpu, s)), calls(torch.manual_seed), args.repeats)
    print("| seeding call | microseconds a call (median) |\n|---|---|")
    for name, sec in (("seed_draws", new), ("torch.manual_seed", old)):
        print(f"| {name} | {1e6 * sec / args.calls:.1f} |")
    print(f"\nratio seed_draws / torch.manual_seed: {new / old:.3f}\n")

    algo, env, obs = _policy()
    steps = max(1, args.calls // 10)

    def acting(old: bool):
        def run():
            if old:
                with mock.patch.object(base, "seed_draws", lambda device, s: torch.manual_seed(s)):
                    for _ in range(steps):
                        algo.act_batch([env], [obs])
            else:
                for _ in range(steps):
                    algo.act_batch([env], [obs])
        return run

    new, old = _alternated(acting(False), acting(True), args.repeats)
    print("| act_batch step, PPO 2 x 256, 4 agents, with | milliseconds a step (median) |\n|---|---|")
    for name, sec in (("seed_draws", new), ("torch.manual_seed", old)):
        print(f"| {name} | {1e3 * sec / steps:.3f} |")
    print(f"\nratio: {new / old:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
