"""The learning signal of every task × variant × reward: what uniform random actions (where a
learner starts) and the scripted heuristic (the ceiling; ``harness run --algo heuristic``) earn.

    python -m benchmarks.checks.learning_signal                          # every task, default counts
    python -m benchmarks.checks.learning_signal --tasks volleyball --random volleyball=2000
    python -m benchmarks.checks.learning_signal --tasks volleyball --backend pybullet

Columns: episodes played; mean episode length; agent-steps with a positive reward per 1000
agent-steps; return per agent per episode (the mean over the measured agents of their summed
reward); the task's own progress metric:

- volleyball: touches and balls sent over the net (the dense reward's event) per episode by the
  measured team, and its points won. Competitive: the measured team plays ``random`` on the
  other side, blue in even episodes and purple in odd ones; random is measured against random.
- key_to_door: episodes in which the door opened, the most robots on the button at once (the
  door needs 5), food delivered per episode.
- collective_transport: how far the food moved toward the nest (mean food-nest distance at the
  start minus at the end, m), the distance at the end, food items in the nest.

A reward mode only changes what is paid, not what happens: for a fixed seed and policy every
reward of a variant sees the same episodes. Episode seeds are 0, 1, …; random actions come from
``--seed``. Episodes are the tasks' own (key_to_door 4000 steps, collective_transport 36 camera
robots and 2000 steps), so their counts are small by default; the counts are in the table.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from gymnasium import spaces

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

from harness import plugins  # noqa: E402

# Default episode counts (random, heuristic) per task: a few minutes in all on 2 cores.
EPISODES = {"volleyball": (1000, 100), "key_to_door": (2, 2), "collective_transport": (1, 1)}


def _random_actions(env, rng):
    out = {}
    for a in env.agents:
        space = env.action_space(a)
        if isinstance(space, spaces.Discrete):
            out[a] = int(space.start + rng.integers(space.n))
        else:
            out[a] = space.start + rng.integers(space.nvec)
    return out


class Progress:
    """A task's progress metric, followed over one episode (see the module docstring)."""

    def __init__(self, env, measured):
        self.env, self.measured = env, measured

    def step(self):
        pass

    def end(self) -> dict[str, float]:
        return {}


class VolleyballProgress(Progress):
    def end(self):
        s, team = self.env.episode_summary(), self.measured[0].split("_")[0]
        events = [e for e in self.env.episode_events() if e["kind"] == "hit" and e["team"] == team]
        sign = 1.0 if team == "blue" else -1.0
        return {"touches": float(len(events)),
                "over the net": sum(s[f"attacks_{a}"] for a in self.measured),
                "won": float(s["winner"] == sign)}


class KeyToDoorProgress(Progress):
    def __init__(self, env, measured):
        super().__init__(env, measured)
        self.most = 0

    def step(self):
        w = self.env.world
        self.most = max(self.most, int(w.in_zone("button", w.robot_positions()).sum()))

    def end(self):
        s = self.env.episode_summary()
        return {"door opened": s["door_open"], "most on button": float(self.most),
                "food delivered": s["food_delivered"]}


class CollectiveTransportProgress(Progress):
    def __init__(self, env, measured):
        super().__init__(env, measured)
        self.start = float(env.food_nest_distances().mean())

    def end(self):
        s = self.env.episode_summary()
        return {"food moved toward the nest m": self.start - s["food_nest_distance"],
                "food–nest at the end m": s["food_nest_distance"], "food in the nest": s["food_in_nest"]}


PROGRESS = {"volleyball": VolleyballProgress, "key_to_door": KeyToDoorProgress,
            "collective_transport": CollectiveTransportProgress}
# Which metrics are fractions of episodes (printed as such) rather than means.
FRACTIONS = {"won", "door opened"}


