"""Probes of collective_transport's learning signal (issue #16): where does DNE get none?

    python -m benchmarks.investigations.ct_probe push                  # physics: n robots pushing at an angle
    python -m benchmarks.investigations.ct_probe reward                # the distance reward's terms, scripted
    python -m benchmarks.investigations.ct_probe random --episodes 2   # uniform random actions
    python -m benchmarks.investigations.ct_probe genomes                 # DNE's generation 0, 36 robots, 5 min
    python -m benchmarks.investigations.ct_probe genomes --init torch --set food_robots_needed=3 --set touch_reward=step
    python -m benchmarks.investigations.ct_probe genomes --genome-ids 7 --children 5   # heritability
    python -m benchmarks.investigations.ct_probe sensitivity --genomes 12 --set camera_width=32 --set camera_height=32

``push``: n robots on a food item's rim, spread evenly over ±spread° round the point straight
behind it (relative to the nest), each aimed at the food's centre or at the nest, drive forward
for 40 steps; how far the food goes toward the nest over the last 30 (m).

``reward``: the distance reward (Table 3.1) of scripted robots: pushing from behind, pushing
from the nest side (outward), one robot pushing (too few to move it), a robot idle beside it.

``random``: uniform random actions (where DQN starts): robots that ever touch food, the most
touching one item at once, food-steps with at least ``food_robots_needed`` robots touching an
item from behind (its far side from the nest, where a push goes nestward), how far each food
moved toward the nest.

``genomes``: networks with random weights, acting greedily — what DNE's generation 0 is
(:func:`plugins.dne.initial_weights`): each genome's action shares, how often a robot's action
changes from one step to the next (0: one fixed action, whatever it sees), robots that touch
food, how far each food moved toward the nest, the fitness (the reward summed over robots).
Then the spread over genomes of the food-nest distance and of the fitness — what selection
has to select on — how many genomes moved any food toward the nest, and the correlation of
fitness with the final distance. Then the same episodes under every reading of Table 3.1's
terms (:class:`Readings`: when the 0.2 and the +2 are paid), each with the correlation and
the two genomes selection would make parents. All genomes play the same episode seed (as DNE's
``common_episodes``). ``--children N`` also plays N children (genome + σ·ε, as DNE breeds)
of each genome: what a mutation keeps of its parent's behaviour.

``sensitivity``: how much a random genome's action scores depend on what it sees, per
``dne.init``: over observations from uniform random play, the spread of each action's score
(centred over actions, as the argmax sees them) against the genome's fixed offsets between
actions, and the share of observations that get the genome's most common action.

Task options: ``--set KEY=VALUE`` (task options, e.g. n_robots=12, max_steps=1000,
camera_width=16); defaults: the task's (36 robots, 2000 steps), camera 16×16 for speed.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

from harness import plugins  # noqa: E402
from tasks.collective_transport import (FORWARD, NEST_CENTER, PUSH_SPEED, STAY,  # noqa: E402
                                        CollectiveTransport)

REACH = 3.0   # food radius + robot radius

TOUCH_READINGS = ("step", "contact", "first")
"""When Table 3.1's 0.2 for touching food is paid: every step of a contact, on the step a
contact begins (the task's ``touch_reward`` readings), or a robot's first contact with
food in the episode (``first``, the probe's own: at most 0.2 a robot an episode)."""
PUSH_READINGS = ("velocity", "progress")


class Readings:
    """The distance reward of one episode summed over robots (DNE's fitness) under every
    reading of Table 3.1's terms at once, from the same trajectory: a genome's trajectory
    does not depend on how its reward is read. ``fitness[(touch, push)]``."""

    def __init__(self, env):
        self.dt = env.cfg.dt
        self.closest = env.food_nest_distances().copy()
        self.touching = np.zeros(env.cfg.n_robots, bool)
        self.ever = np.zeros(env.cfg.n_robots, bool)
        self.touch_steps = self.touch_events = 0      # robot-steps touching food, contacts begun
        self.fitness = {(t, p): 0.0 for t in TOUCH_READINGS for p in PUSH_READINGS}

    def step(self, env, contacts):
        """After ``env.step``: ``contacts`` is ``world.robot_body_contacts()`` (robots, items)."""
        w = env.world
        to_nest = NEST_CENTER - w.body_positions()
        to_nest /= np.linalg.norm(to_nest, axis=1, keepdims=True) + 1e-9
        d = env.food_nest_distances()
        toward = {"velocity": np.einsum("fk,fk->f", w.body_velocities(), to_nest) > PUSH_SPEED,
                  "progress": self.closest - d > PUSH_SPEED * self.dt}
        np.minimum(self.closest, d, out=self.closest)
        touches = contacts.any(axis=1)
        paid = {"step": touches, "contact": touches & ~self.touching, "first": touches & ~self.ever}
        self.touching, self.ever = touches, self.ever | touches
        self.touch_steps += int(touches.sum())
        self.touch_events += int(paid["contact"].sum())
        n = len(touches)
        for (t, p) in self.fitness:
            self.fitness[(t, p)] += (-0.1 * n + 0.2 * paid[t].sum()
                                     + 2.0 * (contacts & toward[p]).any(axis=1).sum())


def make(options, backend="pymunk", **extra):
    _, registry = plugins.build(entry_points=False)
    config = {"camera_width": 16, "camera_height": 16, **options, **extra}
    return CollectiveTransport(backend=registry.backends[backend], config=config)


def _park(env, n_used):
    """All robots from n_used on in a row in the south-west corner, out of the way."""
    pos = env.world.robot_positions().copy()
    k = np.arange(len(pos) - n_used)
    pos[n_used:] = np.stack([-23.0 + 1.3 * k, np.full(len(k), -23.0)], axis=1)
    return pos


def _to_nest(food):
    d = NEST_CENTER - food
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _behind(world, contacts):
    """(n_robots, n_food) touching an item from its far side from the nest."""
    food, pos = world.body_positions(), world.robot_positions()
    ahead = np.einsum("nkc,kc->nk", pos[:, None] - food[None], _to_nest(food))
    return contacts & (ahead < 0)


def place_pushers(env, n, spread_deg, aim, side=-1.0):
    """n robots on food 0's rim round the point behind it (side -1) or in front (+1, the nest
    side), aimed at its centre or along the line to the nest (``aim`` 'centre' or 'nest')."""
    w = env.world
    f = w.body_positions()[0].copy()
    d = _to_nest(f)
    pos, heads = _park(env, n), np.zeros(env.cfg.n_robots)
    base = side * d
    for j, a in enumerate(np.radians(np.linspace(-spread_deg, spread_deg, n)) if n > 1 else [0.0]):
        c, s = math.cos(a), math.sin(a)
        u = np.array([c * base[0] - s * base[1], s * base[0] + c * base[1]])
        pos[j] = f + u * (REACH + 0.02)
        heads[j] = math.atan2(-u[1], -u[0]) if aim == "centre" else math.atan2(-side * d[1], -side * d[0])
    w.set_robot_poses(pos, heads)
    return f, d


def probe_push(args):
    options = dict(args.options, n_robots=8, stay_action=True, camera_width=8, camera_height=8)
    spreads = (0, 20, 40, 60, 90)
    print(f"food moved toward the nest in 30 steps (m) by n robots spread over ±spread°; "
          f"options {args.options or 'defaults'}")
    print("| aim | n | " + " | ".join(f"±{s}°" for s in spreads) + " |")
    print("|---|---|" + "---|" * len(spreads))
    for aim in ("centre", "nest"):
        for n in (1, 2, 3, 4, 5):
            row = []
            for spread in spreads:
                env = make(options, args.backend)
                env.reset(seed=0)
                place_pushers(env, n, spread, aim)
                for t in range(40):
                    if t == 10:      # contacts settle by a centimetre or two first
                        f0 = env.world.body_positions()[0].copy()
                    env.step({a: FORWARD if i < n else STAY for i, a in enumerate(env.agents)})
                row.append((env.world.body_positions()[0] - f0) @ _to_nest(f0))
            print(f"| {aim} | {n} | " + " | ".join(f"{x:.2f}" for x in row) + " |")


def probe_reward(args):
    options = dict(args.options, n_robots=8, stay_action=True, camera_width=8, camera_height=8)
    k = make(options, args.backend).cfg.food_robots_needed
    cases = (("push from behind", k, -1.0, True), ("push from the nest side", k, 1.0, True),
             ("one robot pushing (too few)", 1, -1.0, True), ("touch nothing", 1, -1.0, False))
    print(f"distance reward per pusher, last of 30 steps; food moved toward the nest (m); options "
          f"{args.options or 'defaults'}")
    for name, n, side, drive in cases:
        env = make(options, args.backend)
        env.reset(seed=0)
        f, d = place_pushers(env, n, 0 if n == 1 else 20, "centre", side)
        for _ in range(30):
            _, rewards, *_ = env.step({a: FORWARD if i < n and drive else STAY
                                       for i, a in enumerate(env.agents)})
        moved = (env.world.body_positions()[0] - f) @ d
        print(f"  {name} ({n} robots): reward {rewards['robot_0']:+.2f}; idle robots "
              f"{rewards[env.agents[-1]]:+.2f}; food moved {moved:+.2f} m")


def _episode(env, choose, seed):
    """Play one episode; per-episode statistics of the module docstring."""
    obs, _ = env.reset(seed=seed)
    w, n = env.world, env.cfg.n_robots
    start = env.food_nest_distances().copy()
    counts, switches, prev = np.zeros(env.action_space("robot_0").n), 0, None
    most, behind_k, fitness, paid = 0, 0, 0.0, 0
    readings = Readings(env)
    while env.agents:
        acts = choose(obs)
        if prev is not None:
            switches += int((acts != prev).sum())
        prev = acts
        counts += np.bincount(acts, minlength=len(counts))
        obs, rewards, *_ = env.step(dict(zip(env.agents, acts.tolist())))
        fitness += sum(rewards.values())
        if env.cfg.reward == "distance":      # robot-steps paid the "pushes food to the nest" term
            paid += sum(r > 1.0 for r in rewards.values())
        contacts = w.robot_body_contacts()
        readings.step(env, contacts)
        most = max(most, int(contacts.sum(axis=0).max()))
        behind_k += int((_behind(w, contacts).sum(axis=0) >= env.cfg.food_robots_needed).sum())
    moved = start - env.food_nest_distances()
    if env.cfg.reward == "distance":      # the readings' own sum of the task's reading is its reward
        own = readings.fitness[(env.cfg.touch_reward, env.cfg.push_reward)]
        assert abs(own - fitness) <= 1e-6 * max(1.0, abs(fitness)), (own, fitness)
    return {"readings": readings.fitness, "actions": counts / counts.sum(),
            "switch": switches / max(1, n * (env.steps - 1)), "ever": int(readings.ever.sum()),
            "most": most, "behind": behind_k, "moved": moved,
            "distance": float(env.food_nest_distances().mean()), "fitness": fitness, "paid": paid,
            "touch_steps": readings.touch_steps, "touch_events": readings.touch_events,
            "steps": env.steps}


def _line(label, r, seconds):
    return (f"{label}: {seconds:.0f} s; actions {np.round(r['actions'], 2).tolist()}; switch "
            f"{r['switch']:.3f}; robots touching food {r['ever']}; most on one item {r['most']}; "
            f"food-steps with >= needed behind {r['behind']}; robot-steps paid +2 {r['paid']}; touch robot-steps "
            f"{r['touch_steps']}, contacts begun {r['touch_events']}; moved toward the nest "
            f"{np.round(r['moved'], 2).tolist()} m; distance {r['distance']:.2f} m; fitness {r['fitness']:.0f}")


def probe_random(args):
    env = make(args.options, args.backend)
    rng = np.random.default_rng(args.seed)
    n_act = env.action_space("robot_0").n
    for k in range(args.episodes):
        t0 = time.perf_counter()
        r = _episode(env, lambda obs: rng.integers(n_act, size=len(obs)), seed=k)
        print(_line(f"random, episode seed {k}", r, time.perf_counter() - t0), flush=True)


def probe_genomes(args):
    import torch

    from plugins.dne import Config, build_net, initial_weights
    from plugins.nets import batch_observations
    from torch.nn.utils import vector_to_parameters

    torch.set_num_threads(1)
    env = make(args.options, args.backend)
    config = Config(init=args.init)
    net = build_net(env, config)
    space = env.observation_space("robot_0")

    @torch.no_grad()
    def choose(obs):
        return net(batch_observations(obs, env.agents, space)).argmax(dim=1).numpy()

    results = []
    for g in args.genome_ids or range(args.genomes):
        weights = initial_weights(env, config, args.seed, g)
        rng = np.random.default_rng(args.seed)
        for child in range(args.children + 1):
            label = f"genome {g}" if child == 0 else f"  child {child} of genome {g}"
            theta = weights if child == 0 else weights + config.sigma * rng.standard_normal(
                weights.shape, dtype=np.float32)
            vector_to_parameters(torch.from_numpy(theta), net.parameters())
            t0 = time.perf_counter()
            r = _episode(env, choose, seed=args.episode_seed)
            if child == 0:
                results.append(r)
            print(_line(label, r, time.perf_counter() - t0), flush=True)
    dist = np.array([r["distance"] for r in results])
    fit = np.array([r["fitness"] for r in results])
    toward = np.array([r["moved"].max() for r in results])
    print(f"\ninit {args.init}, {len(results)} genomes, options {args.options or 'defaults'}:")
    print(f"  food-nest distance: mean {dist.mean():.2f}, std {dist.std():.3f}, min {dist.min():.2f}, "
          f"max {dist.max():.2f} m (start {dist.mean() + np.mean([r['moved'].mean() for r in results]):.2f})")
    print(f"  fitness: mean {fit.mean():.0f}, std {fit.std():.0f}, min {fit.min():.0f}, max {fit.max():.0f}")
    print(f"  genomes paid the push term (+2) at all: {sum(r['paid'] > 0 for r in results)}, "
          f"robot-steps paid it: {sum(r['paid'] for r in results)}")
    print(f"  genomes that move some food >= 0.5 m toward the nest: {(toward >= 0.5).sum()}; away: "
          f"{sum((r['moved'] <= -0.5).any() for r in results)}; that never change action: "
          f"{sum(r['switch'] == 0 for r in results)}; one action >= 90 %: "
          f"{sum(r['actions'].max() >= 0.9 for r in results)}")
    if fit.std() > 0 and dist.std() > 0:
        print(f"  correlation of fitness with distance: {np.corrcoef(fit, dist)[0, 1]:+.2f} "
              f"(negative: fitter genomes bring food closer)")
    if env.cfg.reward == "distance":
        _readings_table(results, dist, toward)


def _readings_table(results, dist, toward):
    """The same episodes under every reading of Table 3.1 (:class:`Readings`): what selection
    (the 2 fittest of the generation become the parents) would pick under each."""
    from benchmarks.investigations.dne_selection import spearman      # ties (genomes that never touch food) share a rank

    print("\n  the same episodes under each reading of Table 3.1 (touch: when the 0.2 is paid; push: "
          "when the +2 is paid):\n")
    print("  | touch | push | fitness mean | std | Pearson(fitness, distance) | Spearman | "
          "the 2 fittest: distance (m) | their most food moved toward the nest (m) |")
    print("  |---|---|---|---|---|---|---|---|")
    best = int(np.argmax(toward))
    ranks = []
    for key in results[0]["readings"]:
        f = np.array([r["readings"][key] for r in results])
        ranks.append(f"{key[0]}/{key[1]} {1 + int((f > f[best]).sum())}")
        top = np.argsort(-f, kind="stable")[:2]
        pearson = np.corrcoef(f, dist)[0, 1] if f.std() > 0 and dist.std() > 0 else float("nan")
        print(f"  | {key[0]} | {key[1]} | {f.mean():.0f} | {f.std():.0f} | {pearson:+.2f} | "
              f"{spearman(f, dist):+.2f} | {', '.join(f'{dist[k]:.2f}' for k in top)} | "
              f"{', '.join(f'{toward[k]:+.2f}' for k in top)} |")
    print(f"\n  nearest genome: {np.argmin(dist)} ({dist.min():.2f} m); the one that moved an item most "
          f"toward the nest: {best} ({toward[best]:+.2f} m), its rank by fitness under each reading: "
          + ", ".join(ranks))


def probe_sensitivity(args):
    import torch

    from plugins.dne import Config, build_net, initial_weights
    from plugins.nets import batch_observations
    from torch.nn.utils import vector_to_parameters

    torch.set_num_threads(1)
    env = make(args.options, args.backend)
    space = env.observation_space("robot_0")
    rng = np.random.default_rng(args.seed)
    obs, _ = env.reset(seed=args.episode_seed)
    batches = []
    for t in range(1500):      # robots in the nest, out in the arena, at walls and food
        obs, *_ = env.step({a: int(rng.integers(3)) for a in env.agents})
        if t % 100 == 99:
            batches.append(batch_observations(obs, env.agents, space))
    batch = {k: torch.cat([b[k] for b in batches]) for k in batches[0]}
    print(f"{len(batch['image'])} observations of uniform random play (every 100th step of 1500); "
          f"{args.genomes} genomes per init; options {args.options or 'defaults'}")
    for init in ("torch", "lecun"):
        config = Config(init=init)
        net = build_net(env, config)
        offset, spread, modal = [], [], []
        for g in range(args.genomes):
            vector_to_parameters(torch.from_numpy(initial_weights(env, config, args.seed, g)), net.parameters())
            with torch.no_grad():
                scores = net(batch).numpy()
            centred = scores - scores.mean(axis=1, keepdims=True)   # what the argmax sees
            offset.append(np.abs(centred.mean(axis=0)).mean())      # the genome's fixed preference
            spread.append(centred.std(axis=0).mean())                # what the observation adds
            modal.append(np.bincount(scores.argmax(axis=1), minlength=3).max() / len(scores))
        print(f"  init {init}: action scores' offsets between actions {np.mean(offset):.4f}, their spread "
              f"over observations {np.mean(spread):.4f} ({np.mean(np.array(spread) / np.array(offset)):.0%} "
              f"of it); the most common action takes {np.mean(modal):.0%} of the observations")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("probe", choices=("push", "reward", "random", "genomes", "sensitivity"))
    ap.add_argument("--backend", default="pymunk")
    ap.add_argument("--episodes", type=int, default=1, help="random: episodes (seeds 0, 1, ...)")
    ap.add_argument("--genomes", type=int, default=24, help="genomes: how many (a generation is 24)")
    ap.add_argument("--genome-ids", type=int, nargs="+", help="genomes: only these (of generation 0)")
    ap.add_argument("--children", type=int, default=0,
                    help="genomes: also play this many children (genome + sigma * N(0, I)) of each")
    ap.add_argument("--init", default="lecun", help="genomes: dne.init of the random weights")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random actions / weights")
    ap.add_argument("--episode-seed", type=int, default=0, help="genomes: the episode's reset seed")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="a task option (repeatable)")
    args = ap.parse_args()
    args.options = {}
    for kv in args.sets:
        key, _, value = kv.partition("=")
        args.options[key] = value
    {"push": probe_push, "reward": probe_reward, "random": probe_random, "genomes": probe_genomes,
     "sensitivity": probe_sensitivity}[args.probe](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
