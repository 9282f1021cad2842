"""Algorithm plugins ``hrl`` and ``hil``: the hierarchical methods of thesis chapter 5.

Both start from **sub-controllers**, one per sub-task the task declares in
``Task.subtasks`` (key_to_door: ``opendoor`` on the ``door_opening`` variant with
R_opendoor, ``transport`` on the ``transport`` variant with R_transport, each with
the fixed button). They are either passed in, ``--set
hier.subcontrollers=RUN_A,RUN_B`` (recorded runs, in the task's sub-task order), or
trained as the first stages of the same command: PPO (the task's preset, Table 5.2
on key_to_door), ``hier.subcontroller_steps`` agent-steps each, each stage a run of
its own linked to this one (``parent_run``, ``stage`` = the sub-task's name) whose
``config.json`` records the variant and task options it saw. A stage that finished
is not trained again when this run resumes.

- ``hrl`` (hierarchical RL): the high-level controller is PPO on this run's task
  options (R_sparse by default) whose action, per robot, chooses which frozen
  sub-controller acts: the thesis's switching signal. ``hier.option_steps`` (default
  1: a choice every step) makes one high-level step hold a choice for that many env
  steps, paid their summed reward.
- ``hil`` (hierarchical imitation learning, the thesis's method): every
  sub-controller performs its own sub-task for ``gail.demo_episodes`` episodes,
  recorded as demonstrations and gathered into one set (``RUN_DIR/demos.npz``);
  the high-level controller is PPO + GAIL (:mod:`plugins.ppo_gail`) with R_sparse
  that outputs primitive actions.

**A changing environment** (Experiments 5-6): ``--set task.button=random`` applies
to the high-level stage only; the sub-controllers keep the fixed button of their
sub-task options (key_to_door's ``subtasks``), and each stage's ``config.json``
says which button it saw.

``harness run --task key_to_door --algo hil`` (or ``hrl``) with no other option runs
the whole pipeline: two 500,000-step sub-controllers, then 500,000 high-level
agent-steps.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from typing import Any

from gymnasium import spaces

from harness import demos as hdemos
from harness.api import Task
from harness.config import Pattern, option
from harness.hookspecs import hookimpl
from plugins import ppo as ppo_plugin
from plugins import ppo_gail as gail_plugin

SUBCONTROLLER_FILE = "subcontrollers.json"
_RUN = r"(?:.+-s[0-9]+-[0-9]{8}-[0-9]{6}-[0-9a-f]{4}|ref:[A-Za-z0-9][A-Za-z0-9_.-]*)"
RUN_IDS = Pattern(rf"{_RUN}(,{_RUN})*|",
                  "empty (train them), or run ids / ref:NAME separated by commas")


def _hier_fields():
    return dict(
        hier_subcontrollers=option("", "Recorded runs of the sub-controllers, comma-separated in the "
                                   "task's sub-task order (key_to_door: opendoor, transport); empty: "
                                   "train them first as stage runs.", domain=RUN_IDS),
        hier_subcontroller_steps=option(500_000, "Agent-steps of each sub-controller stage.",
                                        domain="at_least_one"))


@dataclass
class HRLConfig(ppo_plugin.Config):
    hier_subcontrollers: str = _hier_fields()["hier_subcontrollers"]
    hier_subcontroller_steps: int = _hier_fields()["hier_subcontroller_steps"]
    hier_option_steps: int = option(1, "Steps a high-level choice holds (1: the high-level controller "
                                       "chooses every step, a per-step switch).", domain="at_least_one")


@dataclass
class HILConfig(gail_plugin.Config):
    hier_subcontrollers: str = _hier_fields()["hier_subcontrollers"]
    hier_subcontroller_steps: int = _hier_fields()["hier_subcontroller_steps"]


def _refusal(cls, task_cls) -> str | None:
    if not getattr(task_cls, "subtasks", None):
        return (f"algorithm {cls.name!r} needs a task that declares its sub-tasks (Task.subtasks), "
                f"and task {task_cls.name!r} declares none (key_to_door does)")
    return None


class _Hierarchy:
    """What ``hrl`` and ``hil`` share: the sub-controllers, found or trained as stages."""

    config: Any
    make_env: Any
    seed: int

    def planned_stages(self) -> list[tuple[str, str, int]]:
        if [r for r in self.config.hier_subcontrollers.split(",") if r]:
            return []
        task = self.make_env(self.seed)
        subtasks = list(type(task).subtasks)
        task.close()
        return [(name, "ppo", self.config.hier_subcontroller_steps) for name in subtasks]

    def _subcontroller_runs(self, ctx) -> list[tuple[str, str, str]] | None:
        """(sub-task, run id, run dir) per sub-task; None when a stage was interrupted."""
        task = self.make_env(self.seed)
        subtasks = dict(type(task).subtasks)
        options = dataclasses.asdict(task.cfg)
        task.close()
        given = [r for r in self.config.hier_subcontrollers.split(",") if r]
        if given:
            if len(given) != len(subtasks):
                raise ValueError(f"hier.subcontrollers names {len(given)} run(s), but the task has "
                                 f"{len(subtasks)} sub-tasks ({', '.join(subtasks)})")
            from harness.run import load_run, open_store

            with open_store(ctx.results_dir) as store:
                return [(name, run_id, str(load_run(store, run_id, _root(ctx)).run_dir))
                        for name, run_id in zip(subtasks, given)]
        out = []
        for name, (variant, overrides) in subtasks.items():
            result = ctx.run_stage(name, algo="ppo", steps=self.config.hier_subcontroller_steps,
                                   variant=variant, sections={"task": {**options, **overrides}})
            if result.status == "failed":
                raise RuntimeError(f"sub-controller stage {name} (run {result.run_id}) failed: "
                                   f"{result.error}")
            if result.status != "finished":
                return None
            out.append((name, result.run_id, result.run_dir))
        return out


def _root(ctx):
    from pathlib import Path

    return Path(ctx.results_dir)


def _registry(ctx=None):
    registry = getattr(ctx, "registry", None) if ctx is not None else None
    if registry is None:
        from harness import plugins

        registry = plugins.get()[1]
    return registry


class SwitchingTask(Task):
    """A task whose action, per robot, picks which frozen sub-controller acts (HRL).

    Wraps an instance of the real task: same agents, observations and episodes; the
    action space is ``Discrete(number of sub-controllers)``. One step of it holds each
    robot's choice for ``option_steps`` steps of the task (an option, as in semi-Markov
    options) and pays the rewards summed over them; with the default 1 it is the task's
    own step with a per-step switch. The budget counts these high-level steps. The
    sub-controllers act on all the robots that chose them in one call each.
    """

    def __init__(self, inner: Task, policies: list, option_steps: int = 1):
        self.inner, self.policies, self.option_steps = inner, policies, option_steps
        self.name = inner.name
        self.possible_agents = list(inner.possible_agents)
        self.agents = []
        self.metadata = inner.metadata
        self.render_mode = None
        self._obs_space = inner.observation_space(self.possible_agents[0])
        self._act_space = spaces.Discrete(len(policies))
        self._obs: dict = {}

    def __getattr__(self, item):  # task attributes a policy may read (cfg, variant, world ...)
        if item == "inner":
            raise AttributeError(item)
        return getattr(self.inner, item)

    @property
    def pickles_exactly(self) -> bool:
        """The inner task's word (the frozen sub-controllers are the caller's to pickle by
        reference: :meth:`HRLAlgorithm._externals`)."""
        return bool(getattr(self.inner, "pickles_exactly", False))

    def reset(self, seed=None, options=None):
        obs, infos = self.inner.reset(seed=seed, options=options)
        self.agents = list(self.inner.agents)
        self._obs = obs
        return obs, infos

    def step(self, actions):
        """One high-level step: each robot's choice acts for ``option_steps`` env steps (fewer
        when the episode or the robot ends first); the rewards are summed over them."""
        choice = {a: int(u) for a, u in actions.items()}
        agents = list(self.agents)
        rewards = dict.fromkeys(agents, 0.0)
        terms, truncs = dict.fromkeys(agents, False), dict.fromkeys(agents, False)
        infos: dict = {a: {} for a in agents}
        obs = dict(self._obs)
        for _ in range(self.option_steps):
            primitive = switch(self.inner, self.policies, choice,
                               {a: self._obs[a] for a in self.inner.agents})
            step_obs, r, te, tr, inf = self.inner.step(primitive)
            for a in r:
                rewards[a] += float(r[a])
                terms[a], truncs[a] = bool(te[a]), bool(tr[a])
                infos[a] = inf.get(a, {})
            obs.update(step_obs)
            self._obs = {**self._obs, **step_obs}
            if not self.inner.agents:
                break
        self.agents = list(self.inner.agents)
        return ({a: obs[a] for a in agents}, rewards, terms, truncs, infos)

    def teams(self):
        return self.inner.teams()

    def episode_summary(self):
        return self.inner.episode_summary()

    def close(self):
        self.inner.close()


def switch(env, policies, choice: dict[str, int], observations: dict) -> dict:
    """Primitive actions: each live robot's action from the sub-controller it chose."""
    out: dict[str, Any] = {}
    for k, policy in enumerate(policies):
        mine = {a: observations[a] for a in observations if choice.get(a, 0) == k}
        if mine:
            out.update(policy.act(env, mine))
    return out


