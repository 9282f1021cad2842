"""Evaluation protocols: a recorded run's policy played under changed task options.

``harness eval RUN_ID --protocol P --trials N`` loads the run's policy (its final
one, else its latest checkpoint) and plays ``N`` episodes in each *setting* of the
protocol, each setting the run's own task options with a few changed:

=================  =====================================================================
protocol           settings (SPEC's numbers)
=================  =====================================================================
standard           the run's own options (its result replaces the run's leaderboard entry)
scalability        robot counts: collective_transport 6, 12, 24, 36, 48;
                   key_to_door 4, 6, 9, 18, 36 (``task.n_robots``)
flexibility        key_to_door: food shapes (disc, box, triangle, pentagram), food counts
                   (2, 3, 4, 6, 8), the button fixed or random; collective_transport: the
                   open arena and the obstacles variant
fault_tolerance    robots that stop for good mid-episode: 0, 1/6, 1/3 and 1/2 of the swarm
                   from ``task.fail_at`` on, or from half the episode limit where fail_at
                   lies beyond it (``task.failed_robots``; collective_transport)
=================  =====================================================================

Every setting goes through :func:`~harness.run.spec.resolve`, the one gate, and a
setting whose observation or action space differs from the one the policy was trained
on is skipped with the reason (a policy cannot read a longer observation). Each
setting's episodes are recorded as one evaluation in the store, with the protocol and
the options it changed, and in ``<run_dir>/eval_<protocol>.json``; the report draws
them. A task that a protocol does not apply to is refused with a sentence naming the
tasks it does apply to. Episodes use seeds ``seed, seed + 1, ...`` in every setting, so
settings differ in their options only.

:func:`evaluate_run` (``harness eval RUN_ID`` without a protocol) plays the run's own
options again and records nothing.

What must not live here: the episode loop (that is :func:`~harness.run.evaluation.evaluate`).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from harness.errors import UsageError
from harness.run.evaluation import IN_FLIGHT, Evaluation, eval_seed_of, evaluate
from harness.run.progress import Progress
from harness.run.results import (check_writable, load_run, open_store, plain, store_of_run,
                                 write_json)
from harness.run.matches import load_policy, policy_of_run_dir
from harness.run.spec import RunSpec, check_render_mode, resolve

PROTOCOLS = {
    "standard": "the run's own task options, N trials (replaces its leaderboard entry)",
    "scalability": "robot counts from the thesis (task.n_robots)",
    "flexibility": "food shapes and counts, obstacles, button position",
    "fault_tolerance": "robots stopped for good mid-episode (task.failed_robots)",
}

SCALABILITY = {"collective_transport": (6, 12, 24, 36, 48), "key_to_door": (4, 6, 9, 18, 36)}
FLEXIBILITY = {
    "key_to_door": (("food_shape", ("disc", "box", "triangle", "pentagram")),
                    ("n_food", (2, 3, 4, 6, 8)),
                    ("button", ("fixed", "random"))),
    "collective_transport": (("variant", ("standard", "obstacles")),),
}
FAULT_FRACTIONS = (0.0, 1 / 6, 1 / 3, 1 / 2)
DEFAULT_TRIALS = 20


@dataclass
class Setting:
    """One setting of a protocol: the task options it changes (``variant`` included)."""

    changes: dict
    label: str


@dataclass
class SettingResult:
    setting: Setting
    evaluation: Evaluation | None = None
    skipped: str | None = None
    eval_id: int | None = None
    gif: Path | None = None


@dataclass
class ProtocolResult:
    run_id: str
    task: str
    protocol: str
    trials: int
    results: list[SettingResult] = field(default_factory=list)
    complete: bool = True


def settings_for(protocol: str, task: str, task_config, variant: str) -> list[Setting]:
    """The settings of ``protocol`` for a run of ``task``; UsageError where it does not apply."""
    if protocol not in PROTOCOLS:
        raise UsageError(f"unknown protocol {protocol!r}; valid: {', '.join(PROTOCOLS)}")
    if protocol == "standard":
        return [Setting({}, "the run's options")]
    if protocol == "scalability":
        if task not in SCALABILITY:
            raise UsageError(f"protocol scalability varies the robot count, which task {task!r} "
                             f"does not have; it applies to {', '.join(SCALABILITY)}")
        return [Setting({"n_robots": n}, f"{n} robots") for n in SCALABILITY[task]]
    if protocol == "flexibility":
        if task not in FLEXIBILITY:
            raise UsageError(f"protocol flexibility varies food and obstacles, which task "
                             f"{task!r} does not have; it applies to {', '.join(FLEXIBILITY)}")
        return [Setting({key: value}, f"{key} {value}")
                for key, values in FLEXIBILITY[task] for value in values]
    # fault_tolerance
    if not hasattr(task_config, "failed_robots") or not hasattr(task_config, "n_robots"):
        raise UsageError(f"protocol fault_tolerance stops robots mid-episode through the "
                         f"task option failed_robots, which task {task!r} does not have; it "
                         f"applies to collective_transport")
    n = int(task_config.n_robots)
    counts = list(dict.fromkeys(int(round(f * n)) for f in FAULT_FRACTIONS))
    # The robots fail at the run's fail_at (thesis default: 1000 of 2000 steps), or half
    # way through the episode where that lies beyond the episode's end.
    fail_at = int(task_config.fail_at)
    if fail_at >= int(getattr(task_config, "max_steps", fail_at + 1)):
        fail_at = int(task_config.max_steps) // 2
    return [Setting({"failed_robots": k, "fail_at": fail_at},
                    f"{k} of {n} robots fail at step {fail_at}") for k in counts]


def _spaces(env) -> tuple:
    agent = env.possible_agents[0]
    return env.observation_space(agent), env.action_space(agent)


def _only(settings: list[Setting], only: list[str], protocol: str) -> list[Setting]:
    """The settings that change any of ``only``'s ``KEY=VALUE`` pairs, in protocol order."""
    valid = [f"{k}={v}" for st in settings for k, v in st.changes.items()]
    for pair in only:
        if pair not in valid:
            raise UsageError(f"--setting {pair!r} is not a setting of protocol {protocol!r} here; "
                             f"valid: {', '.join(valid) or 'none'}")
    return [st for st in settings if any(f"{k}={v}" in only for k, v in st.changes.items())]


