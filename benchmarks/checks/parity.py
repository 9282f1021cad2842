"""Backend parity: every task's scripted heuristic on every backend, side by side (issue 10).

    OMP_NUM_THREADS=1 nice python -m benchmarks.checks.parity --jobs 3 > parity.md
    python -m benchmarks.checks.parity --episodes 5 --games 20 --tasks volleyball   # a quick look

For each task, variant and backend that can run it, the task's heuristic plays
``--episodes`` episodes (seeds 0, 1, ...; volleyball: ``--games`` games, the
heuristic on both teams) on the task's defaults (collective_transport with 8 × 8
cameras: the heuristic does not look, and the physics is the same). The same seeds on every backend,
so the rows differ by physics only. Printed: one markdown table row per task,
variant and metric, each backend's mean with its 95 % interval, and a verdict:
``overlap`` when the intervals share a point, ``DIFFER`` when they do not (the issue's
criterion), and, for two backends, the two-sided p of a two-sample test of "same mean"
(two proportions, pooled, for success; the normal approximation of Welch's test
otherwise; episodes taken as independent). Two 95 % intervals can overlap while p < 0.05:
overlap is the weaker check, so the p column says how close a row is to differing.

Intervals: success (a 0/1 outcome) gets Wilson's score interval; every other
metric the mean ± 1.96 standard errors (normal approximation over episodes). With
few episodes both are wide: a verdict is only as strong as its episode count,
which the table prints.

Metrics: success, length, return_mean, and per task — collective_transport:
food_nest_distance, food_in_nest; key_to_door: door_open_step (episodes where the
door opened), food_delivered; volleyball: hits, passes, winner (+1 blue, -1 purple).
Episodes run in ``--jobs`` processes, one per (task, variant, backend, chunk).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

import numpy as np  # noqa: E402

TASKS = ("collective_transport", "key_to_door", "volleyball")
METRICS = {
    "collective_transport": ("success", "length", "return_mean", "food_nest_distance", "food_in_nest"),
    "key_to_door": ("success", "length", "return_mean", "door_open_step", "food_delivered"),
    "volleyball": ("length", "hits", "passes", "winner", "success"),
}
# The heuristics read privileged state, not images: collective_transport's cameras are
# shrunk to 8 × 8 (a quarter of the step's time otherwise), which changes no physics.
CONFIG = {"collective_transport": {"camera_width": 8, "camera_height": 8}}


def _registry():
    from harness import plugins
    return plugins.build(entry_points=False)[1]


def _play(job):
    """Episodes ``seeds`` of the heuristic on (task, variant, backend): their summaries."""
    task, variant, backend, seeds = job
    reg = _registry()
    env = reg.task(task)(backend=reg.backends[backend], variant=variant, config=CONFIG.get(task))
    policy = env.heuristic(env)
    out = []
    for seed in seeds:
        observations, _ = env.reset(seed=seed)
        while env.agents:
            observations, *_ = env.step(policy.act(env, observations))
        out.append(dict(env.episode_summary()))
    env.close()
    return job, out


def interval(values, binary=False):
    """(mean, low, high) of the 95 % interval; NaNs dropped; (nan, nan, nan) without values."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], float)
    n = len(x)
    if not n:
        return math.nan, math.nan, math.nan
    m = float(x.mean())
    if binary:   # Wilson score interval
        z = 1.96
        centre = (m + z * z / (2 * n)) / (1 + z * z / n)
        half = z * math.sqrt(m * (1 - m) / n + z * z / (4 * n * n)) / (1 + z * z / n)
        return m, centre - half, centre + half
    half = 1.96 * float(x.std(ddof=1)) / math.sqrt(n) if n > 1 else 0.0
    return m, m - half, m + half


def _values(eps, metric):
    vals = [e.get(metric) for e in eps]
    if metric == "door_open_step":
        vals = [v for v, e in zip(vals, eps) if e.get("door_open")]
    return [float(v) for v in vals if v is not None and math.isfinite(float(v))]


