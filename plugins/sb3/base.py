""":class:`SB3Algorithm`, the base of every Stable-Baselines3 plugin, and its :class:`RunCallback`.

One SB3 model controls every robot through a
:class:`plugins.sb3.vec.SharedPolicyVecEnv` (parameter sharing), so SB3's
``num_timesteps`` is the budget's agent-steps. The base owns the life cycle
that ``ppo`` and ``dqn`` share: build the vec env (on a competitive task the
learning team only, the other played by self-play's opponent, see
:mod:`plugins.sb3.selfplay`), restore the episode counters, load the
checkpoint's model or create one, learn the remaining budget, save a
checkpoint when stopped, and act by stacking the live agents' observations.

A subclass says only what differs (template methods, as SB3's ``on_step`` /
``_on_step``; the defaults do nothing):

=====================  ==========================================================
``sb3_class``          the SB3 model class (``PPO``, a ``DQN`` subclass)
``Callback``           a :class:`RunCallback` subclass: extra reports, per-step work
``_hyperparameters``   model arguments the current config decides, on resume too
``_policy_kwargs``     the networks of a new model
``_model_kwargs``      other arguments of a new model only
``_make_venv``         the vec env; extend it to check or seed what SB3 gets
``_learn_kwargs``      extra arguments of ``model.learn``
``_on_resume``         after a checkpoint's model is loaded with the env
``_save_extra``        more files in a checkpoint, and entries for ``state.json``
=====================  ==========================================================

The subclass's ``Config`` has a ``device`` option and, where
``competitive_ok``, the ``selfplay_*`` options (:func:`harness.selfplay.option_of`).

A checkpoint is a directory: ``model.zip`` (SB3's), ``state.json`` (steps done,
the vec env's episode counters and what ``_save_extra`` adds, written last)
and, on a competitive task, self-play's files. Each goes through a temporary
file, so a Ctrl-C mid-write keeps the previous one.
"""

from __future__ import annotations

import abc
import json
import os
from typing import Any, ClassVar

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import set_random_seed

from harness.api import Algorithm, RunContext, Task, shared_policy_refusal
from harness.selfplay import SelfPlayConfig
from plugins.sb3.distributions import use_fast_distribution
from plugins.sb3.selfplay import SelfPlay
from plugins.sb3.vec import SharedPolicyVecEnv

MODEL_FILE = "model.zip"
STATE_FILE = "state.json"
ACT_STREAM = 0xAC7
"""Second word of the seed of an algorithm's acting generator (its first: the run's seed)."""


class RunCallback(BaseCallback):
    """Connects an SB3 training loop to the runner: progress, one report per finished
    episode (the vec env's ``episode_summary``), self-play's clock, checkpoints, and
    stopping on Ctrl-C.

    Template: subclasses add to a report with :meth:`episode_metrics` and act on every
    vec step with :meth:`on_agent_step`; SB3's own hooks (``_on_rollout_end``) work too.
    """

    def __init__(self, algo: SB3Algorithm, ctx: RunContext):
        super().__init__()
        self.algo = algo
        self.ctx = ctx
        self.stopped = False

    def episode_metrics(self, summary: dict) -> dict:
        return summary

    def on_agent_step(self, step: int) -> None:
        pass

    def _on_step(self) -> bool:
        step = self.num_timesteps
        self.algo.steps_done = step
        if self.algo.selfplay is not None:
            self.algo.selfplay.on_step(step)
        self.on_agent_step(step)
        for info in self.locals["infos"]:
            summary = info.get("episode_summary")
            if summary is not None:
                self.ctx.report(step, self.episode_metrics(summary))
        self.ctx.progress(step)
        if self.ctx.checkpoint_due(step):
            self.algo.save(self.ctx.checkpoint_dir)
        if self.ctx.should_stop():
            self.stopped = True
            return False
        return True


