"""Where a step of key_to_door copies stepped together goes (issue #11: 150 k agent-steps/s at
32 copies?).

    OMP_NUM_THREADS=1 python -m benchmarks.perf.copies_profile [--copies 32] [--steps 400]

Times ``KeyToDoor.step_arrays`` over ``--copies`` copies with random actions (as
``bench_throughput.py``'s batched row, resets included) three times, then once under cProfile,
and splits the profiled step into what runs per copy — each world's physics step and each
world's commands — and what runs once over all copies (the rules and rewards, the sensor sweep
and observations). The per-copy share bounds the rate: were everything vectorised free, the
rate could rise by 1 / share at most. ``--eval`` instead times ``bench_throughput.py``'s
evaluation row (an untrained PPO over 20 key_to_door door_opening episodes of 4,000 steps, all
in flight) with wall clocks round the env's batched step and the policy's batched call. Run it
alone on the machine: it is a timing.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

from benchmarks.perf.bench_throughput import copies_rate, eval_seconds  # noqa: E402
from benchmarks.perf.selfplay_profile import clocked  # noqa: E402

PARTS = (  # (label, function name, file it must be in)
    ("the whole step (step_arrays)", "step_arrays", "key_to_door.py"),
    ("per copy: physics (each world's step)", "step", "pymunk_backend.py"),
    ("per copy: commands (set_robot_commands_worlds)", "set_robot_commands_worlds", "physics.py"),
    ("all copies: rules and rewards (_rules_copies)", "_rules_copies", "key_to_door.py"),
    ("all copies: sensors and observations (_observe_copies)", "_observe_copies", "key_to_door.py"),
    ("  of which the sensor sweep (ray_cast_worlds)", "ray_cast_worlds", "physics.py"),
)


def evaluation() -> int:
    import torch

    from plugins.sb3.base import SB3Algorithm
    from tasks.key_to_door import KeyToDoor

    torch.set_num_threads(1)
    spent = {"env (KeyToDoor.step_copies)": 0.0, "policy (act_batch)": 0.0}
    KeyToDoor.step_copies = classmethod(clocked("env (KeyToDoor.step_copies)", KeyToDoor.step_copies.__func__,
                                                spent))
    SB3Algorithm.act_batch = clocked("policy (act_batch)", SB3Algorithm.act_batch, spent)
    seconds, env_steps = eval_seconds(20)
    print(f"20 episodes in flight, {env_steps:,} env steps: {seconds:.1f} s\n")
    print("| part | seconds | share |")
    print("|---|---|---|")
    for label, secs in [*spent.items(), ("the rest (resets, bookkeeping)", seconds - sum(spent.values()))]:
        print(f"| {label} | {secs:.1f} | {secs / seconds:.0%} |")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--copies", type=int, default=32)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--eval", action="store_true", help="split the batched evaluation instead")
    args = ap.parse_args()
    if args.eval:
        return evaluation()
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