class HRLAlgorithm(_Hierarchy, gail_plugin.StagedCheckpoints, ppo_plugin.PPOAlgorithm):
    name = "hrl"
    description = ("hierarchical RL (thesis ch. 5): PPO on the sparse reward chooses which frozen "
                   "sub-controller acts; sub-controllers trained first as stage runs.")
    Config = HRLConfig
    presets = ppo_plugin.THESIS_PRESETS
    section_aliases = {"ppo": "", "hier": "hier_"}
    competitive_ok = False
    default_steps = 500_000

    @classmethod
    def supports(cls, task_cls, task_config=None, config=None):
        return (gail_plugin.lean_refusal(cls.name, config)
                or super().supports(task_cls, task_config, config) or _refusal(cls, task_cls))

    def __init__(self, config, make_env, seed: int):
        super().__init__(config, make_env, seed)
        self._raw_make_env = make_env
        self._subcontrollers: list[tuple[str, str, str]] | None = None
        self._policies: list | None = None

    def _load_policies(self, registry=None) -> list:
        if self._policies is None:
            from harness.run.matches import policy_of_run_dir

            self._policies = [policy_of_run_dir(run_dir, registry or _registry(), name=run_id)[0]
                              for _, run_id, run_dir in self._subcontrollers]
        return self._policies

    def _switching(self, policies):
        raw, steps = self._raw_make_env, self.config.hier_option_steps

        def make(seed=None):
            return SwitchingTask(raw(seed), policies, steps)
        return make

    def _learn(self, ctx) -> None:
        if self._subcontrollers is None:
            self._subcontrollers = self._subcontroller_runs(ctx)
            if self._subcontrollers is None:
                return  # a stage was interrupted: stop, resumable
        ctx.log("sub-controllers: " + ", ".join(f"{n} = {r}" for n, r, _ in self._subcontrollers))
        self.make_env = self._switching(self._load_policies(_registry(ctx)))
        super()._learn(ctx)

    def act(self, env, observations):
        choice = super().act(env, observations)
        return switch(env, self._load_policies(), choice, observations)

    def _save_extra(self, path: str) -> dict[str, Any]:
        return {**super()._save_extra(path), "subcontrollers": self._subcontrollers}

    def _externals(self) -> dict[str, Any]:
        # The switching copies share the frozen sub-controllers: referred to, never copied.
        out = super()._externals()
        if self._policies is not None:
            out["hier.subcontrollers"] = self._policies
        return out

    def _load_extra(self, path: str, state: dict) -> None:
        if state.get("subcontrollers"):
            self._subcontrollers = [tuple(s) for s in state["subcontrollers"]]
            self._policies = None


