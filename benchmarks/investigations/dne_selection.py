"""What DNE's selection rewards, generation by generation, read from a run's
``individuals.jsonl`` (every individual's fitness and episode summary; plugins/dne.py).

    python -m benchmarks.investigations.dne_selection RUN_DIR [--metric food_nest_distance] [--window 10]

Per generation: the fitness (best, mean), the metric of the elite (the fittest
individual of that generation), of the two fittest (the parents of the next generation;
``dne.parents``), of the population (mean, best = smallest), and the Spearman rank
correlation over the population between fitness and the metric. For
collective_transport's food–nest distance (lower is better) a negative correlation
means selection picks the individuals that left the food nearer the nest; positive, the
ones that pushed it away; near 0, nothing about the distance.

Then, over the generations: the least-squares slope of each column per 10 generations
with its 95 % interval (normal approximation; every generation meets a new layout, so
the rows are noisy), and the means of the first and last ``--window`` generations;
``--bins K``: each column's mean over blocks of K generations.
With ``dne.elite_candidates`` the "elite" column is still the fittest on the generation's
episode, and a last column gives the re-evaluated elite's metric, its mean over its
``dne.elite_episodes`` extra episodes. Does not train anything; run it while the run goes on
(it reads what is there).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np


def ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 0..n-1, ties sharing their mean rank (many genomes of a generation tie)."""
    order = np.argsort(x, kind="stable")
    r = np.empty(len(x))
    r[order] = np.arange(len(x))
    for value in np.unique(x):
        tied = x == value
        if tied.sum() > 1:
            r[tied] = r[tied].mean()
    return r


def spearman(a, b) -> float:
    ra, rb = ranks(np.asarray(a, float)), ranks(np.asarray(b, float))
    if ra.std() == 0 or rb.std() == 0:
        return math.nan
    return float(np.corrcoef(ra, rb)[0, 1])


def slope(y: list[float], x: list[float] | None = None) -> tuple[float, float]:
    """Least-squares slope of y over x (default: its index), per 10 steps, and its 95 % half-width."""
    y = np.asarray(y, float)
    x = np.arange(len(y), dtype=float) if x is None else np.asarray(x, float)
    keep = np.isfinite(y)
    x, y = x[keep], y[keep]
    if len(y) < 3:
        return math.nan, math.nan
    xc = x - x.mean()
    b = float((xc * (y - y.mean())).sum() / (xc ** 2).sum())
    resid = y - y.mean() - b * xc
    se = math.sqrt(float((resid ** 2).sum()) / (len(y) - 2) / float((xc ** 2).sum()))
    return 10 * b, 10 * 1.96 * se


def elite_index(row: dict) -> int:
    """The generation's elite in a line of ``individuals.jsonl``: the re-evaluated one
    (``dne.elite_candidates``), else the fittest (ties: the lower index, as the run's)."""
    if "elite" in row:
        return int(row["elite"]["chosen"])
    return int(np.argsort(-np.asarray(row["fitness"]), kind="stable")[0])


def read(run_dir: Path) -> list[dict]:
    path = run_dir / "individuals.jsonl"
    if not path.exists():
        raise SystemExit(f"{path} does not exist (runs recorded before individuals.jsonl have no per-individual "
                         "data)")
    rows = {}
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except ValueError:
            continue            # a line cut short by a kill mid-write
        rows[row["generation"]] = row
    return [rows[g] for g in sorted(rows)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--metric", default="food_nest_distance")
    ap.add_argument("--window", type=int, default=10)
    ap.add_argument("--bins", type=int, default=0, metavar="K",
                    help="also print each column's mean over blocks of K generations")
    args = ap.parse_args()
    rows = read(args.run_dir)
    if not rows:
        print("no generation recorded yet")
        return 1
    if args.metric not in rows[0]["summary"]:
        raise SystemExit(f"unknown --metric {args.metric!r}; the summaries have: "
                         f"{', '.join(sorted(rows[0]['summary']))}")
    m = args.metric
    chosen = "elite" in rows[-1]   # dne.elite_candidates: the re-evaluated elite's mean over its episodes
    cols = {k: [] for k in ("fitness best", "fitness mean", "elite", "parents", "population mean",
                            "population best", "rho") + (("re-evaluated elite",) if chosen else ())}
    extra = " re-evaluated elite: its extra episodes' mean |" if chosen else ""
    print(f"| generation | fitness best | fitness mean | {m}: elite | parents (2 fittest) | population mean |"
          f" population best | Spearman(fitness, {m}) |{extra}")
    print("|---|---|---|---|---|---|---|---|" + ("---|" if chosen else ""))
    for row in rows:
        fit = np.asarray(row["fitness"])
        val = np.asarray(row["summary"][m])
        order = np.argsort(-fit, kind="stable")
        vals = [fit.max(), fit.mean(), val[order[0]], val[order[:2]].mean(), val.mean(), val.min(),
                spearman(fit, val)]
        if chosen:
            e = row.get("elite")
            vals.append(e["summary"][m][e["candidates"].index(e["chosen"])] if e else math.nan)
        for k, v in zip(cols, vals):
            cols[k].append(float(v))
        print(f"| {row['generation']} | {vals[0]:.0f} | {vals[1]:.0f} | {vals[2]:.2f} | {vals[3]:.2f} | "
              f"{vals[4]:.2f} | {vals[5]:.2f} | {vals[6]:+.2f} |" + (f" {vals[7]:.2f} |" if chosen else ""))
    if args.bins > 0:
        print(f"\nMeans over blocks of {args.bins} generations:\n")
        print("| generations | " + " | ".join(cols) + " |")
        print("|---|" + "---|" * len(cols))
        for start in range(0, len(rows), args.bins):
            block = slice(start, start + args.bins)
            gens = [r["generation"] for r in rows[block]]
            cells = [f"{np.nanmean(v[block]):.0f}" if k.startswith("fitness") else
                     f"{np.nanmean(v[block]):+.2f}" if k == "rho" else f"{np.nanmean(v[block]):.2f}"
                     for k, v in cols.items()]
            print(f"| {gens[0]}–{gens[-1]} | " + " | ".join(cells) + " |")
    kept = [elite_index(r) == 0 for r in rows[1:]]   # re-evaluated: kept when chosen again
    if kept:
        runs, n = [], 1
        for k in kept:
            if k:
                n += 1
            else:
                runs.append(n)
                n = 1
        runs.append(n)
        print(f"\nThe elite carried over (index 0) was {'chosen' if chosen else 'the fittest'} again in "
              f"{sum(kept)} of {len(kept)} "
              f"generations; an elite lasted {np.mean(runs):.1f} generations on average, {max(runs)} at most.")
    spread = [max(r["fitness"]) - min(r["fitness"]) for r in rows]
    print(f"A generation's fitness range (fittest minus least fit, on its one layout): median "
          f"{np.median(spread):.0f}, {min(spread):.0f} to {max(spread):.0f}.")
    w = min(args.window, len(rows))
    print(f"\n{len(rows)} generations. Slope per 10 generations (95 % interval); mean of the first and last {w}:\n")
    print("| column | slope / 10 generations | first | last |")
    print("|---|---|---|---|")
    for k, v in cols.items():
        b, h = slope(v)
        print(f"| {k} | {b:+.3g} ± {h:.2g} | {np.nanmean(v[:w]):.3g} | {np.nanmean(v[-w:]):.3g} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