def run_protocol(run_id: str, protocol: str, *, trials: int = DEFAULT_TRIALS,
                 seed: int | None = None, results: str | os.PathLike | None = None,
                 registry=None, progress: bool = True, render: bool = False,
                 only: list[str] | None = None) -> ProtocolResult:
    """Evaluate run ``run_id`` under ``protocol`` (see the module docstring) and record
    each setting's episodes. ``seed`` defaults to the run's ``run.eval_seed``. A Ctrl-C
    keeps the settings finished so far (``complete=False``). ``render``: also one
    episode of each setting as a GIF, ``<run_dir>/eval_<protocol>/<setting>.gif``.
    ``only``: ``KEY=VALUE`` strings (``n_food=8``); just the settings that change one of
    them are played (to finish a protocol that was stopped, or to look at one case).
    ``run_id`` may be a reference entry, ``ref:NAME``: its run is first added to the results
    directory as ``harness archive --import`` adds it (a copy: ``reference/`` stays as it is),
    and the result is of that run."""
    if trials < 1:
        raise UsageError(f"--trials must be at least 1, got {trials}")
    if protocol not in PROTOCOLS:
        raise UsageError(f"unknown protocol {protocol!r}; valid: {', '.join(PROTOCOLS)}")
    if registry is None:
        from harness import plugins

        registry = plugins.get()[1]
    from harness.run import reference

    if reference.is_reference(run_id):  # recorded as its run, imported (copied) first
        run_id = reference.import_entry(run_id, results).archive.run_id
    root = store_of_run(results, run_id)
    check_writable(root)
    with open_store(root) as store:
        algorithm, resolved, stored = load_policy(store, run_id, registry, root)
        run_dir = Path(stored.run_dir)
        settings = settings_for(protocol, resolved.task, resolved.task_config, resolved.variant)
        if only:
            settings = _only(settings, only, protocol)
        first_seed = eval_seed_of(resolved) if seed is None else int(seed)
        env = resolved.make_env()
        try:
            trained_spaces = _spaces(env)
        finally:
            env.close()
        out = ProtocolResult(run_id, resolved.task, protocol, trials)
        base = RunSpec.from_config(resolved.to_config())
        plans = []
        for setting in settings:
            spec = RunSpec.from_config(resolved.to_config())
            changes = dict(setting.changes)
            if "variant" in changes:
                spec.variant = changes.pop("variant")
            spec.sections = {**base.sections, "task": {**base.sections["task"], **changes}}
            done = SettingResult(setting)
            out.results.append(done)
            try:
                here = resolve(spec, registry)
                env = here.make_env()
                try:
                    if _spaces(env) != trained_spaces:
                        done.skipped = ("its observation or action space differs from the one "
                                        "the policy was trained on")
                finally:
                    env.close()
            except Exception as exc:  # a setting the task refuses: say why, go on
                done.skipped = f"{type(exc).__name__}: {exc}"
                continue
            if done.skipped is None:
                plans.append((done, here))
        with Progress(trials * len(plans), f"eval {protocol}", enabled=progress) as bar:
            try:
                for k, (done, here) in enumerate(plans):
                    label = done.setting.label
                    episodes = evaluate(algorithm, here.make_env, episodes=trials,
                                        seed=first_seed,
                                        on_episode=lambda n: bar.update(k * trials + n, label))
                    done.evaluation = episodes
                    done.eval_id = store.add_evaluation(
                        run_id, episodes.episodes, seeds=episodes.seeds, protocol=protocol,
                        setting=done.setting.changes)
                    if render:
                        from harness.run.render import render_episodes

                        name = re.sub(r"[^A-Za-z0-9_.-]+", "_", done.setting.label)
                        done.gif = render_episodes(
                            algorithm, here, run_dir / f"eval_{protocol}" / f"{name}.gif",
                            run_id=run_id, seed=first_seed, progress=False).path
            except KeyboardInterrupt:
                out.complete = False
        if run_dir.is_dir():
            write_json(run_dir / f"eval_{protocol}.json", plain({
                "run_id": run_id, "protocol": protocol, "trials": trials,
                "first_seed": first_seed, "complete": out.complete,
                "settings": [{"changes": r.setting.changes, "label": r.setting.label,
                              "skipped": r.skipped, "eval_id": r.eval_id,
                              "mean": None if r.evaluation is None else r.evaluation.mean(),
                              "episodes": None if r.evaluation is None else r.evaluation.episodes}
                             for r in out.results]}))
        return out


