"""Where PPO dense self-play on volleyball (Table 4.3) spends its time (issue #11: 10 k learner
agent-steps/s?).

    OMP_NUM_THREADS=1 python -m benchmarks.perf.selfplay_profile [--steps 40960]

Runs ``Algorithm.learn`` (as ``bench_throughput.py``'s learn rows: no start-up, no evaluation)
for ``--steps`` learner agent-steps with a wall clock round three functions, and splits it into
the env (volleyball's step: physics, referee, observations), the opponents' actions (frozen
snapshots, one batched call per opponent and step), the PPO update (SB3's ``train``), and the
rest (the learner's forward passes and sampling, the vec env, buffers, episode resets). Each part's share bounds the
rate: were all the other parts free, the run could go 1 / share times as fast. The clocks cost
about a microsecond a call (cProfile, which slows Python-heavy parts most, is not used); run it
alone on the machine.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

from benchmarks.perf.bench_throughput import TABLE_4_3, quiet_context  # noqa: E402

PARTS = (  # (label, module, class, method)
    ("env: volleyball's step (physics, referee, observations)", "tasks.volleyball", "Volleyball", "step"),
    ("opponents' actions (SB3Policies.act)", "plugins.sb3.selfplay", "SB3Policies", "act"),
    ("PPO update (SB3 train)", "stable_baselines3.ppo.ppo", "PPO", "train"),
)


def clocked(label: str, fn, spent: dict):
    """``fn`` adding its wall time to ``spent[label]`` on every call."""
    @functools.wraps(fn)
    def wrapper(*a, **k):
        start = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            spent[label] = spent.get(label, 0.0) + time.perf_counter() - start
    return wrapper


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=40960)
    args = ap.parse_args()

    from harness import plugins
    from harness.run import RunSpec, resolve

    resolved = resolve(RunSpec.from_sources(task="volleyball", algo="ppo", steps=args.steps, seed=0,
                                            sets=TABLE_4_3), plugins.get()[1])
    cum: dict[str, float] = {}
    for label, module, cls_name, method in PARTS:
        cls = getattr(importlib.import_module(module), cls_name)
        setattr(cls, method, clocked(label, getattr(cls, method), cum))
    algo = resolved.algo_cls(resolved.algo_config, resolved.make_env, 0)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        algo.learn(quiet_context(resolved, args.steps, tmp))
        seconds = time.perf_counter() - start
    print(f"{algo.steps_done:,} learner agent-steps in {seconds:.1f} s "
          f"({algo.steps_done / seconds:,.0f} agent-steps/s)\n")
    print("| part | seconds | share | rate were the rest free (agent-steps/s) |")
    print("|---|---|---|---|")
    rest = seconds - sum(cum.values())
    for label, secs in [*cum.items(), ("the rest (learner's forward and sampling, vec env, buffers)", rest)]:
        print(f"| {label} | {secs:.1f} | {secs / seconds:.0%} | {algo.steps_done / secs:,.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
