"""The maintained speed benchmarks, each measured against a bound or a peer
(benchmarks/perf/README.md). One runner: ``python -m benchmarks.perf --list``.

:data:`BENCHMARKS` is the runner's table and the README's: what each measures, against
what, and the arguments of its full and ``--quick`` runs. A new benchmark module here gets
a row (tests/test_benchmarks.py checks that every module has one).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Benchmark:
    name: str
    """The module's name in benchmarks/perf/."""
    measures: str
    """What it measures, in one line."""
    against: str
    """The bound or peer it is measured against."""
    args: tuple[str, ...] = ()
    """Arguments of the full run."""
    quick: tuple[str, ...] = ()
    """Arguments of the ``--quick`` run (fewer steps or rounds: noisier, for a smoke run)."""
    pytest: bool = False
    """A pytest-benchmark file (run by ``python -m pytest``) rather than a script."""
    default: bool = True
    """In the runner's default set; False for profiles and for what disturbs the machine."""
    why_not_default: str = ""


# pytest-benchmark at its smallest: one round, no warm-up, for --quick
_PYTEST_QUICK = ("--benchmark-min-rounds=1", "--benchmark-max-time=0.000001", "--benchmark-warmup=off")
_PYTEST_COLUMNS = ("--benchmark-columns=median,mean,ops,rounds", "--benchmark-sort=name")

BENCHMARKS: tuple[Benchmark, ...] = (
    Benchmark("bench_env", pytest=True,
              measures="key_to_door per backend: env step (9, 36 robots), world step, ray casts "
                       "(vectorised and one by one), robot cameras; agent-steps/s, rays/s, images/s "
                       "in extra_info",
              against="issue #11: key_to_door >= 100 k agent-steps/s; the peers' rates are "
                      "bench_throughput's rows",
              args=_PYTEST_COLUMNS, quick=_PYTEST_QUICK),
    Benchmark("bench_tasks", pytest=True,
              measures="collective_transport step (36 robots, 32x32 cameras x 4 frames, 8 IR), "
                       "volleyball step, one small DNE generation, on every backend that serves "
                       "the task",
              against="issue #11: collective_transport >= 1,000 env-steps/s with 36 cameras",
              args=_PYTEST_COLUMNS, quick=_PYTEST_QUICK),
    Benchmark("bench_store", pytest=True,
              measures="the results store's hot paths: one episode's add_metrics, 1,000 rows, "
                       "a 20-entry x 5-seed leaderboard",
              against="one add_metrics call (a transaction per finished episode) far below an "
                      "episode's duration",
              args=_PYTEST_COLUMNS, quick=_PYTEST_QUICK),
    Benchmark("bench_throughput",
              measures="issue #11's table in one process: PPO end to end and learn alone "
                       "(sb3, lean), evaluation of 20 episodes in flight, volleyball self-play, "
                       "env steps of every task, 32 batched key_to_door copies, DQN replay bytes",
              against="issue #11's targets (20 k, <= 15 s, 10 k, 1,000, 150 k, < 4 GB; in its "
                      "table) and the peers VMAS transport and mpe2 simple_spread (extra 'bench')",
              quick=("--quick",)),
    Benchmark("bench_top_view",
              measures="milliseconds of one env.render() (rgb_array) per task and backend",
              against="< 100 ms a frame: a live window at the tasks' render_fps of 10",
              quick=("--frames", "3")),
    Benchmark("ppo_update_cost",
              measures="PPO's update alone (ppo.impl=lean, Table 5.2) per agent-step, per torch "
                       "thread count",
              against="its inverse bounds the end-to-end rate from above: is issue #11's 20 k "
                      "agent-steps/s within reach?",
              quick=("--threads", "1", "--repeats", "1")),
    Benchmark("attention_cost",
              measures="the entity attention layer's forward and backward pass per batch of 2,048 "
                       "at volleyball's 6 / 20 / 100 rays (7 / 21 / 101 entities)",
              against="its reference order of computation (entity_outputs, then each type's "
                      "mean; peer): the same outputs, less time",
              quick=("--rays", "6", "--batch", "256", "--repeats", "1")),
    Benchmark("seeding_cost",
              measures="seeding a sampled action's draws (ppo.deterministic=false: once a step of "
                       "every sampled game): the call alone, and one act_batch step of a PPO policy",
              against="torch.manual_seed (peer: the same draws, plus a stack trace per accelerator)",
              quick=("--calls", "100", "--repeats", "1")),
    Benchmark("dne_generation",
              measures="wall and CPU time of one thesis-size DNE generation (24 x 36 robots x "
                       "2,000 steps) per precision",
              against="issue #11: <= 3 min on 2 cores",
              quick=("--precision", "bfloat16", "--workers", "1", "--individuals", "1")),
    Benchmark("compiled_ray_casts",
              measures="task.ray_casts=compiled against numpy: agreement of images, labels, "
                       "sensors and rewards, then env steps/s and key_to_door copies' rates",
              against="the peer is the numpy path (the same episodes; faster is the point)",
              quick=("--steps", "20", "--rounds", "1", "--speed-steps", "40")),
    Benchmark("allocator_cost",
              measures="a short DQN run on collective transport (training, then 4 evaluation "
                       "episodes at once) with glibc's malloc set (every harness command: no "
                       "per-block mmap, trim threshold 256 MB) and as glibc starts: wall, user and system time, page faults",
              against="the peer is HARNESS_MALLOC=default (the same run: equal evaluations, "
                      "fewer faults and less system time)",
              quick=("--repeats", "1", "--steps", "2000", "--episodes", "1")),
    Benchmark("bench_competing", default=False,
              why_not_default="spins extra CPU-bound processes: run it alone on an idle machine",
              measures="a short PPO run's wall time alone and beside --competitors busy processes, "
                       "per run.threads",
              against="issue #11: at most 1.5 x its time alone with one competitor",
              quick=("--steps", "4000", "--threads", "0")),
    Benchmark("copies_profile", default=False,
              why_not_default="a profile (where the time goes), not a rate against a bound",
              measures="where a step of 32 key_to_door copies stepped together goes (per copy "
                       "against once over all copies); --eval: the batched evaluation",
              against="the per-copy share bounds the batched rate (issue #11: 150 k agent-steps/s)",
              quick=("--steps", "50")),
    Benchmark("selfplay_profile", default=False,
              why_not_default="a profile (where the time goes), not a rate against a bound",
              measures="where PPO dense self-play on volleyball (Table 4.3) spends its time: env, "
                       "opponents, update, the rest",
              against="each part's share bounds the rate (issue #11: 10 k learner agent-steps/s)",
              quick=("--steps", "20480")),
)