def evaluate_run(run_id: str, *, results=None, registry=None, episodes: int | None = None,
                 seed: int | None = None, render_mode: str | None = None):
    """``harness eval RUN_ID`` without ``--protocol``: play the recorded policy of ``run_id``
    (or of a reference entry, ``ref:NAME``) again, ``episodes`` episodes (default the run's
    ``run.eval_episodes``) from ``seed`` (default its ``run.eval_seed``), drawn in
    ``render_mode`` (``"human"``: a live window). Returns (the run's resolved spec, the
    :class:`Evaluation`); nothing is recorded: the run's own evaluation stays."""
    if registry is None:
        from harness import plugins

        registry = plugins.get()[1]
    from harness.run import reference

    if reference.is_reference(run_id):  # read in place: nothing recorded, no store needed
        stored = reference.resolve(run_id).stored()
    else:
        root = store_of_run(results, run_id)
        with open_store(root) as store:
            stored = load_run(store, run_id, root)
    policy, resolved = policy_of_run_dir(stored.run_dir, registry, config=stored.config,
                                         name=run_id)
    check_render_mode(resolved, render_mode)

    def make_env(s):
        return resolved.make_env(s, render_mode=render_mode)

    run_config = resolved.run_config
    evaluation = evaluate(policy, make_env,
                          episodes=run_config.eval_episodes if episodes is None else episodes,
                          seed=eval_seed_of(resolved) if seed is None else seed,
                          in_flight=1 if render_mode == "human" else IN_FLIGHT)
    return resolved, evaluation
