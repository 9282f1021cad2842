"""Issue #11's speed-ups, before and after, measured back to back on one machine.

    git archive 80bc214 | (mkdir -p /tmp/before && tar -x -C /tmp/before)
    .venv/bin/python benchmarks/investigations/bench_before_after.py --before /tmp/before --rounds 2

Runs each measurement in a fresh process with ``PYTHONPATH`` set to the tree before
the change and to this tree, alternating, ``--rounds`` times, and prints the median of
each and their ratio. The machine may be shared: the rows report CPU seconds of the
measuring process (``time.process_time``) next to wall seconds, and ratios of the
same measure taken minutes apart. Rows:

- ``env``: key_to_door (9 robots), 2,000 env steps of one copy, random actions;
- ``env32``: 32 copies stepped together (``step_copies``; before: each copy's ``step``);
- ``eval``: 20 key_to_door door_opening episodes of an untrained PPO policy
  (before: one after another; after: all in flight);
- ``learn``: PPO ``learn`` at Table 5.2 settings, 20,000 agent-steps (sb3; and lean after).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[2]

MEASURE = r'''
import json, os, sys, time
import numpy as np
import torch
torch.set_num_threads(1)
torch.optim.Adam([torch.zeros(1, requires_grad=True)])   # torch's lazy imports, outside the timing
from harness import plugins
what, impl = sys.argv[1], sys.argv[2]
reg = plugins.get()[1]
cls = reg.task("key_to_door")
rng = np.random.default_rng(0)
def timed(fn):
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c
if what in ("env", "env32"):
    n = 1 if what == "env" else 32
    steps = 2000 // n if n == 1 else 100
    envs = [cls(backend=reg.backends["pymunk"], config={}) for _ in range(n)]
    for i, e in enumerate(envs):
        e.reset(seed=i)
    acts = rng.integers(0, 7, (steps, n, 9))
    names = envs[0].possible_agents
    def loop():
        for t in range(steps):
            actions = [{a: int(acts[t, i, j]) for j, a in enumerate(names)} for i in range(n)]
            if hasattr(cls, "step_copies"):
                cls.step_copies(envs, actions)
            else:
                for e, a in zip(envs, actions):
                    e.step(a)
    wall, cpu = timed(loop)
    work = steps * n * 9
elif what == "eval":
    from stable_baselines3 import PPO
    from harness.run import RunSpec, evaluate, resolve
    from plugins.sb3.vec import SharedPolicyVecEnv
    resolved = resolve(RunSpec.from_sources(task="key_to_door", algo="ppo", variant="door_opening",
                                            seed=0, sets=["task.reward=opendoor"]), reg)
    algo = resolved.algo_cls(resolved.algo_config, resolved.make_env, 0)
    venv = SharedPolicyVecEnv(resolved.make_env, n_envs=1)
    algo.model = PPO("MlpPolicy", venv, policy_kwargs=algo._policy_kwargs(venv.envs[0]), seed=0,
                     **algo._hyperparameters(venv.num_envs))
    out = {}
    wall, cpu = timed(lambda: out.update(r=evaluate(algo, resolved.make_env, episodes=20, seed=10_000)))
    work = int(sum(e["length"] for e in out["r"].episodes)) * 9
else:
    import tempfile
    from harness.api import RunContext
    from harness.run import RunSpec, resolve
    sets = ["task.reward=opendoor"] + ([f"ppo.impl={impl}"] if impl != "sb3" else [])
    resolved = resolve(RunSpec.from_sources(task="key_to_door", algo="ppo", variant="door_opening",
                                            steps=20_000, seed=0, sets=sets), reg)
    class Ctx(RunContext):
        def __init__(self, tmp):
            self.run_id, self.run_dir, self.checkpoint_dir = "b", tmp, tmp + "/c"
            self.seed, self.total_steps, self.n_envs, self.steps_done = 0, 20_000, 4, 0
        def report(self, step, metrics): pass
        def progress(self, step): pass
        def should_stop(self): return False
        def checkpoint_due(self, step): return False
        def log(self, message): pass
    algo = resolved.algo_cls(resolved.algo_config, resolved.make_env, 0)
    with tempfile.TemporaryDirectory() as tmp:
        wall, cpu = timed(lambda: algo.learn(Ctx(tmp)))
    work = algo.steps_done
print(json.dumps({"wall": wall, "cpu": cpu, "work": work}))
'''


def measure(tree: Path, what: str, impl: str = "sb3") -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", MEASURE, what, impl], env=env, cwd=tree,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", required=True, help="a checkout of the code before the change")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    before = Path(args.before).resolve()
    rows = [("env", "sb3"), ("env32", "sb3"), ("eval", "sb3"), ("learn", "sb3"), ("learn", "lean")]
    results: dict = {}
    for _ in range(args.rounds):
        for what, impl in rows:
            for name, tree in (("before", before), ("after", HERE)):
                if impl == "lean" and name == "before":
                    continue
                r = measure(tree, what, impl)
                results.setdefault((what, impl, name), []).append(r)
                print(f"  {what} {impl} {name}: {r}", flush=True)
    print("\n| measurement | before: agent-steps/s (wall, CPU) | after | after / before (CPU) |")
    print("|---|---|---|---|")
    for what, impl in rows:
        cells, cpu_rate = [], {}
        for name in ("before", "after"):
            got = results.get((what, impl, name))
            if not got:
                cells.append("–")
                continue
            wall = statistics.median(g["work"] / g["wall"] for g in got)
            cpu = statistics.median(g["work"] / g["cpu"] for g in got)
            cpu_rate[name] = cpu
            cells.append(f"{wall:,.0f}, {cpu:,.0f}")
        ref = results.get((what, "sb3", "before"))
        if ref and "after" in cpu_rate:
            base = statistics.median(g["work"] / g["cpu"] for g in ref)
            ratio = f"{cpu_rate['after'] / base:.2f}"
        else:
            ratio = ""
        print(f"| {what}{' (' + impl + ')' if what == 'learn' else ''} | {cells[0]} | {cells[1]} | {ratio} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
