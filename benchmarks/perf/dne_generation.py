"""Wall time of one DNE generation at the thesis's size (issue #11, item 4).

    OMP_NUM_THREADS=1 python -m benchmarks.perf.dne_generation --precision float32 bfloat16 --workers 2

Generation 0 of ``dne`` on collective_transport as the thesis sets it: 24 individuals, each
one episode of 36 robots and 2000 steps (1.73 M agent-steps), the task's 32×32 cameras (4
frames), distance reward, evaluated by ``--workers`` processes exactly as a run evaluates
them (``DNEAlgorithm._evaluate``). Per precision it prints the wall time, the CPU seconds of
every process involved, and the agent-steps. ``--individuals`` plays fewer (the time of the
whole generation is then the printed rate times 24); ``--set`` changes task or dne options.
Where the time goes within one process: ``--profile`` splits one individual's episode into
the forward passes and the env steps. ``--stacked K``: K genomes' forward passes on the same
observations one after another against all K in one call (``torch.func.vmap`` over
``functional_call`` of stacked weights), on this task and on key_to_door (whose DNE network
is an MLP): whether batching the population's forward passes pays. ``--cameras``: the
milliseconds of collective_transport's camera pass (``_camera()``) for 4, 12 and 36 robots:
its fixed cost per call, which batching copies could save, against its cost per robot.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

import numpy as np  # noqa: E402
import torch  # noqa: E402


class _Ctx:
    def should_stop(self) -> bool:
        return False

    def log(self, message: str) -> None:
        print(message, flush=True)


def _cpu_seconds() -> float:
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _resolved(precision: str, workers: int, sets: list[str]):
    from harness import plugins
    from harness.run import RunSpec, resolve

    spec = RunSpec.from_sources(task="collective_transport", algo="dne", seed=0, sets=[
        "task.reward=distance", f"dne.precision={precision}", f"dne.workers={workers}",
        "dne.progress=false", *sets])
    return resolve(spec, plugins.get()[1])


def generation(precision: str, workers: int, individuals: int, sets: list[str]) -> dict:
    resolved = _resolved(precision, workers, sets)
    algo = resolved.algo_cls(resolved.algo_config, resolved.make_env, 0)
    algo._env = resolved.make_env(0)
    population = algo._initial_population(algo._env)[:individuals]
    pool = algo._start_workers(_Ctx())
    try:
        if pool is not None:  # the workers' start-up (spawn, imports, env) is not the generation's
            pool.map(int, range(workers))
        cpu0, t0 = _cpu_seconds(), time.perf_counter()
        results = algo._evaluate(population, pool, _Ctx())
        wall = time.perf_counter() - t0
    finally:
        if pool is not None:
            pool.close()
            pool.join()
        algo._env.close()
    cpu = _cpu_seconds() - cpu0  # the pool's children count once they are joined
    return {"wall": wall, "cpu": cpu, "agent_steps": sum(r["agent_steps"] for r in results),
            "fitness": [r["fitness"] for r in results]}


def profile(precision: str, sets: list[str], steps: int) -> dict:
    from plugins.dne import action_scores, bfloat16_copy
    from plugins.nets import batch_observations

    resolved = _resolved(precision, 1, sets)
    algo = resolved.algo_cls(resolved.algo_config, resolved.make_env, 0)
    env = resolved.make_env(0)
    net = algo._network(env)
    torch.nn.utils.vector_to_parameters(torch.from_numpy(algo._initial_population(env)[0]), net.parameters())
    if precision == "bfloat16":  # as dne's play() acts: the weights rounded once
        net = bfloat16_copy(net)
    space = env.observation_space(env.possible_agents[0])
    obs, _ = env.reset(seed=0)
    forward = stepping = 0.0
    with torch.no_grad():
        for _ in range(steps):
            t0 = time.perf_counter()
            agents = list(obs)
            actions = action_scores(net, batch_observations(obs, agents, space), precision).argmax(1).tolist()
            t1 = time.perf_counter()
            obs, *_ = env.step(dict(zip(agents, actions)))
            t2 = time.perf_counter()
            forward, stepping = forward + t1 - t0, stepping + t2 - t1
    return {"forward_ms": 1000 * forward / steps, "env_ms": 1000 * stepping / steps}


def stacked(k: int, sets: list[str], rounds: int = 20) -> list[tuple[str, float, float, bool]]:
    """(task, ms one after another, ms in one vmapped call, same argmax) for ``k`` genomes."""
    import copy

    from torch.func import functional_call, stack_module_state, vmap

    from harness import plugins
    from harness.run.spec import make_task
    from plugins.dne import Config, build_net, initial_weights
    from plugins.nets import batch_observations

    registry = plugins.get()[1]
    out = []
    for task, config in (("collective_transport", {"reward": "distance"}), ("key_to_door", {})):
        env = make_task(registry.task(task), config=config, registry=registry)
        cfg = Config()
        nets = []
        for i in range(k):
            net = build_net(env, cfg)
            torch.nn.utils.vector_to_parameters(torch.from_numpy(initial_weights(env, cfg, 0, i)), net.parameters())
            nets.append(net)
        obs, _ = env.reset(seed=0)
        x = batch_observations(obs, list(obs), env.observation_space(env.possible_agents[0]))
        params, buffers = stack_module_state(nets)
        base = copy.deepcopy(nets[0]).to("meta")

        def one(p, b, xx):
            return functional_call(base, (p, b), (xx,))
        xs = ({key: v.unsqueeze(0).expand(k, *v.shape) for key, v in x.items()} if isinstance(x, dict)
              else x.unsqueeze(0).expand(k, *x.shape))
        with torch.no_grad():
            together = vmap(one)(params, buffers, xs)
            apart = torch.stack([n(x) for n in nets])
            same = bool((together.argmax(-1) == apart.argmax(-1)).all())
            t0 = time.perf_counter()
            for _ in range(rounds):
                [n(x) for n in nets]
            t1 = time.perf_counter()
            for _ in range(rounds):
                vmap(one)(params, buffers, xs)
            t2 = time.perf_counter()
        out.append((task, 1000 * (t1 - t0) / rounds, 1000 * (t2 - t1) / rounds, same))
        env.close()
    return out


def cameras(rounds: int = 200) -> list[tuple[int, float]]:
    """(robots, ms of one camera pass over all robots) on collective_transport."""
    from harness import plugins
    from harness.run.spec import make_task

    registry = plugins.get()[1]
    out = []
    for n in (4, 12, 36):
        env = make_task(registry.task("collective_transport"), config={"n_robots": n}, registry=registry)
        env.reset(seed=0)
        t0 = time.perf_counter()
        for _ in range(rounds):
            env._camera()
        out.append((n, 1000 * (time.perf_counter() - t0) / rounds))
        env.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--precision", nargs="+", default=["float32", "bfloat16"], choices=("float32", "bfloat16"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--individuals", type=int, default=24)
    ap.add_argument("--profile", type=int, default=0, metavar="STEPS",
                    help="instead: split STEPS env steps of one individual into forward passes and env steps")
    ap.add_argument("--stacked", type=int, default=0, metavar="K",
                    help="instead: K genomes' forward passes one after another against one vmapped call")
    ap.add_argument("--cameras", action="store_true",
                    help="instead: the camera pass's cost for 4, 12 and 36 robots")
    ap.add_argument("--set", action="append", default=[], dest="sets", metavar="SECTION.KEY=VALUE")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"{os.cpu_count()} CPUs; load average {os.getloadavg()[0]:.1f}; torch {torch.__version__}; "
          f"sets {args.sets or 'none'}", flush=True)
    if args.cameras:
        print("| robots | camera pass (ms) |")
        print("|---|---|")
        for n, ms in cameras():
            print(f"| {n} | {ms:.2f} |", flush=True)
        return 0
    if args.stacked:
        print(f"| task | {args.stacked} genomes one after another (ms) | in one vmapped call (ms) | same actions |")
        print("|---|---|---|---|")
        for task, apart, together, same in stacked(args.stacked, args.sets):
            print(f"| {task} | {apart:.2f} | {together:.2f} | {same} |", flush=True)
        return 0
    if args.profile:
        print("| precision | forward pass, all robots (ms / step) | env step (ms / step) |")
        print("|---|---|---|")
        for p in args.precision:
            r = profile(p, args.sets, args.profile)
            print(f"| {p} | {r['forward_ms']:.2f} | {r['env_ms']:.2f} |", flush=True)
        return 0
    print("| precision | workers | individuals | agent-steps | wall (s) | CPU (s) | agent-steps / s "
          "| a generation of 24 (wall, s) |")
    print("|---|---|---|---|---|---|---|---|")
    for p in args.precision:
        r = generation(p, args.workers, args.individuals, args.sets)
        print(f"| {p} | {args.workers} | {args.individuals} | {r['agent_steps']:,} | {r['wall']:.0f} | "
              f"{r['cpu']:.0f} | {r['agent_steps'] / r['wall']:,.0f} | "
              f"{r['wall'] * 24 / args.individuals:.0f} |", flush=True)
        print(f"  fitnesses: {np.round(r['fitness'], 1).tolist()}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
