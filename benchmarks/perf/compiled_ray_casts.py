"""The compiled ray casts against numpy's on collective_transport (issue #11).

    OMP_NUM_THREADS=1 python -m benchmarks.perf.compiled_ray_casts [--steps 300] [--rounds 3]

1. **Agreement.** On each backend, two copies of the task from the same seed, one with
   ``task.ray_casts=numpy`` (the default) and one with ``compiled``, step through the same
   uniform random actions (a 2000-step episode's first ``--steps``). Per step it compares
   the camera images, the label images, the IR sensor readings and the rewards; it prints
   how many differ (and the largest sensor difference), whether the two episodes stayed
   the same throughout, and then the raw distances of the sensors' rays
   (``World.ray_cast`` against ``compiled.ray_cast``) on those states.
2. **Speed.** Env steps a second with random actions (resets included), the two settings
   alternated ``--rounds`` times in this one process, after a warm-up that compiles or
   loads the kernels (bench_throughput's ``env_rate``). ``--camera N`` sets N×N cameras
   (default the task's 32; the thesis's is 128).
``--profile``: instead of all that, where the compiled step's time goes: 1,000 random-action
steps of collective_transport under cProfile, split into the cameras (the kernel and around it),
the IR sensors, the world's step (commands and physics), the reward and the rest.

3. **key_to_door** (``task.ray_casts`` there is its sensor sweep over copies): 8 copies
   stepped together through the same random actions with each setting, their observation
   arrays and rewards compared; then, alternated ``--rounds`` times, 32 copies' agent-steps
   a second (bench_throughput's ``copies_rate``) and the evaluation of 20 × 4,000-step
   door_opening episodes in flight (``eval_seconds``, an untrained PPO policy).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

from benchmarks.perf.bench_throughput import copies_rate, env_rate, eval_seconds  # noqa: E402

from harness import plugins  # noqa: E402
from harness.sim import compiled  # noqa: E402
from harness.sim.physics import ray_origins  # noqa: E402


def agreement(backend: str, steps: int, camera: int) -> dict:
    reg = plugins.get()[1]
    cls = reg.task("collective_transport")
    cfg = {"camera_width": camera, "camera_height": camera}
    envs = [cls(backend=reg.backends[backend], config={**cfg, "ray_casts": r}) for r in ("numpy", "compiled")]
    obs = [e.reset(seed=0)[0] for e in envs]
    rng = np.random.default_rng(0)
    out = dict(steps=0, image_bytes=0, labels=0, sensors=0, rewards=0, sensor_max=0.0,
               rays=0, ray_hits_differ=0, ray_max=0.0, pixels=0)
    for step in range(steps + 1):
        if step:
            act = {a: int(rng.integers(3)) for a in envs[0].agents}
            res = [e.step(act) for e in envs]
            obs = [r[0] for r in res]
            out["rewards"] += sum(res[0][1][a] != res[1][1][a] for a in res[0][1])
            out["steps"] += 1
        a, b = obs
        for k in a:
            out["image_bytes"] += int((a[k]["image"] != b[k]["image"]).sum())
            ds = np.abs(a[k]["sensors"].astype(float) - b[k]["sensors"])
            out["sensors"] += int((ds > 0).sum())
            out["sensor_max"] = max(out["sensor_max"], float(ds.max()))
        out["labels"] += int((envs[0]._labels != envs[1]._labels).sum())
        out["pixels"] += envs[0]._labels.size
        w = envs[0].world
        pos, head = w.robot_positions(), w.robot_headings()
        o, ang, owner = ray_origins(pos, head, 8, 2 * math.pi / 8, w.robot_spec.radius)
        want = w.ray_cast(o, ang, 2.0, exclude_robot=owner, robot_positions=pos)
        got = compiled.ray_cast(w, o, ang, 2.0, exclude_robot=owner, robot_positions=pos)
        out["rays"] += len(o)
        out["ray_hits_differ"] += int(((want[1] != got[1]) | (want[2] != got[2])).sum())
        out["ray_max"] = max(out["ray_max"], float(np.abs(want[0] - got[0]).max()))
    return out


def key_to_door_agreement(backend: str, steps: int, copies: int = 8) -> dict:
    reg = plugins.get()[1]
    cls = reg.task("key_to_door")
    sets = [[cls(backend=reg.backends[backend], config={"ray_casts": r}) for _ in range(copies)]
            for r in ("numpy", "compiled")]
    for envs in sets:
        for i, e in enumerate(envs):
            e.reset(seed=i)
    rng = np.random.default_rng(0)
    out = dict(values=0, differing=0, largest=0.0, rewards=0)
    for t in range(steps):
        act = rng.integers(0, 7, (copies, sets[0][0].cfg.n_robots))
        res = []
        for envs in sets:
            for i, e in enumerate(envs):
                if not e.agents:
                    e.reset(seed=copies + t * copies + i)
            res.append(cls.step_arrays(envs, act))
        a, b = res[0][0], res[1][0]
        out["values"] += a.size
        out["differing"] += int((a != b).sum())
        out["largest"] = max(out["largest"], float(np.abs(a.astype(float) - b).max()))
        out["rewards"] += int((res[0][1] != res[1][1]).sum())
    return out


def profile(steps: int, camera: int) -> None:
    import cProfile
    import pstats

    cfg = {"camera_width": camera, "camera_height": camera, "ray_casts": "compiled"}
    env_rate("collective_transport", 5, cfg)   # compile or load the kernels
    prof = cProfile.Profile()
    prof.enable()
    env_rate("collective_transport", steps, cfg)
    prof.disable()
    stats = pstats.Stats(prof).stats   # {(file, line, name): (cc, nc, tottime, cumtime, callers)}

    def cum(name: str, where: str) -> float:
        return sum(v[3] for k, v in stats.items() if k[2] == name and k[0].endswith(where))

    total = cum("step", "collective_transport.py")
    parts = [
        ("cameras: the render kernel", cum("render", "_kernels.py")),
        ("cameras: around it (shapes, directions, wrapper)",
         cum("render_compiled", "compiled.py") - cum("render", "_kernels.py")),
        ("cameras: food tops (kernel and wrapper)", cum("paint_disc_tops", "compiled.py")),
        ("IR sensors (ray origins, kernel and wrapper)",
         cum("ray_cast", "compiled.py") + cum("ray_origins", "physics.py")),
        ("world: commands", cum("set_robot_commands", "physics.py")),
        ("world: physics step", cum("step", "pymunk_backend.py")),
        ("reward", cum("_reward", "collective_transport.py")),
    ]
    parts.append(("the rest (frame stack, observation dicts, bookkeeping)", total - sum(p[1] for p in parts)))
    print(f"collective_transport step, task.ray_casts=compiled, {camera}² cameras, {steps} steps under "
          f"cProfile: {total / steps * 1e3:.3f} ms a step")
    print("| part | ms a step | share |\n|---|---|---|")
    for name, sec in parts:
        print(f"| {name} | {sec / steps * 1e3:.3f} | {sec / total:.0%} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--camera", type=int, default=32, help="camera width and height (default 32)")
    ap.add_argument("--speed-steps", type=int, default=400)
    ap.add_argument("--profile", action="store_true", help="only split the compiled step (cProfile)")
    args = ap.parse_args()
    compiled.require()
    if args.profile:
        profile(1000, args.camera)
        return 0
    print(f"agreement, {args.steps} steps from seed 0, {args.camera}² cameras, random actions")
    for backend in ("pymunk", "pybullet"):
        r = agreement(backend, args.steps, args.camera)
        print(f"  {backend}: differing camera bytes {r['image_bytes']:,}, labels {r['labels']:,} "
              f"of {r['pixels']:,}, sensor values {r['sensors']:,} (largest {r['sensor_max']:.1e}), "
              f"rewards {r['rewards']}; sensor rays {r['rays']:,}: hits differing "
              f"{r['ray_hits_differ']}, largest distance difference {r['ray_max']:.1e} m")
    cfg = {"camera_width": args.camera, "camera_height": args.camera}
    env_rate("collective_transport", 5, {**cfg, "ray_casts": "compiled"})   # compile or load
    print(f"speed, env-steps/s, {args.speed_steps} steps a round, pymunk")
    rates = {"numpy": [], "compiled": []}
    for _ in range(args.rounds):
        for r in rates:
            rates[r].append(env_rate("collective_transport", args.speed_steps, {**cfg, "ray_casts": r})[0])
    for r, v in rates.items():
        print(f"  {r}: " + ", ".join(f"{x:.0f}" for x in v) + f" (median {np.median(v):.0f})")
    print(f"  compiled / numpy (medians): {np.median(rates['compiled']) / np.median(rates['numpy']):.2f}")
    print(f"key_to_door, 8 copies stepped together, {args.steps} steps, random actions")
    for backend in ("pymunk", "pybullet"):
        r = key_to_door_agreement(backend, args.steps)
        print(f"  {backend}: differing observation values {r['differing']:,} of {r['values']:,} "
              f"(largest {r['largest']:.1e}), rewards {r['rewards']}")
    copies_rate("key_to_door", 4, 5, {"ray_casts": "compiled"})
    rates = {"numpy": [], "compiled": []}
    evals = {"numpy": [], "compiled": []}
    for _ in range(args.rounds):
        for r in rates:
            rates[r].append(copies_rate("key_to_door", 32, 1000, {"ray_casts": r}))
            evals[r].append(eval_seconds(20, sets=[f"task.ray_casts={r}"])[0])
    print("key_to_door, 32 copies, agent-steps/s (pymunk); evaluation of 20 × 4,000-step episodes, s")
    for r in rates:
        print(f"  {r}: " + ", ".join(f"{x:,.0f}" for x in rates[r]) + f" (median {np.median(rates[r]):,.0f}); "
              "evaluation " + ", ".join(f"{x:.1f}" for x in evals[r]) + f" (median {np.median(evals[r]):.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
