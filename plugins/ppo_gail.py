"""Algorithm plugin ``ppo_gail``: PPO with a GAIL reward signal, the thesis's chapter 4 pipeline.

``harness run --task volleyball --algo ppo_gail`` with no other option runs the
whole of Simulation 1's third experiment, each stage its own run record linked
to this one (``harness leaderboard`` lists them; the store's ``parent_run`` and
``stage`` columns say which is which):

1. **expert** (stage run): PPO with ``task.reward=dense``,
   by self-play on a competitive task, ``gail.expert_steps`` agent-steps, with this
   run's PPO settings (Table 4.3 on volleyball);
2. **demonstrations**: ``gail.demo_episodes`` episodes of the expert, recorded into
   ``RUN_DIR/demos.npz`` (:mod:`harness.demos`) and listed in the store;
3. **imitation** (this run): PPO on this run's task options (the sparse reward by
   default), by self-play, with the GAIL reward of :mod:`plugins.gail` added inside
   each rollout.

Each stage is resumable: ``harness run --resume`` of this run skips a finished
expert, resumes an interrupted one, re-records missing or damaged demonstrations
and resumes the imitation from its checkpoint. ``--set gail.expert=RUN_ID`` uses a
recorded run as the expert, ``gail.expert=heuristic`` the task's scripted policy,
and ``--set gail.demos=FILE`` a demonstration file (stages 1-2 skipped; the file
is checked against the task before anything runs: exit 2 on a mismatch).
``gail.expert=auto`` (the default) trains the PPO expert where the task has a
dense reward, else it takes the heuristic.

Options: PPO's (also as ``--set ppo.KEY=VALUE``; ``ppo.attention=true`` gives the
discriminator the attention layer too, SPEC Fig. 4.12) and ``gail_*`` (also as
``--set gail.KEY=VALUE``), whose defaults are ML-Agents' GAIL defaults (the thesis
gives none): strength 1.0, gamma 0.99, learning rate 3e-4, state-only (no
actions), 2 × 128 units. The budget (``--steps``) is the imitation stage's.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from gymnasium import spaces

from harness import demos as hdemos
from harness.config import Pattern, option
from harness.hookspecs import hookimpl
from plugins import ppo as ppo_plugin
from plugins.gail import GAILReward, GAILRolloutBuffer, GAILSettings
from plugins.sb3.base import MODEL_FILE, STATE_FILE

GAIL_FILE = "gail.pt"
DEMO_FILE = "demos.npz"
EXPERT_REWARD = "dense"
"""The expert stage's ``task.reward`` (the thesis's PPO-dense expert)."""
PIPELINE_ONLY = "pipeline_only"
"""``state.json`` key of a checkpoint saved before the imitation stage built a model."""


@dataclass
class Config(ppo_plugin.Config):
    gail_expert: str = option("auto", "The expert whose demonstrations GAIL imitates: auto (the "
                              "reference PPO-dense policy of the task's setting where reference/ "
                              "holds one, with this run's sensors or, where the task's sensors only "
                              "append to the observation, without them, acting on the rest, else "
                              "PPO with task.reward=dense trained as a stage run where the task "
                              "has a dense reward, else the heuristic), heuristic, "
                              "random, a run id, or ref:NAME (a reference entry).",
                              domain=Pattern(r"auto|heuristic|random|ref:[A-Za-z0-9][A-Za-z0-9_.-]*|"
                                             r".+-s[0-9]+-[0-9]{8}-[0-9]{6}-[0-9a-f]{4}",
                                             "auto, heuristic, random, a run id or ref:NAME"))
    gail_demos: str = option("", "A demonstration file to imitate (harness demo record); when "
                             "given, no expert is trained and nothing is recorded.",
                             domain=Pattern(r"(.+\.npz)?", "a .npz file, or empty for none"))
    gail_expert_steps: int = option(100_000, "Agent-steps of the expert stage (gail.expert=auto).",
                                    domain="at_least_one")
    gail_demo_episodes: int = option(50, "Episodes of the expert recorded as demonstrations.",
                                     domain="at_least_one")
    gail_strength: float = option(1.0, "Scale of the GAIL reward (ML-Agents default 1.0).",
                                  domain="non_negative")
    gail_gamma: float = option(0.99, "Discount of the GAIL reward, with its own critic "
                                     "(ML-Agents default 0.99).", domain="probability")
    gail_learning_rate: float = option(3e-4, "Adam learning rate of the discriminator and the "
                                             "GAIL critic.", domain="positive")
    gail_use_actions: bool = option(False, "Discriminator sees actions too, D(s, a) (ML-Agents "
                                           "default: state only, D(s)).")
    gail_hidden_units: int = option(128, "Units per hidden layer of the discriminator and of the "
                                         "GAIL critic.", domain="at_least_one")
    gail_num_layers: int = option(2, "Hidden layers of the discriminator and of the GAIL critic.",
                                  domain="non_negative")


_PPO_FIELDS = tuple(f.name for f in dataclasses.fields(ppo_plugin.Config))


class GAILCallback(ppo_plugin.PPOCallback):
    """PPO's callback; the GAIL metrics are reported by the buffer at each rollout's end."""


class StagedCheckpoints:
    """``save`` and ``load`` of an SB3 pipeline (``ppo_gail``, ``hrl``, ``hil``) that may be
    stopped in one of its stages, before its own model exists: its checkpoint is then a
    ``state.json`` saying so, and a resume finds the stages in the store. After a model's
    checkpoint is loaded, ``_load_extra(path, state)`` restores what ``_save_extra`` wrote."""

    def save(self, path: str) -> None:
        if self.model is not None:
            super().save(path)
            return
        from harness.run.results import write_json

        os.makedirs(path, exist_ok=True)
        write_json(Path(path) / STATE_FILE, {"algorithm": self.name, "steps_done": 0,
                                             PIPELINE_ONLY: True})

    def load(self, path: str) -> None:
        with open(os.path.join(path, STATE_FILE)) as f:
            state = json.load(f)
        if state.get(PIPELINE_ONLY) and not os.path.exists(os.path.join(path, MODEL_FILE)):
            self.steps_done = 0  # stopped in a stage: learn() finds the stages in the store
            return
        super().load(path)
        self._load_extra(path, state)

    def _load_extra(self, path: str, state: dict) -> None:
        pass


def _instance_setting(task) -> tuple[str | None, str | None, dict]:
    """(variant, backend, task options) as a task instance holds them: None where it does not
    say; options from ``cfg`` (a task built on :meth:`harness.api.Task._setup`) or ``config``."""
    cfg = getattr(task, "cfg", None) or getattr(task, "config", None)
    return (getattr(task, "variant", None),
            getattr(getattr(task, "backend_cls", None), "name", None),
            dataclasses.asdict(cfg) if dataclasses.is_dataclass(cfg) else {})


def _setting_of(ctx, task) -> tuple[str | None, str | None, dict]:
    """(variant, backend, task options) of this run: as its ``config.json`` records them (the
    runner writes it before training), else as the task instance holds them."""
    path = os.path.join(ctx.run_dir, "config.json")
    if os.path.isfile(path):
        with open(path) as f:
            config = json.load(f)
        return config["variant"], config["backend"], dict(config["sections"].get("task", {}))
    return _instance_setting(task)


class PPOGAILAlgorithm(StagedCheckpoints, ppo_plugin.PPOAlgorithm):
    name = "ppo_gail"
    description = ("PPO + GAIL (ML-Agents' reward signal) on the sparse reward, imitating a PPO-dense "
                   "expert trained first (thesis ch. 4).")
    Config = Config
    Callback = GAILCallback
    presets = ppo_plugin.THESIS_PRESETS
    section_aliases = {"ppo": "", "gail": "gail_"}
    training_only = {
        **ppo_plugin.PPOAlgorithm.training_only,
        f"final/{GAIL_FILE}": "the discriminator: it makes training's reward, never an action",
        DEMO_FILE: "demonstrations recorded from the expert: harness demo record makes them again"}
    imitates_an_expert = True
    """Whether gail.expert=auto must find an expert (a PPO-dense one or the heuristic);
    ``hil`` imitates its sub-controllers instead."""

    @classmethod
    def supports(cls, task_cls, task_config=None, config=None):
        why = lean_refusal(cls.name, config) or super().supports(task_cls, task_config, config)
        if why is None and "camera_width" in _option_names(task_cls):
            why = (f"ppo_gail's discriminator takes vector observations, and task "
                   f"{task_cls.name!r} observes through cameras")
        auto = config is None or (config.gail_expert == "auto" and not config.gail_demos)
        if (why is None and auto and cls.imitates_an_expert
                and EXPERT_REWARD not in _reward_choices_of(task_cls)):
            try:
                heuristic = task_cls.heuristic
            except TypeError:  # one that breaks the contract: the heuristic plugin says why
                heuristic = None
            if heuristic is None:
                why = (f"ppo_gail with gail.expert=auto imitates a PPO expert trained on "
                       f"task.reward={EXPERT_REWARD} or else the task's heuristic, and task "
                       f"{task_cls.name!r} has neither; name an expert (gail.expert=RUN_ID "
                       "or ref:NAME) or demonstrations (gail.demos=FILE)")
        return why

    @classmethod
    def check_run(cls, resolved):
        env = resolved.make_env()
        try:
            agent = env.possible_agents[0]
            obs_space, act_space = env.observation_space(agent), env.action_space(agent)
        finally:
            env.close()
        if not isinstance(obs_space, spaces.Box) or len(obs_space.shape) != 1:
            return (f"ppo_gail takes flat vector observations; task {resolved.task!r} observes "
                    f"{obs_space}")
        c = resolved.algo_config
        if c.gail_demos:
            try:
                hdemos.load(c.gail_demos, task_name=resolved.task, observation_space=obs_space,
                            action_space=act_space, task_config=resolved.task_config,
                            stored_defaults=resolved.task_cls.stored_defaults)
            except hdemos.DemoError as exc:
                return f"gail.demos: {exc}"
        return None

    def __init__(self, config, make_env, seed: int):
        super().__init__(config, make_env, seed)
        self.gail: GAILReward | None = None
        self._demos: hdemos.Demos | None = None
        self._gail_state: dict | None = None

    # -- the pipeline --------------------------------------------------------------------

    def _reference_expert(self) -> str | None:
        """``ref:NAME`` of the reference PPO-dense policy of this run's task, variant, backend
        and task options (every one as this run has it, the reward and the task's
        ``appended_observation_options`` aside), one with this run's values of those first,
        then the longest trained; None when reference/ holds none. An expert without this
        run's sensors acts on the part of the observation it knows (record_demos)."""
        try:
            from harness.run import reference
        except ImportError:
            return None
        task = self.make_env(self.seed)
        try:
            name = type(task).name
            variant, backend, full = _instance_setting(task)  # None: a task that does not say
            # the reward aside, and the options that only append to the observation (the
            # expert then acts on the part it knows: record_demos)
            appended = getattr(type(task), "appended_observation_options", ())
            ignored = {"reward", *appended}
            mine = {k: v for k, v in full.items() if k not in ignored}
            sensors = {k: full[k] for k in appended if k in full}
        finally:
            task.close()
        fits = []
        try:
            found = reference.entries()
        except Exception:  # reference results are an extra: train the expert instead
            return None
        for e in found:
            if not (e.task == name and variant in (None, e.variant)
                    and backend in (None, e.backend) and e.algo == "ppo"
                    and e.status == "finished" and not e.quoted):
                continue
            theirs = dict((e.stored().config.get("sections") or {}).get("task") or {})
            if theirs.pop("reward", None) != EXPERT_REWARD:
                continue
            same_sensors = all(theirs.get(k) == v for k, v in sensors.items())
            theirs = {k: v for k, v in theirs.items() if k not in ignored}
            # every task option but the reward as this run has it (JSON keeps tuples as lists)
            if {k: list(v) if isinstance(v, tuple) else v for k, v in mine.items()} == theirs:
                fits.append((same_sensors, e.steps_done or 0, e.name))
        if not fits:
            return None
        # one with this run's sensors first, else one without that acts on the rest
        return f"ref:{max(fits)[2]}"

    def planned_stages(self) -> list[tuple[str, str, int]]:
        c = self.config
        if c.gail_demos or c.gail_expert != "auto":
            return []
        task = self.make_env(self.seed)
        dense = EXPERT_REWARD in _reward_choices_of(type(task))
        task.close()
        if not dense or self._reference_expert() is not None:
            return []
        return [("expert", "ppo", c.gail_expert_steps)]

    def _expert_stage(self, ctx) -> str | None:
        """Run id of the expert stage once it has finished; None when it has not."""
        c = self.config
        task = self.make_env(self.seed)
        task_options = dataclasses.asdict(task.cfg)
        task.close()
        ppo_options = {k: getattr(c, k) for k in _PPO_FIELDS}
        result = ctx.run_stage("expert", algo="ppo", steps=c.gail_expert_steps, sections={
            "task": {**task_options, "reward": EXPERT_REWARD}, "ppo": ppo_options})
        if result.status == "failed":
            raise RuntimeError(f"stage expert (run {result.run_id}) failed: {result.error}")
        return result.run_id if result.status == "finished" else None

    def _demo_file(self, ctx) -> str | None:
        """The demonstrations to imitate: given, or recorded now from the expert."""
        c = self.config
        if c.gail_demos:
            return c.gail_demos
        path = os.path.join(ctx.run_dir, DEMO_FILE)
        if os.path.exists(path):
            try:
                hdemos.load(path)
                return path
            except hdemos.DemoError as exc:
                ctx.log(f"recording the demonstrations again: {exc}")
        return self._record_demos(ctx, path)

    def _record_demos(self, ctx, path: str) -> str | None:
        """Record the demonstrations into ``path``; None when a stage was interrupted."""
        c = self.config
        source = c.gail_expert
        if source == "auto":
            task = self.make_env(self.seed)
            dense = EXPERT_REWARD in _reward_choices_of(type(task))
            task.close()
            source = "heuristic"
            if dense:
                source = self._reference_expert()
                if source is not None:
                    ctx.log(f"gail.expert=auto: the reference policy {source} of this task's "
                            "setting is the expert (no expert stage is trained)")
                else:
                    source = self._expert_stage(ctx)
                if source is None:
                    return None
        from harness.run.demonstrations import record_demos

        task = self.make_env(self.seed)
        variant, backend, options = _setting_of(ctx, task)
        task.close()
        ctx.log(f"recording {c.gail_demo_episodes} episodes of {source} as demonstrations")
        # A fixed policy plays on this run's options; a trained expert on its own, with this
        # run's sensors where they only append to the observation (it acts on the rest).
        appended = getattr(type(task), "appended_observation_options", ())
        sections = ({"task": options} if source in ("heuristic", "random") else
                    {"task": {k: options[k] for k in appended}} if appended else None)
        record_demos(source, episodes=c.gail_demo_episodes, task=type(task).name, variant=variant,
                     backend=backend, sections=sections, seed=self.seed, out=path,
                     results=ctx.results_dir, registry=getattr(ctx, "registry", None), log=ctx.log)
        return path

    def _learn(self, ctx) -> None:
        if self._demos is None:
            path = self._demo_file(ctx)
            if path is None or ctx.should_stop():
                return  # a stage was interrupted: this run stops too, resumable
            task = self.make_env(self.seed)
            agent = task.possible_agents[0]
            self._demos = hdemos.load(path, task_name=type(task).name,
                                      observation_space=task.observation_space(agent),
                                      action_space=task.action_space(agent),
                                      task_config=getattr(task, "cfg", None),
                                      stored_defaults=type(task).stored_defaults)
            task.close()
            ctx.log(f"imitating {len(self._demos):,} agent-steps of {self._demos.meta['source']} "
                    f"({path})")
        super()._learn(ctx)

    # -- the GAIL signal in SB3's PPO ------------------------------------------------------

    def _hyperparameters(self, num_envs: int) -> dict[str, Any]:
        return {**super()._hyperparameters(num_envs), "rollout_buffer_class": GAILRolloutBuffer}

    def _build_model(self, task, venv, ctx) -> None:
        super()._build_model(task, venv, ctx)
        c = self.config
        if self.gail is None:
            layout = None
            if c.attention:
                from plugins.attention import layout_of

                layout = layout_of(task)
            settings = GAILSettings(strength=c.gail_strength, gamma=c.gail_gamma,
                                    learning_rate=c.gail_learning_rate, use_actions=c.gail_use_actions,
                                    hidden_units=c.gail_hidden_units, num_layers=c.gail_num_layers,
                                    batch_size=c.batch_size, n_epochs=c.n_epochs,
                                    gae_lambda=c.gae_lambda, attention=c.attention,
                                    attention_units=c.attention_units)
            self.gail = GAILReward(settings, venv.observation_space, venv.action_space,
                                   self._demos.obs, self._demos.actions, seed=self.seed,
                                   layout=layout, device=c.device)
            if self._gail_state is not None:
                self.gail.load_state_dict(self._gail_state)
                self._gail_state = None
        buffer = self.model.rollout_buffer
        model = self.model
        buffer.gail = self.gail
        buffer.last_obs = lambda: model._last_obs
        buffer.on_stats = lambda stats: ctx.report(model.num_timesteps, stats)

    def _save_extra(self, path: str) -> dict[str, Any]:
        extra = super()._save_extra(path)
        # The discriminator and its critic; loaded and not trained since, as they were read.
        gail = self.gail.state_dict() if self.gail is not None else self._gail_state
        if gail is not None:
            tmp = os.path.join(path, GAIL_FILE + ".tmp")
            torch.save(gail, tmp)
            os.replace(tmp, os.path.join(path, GAIL_FILE))
        if self._demos is not None and self._demos.path:
            extra["demos"] = self._demos.path
        return extra

    def _load_extra(self, path: str, state: dict) -> None:
        gail = os.path.join(path, GAIL_FILE)
        self.gail = None  # built again, with this state, when training goes on
        if os.path.exists(gail):
            self._gail_state = torch.load(gail, weights_only=False)
        if state.get("demos") and os.path.exists(state["demos"]):
            self._demos = hdemos.load(state["demos"])


def lean_refusal(name: str, config) -> str | None:
    """Why ``name`` (built on SB3's PPO) cannot take ``ppo.impl=lean``; None if not asked."""
    if config is not None and getattr(config, "impl", "sb3") == "lean":
        return (f"algorithm {name!r} builds on Stable-Baselines3's PPO (its rollout buffer and "
                f"life cycle); ppo.impl=lean is for ppo alone: drop the option")
    return None


def _fields(task_cls) -> dict:
    from harness.registry import config_class

    return {f.name: f for f in dataclasses.fields(config_class(task_cls))}


def _option_names(task_cls) -> set[str]:
    return set(_fields(task_cls))


def _reward_choices_of(task_cls) -> tuple:
    field = _fields(task_cls).get("reward")
    return tuple(field.metadata.get("choices") or ()) if field is not None else ()


@hookimpl
def harness_register(registry) -> None:
    registry.add_algorithm(PPOGAILAlgorithm)
