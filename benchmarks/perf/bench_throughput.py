"""Throughput, side by side in one run on one machine: this project's figures of issue #11
next to the peers' (VMAS transport, mpe2 simple_spread), each with its target.

    .venv/bin/python -m benchmarks.perf.bench_throughput            # about 3 minutes on an idle machine
    .venv/bin/python -m benchmarks.perf.bench_throughput --quick    # shorter env-step rows, noisier

The peers come with the optional extra ``bench`` (``pip install -e ".[bench]"``); a peer
that is not installed is reported as such. Every process uses one torch thread unless
``--threads`` says otherwise, so a run beside another job measures what it would alone.
Speeds are agent-steps per second (agents × env steps) unless a row says env-steps;
a training row counts the learner's agent-steps (the budget's unit), evaluation included
as the runner does it (``run.eval_episodes=1``, end to end through ``harness run``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

import numpy as np  # noqa: E402

TABLE_5_2 = ["task.reward=opendoor"]  # ppo's defaults are Table 5.2
TABLE_4_3 = ["task.reward=dense", "ppo.buffer_size=20480", "ppo.batch_size=2048",
             "ppo.learning_rate=2e-4", "ppo.gamma=0.96", "ppo.clip_range=0.15"]


def _timed(fn, *args) -> float:
    start = time.perf_counter()
    fn(*args)
    return time.perf_counter() - start


def train_rate(task: str, variant: str | None, sets: list[str], steps: int) -> float:
    """Learner agent-steps per second of ``harness run --algo ppo`` (training and evaluation)."""
    from harness.run import RunSpec, run

    spec = RunSpec.from_sources(task=task, algo="ppo", variant=variant, steps=steps, seed=0,
                                sets=sets + ["run.eval_episodes=1", "run.progress=false"])
    with tempfile.TemporaryDirectory() as tmp:
        seconds = _timed(lambda: run(spec, results=tmp))
    return steps / seconds


def quiet_context(resolved, steps: int, tmp: str):
    """A RunContext for timing ``Algorithm.learn`` alone: no reports, checkpoints or stops."""
    from harness.api import RunContext

    class Context(RunContext):
        def __init__(self):
            self.run_id, self.run_dir, self.checkpoint_dir = "bench", tmp, os.path.join(tmp, "ckpt")
            self.seed, self.total_steps, self.n_envs, self.steps_done = 0, steps, resolved.run_config.n_envs, 0

        def report(self, step, metrics): pass
        def progress(self, step): pass
        def should_stop(self): return False
        def checkpoint_due(self, step): return False
        def log(self, message): pass

    return Context()


def learn_rate(task: str, variant: str | None, sets: list[str], steps: int) -> float:
    """Learner agent-steps per second of ``Algorithm.learn`` alone (no start-up, no evaluation)."""
    from harness import plugins
    from harness.run import RunSpec, resolve

    resolved = resolve(RunSpec.from_sources(task=task, algo="ppo", variant=variant, steps=steps, seed=0,
                                            sets=sets), plugins.get()[1])
    algo = resolved.algo_cls(resolved.algo_config, resolved.make_env, 0)
    with tempfile.TemporaryDirectory() as tmp:
        seconds = _timed(algo.learn, quiet_context(resolved, steps, tmp))
    return algo.steps_done / seconds


def copies_rate(task: str, copies: int, steps: int, config: dict | None = None) -> float | None:
    """Agent-steps per second of ``copies`` copies stepped together with random actions
    (``Task.step_arrays``; None where the task has no array step); ``config``: task options."""
    from harness import plugins

    cls = plugins.get()[1].task(task)
    if cls.step_arrays is None:
        return None
    envs = [cls(backend=plugins.get()[1].backends["pymunk"], config=dict(config or {})) for _ in range(copies)]
    for i, env in enumerate(envs):
        env.reset(seed=i)
    n = len(envs[0].possible_agents)
    actions = np.random.default_rng(0).integers(0, envs[0].action_space(envs[0].possible_agents[0]).n,
                                                (steps, copies, n))

    def loop():
        for t in range(steps):
            for i, env in enumerate(envs):
                if not env.agents:
                    env.reset(seed=copies + t * copies + i)
            cls.step_arrays(envs, actions[t])

    return steps * copies * n / _timed(loop)


def replay_bytes() -> tuple[float, float]:
    """Bytes of a 100,000-transition DQN replay buffer at the thesis's camera (4 × 128² RGB
    frames and 14 sensors, 144 sub-envs): SB3's DictReplayBuffer (computed: it keeps both
    observations whole) and the compact one (allocated; nothing resident until written)."""
    from gymnasium import spaces

    from plugins.sb3.replay import CompactFrameReplayBuffer

    obs = spaces.Dict({"image": spaces.Box(0, 255, (12, 128, 128), np.uint8),
                       "sensors": spaces.Box(0, 1, (14,), np.float32)})
    per_env = 100_000 // 144
    sb3 = per_env * 144 * 2 * (12 * 128 * 128 + 14 * 4) + per_env * 144 * (8 + 4 * 3)
    compact = CompactFrameReplayBuffer(100_000, obs, spaces.Discrete(3), "cpu", n_envs=144)
    return float(sb3), float(compact.nbytes())


def eval_seconds(in_flight: int, episodes: int = 20, sets: list[str] = ()) -> tuple[float, int]:
    """Seconds to evaluate an (untrained) PPO policy over ``episodes`` key_to_door
    door_opening episodes of up to 4000 steps, ``in_flight`` of them stepped together;
    and the env steps played. ``sets``: more ``--set`` options (e.g. task.ray_casts)."""
    from stable_baselines3 import PPO

    from harness import plugins
    from harness.run import RunSpec, evaluate, resolve
    from plugins.sb3.vec import SharedPolicyVecEnv

    spec = RunSpec.from_sources(task="key_to_door", algo="ppo", variant="door_opening", seed=0,
                                sets=TABLE_5_2 + list(sets))
    resolved = resolve(spec, plugins.get()[1])
    algo = resolved.algo_cls(resolved.algo_config, resolved.make_env, 0)
    venv = SharedPolicyVecEnv(resolved.make_env, n_envs=1)
    algo.model = PPO("MlpPolicy", venv, policy_kwargs=algo._policy_kwargs(venv.envs[0]),
                     seed=0, **algo._hyperparameters(venv.num_envs))
    start = time.perf_counter()
    result = evaluate(algo, resolved.make_env, episodes=episodes, seed=10_000, in_flight=in_flight)
    seconds = time.perf_counter() - start
    return seconds, int(sum(e["length"] for e in result.episodes))


def env_rate(task: str, steps: int, config: dict | None = None) -> tuple[float, int]:
    """Env steps per second with uniform random actions (resets included), and the agent count."""
    from harness import plugins

    registry = plugins.get()[1]
    cls = registry.task(task)
    env = cls(backend=registry.backends["pymunk"], config=config or {})
    rng = np.random.default_rng(0)
    space = env.action_space(env.possible_agents[0])
    env.reset(seed=0)

    def loop():
        for _ in range(steps):
            if not env.agents:
                env.reset()
            if hasattr(space, "nvec"):
                env.step({a: rng.integers(space.nvec) for a in env.agents})
            else:
                env.step({a: int(rng.integers(space.n)) for a in env.agents})

    seconds = _timed(loop)
    n = len(env.possible_agents)
    env.close()
    return steps / seconds, n


def vmas_rate(num_envs: int, steps: int) -> float | None:
    try:
        import torch
        import vmas
    except ImportError:
        return None
    env = vmas.make_env("transport", num_envs=num_envs, device="cpu", continuous_actions=True,
                        seed=0)
    env.reset()
    actions = [torch.zeros(num_envs, 2) for _ in env.agents]
    seconds = _timed(lambda: [env.step(actions) for _ in range(steps)])
    return steps * num_envs * len(env.agents) / seconds


def mpe2_rate(steps: int) -> float | None:
    try:
        from mpe2 import simple_spread_v3
    except ImportError:
        return None
    env = simple_spread_v3.parallel_env(N=9, max_cycles=10 ** 9)
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def loop():
        for _ in range(steps):
            env.step({a: int(rng.integers(5)) for a in env.agents})

    seconds = _timed(loop)
    return steps * 9 / seconds


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="a tenth of the env-step rows' steps (training rows keep their budget)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    args = ap.parse_args()
    os.environ["OMP_NUM_THREADS"] = os.environ["MKL_NUM_THREADS"] = str(args.threads)
    import torch

    torch.set_num_threads(args.threads)
    torch.optim.Adam([torch.zeros(1, requires_grad=True)])  # torch's lazy imports, before any timing
    k = 10 if args.quick else 1
    rows = []

    def row(what, value, unit, target=None):
        ratio = f"{value / target:.2f}" if (value is not None and target) else ""
        shown = "not installed" if value is None else (f"{value:,.0f}" if value >= 100 else f"{value:.1f}")
        rows.append((what, shown, unit, f"{target:,.0f}" if target else "", ratio))
        print(f"  {what}: {shown} {unit}", flush=True)

    print("measuring (one process, one line each)", flush=True)
    row("PPO end to end, key_to_door door_opening, Table 5.2", train_rate(
        "key_to_door", "door_opening", TABLE_5_2, 60_000), "agent-steps/s", 20_000)
    seconds, played = eval_seconds(1, episodes=2)
    row(f"evaluation one episode at a time, key_to_door door_opening (untrained PPO, "
        f"{played // 2:,} steps an episode): per episode", seconds / 2, "s", None)
    seconds, played = eval_seconds(20)
    row(f"evaluation, 20 key_to_door episodes in flight ({played:,} env steps)", seconds, "s", None)
    rows[-1] = rows[-1][:3] + ("≤ 15", f"{seconds / 15:.2f}")
    for impl in ("sb3", "lean"):
        row(f"PPO training alone (learn), key_to_door door_opening, Table 5.2, ppo.impl={impl}",
            learn_rate("key_to_door", "door_opening", TABLE_5_2 + [f"ppo.impl={impl}"], 40_000),
            "agent-steps/s", 20_000)
    row("PPO end to end, key_to_door door_opening, Table 5.2, ppo.impl=lean", train_rate(
        "key_to_door", "door_opening", TABLE_5_2 + ["ppo.impl=lean"], 60_000), "agent-steps/s", 20_000)
    row("PPO dense self-play, volleyball, Table 4.3", train_rate(
        "volleyball", None, TABLE_4_3, 30_000), "learner agent-steps/s", 10_000)
    for task, config, n_steps, target in (
            ("key_to_door", {}, 4000, None), ("volleyball", {}, 4000, None),
            ("collective_transport", {}, 400, None)):
        rate, agents = env_rate(task, n_steps // k, config)
        label = f"env step, random actions, {task} ({agents} agents), 1 copy"
        row(label, rate * agents, "agent-steps/s", target)
        if task == "collective_transport":
            row(label.replace("1 copy", "36 robots, 32² cameras"), rate, "env-steps/s", 1000)
            from harness.sim import compiled

            fast = compiled.available()
            if fast:
                env_rate(task, 5, {"ray_casts": "compiled"})   # compile or load the kernels first
            row(label.replace("1 copy", "36 robots, 32² cameras, task.ray_casts=compiled"),
                env_rate(task, n_steps // k, {"ray_casts": "compiled"})[0] if fast else None,
                "env-steps/s", 1000)
    row("batched env, random actions, key_to_door (9 agents), 32 copies (step_arrays)",
        copies_rate("key_to_door", 32, 2000 // k), "agent-steps/s", 150_000)
    sb3_bytes, compact_bytes = replay_bytes()
    row("DQN replay buffer, 100 k transitions, 4 × 128² frames: SB3's DictReplayBuffer",
        sb3_bytes / 1e9, "GB")
    row("DQN replay buffer, 100 k transitions, 4 × 128² frames: compact (dqn.compact_buffer)",
        compact_bytes / 1e9, "GB")
    rows[-1] = rows[-1][:3] + ("≤ 4", f"{compact_bytes / 4e9:.2f}")
    row("peer: VMAS transport, 1 env", vmas_rate(1, 2000 // k), "agent-steps/s")
    row("peer: VMAS transport, 32 batched envs", vmas_rate(32, 1000 // k), "agent-steps/s")
    row("peer: mpe2 simple_spread N=9", mpe2_rate(2000 // k), "agent-steps/s")

    print("\n| what | measured | unit | target | measured / target |")
    print("|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
