"""Where a step of key_to_door copies stepped together goes (issue #11: 150 k agent-steps/s at
32 copies?).

    OMP_NUM_THREADS=1 python benchmarks/copies_profile.py [--copies 32] [--steps 400]

Times ``KeyToDoor.step_arrays`` over ``--copies`` copies with random actions (as
``bench_throughput.py``'s batched row, resets included) three times, then once under cProfile,
and splits the profiled step into what runs per copy — each world's physics step and each
world's commands — and what runs once over all copies (the rules and rewards, the sensor sweep
and observations). The per-copy share bounds the rate: were everything vectorised free, the
rate could rise by 1 / share at most. Run it alone on the machine: it is a timing.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_throughput import copies_rate  # noqa: E402

PARTS = (  # (label, function name, file it must be in)
    ("the whole step (step_arrays)", "step_arrays", "key_to_door.py"),
    ("per copy: physics (each world's step)", "step", "pymunk_backend.py"),
    ("per copy: commands (set_robot_commands_worlds)", "set_robot_commands_worlds", "physics.py"),
    ("all copies: rules and rewards (_rules_copies)", "_rules_copies", "key_to_door.py"),
    ("all copies: sensors and observations (_observe_copies)", "_observe_copies", "key_to_door.py"),
    ("  of which the sensor sweep (ray_cast_worlds)", "ray_cast_worlds", "physics.py"),
)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--copies", type=int, default=32)
    ap.add_argument("--steps", type=int, default=400)
    args = ap.parse_args()
    copies_rate("key_to_door", args.copies, 30)  # warm-up
    rates = [copies_rate("key_to_door", args.copies, args.steps) for _ in range(3)]
    print("agent-steps/s, 3 rounds:", ", ".join(f"{r:,.0f}" for r in rates))
    prof = cProfile.Profile()
    prof.enable()
    copies_rate("key_to_door", args.copies, args.steps)
    prof.disable()
    cum = {}
    for (path, _, name), (_, _, _, seconds, _) in pstats.Stats(prof).stats.items():
        for label, fn, where in PARTS:
            if name == fn and path.endswith(where):
                cum[label] = cum.get(label, 0.0) + seconds
    whole = cum[PARTS[0][0]]
    print(f"\nunder cProfile, {args.steps} steps of {args.copies} copies:\n")
    print("| part | seconds | share of the step |")
    print("|---|---|---|")
    for label, _, _ in PARTS:
        print(f"| {label} | {cum.get(label, 0.0):.3f} | {cum.get(label, 0.0) / whole:.0%} |")
    per_copy = sum(cum.get(p[0], 0.0) for p in PARTS[1:3]) / whole
    print(f"\nper copy: {per_copy:.0%} of the step; with everything else free the rate could rise "
          f"{1 / per_copy:.1f}x at most (to {max(rates) / per_copy:,.0f} agent-steps/s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