def measure(task_cls, backend, variant, reward, policy, episodes, seed, options=None):
    env = task_cls(backend=backend, variant=variant, config={**(options or {}), "reward": reward})
    rng = np.random.default_rng(seed)
    teams = env.teams()
    scripted = env.heuristic(env) if policy == "heuristic" else None
    positive = agent_steps = 0
    returns, lengths, progress = [], [], {}
    for k in range(episodes):
        env.reset(seed=k)
        if task_cls.competitive:
            names = list(teams)
            measured = teams[names[k % 2]]
        else:
            measured = list(env.possible_agents)
        tracker = PROGRESS.get(task_cls.name, Progress)(env, measured)
        ret = dict.fromkeys(measured, 0.0)
        while env.agents:
            acts = _random_actions(env, rng)
            if scripted is not None:
                acts.update(scripted.act(env, {a: None for a in measured if a in env.agents}))
            _, rew, _, _, _ = env.step(acts)
            for a in measured:
                r = rew.get(a, 0.0)
                ret[a] += r
                positive += r > 0
            agent_steps += len(measured)
            tracker.step()
        returns.append(np.mean(list(ret.values())))
        lengths.append(env.steps)
        for key, value in tracker.end().items():
            progress.setdefault(key, []).append(value)
    env.close()
    return {"episodes": episodes, "length": float(np.mean(lengths)),
            "per_1000": 1000.0 * positive / max(agent_steps, 1), "return": float(np.mean(returns)),
            "progress": {key: float(np.mean(v)) for key, v in progress.items()}}


def _format_progress(p):
    out = []
    for key, value in p.items():
        if key in FRACTIONS:
            out.append(f"{key} {value:.0%}")
        elif key.endswith(" m"):
            out.append(f"{key.removesuffix(' m')} {value:.2f} m")
        else:
            out.append(f"{key} {value:.3g}")
    return ", ".join(out)


def _counts(pairs, what):
    out = {}
    for kv in pairs:
        task, _, n = kv.partition("=")
        if task not in EPISODES or not n.isdigit():
            raise SystemExit(f"--{what} takes TASK=N with TASK one of {', '.join(EPISODES)}, not {kv!r}")
        out[task] = int(n)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="+", default=list(EPISODES), choices=list(EPISODES))
    ap.add_argument("--backend", default="pymunk")
    ap.add_argument("--random", action="append", default=[], metavar="TASK=N",
                    help="random-action episodes per task × variant × reward (repeatable)")
    ap.add_argument("--heuristic", action="append", default=[], metavar="TASK=N",
                    help="heuristic episodes per task × variant × reward (repeatable)")
    ap.add_argument("--rewards", nargs="+", help="only these reward modes")
    ap.add_argument("--variants", nargs="+", help="only these variants")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random actions")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="TASK.KEY=VALUE",
                    help="a task option, e.g. volleyball.agent_gravity=2.45 (repeatable)")
    args = ap.parse_args()
    options: dict[str, dict[str, str]] = {}
    for kv in args.sets:
        key, eq, value = kv.partition("=")
        task, dot, field = key.partition(".")
        if not (eq and dot and task in EPISODES):
            raise SystemExit(f"--set takes TASK.KEY=VALUE with TASK one of {', '.join(EPISODES)}, not {kv!r}")
        options.setdefault(task, {})[field] = value
    n_random, n_heuristic = _counts(args.random, "random"), _counts(args.heuristic, "heuristic")
    _, registry = plugins.build(entry_points=False)
    backend = registry.backend(args.backend)
    print(f"backend {args.backend}; episode seeds 0, 1, ...; random actions seeded {args.seed}"
          + "".join(f"; --set {kv}" for kv in args.sets) + "\n")
    print("| task | variant | reward | policy | episodes | mean length | positive-reward agent-steps "
          "per 1000 | return per agent per episode | progress |")
    print("|---|---|---|---|---|---|---|---|---|")
    t_all = time.perf_counter()
    for name in args.tasks:
        task_cls = registry.tasks[name]
        rewards = [r for r in task_cls.Config.__dataclass_fields__["reward"].metadata["choices"]
                   if not args.rewards or r in args.rewards]
        variants = [v for v in task_cls.variants if not args.variants or v in args.variants]
        for variant in variants:
            for reward in rewards:
                for policy, counts in (("random", n_random), ("heuristic", n_heuristic)):
                    n = counts.get(name, EPISODES[name][policy == "heuristic"])
                    if n <= 0:
                        continue
                    label = policy if not task_cls.competitive or policy == "random" else "heuristic vs random"
                    m = measure(task_cls, backend, variant, reward, policy, n, args.seed, options.get(name))
                    print(f"| {name} | {variant} | {reward} | {label} | {m['episodes']} | {m['length']:.1f} | "
                          f"{m['per_1000']:.3g} | {m['return']:.3g} | {_format_progress(m['progress'])} |",
                          flush=True)
    print(f"\n{time.perf_counter() - t_all:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