class HILAlgorithm(_Hierarchy, gail_plugin.PPOGAILAlgorithm):
    name = "hil"
    imitates_an_expert = False   # the sub-controllers' demonstrations, not an expert's
    description = ("hierarchical imitation learning (thesis ch. 5): sub-controllers' demonstrations "
                   "of their sub-tasks teach PPO + GAIL on the sparse reward, primitive actions.")
    Config = HILConfig
    presets = ppo_plugin.THESIS_PRESETS
    section_aliases = {"ppo": "", "gail": "gail_", "hier": "hier_"}
    training_only = {
        **gail_plugin.PPOGAILAlgorithm.training_only,
        "demos-*.npz": "demonstrations recorded from the sub-controllers: harness demo record "
                       "makes them again"}
    competitive_ok = False
    default_steps = 500_000

    @classmethod
    def supports(cls, task_cls, task_config=None, config=None):
        return super().supports(task_cls, task_config, config) or _refusal(cls, task_cls)

    def _record_demos(self, ctx, path: str) -> str | None:
        c = self.config
        subs = self._subcontroller_runs(ctx)
        if subs is None:
            return None
        from harness.run.demonstrations import record_demos
        from harness.run import open_store

        parts = []
        for name, run_id, _ in subs:
            out = os.path.join(ctx.run_dir, f"demos-{name}.npz")
            kept = _recorded_part(out, run_id, c.gail_demo_episodes)
            if kept is not None:  # recorded before an interruption: resume from it
                ctx.log(f"sub-controller {name}: its {kept.episodes} demonstration episodes "
                        f"were recorded before ({out})")
                parts.append(kept)
                continue
            if ctx.should_stop():
                return None  # stopped between two sub-controllers: resumable from here
            ctx.log(f"recording {c.gail_demo_episodes} episodes of sub-controller {name} ({run_id}) "
                    "on its sub-task")
            parts.append(record_demos(run_id, episodes=c.gail_demo_episodes, seed=self.seed,
                                      out=out, results=ctx.results_dir, registry=_registry(ctx),
                                      log=ctx.log))
        gathered = hdemos.concatenate(parts, source="hil", meta={"subcontrollers": [
            {"subtask": n, "run": r} for n, r, _ in subs]})
        hdemos.save(gathered, path)
        with open_store(ctx.results_dir) as store:
            store.add_demos(path=os.path.abspath(path), task=gathered.meta["task"],
                            variant=gathered.meta["variant"], backend=gathered.meta.get("backend"),
                            source="hil", source_run=ctx.run_id, episodes=gathered.episodes,
                            agent_steps=len(gathered), sha256=gathered.meta["sha256"])
        return path


def _recorded_part(path: str, run_id: str, episodes: int):
    """A sub-controller's demonstrations already written at ``path`` by this run (the
    same source run and episode count, intact), else None."""
    if not os.path.exists(path):
        return None
    try:
        part = hdemos.load(path)
    except hdemos.DemoError:
        return None
    if part.meta.get("source_run") != run_id or part.episodes != episodes:
        return None
    return part


@hookimpl
def harness_register(registry) -> None:
    registry.add_algorithm(HRLAlgorithm)
    registry.add_algorithm(HILAlgorithm)
