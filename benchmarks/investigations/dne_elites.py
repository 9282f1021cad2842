"""DNE's elites measured on fixed layouts: a training curve without the per-generation layout's luck.

During a DNE run every generation meets one new start layout (``dne.common_episodes``), so
the elite's food–nest distance in ``metrics.jsonl`` or ``individuals.jsonl`` mixes what
the elite can do with how hard that generation's layout was (on collective_transport it
swings 10–24 m from one generation to the next). This script replays the run's genetic
algorithm from its seed and ``individuals.jsonl`` — generation 0 from ``initial_weights``,
then ``next_generation`` with the recorded fitnesses and the run's mutation stream, no
episode played — checks that the replay ends on the checkpoint's population to the bit,
and plays the elite of every ``--every``-th generation on the same ``--seeds`` (reset
seeds no generation of the run used: derived seeds are 32-bit hashes, these are small
integers), greedy, in the run's precision, on the run's task options.

    OMP_NUM_THREADS=1 python -m benchmarks.investigations.dne_elites RUN_DIR [--every 10] [--seeds 20000 ...]
        [--span FIRST LAST] [--compiled] [--cache FILE]

``--compiled``: play with ``task.ray_casts=compiled`` (numpy's episodes to the bit,
docs/notes/2026-12-speed.md, "Fourth round"; faster). ``--cache``: a JSON-lines file of the episodes
played so far (default ``RUN_DIR/elites_fixed.jsonl``); a second call plays only what is
missing, so it can follow a run that goes on.

Prints one row per evaluated generation: the elite's metric on each seed, their mean, the
items in the nest, and its fitness there (mean, lowest and highest over the seeds); then the least-squares slope of the per-generation
mean per 10 generations with its 95 % interval (normal approximation), and the first and
last rows' means with the paired difference over the seeds.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

from benchmarks.investigations.dne_selection import elite_index, read, slope  # noqa: E402
from harness import plugins  # noqa: E402
from harness.run.spec import RunSpec, resolve  # noqa: E402


def replay(run_dir: Path, resolved) -> tuple[dict[int, np.ndarray], list[dict]]:
    """The elite of every recorded generation 1..G, replayed, and the generations' lines of
    ``individuals.jsonl``."""
    from plugins.dne import initial_weights, next_generation, saved_population

    config = resolved.algo_config
    lines = read(run_dir)
    if [x["generation"] for x in lines] != list(range(1, len(lines) + 1)):
        raise SystemExit(f"{run_dir}/individuals.jsonl does not hold generations 1..{len(lines)} in full")
    saved_dir = next((d for d in (run_dir / "final", run_dir / "checkpoints" / "latest")
                      if (d / "population.npz").exists()), None)
    if saved_dir is None:
        raise SystemExit(f"{run_dir} has no saved population (final/ or checkpoints/latest/)")
    env = resolved.make_env(resolved.seed)
    saved, _, saved_generation = saved_population(saved_dir, env, config)
    rng = np.random.default_rng(resolved.seed)
    population = np.stack([initial_weights(env, config, resolved.seed, i)
                           for i in range(config.population_size)])
    env.close()
    elites = {}
    for g, line in enumerate(lines, start=1):
        fitness = np.array(line["fitness"], dtype=float)
        if g == saved_generation and not np.array_equal(population, saved):
            raise SystemExit(f"the replay does not reproduce the checkpoint's generation {g}")
        elites[g] = population[elite_index(line)].copy()
        if g < len(lines):
            chosen = line["elite"]["chosen"] if "elite" in line else None   # dne.elite_candidates
            population, _ = next_generation(population, fitness, rng, config.parents, config.sigma,
                                            chosen)
    if saved_generation > len(lines):
        raise SystemExit(f"the checkpoint is at generation {saved_generation}, "
                         f"individuals.jsonl has {len(lines)}")
    print(f"replayed {len(lines)} generations; generation {saved_generation} equals the checkpoint's "
          f"population to the bit", file=sys.stderr)
    return elites, lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("--every", type=int, default=10, help="evaluate generations 1, 1+K, 1+2K, ... and the last")
    p.add_argument("--span", type=int, nargs=2, metavar=("FIRST", "LAST"), default=None,
                   help="instead: every --every-th generation from FIRST to LAST")
    p.add_argument("--seeds", type=int, nargs="+", default=[20000, 20001, 20002, 20003, 20004])
    p.add_argument("--metric", default="food_nest_distance")
    p.add_argument("--compiled", action="store_true", help="play with task.ray_casts=compiled")
    p.add_argument("--cache", type=Path, default=None)
    p.add_argument("--check", action="store_true",
                   help="first play the last generation's elite on that generation's own episode and "
                        "require the recorded fitness")
    args = p.parse_args(argv)
    if args.every < 1:
        p.error("--every: expected an integer >= 1")
    from plugins.dne import build_net, play

    registry = plugins.get()[1]
    config = json.loads((args.run_dir / "config.json").read_text())
    if config.get("algo") != "dne":
        raise SystemExit(f"{args.run_dir} is a {config.get('algo')!r} run, not dne")
    resolved = resolve(RunSpec.from_config(config), registry)
    elites, lines = replay(args.run_dir, resolved)
    last = max(elites)
    if args.span:
        first, to = args.span
        if not 1 <= first <= to <= last:
            p.error(f"--span: expected 1 <= FIRST <= LAST <= {last} (the generations recorded)")
        wanted = list(range(first, to + 1, args.every))
    else:
        wanted = sorted(set(range(1, last + 1, args.every)) | {last})
    if args.compiled:
        config = json.loads(json.dumps(config))
        config["sections"].setdefault("task", {})["ray_casts"] = "compiled"
        resolved_play = resolve(RunSpec.from_config(config), registry)
    else:
        resolved_play = resolved
    cache = args.cache or args.run_dir / "elites_fixed.jsonl"
    done = {}
    if cache.exists():
        for raw in cache.read_text().splitlines():
            try:
                row = json.loads(raw)
                done[(row["generation"], row["seed"])] = row
            except (ValueError, KeyError):
                continue   # a line cut short by a kill mid-write
    env = resolved_play.make_env(resolved.seed)
    net = build_net(env, resolved.algo_config)
    if args.check:
        from plugins.dne import EPISODE, derived_seed

        own = [derived_seed(resolved.seed, EPISODE, last - 1, 0, k)
               for k in range(resolved.algo_config.episodes_per_individual)]
        if not resolved.algo_config.common_episodes:
            raise SystemExit("--check: the run did not play common episodes (dne.common_episodes=false)")
        got = play(env, net, elites[last], own, False, resolved.algo_config.precision)["fitness"]
        recorded = lines[-1]["fitness"][elite_index(lines[-1])]
        if got != recorded:
            raise SystemExit(f"generation {last}'s elite earns {got} on its own episode, recorded {recorded}")
        print(f"generation {last}'s elite earns its recorded fitness {got:.6g} on its own episode",
              file=sys.stderr)
    with open(cache, "a", encoding="utf-8") as out:
        for g in wanted:
            for seed in args.seeds:
                if (g, seed) in done:
                    continue
                r = play(env, net, elites[g], [seed], False, resolved.algo_config.precision)
                row = {"generation": g, "seed": seed, "fitness": r["fitness"], **r["summary"]}
                done[(g, seed)] = row
                out.write(json.dumps(row) + "\n")
                out.flush()
    env.close()

    print(f"| generation | {args.metric}: " + " | ".join(f"seed {s}" for s in args.seeds)
          + " | mean | food in the nest (mean) | fitness: mean | lowest | highest |")
    print("|---" * (len(args.seeds) + 6) + "|")
    means = []
    for g in wanted:
        rows = [done[(g, s)] for s in args.seeds]
        m = [r[args.metric] for r in rows]
        means.append(float(np.mean(m)))
        nest = np.mean([r.get("food_in_nest", math.nan) for r in rows])
        fit = [r["fitness"] for r in rows]
        print(f"| {g} | " + " | ".join(f"{v:.2f}" for v in m) + f" | {np.mean(m):.2f} | {nest:.2f} | "
              f"{np.mean(fit):.0f} | {min(fit):.0f} | {max(fit):.0f} |")
    b, h = slope(means, wanted)
    print(f"\nslope of the mean per 10 generations: {b:+.3f} ± {h:.3f} (95 %), over {len(wanted)} "
          f"generations {wanted[0]}–{wanted[-1]}")
    first = np.array([done[(wanted[0], s)][args.metric] for s in args.seeds])
    final = np.array([done[(wanted[-1], s)][args.metric] for s in args.seeds])
    d = final - first
    half = 1.96 * d.std(ddof=1) / math.sqrt(len(d)) if len(d) > 1 else math.nan
    print(f"generation {wanted[0]}: {first.mean():.2f}; generation {wanted[-1]}: {final.mean():.2f}; "
          f"paired difference {d.mean():+.2f} ± {half:.2f} (95 %, normal, {len(d)} seeds)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
