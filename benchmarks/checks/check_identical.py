"""Byte-identity check for refactors: the same seed gives the same ``metrics.jsonl`` and ``eval.json``.

Runs every built-in algorithm on every task it supports (on every backend
that can run the task), at a tiny budget on a shortened task, and prints one
sha256 per (task, algorithm, backend) of the two files, with run ids and
paths stripped (they differ per run by design). Save the output before a
refactor and compare after::

    .venv/bin/python -m benchmarks.checks.check_identical > before.txt
    # ... change the code ...
    .venv/bin/python -m benchmarks.checks.check_identical > after.txt
    diff before.txt after.txt && echo identical

Takes under a minute on one idle core (34 hashes in 2-5 min on a shared one, 2026-12-24).
``ALGO ...`` limits it to those algorithms, e.g. ``random heuristic ppo dne dqn``. The hash
lines are those ending in ``: <16 hex digits>``; the runner's own lines name run ids.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import tempfile

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import torch  # noqa: E402

torch.set_num_threads(1)

from harness import plugins  # noqa: E402

try:  # the runner's module layout changed in the restructure; either works
    from harness.run import RunSpec, run
except ImportError:  # pragma: no cover - before the restructure
    from harness.run import RunSpec, run

SMALL_TASK = {
    "key_to_door": ["task.n_robots=4", "task.max_steps=25"],
    "collective_transport": ["task.n_robots=6", "task.max_steps=25"],
    "volleyball": ["task.max_steps=40"],
}
LONG_TASK = {  # fixed policies are cheap: long enough for the heuristic to make progress
    "key_to_door": ["task.max_steps=300"],
    "collective_transport": ["task.n_robots=6", "task.max_steps=400"],
    "volleyball": ["task.max_steps=400"],
}
SMALL_ALGO = {
    "ppo": ["ppo.buffer_size=64", "ppo.batch_size=32", "ppo.hidden_units=16"],
    "dne": ["dne.population_size=3", "dne.workers=1", "dne.hidden_units=16"],
    "dqn": ["dqn.buffer_size=500", "dqn.learning_starts=50", "dqn.hidden_units=16",
            "dqn.target_update_interval=100"],
}
# the staged methods: their stages (sub-controllers, GAIL's expert) at the same tiny budget
SMALL_ALGO["hrl"] = SMALL_ALGO["ppo"] + ["hier.subcontroller_steps=200"]
SMALL_ALGO["hil"] = SMALL_ALGO["hrl"] + ["gail.expert_steps=200", "gail.demo_episodes=2"]
SMALL_ALGO["ppo_gail"] = SMALL_ALGO["ppo"] + ["gail.expert_steps=200", "gail.demo_episodes=2"]


def _digest(run_dir: str) -> str:
    h = hashlib.sha256()
    with open(os.path.join(run_dir, "metrics.jsonl"), "rb") as f:
        h.update(f.read())
    with open(os.path.join(run_dir, "eval.json")) as f:
        data = json.load(f)
    data.pop("run_id", None)
    h.update(json.dumps(data, sort_keys=True).encode())
    return h.hexdigest()[:16]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("algos", nargs="*", metavar="ALGO",
                        help="only these algorithms (default: every built-in one), e.g. random heuristic ppo")
    only = set(parser.parse_args(argv).algos)
    _, registry = plugins.build(entry_points=False)
    failures = 0
    with tempfile.TemporaryDirectory() as tmp:
        for task in sorted(registry.tasks):
            task_cls = registry.tasks[task]
            for algo in sorted(registry.algorithms):
                algo_cls = registry.algorithms[algo]
                try:
                    why = algo_cls.supports(task_cls)
                except TypeError:  # after the restructure supports() takes the resolved configs
                    why = None
                if why is not None or (only and algo not in only):
                    continue
                for backend in sorted(registry.backends):
                    feats = set(getattr(registry.backends[backend], "features", ()))
                    if not set(task_cls.required_features) <= feats:
                        continue
                    task_sets = SMALL_TASK[task] if algo_cls.trains else LONG_TASK[task]
                    sets = task_sets + SMALL_ALGO.get(algo, []) + [
                        "run.n_envs=2", "run.eval_episodes=2", "run.progress=false",
                        "run.checkpoint_every=100"]
                    spec = RunSpec.from_sources(sets=sets, task=task, algo=algo,
                                                backend=backend, seed=3, steps=200)
                    result = run(spec, results=tmp)
                    if result.status != "finished":
                        failures += 1
                        print(f"{task} {algo} {backend}: {result.status}", flush=True)
                        continue
                    print(f"{task} {algo} {backend}: {_digest(str(result.run_dir))}", flush=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