def two_sample_p(a, b, binary=False) -> float:
    """Two-sided p of "the same mean" for two samples (see the module docstring)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n1, n2 = len(a), len(b)
    if n1 < 2 or n2 < 2:
        return math.nan
    d = float(a.mean() - b.mean())
    if binary:
        pooled = (a.sum() + b.sum()) / (n1 + n2)
        se = math.sqrt(pooled * (1 - pooled) * (1 / n1 + 1 / n2))
    else:
        se = math.sqrt(float(a.var(ddof=1)) / n1 + float(b.var(ddof=1)) / n2)
    if se == 0:
        return 1.0 if d == 0 else 0.0
    return math.erfc(abs(d) / se / math.sqrt(2))


def _cell(iv):
    m, lo, hi = iv
    if math.isnan(m):
        return "–"
    return f"{m:.3g} [{lo:.3g}, {hi:.3g}]"


def table(results, backends) -> list[str]:
    """Markdown rows: task, variant, metric, n (episodes; per backend where they differ), one
    cell per backend, verdict."""
    two = len(backends) == 2
    lines = ["| task | variant | metric | n | " + " | ".join(backends) + " | verdict |" + (" p |" if two else ""),
             "|---|---|---|---|" + "---|" * len(backends) + "---|" + ("---|" if two else "")]
    for (task, variant), by_backend in results.items():
        for metric in METRICS[task]:
            ivs, ns, samples = [], [], []
            for b in backends:
                eps = by_backend.get(b, [])
                samples.append(_values(eps, metric))
                ivs.append(interval(samples[-1], binary=metric == "success"))
                ns.append(len(eps))
            live = [iv for iv in ivs if not math.isnan(iv[0])]
            if len(live) < 2:
                verdict = "–"
            else:
                verdict = "overlap" if max(iv[1] for iv in live) <= min(iv[2] for iv in live) + 1e-12 else "DIFFER"
            n_text = str(ns[0]) if len(set(ns)) == 1 else "/".join(map(str, ns))
            p_text = ""
            if two:
                p = two_sample_p(*samples, binary=metric == "success")
                p_text = " – |" if math.isnan(p) else f" {p:.2g} |"
            lines.append(f"| {task} | {variant} | {metric} | {n_text} | "
                         + " | ".join(_cell(iv) for iv in ivs) + f" | {verdict} |" + p_text)
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=100, help="episodes per row (cooperative tasks)")
    ap.add_argument("--games", type=int, default=100, help="volleyball games per row")
    ap.add_argument("--tasks", default=",".join(TASKS), help="comma-separated task names")
    ap.add_argument("--variants", default="", help="comma-separated variants (default: every one)")
    ap.add_argument("--backends", default="", help="comma-separated backends (default: every one registered)")
    ap.add_argument("--jobs", type=int, default=1, help="processes")
    ap.add_argument("--chunk", type=int, default=10, help="episodes per job")
    ap.add_argument("--first-seed", type=int, default=0, help="seed of the first episode")
    ap.add_argument("--json", default="", help="also write the episodes' summaries to this file")
    ap.add_argument("--merge", nargs="+", default=[], help="print one table from files written by --json "
                    "(runs split by task, variant or backend); plays nothing")
    args = ap.parse_args(argv)
    if args.merge:
        results, backends = {}, set()
        for path in args.merge:
            for row in json.loads(Path(path).read_text()):
                results.setdefault((row["task"], row["variant"]), {}).setdefault(row["backend"], []).extend(
                    row["episodes"])
                backends.add(row["backend"])
        print(f"<!-- benchmarks/checks/parity.py --merge {' '.join(args.merge)} -->")
        print("\n".join(table(results, sorted(backends))))
        return 0
    reg = _registry()
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    for t in tasks:
        if t not in TASKS:
            ap.error(f"unknown task {t!r}; valid: {', '.join(TASKS)}")
    backends = [b.strip() for b in args.backends.split(",") if b.strip()] or sorted(reg.backends)
    jobs, results = [], {}
    for t in tasks:
        cls = reg.task(t)
        n = args.games if t == "volleyball" else args.episodes
        wanted = [v.strip() for v in args.variants.split(",") if v.strip()]
        for variant in cls.variants:
            if wanted and variant not in wanted:
                continue
            results[(t, variant)] = {}
            for b in backends:
                if not cls.required_features <= set(reg.backends[b].features):
                    continue
                results[(t, variant)][b] = []
                for start in range(0, n, args.chunk):
                    seeds = range(args.first_seed + start, args.first_seed + min(n, start + args.chunk))
                    jobs.append((t, variant, b, list(seeds)))
    t0 = time.time()
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            done = list(pool.map(_play, jobs))
    else:
        done = []
        for j in jobs:
            done.append(_play(j))
            print(f"{j[:3]} seeds {j[3][0]}-{j[3][-1]}: {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    for (t, variant, b, seeds), eps in sorted(done, key=lambda d: (d[0][:3], d[0][3][0])):
        results[(t, variant)][b].extend(eps)
    if args.json:
        Path(args.json).write_text(json.dumps([dict(task=t, variant=v, backend=b, episodes=eps)
                                               for (t, v), by in results.items() for b, eps in by.items()]))
    print(f"<!-- benchmarks/checks/parity.py {' '.join(argv if argv is not None else sys.argv[1:])}: "
          f"{time.time() - t0:.0f} s, {args.jobs} processes -->")
    print("\n".join(table(results, backends)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
