"""Run the maintained speed benchmarks, each in a fresh process, one after another.

    python -m benchmarks.perf --list                 # what each measures, against what
    python -m benchmarks.perf                        # every default benchmark, full size
    python -m benchmarks.perf --quick                # the same, smallest sizes (a smoke run)
    python -m benchmarks.perf bench_env bench_top_view   # these only (any, default or not)
    python -m benchmarks.perf --dry-run --quick      # print the commands only

Timings want an otherwise idle machine (benchmarks/perf/README.md); each process gets one
OpenMP thread unless OMP_NUM_THREADS is set. Exit 1 if a benchmark failed, 2 for an
unknown name.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from benchmarks.perf import BENCHMARKS, Benchmark

REPO = Path(__file__).resolve().parents[2]


def command(bench: Benchmark, quick: bool) -> list[str]:
    args = list(bench.quick if quick else bench.args)
    if bench.pytest:
        return [sys.executable, "-m", "pytest", "-q", f"benchmarks/perf/{bench.name}.py", *args]
    return [sys.executable, "-m", f"benchmarks.perf.{bench.name}", *args]


def listing() -> str:
    lines = []
    for b in BENCHMARKS:
        kind = "pytest-benchmark" if b.pytest else "script"
        flag = "" if b.default else f"  [not in the default run: {b.why_not_default}]"
        lines += [f"{b.name} ({kind}){flag}", f"    measures: {b.measures}", f"    against:  {b.against}",
                  f"    run:      python {' '.join(command(b, False)[1:])}",
                  f"    --quick:  python {' '.join(command(b, True)[1:])}"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.perf", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help="benchmarks to run (default: every one in the default set)")
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    parser.add_argument("--quick", action="store_true", help="the smallest sizes: a smoke run, noisy numbers")
    parser.add_argument("--dry-run", action="store_true", help="print the commands only")
    args = parser.parse_args(argv)
    if args.list:
        print(listing())
        return 0
    by_name = {b.name: b for b in BENCHMARKS}
    unknown = [n for n in args.names if n not in by_name]
    if unknown:
        print(f"unknown benchmark {', '.join(unknown)}; valid: {', '.join(by_name)}", file=sys.stderr)
        return 2
    chosen = [by_name[n] for n in args.names] if args.names else [b for b in BENCHMARKS if b.default]
    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    done = []
    for bench in chosen:
        cmd = command(bench, args.quick)
        print(f"+ python {' '.join(cmd[1:])}", flush=True)
        if args.dry_run:
            continue
        started = time.perf_counter()
        code = subprocess.call(cmd, cwd=REPO, env=env)
        done.append((bench.name, code, time.perf_counter() - started))
    if done:
        print("\n| benchmark | exit | wall s |\n|---|---|---|")
        for name, code, seconds in done:
            print(f"| {name} | {code} | {seconds:.0f} |")
    return 1 if any(code for _, code, _ in done) else 0


if __name__ == "__main__":
    sys.exit(main())