class SB3Algorithm(Algorithm):
    """An algorithm that trains one Stable-Baselines3 model shared by all robots."""

    sb3_class: ClassVar[type]
    """The SB3 model class: its constructor builds a new model, its ``load`` a saved one."""
    Callback: ClassVar[type[RunCallback]] = RunCallback

    @classmethod
    def supports(cls, task_cls, task_config=None, config=None):
        # Camera observations go through the thesis's conv stack (plugins.nets).
        from plugins.nets import camera_refusal

        return (super().supports(task_cls, task_config, config)
                or shared_policy_refusal(cls.name, task_cls)
                or camera_refusal(cls.name, task_cls, task_config))

    def __init__(self, config, make_env, seed: int):
        super().__init__(config, make_env, seed)
        self.model: Any = None
        self.venv: SharedPolicyVecEnv | None = None
        self.selfplay: SelfPlay | None = None
        """Self-play state on a competitive task (snapshots, opponent, Elo)."""
        self._checkpoint: str | None = None
        """Directory of a loaded checkpoint, read when training or acting needs it."""
        self._checkpoint_state: dict = {}
        """Its ``state.json``."""
        self._episode_counts: list[int] | None = None
        self._selfplay_checkpoint: str | None = None
        self._act_rng = np.random.default_rng([seed, ACT_STREAM])
        """Seeds the draws of sampled actions (``deterministic=false``), apart from training's."""

    # -- hooks -----------------------------------------------------------------------

    @abc.abstractmethod
    def _hyperparameters(self, num_envs: int) -> dict[str, Any]:
        """Model arguments from the config, for a new model and for a loaded one (the
        current config wins over the checkpoint's); ``num_envs`` sub-envs."""

    def _policy_kwargs(self, task: Task) -> dict[str, Any]:
        """``policy_kwargs`` of a new model; ``task`` is a fresh instance of the raw task."""
        return {}

    def _model_kwargs(self) -> dict[str, Any]:
        """Further arguments of a new model only (a loaded one has them saved)."""
        return {}

    def _learn_kwargs(self, venv: SharedPolicyVecEnv) -> dict[str, Any]:
        return {}

    def _on_resume(self, ctx: RunContext, path: str, state: dict) -> None:
        """Called once the model of checkpoint directory ``path`` is loaded with the env;
        ``state`` is the checkpoint's ``state.json``."""

    def _save_extra(self, path: str) -> dict[str, Any]:
        """Write more into checkpoint directory ``path``; returns entries for ``state.json``."""
        return {}

    # -- training ----------------------------------------------------------------------

    def _make_venv(self, task: Task, ctx: RunContext) -> SharedPolicyVecEnv:
        """``ctx.n_envs`` copies of the task; on a competitive one the learning team only."""
        make_env, team = self.make_env, {}
        if getattr(task, "competitive", False):
            if self.selfplay is None:
                self.selfplay = SelfPlay(SelfPlayConfig.from_prefixed(self.config), task.teams(),
                                         seed=self.seed)
                if self._selfplay_checkpoint is not None:
                    self.selfplay.load(self._selfplay_checkpoint)
            self.selfplay.log = ctx.log
            make_env = self.selfplay.wrap(self.make_env)
            team = dict(agents=self.selfplay.learner_agents, other_actions=self.selfplay.opponent_actions)
        return SharedPolicyVecEnv(make_env, n_envs=ctx.n_envs, seed=self.seed, **team)

    def _build_model(self, task: Task, venv: SharedPolicyVecEnv, ctx: RunContext) -> None:
        """``self.model`` over ``venv``: the checkpoint's, the one trained before, or a new one."""
        hyper = self._hyperparameters(venv.num_envs)
        tensorboard_log = os.path.join(ctx.run_dir, "tensorboard")
        if self._checkpoint is not None:
            # load with the env, not set_env: the number of sub-envs (so PPO's n_steps, the
            # replay buffer's shape) may differ from the saved run's.
            self.model = self.sb3_class.load(os.path.join(self._checkpoint, MODEL_FILE), env=venv,
                                             device=self.config.device, tensorboard_log=tensorboard_log,
                                             **hyper)
            self.model.num_timesteps = self.steps_done
            self._on_resume(ctx, self._checkpoint, self._checkpoint_state)
            self._checkpoint = None
        elif self.model is not None:  # learn() again on the same object
            self.model.set_env(venv)
        else:
            policy = "MultiInputPolicy" if isinstance(venv.observation_space, spaces.Dict) else "MlpPolicy"
            self.model = self.sb3_class(policy, venv, policy_kwargs=self._policy_kwargs(task),
                                        tensorboard_log=tensorboard_log, device=self.config.device,
                                        verbose=0, **self._model_kwargs(), **hyper)
        use_fast_distribution(self.model.policy)  # again after a load: SB3 rebuilds its own

    def _learn(self, ctx: RunContext) -> None:
        # set_random_seed, not the model's seed=...: that also seeds the vec env's spaces
        # and resets it in SB3's own way; the vec env seeds its copies itself.
        set_random_seed(self.seed)
        task = self.make_env(self.seed)  # what the task is: competitive? its spaces and layout?
        venv = self._make_venv(task, ctx)
        if self._episode_counts is not None and len(self._episode_counts) == venv.n_copies:
            venv.episode_counts = list(self._episode_counts)  # resume: no episode seed twice
        self._build_model(task, venv, ctx)
        task.close()
        if self.selfplay is not None:
            self.selfplay.attach(self.model, self.steps_done)
        if self.venv is not None:
            self.venv.close()
        self.venv = venv
        callback = self.Callback(self, ctx)
        remaining = ctx.total_steps - self.steps_done
        if remaining > 0:
            # reset_num_timesteps=False: the budget counts from steps_done on resume.
            self.model.learn(total_timesteps=remaining, callback=callback, reset_num_timesteps=False,
                             tb_log_name=self.name, progress_bar=False, **self._learn_kwargs(venv))
        self.steps_done = self.model.num_timesteps
        if callback.stopped:
            ctx.log(f"{self.name}: stopped at {self.steps_done} agent-steps; saving a checkpoint")
            self.save(ctx.checkpoint_dir)

    # -- acting ------------------------------------------------------------------------

    def act(self, env: Task, observations: dict[str, Any]) -> dict[str, Any]:
        return self.act_batch([env], [observations])[0]

    def act_batch(self, envs, observations) -> list[dict[str, Any]]:
        """The live agents of every copy in one ``predict``: the most probable actions, or,
        where the config says ``deterministic=false``, actions drawn from the policy (torch's
        draws then come from this algorithm's own generator, so neither training's random
        numbers nor anyone else's move, and a run's evaluation is reproducible)."""
        if self.model is None:
            if self._checkpoint is None:
                raise RuntimeError(f"{self.name}: act() before learn() or load()")
            self.model = self.sb3_class.load(os.path.join(self._checkpoint, MODEL_FILE),
                                             device=self.config.device)
            use_fast_distribution(self.model.policy)
        members = [(c, a) for c, (env, obs) in enumerate(zip(envs, observations))
                   for a in env.agents if a in obs]
        out: list[dict[str, Any]] = [{} for _ in envs]
        if not members:
            return out
        space = self.model.observation_space
        if isinstance(space, spaces.Dict):  # stacked per key, as the vec env hands them over
            batch = {k: np.stack([np.asarray(observations[c][a][k], dtype=s.dtype) for c, a in members])
                     for k, s in space.spaces.items()}
        else:
            batch = np.stack([np.asarray(observations[c][a], dtype=np.float32) for c, a in members])
        if getattr(self.config, "deterministic", True):
            actions, _ = self.model.predict(batch, deterministic=True)
        else:
            device = self.model.device
            with torch.random.fork_rng(devices=[] if device.type == "cpu" else [device]):
                torch.manual_seed(int(self._act_rng.integers(2 ** 63)))
                actions, _ = self.model.predict(batch, deterministic=False)
        discrete = isinstance(self.model.action_space, spaces.Discrete)
        for (c, a), u in zip(members, actions.tolist() if discrete else actions):
            out[c][a] = u
        return out

    # -- checkpoints -------------------------------------------------------------------

    def save(self, path: str) -> None:
        if self.model is None:
            raise RuntimeError(f"{self.name}: nothing to save before learn() or load()")
        os.makedirs(path, exist_ok=True)
        tmp = os.path.join(path, "model.tmp.zip")
        self.model.save(tmp)
        os.replace(tmp, os.path.join(path, MODEL_FILE))
        extra = self._save_extra(path)
        if self.selfplay is not None:
            self.selfplay.save(path)  # snapshots and opponent, so a resume plays on as before
        counts = self.venv.episode_counts if self.venv is not None else self._episode_counts
        state = {"algorithm": self.name, "steps_done": int(self.steps_done), "episode_counts": counts,
                 **extra}
        tmp = os.path.join(path, "state.tmp.json")
        with open(tmp, "w") as f:
            json.dump(state, f)
        os.replace(tmp, os.path.join(path, STATE_FILE))

    def load(self, path: str) -> None:
        with open(os.path.join(path, STATE_FILE)) as f:
            state = json.load(f)
        if not os.path.exists(os.path.join(path, MODEL_FILE)):
            raise FileNotFoundError(f"{self.name} checkpoint {path!r} has {STATE_FILE} but no {MODEL_FILE}")
        self.steps_done = int(state["steps_done"])
        self._episode_counts = state.get("episode_counts")
        self._checkpoint, self._checkpoint_state = path, state
        self.selfplay = None
        self._selfplay_checkpoint = path if SelfPlay.saved_in(path) else None
        self.model = None  # read lazily: learn() needs the env to size its buffers
