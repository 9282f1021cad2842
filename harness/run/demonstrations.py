"""Recording demonstrations of a run's policy or of a fixed policy, listed in the store.

The file format and its checks are :mod:`harness.demos`; this module finds the
policy (a recorded run's trained policy, on that run's task options, or
``heuristic`` / ``random`` on the options given), plays it and lists the file.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

from harness import demos as hdemos
from harness.errors import UsageError
from harness.run.matches import FIXED_PLAYERS, prefix_view, run_policy
from harness.run.results import check_writable, open_store, results_dir, store_of_run
from harness.run.spec import RunSpec, resolve

DEMO_DIR = "demos"
"""Where demonstration files go in a results directory unless ``--out`` says."""


def default_demo_path(root: Path, task: str, source: str) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    source = source.replace(":", "-")  # ref:NAME: no ':' in a file name
    return root / DEMO_DIR / f"{task}-{source}-{stamp}{hdemos.SUFFIX}"


def record_demos(source: str, *, episodes: int, task: str | None = None,
                 variant: str | None = None, backend: str | None = None,
                 sets: list[str] | None = None, sections: dict | None = None, seed: int = 0, out: str | os.PathLike | None = None,
                 results: str | os.PathLike | None = None, registry=None,
                 log=None) -> hdemos.Demos:
    """Play ``episodes`` episodes of ``source`` (a run id, a reference entry ``ref:NAME``,
    ``heuristic`` or ``random``) and
    write them as a demonstration file (``out``, else under the results directory's
    ``demos/``), listed in the store. A run is played on its own task options, with
    ``variant`` / ``backend`` / ``sections`` ({"task": {...}}) / ``sets``
    (``task.KEY=VALUE``, over ``sections``) applied over them."""
    if registry is None:
        from harness import plugins

        registry = plugins.get()[1]
    from harness.run.reference import is_reference

    root = results_dir(results)
    if source not in FIXED_PLAYERS and not is_reference(source):
        store_of_run(results, source, note=f"; a source is a run id, ref:NAME or one of "
                                           f"{', '.join(FIXED_PLAYERS)}")
    check_writable(root)
    with open_store(root) as store:
        extra = RunSpec.from_sources(sets=sets)
        for section, values in (sections or {}).items():
            extra.sections[section] = {**values, **extra.sections.get(section, {})}
        unknown = [s for s in extra.sections if s not in ("task", "backend")]
        if unknown:
            raise UsageError(f"--set {unknown[0]}.…: demonstrations take task.KEY=VALUE and "
                             "backend.KEY=VALUE options only")
        if source in FIXED_PLAYERS:
            if task is None:
                raise UsageError(f"demonstrations of {source!r} need the task: --task NAME")
            resolved = resolve(RunSpec(task=task, algo=source, variant=variant, backend=backend,
                                       seed=seed, sections=extra.sections), registry)
            policy = resolved.algo_cls(resolved.algo_config, resolved.make_env, seed)
            source_run = None
            act = policy.act
        else:
            policy, trained = run_policy(source, store, registry, root)
            if task is not None and task != trained.task:
                raise UsageError(f"run {source!r} is of task {trained.task!r}, not {task!r}")
            # The run's own options, with what was asked for on top.
            spec = RunSpec.from_config(trained.to_config())
            spec.variant = variant or spec.variant
            spec.backend = backend or spec.backend
            for section, values in extra.sections.items():
                spec.sections.setdefault(section, {}).update(values)
            resolved = resolve(spec, registry)
            source_run = source
            act = prefix_view(policy, trained, resolved, source)
        if log is not None:
            log(f"recording {episodes} episode(s) of {source} on {resolved.task} "
                f"(variant {resolved.variant}, backend {resolved.backend})")
            if getattr(act, "prefix", None):
                log(f"{source} acts on the first {act.prefix} values of each observation, "
                    "the ones it was trained on; the demonstrations hold them all")
        meta = {"task": resolved.task, "variant": resolved.variant, "backend": resolved.backend,
                "source": "run" if source_run else source, "source_run": source_run,
                "task_config": dataclasses.asdict(resolved.task_config)}
        if getattr(act, "prefix", None):
            meta["expert_observation_prefix"] = act.prefix
        recorded = hdemos.record(act, resolved.make_env, episodes=episodes, seed=seed,
                                 meta=meta)
        path = Path(out) if out is not None else default_demo_path(root, resolved.task,
                                                                   source_run or source)
        hdemos.save(recorded, path)
        store.add_demos(path=str(Path(recorded.path).resolve()), task=resolved.task,
                        variant=resolved.variant, backend=resolved.backend,
                        source=recorded.meta["source"], source_run=source_run,
                        episodes=episodes, agent_steps=len(recorded),
                        sha256=recorded.meta["sha256"])
        return recorded
