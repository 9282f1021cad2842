"""What PPO's update alone costs per agent-step at the thesis's Table 5.2 settings
(issue #11: is 20 k agent-steps/s on 2 cores within reach of this CPU?).

    python -m benchmarks.perf.ppo_update_cost [--threads 1 2] [--repeats 5] [--learn]

Builds ``ppo.impl=lean``'s actor and critic for key_to_door door_opening (Table 5.2:
2 × 256 tanh, buffer 2,048, mini-batches of 128, 3 epochs, Adam), fills one buffer with
observations drawn from the task's observation space, and times ``LeanPPO._update`` on
it (the whole update: 3 epochs × 16 mini-batches, forward, backward, gradient clip, fused
Adam) with each number of torch threads. The update's seconds per buffer divided by the
buffer's agent-steps is what every trained agent-step costs in the update, whatever the
rollout costs; its inverse bounds the end-to-end rate from above. ``--learn`` also times
``Algorithm.learn`` end to end (80 k agent-steps, 16 copies) in this process, so the
rollout's share is the difference. Run it alone on the machine: it is a timing.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

from benchmarks.perf.bench_throughput import TABLE_5_2, learn_rate  # noqa: E402


def update_seconds(threads: int, repeats: int) -> tuple[float, int]:
    from harness import plugins
    from harness.run import RunSpec, resolve
    from plugins.lean_ppo import LeanPPO

    torch.set_num_threads(threads)
    resolved = resolve(RunSpec.from_sources(task="key_to_door", algo="ppo", variant="door_opening", steps=1,
                                            seed=0, sets=TABLE_5_2 + ["ppo.impl=lean"]), plugins.get()[1])
    c = resolved.algo_config
    ppo = LeanPPO(c, resolved.make_env, 0)
    env = resolved.make_env(0)
    space = env.observation_space(env.possible_agents[0])
    n_act = int(env.action_space(env.possible_agents[0]).n)
    env.close()
    rng = np.random.default_rng(0)
    n = c.buffer_size
    obs = torch.as_tensor(rng.uniform(space.low, space.high, (n, *space.shape)).astype(np.float32))
    actions = torch.as_tensor(rng.integers(n_act, size=n))
    with torch.no_grad():
        old_log_p = torch.log_softmax(ppo.actor(obs), -1).gather(1, actions[:, None])[:, 0]
    advantages = torch.as_tensor(rng.standard_normal(n).astype(np.float32))
    returns = torch.as_tensor(rng.standard_normal(n).astype(np.float32))
    ppo._update(obs, actions, old_log_p, advantages, returns)      # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        ppo._update(obs, actions, old_log_p, advantages, returns)
        times.append(time.perf_counter() - start)
    return float(np.median(times)), n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--learn", action="store_true", help="also time learn end to end (one thread)")
    args = ap.parse_args()
    print("| torch threads | update of one 2,048-step buffer (s, median) | per agent-step (µs) | "
          "bound on agent-steps/s (update alone) |")
    print("|---|---|---|---|")
    for t in args.threads:
        seconds, n = update_seconds(t, args.repeats)
        print(f"| {t} | {seconds:.3f} | {1e6 * seconds / n:.1f} | {n / seconds:,.0f} |", flush=True)
    if args.learn:
        torch.set_num_threads(1)
        rate = learn_rate("key_to_door", "door_opening", TABLE_5_2 + ["ppo.impl=lean", "run.n_envs=16"], 80_000)
        print(f"\nlearn end to end, one thread, 16 copies: {rate:,.0f} agent-steps/s "
              f"({1e6 / rate:.1f} µs an agent-step)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
