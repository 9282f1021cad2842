""":class:`SB3Algorithm`, the base of every Stable-Baselines3 plugin, and its :class:`RunCallback`.

One SB3 model controls every robot through a
:class:`plugins.sb3.vec.SharedPolicyVecEnv` (parameter sharing), so SB3's
``num_timesteps`` is the budget's agent-steps. The base owns the life cycle
that ``ppo`` and ``dqn`` share: build the vec env (on a competitive task the
learning team only, the other played by self-play's opponent, see
:mod:`plugins.sb3.selfplay`), load the checkpoint's model or create one, go
on from the checkpoint's continuation, learn the remaining budget, save
checkpoints at update boundaries, and act by stacking the live agents'
observations.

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
``_on_load``           read (and so check) those files when a checkpoint is loaded
``_externals``         objects the env copies share that a continuation refers to
=====================  ==========================================================

The subclass's ``Config`` has a ``device`` option and, where
``competitive_ok``, the ``selfplay_*`` options (:func:`harness.selfplay.option_of`).

A checkpoint is a directory: ``model.zip`` (SB3's), ``state.json`` (steps done,
the vec env's episode counters, the continuation and what ``_save_extra`` adds,
signed with the sha256 of itself and of every other file, written last) and, on a
competitive task, self-play's files. Each goes through a temporary file, so a Ctrl-C
mid-write keeps the previous one; :meth:`SB3Algorithm.load` reads all of them (the
model is built from ``model.zip`` there and then), so a damaged checkpoint fails to
load rather than failing the training that follows, and a checkpoint can be saved
again, or act, without any training in between.

Checkpoints fall on *update boundaries* only: at the start of a rollout (SB3's
``on_rollout_start``: the previous rollout trained on) and at the end of training.
There the algorithm takes its *continuation* (:mod:`plugins.sb3.continuation`): the
steps counted, the random states (torch, numpy, Python, the warm-up action space's,
the acting generator's), the copies' episode counters, the self-play schedule and,
where every copy ``pickles_exactly``, the copies themselves mid-episode with SB3's
last observations. A stop mid-rollout drops the rollout: what is saved is the last
boundary's continuation with the model, which no update has changed since, and the
run's ``steps_done`` is the boundary's (the steps counted are the steps trained on).
A stop in a rollout's last step waits for its update, and where dropping the rollout
would leave its steps in a replay buffer (DQN) the stop waits for the next boundary.
A resumed run takes the continuation at its first boundary, so it goes on as the run
that was never stopped would have: bit for bit where the copies pickle; elsewhere the
episodes in flight start again (docs/guide/resuming-and-archives.md).
"""

from __future__ import annotations

import abc
import io
import json
import os
import zipfile
from typing import Any, ClassVar

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.utils import set_random_seed

from harness.api import Algorithm, RunContext, Task, shared_policy_refusal
from harness.selfplay import SelfPlayConfig
from plugins.sb3 import continuation as cont
from plugins.sb3.distributions import use_fast_distribution
from plugins.sb3.selfplay import STATE_FILE as SELFPLAY_STATE_FILE, WEIGHTS_FILE as SELFPLAY_WEIGHTS_FILE
from plugins.sb3.selfplay import SelfPlay, save_schedule
from plugins.sb3.vec import SharedPolicyVecEnv

MODEL_FILE = "model.zip"


def _save_deflated(model, zip_path: str) -> None:
    """``model.save`` to ``zip_path``, its members deflated (level 1): SB3 writes its zip
    stored (uncompressed), into memory here, and reads either. The same members, names and
    times. What it saves: the pickled last observations in ``data`` (DQN at chapter 3's 36
    robots x 4 frames of 32 x 32 cameras: a 10.4 MB ``model.zip`` became 5.1 MB, in 0.4 s);
    float weights barely shrink."""
    stored = io.BytesIO()
    model.save(stored)
    stored.seek(0)
    with zipfile.ZipFile(stored) as src, \
            zipfile.ZipFile(zip_path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as dst:
        for info in src.infolist():
            dst.writestr(info, src.read(info), compress_type=zipfile.ZIP_DEFLATED, compresslevel=1)


STATE_FILE = "state.json"
ACT_STREAM = 0xAC7
"""Second word of the seed of an algorithm's acting generator (its first: the run's seed)."""


def seed_draws(device: torch.device, seed: int) -> None:
    """Seed the generator that ``device``'s draws come from: on the CPU its default generator
    alone, which is what :func:`torch.manual_seed` gives the CPU. ``torch.manual_seed`` also
    queues a seed for every accelerator torch knows (CUDA, XPU, MTIA), each recording a
    ``traceback.format_stack()`` while that accelerator is not initialised: on a CPU machine
    that is most of its cost, and it ran once per step of every sampled match
    (``benchmarks/perf/seeding_cost.py``)."""
    if device.type == "cpu":
        torch.default_generator.manual_seed(seed)
    else:
        torch.manual_seed(seed)


class RunCallback(BaseCallback):
    """Connects an SB3 training loop to the runner: progress, one report per finished
    episode (the vec env's ``episode_summary``), self-play's clock, checkpoints at update
    boundaries, and stopping on Ctrl-C.

    Template: subclasses add to a report with :meth:`episode_metrics` and act on every
    vec step with :meth:`on_agent_step`; SB3's own hooks (``_on_rollout_end``) work too.
    """

    def __init__(self, algo: SB3Algorithm, ctx: RunContext):
        super().__init__()
        self.algo = algo
        self.ctx = ctx
        self.stopped = False
        self._in_rollout = 0
        """Vec steps of the current rollout so far."""
        self._stop_at_boundary = False
        """A stop came where the rollout is not dropped: stop after the next boundary."""

    def episode_metrics(self, summary: dict) -> dict:
        return summary

    def on_agent_step(self, step: int) -> None:
        pass

    def _on_rollout_start(self) -> None:
        # An update boundary: all that was collected is trained on, nothing more collected.
        self._in_rollout = 0
        step = self.num_timesteps
        due = self.ctx.checkpoint_due(step)
        # An on-policy run may stop in any rollout, so it keeps every boundary; an off-policy
        # one (a boundary every train_freq vec steps) stops only at one it knows of.
        keep = due or self._stop_at_boundary or isinstance(self.model, OnPolicyAlgorithm)
        self.algo._at_boundary(step, capture=keep)
        if due:
            self.algo.save(self.ctx.checkpoint_dir)

    def _on_step(self) -> bool:
        self._in_rollout += 1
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
        if self._stopping():
            self.stopped = True
            return False
        return True

    def _stopping(self) -> bool:
        """Whether to stop at this vec step, dropping its rollout (the algorithm saves its
        last boundary). An on-policy rollout is dropped right away (it is thrown away at
        every update anyway), unless this is its last step: then its update comes first.
        An off-policy rollout's steps go into the replay buffer as they come, so there the
        stop waits for the update too (at most ``train_freq`` vec steps): the first step
        after the next boundary stops."""
        if self._stop_at_boundary:
            return self._in_rollout == 1
        if not self.ctx.should_stop():
            return False
        on_policy = isinstance(self.model, OnPolicyAlgorithm)
        if not on_policy or self._in_rollout == self.model.n_steps:
            self._stop_at_boundary = True
            return False
        return True


class SB3Algorithm(Algorithm):
    """An algorithm that trains one Stable-Baselines3 model shared by all robots."""

    sb3_class: ClassVar[type]
    """The SB3 model class: its constructor builds a new model, its ``load`` a saved one."""
    Callback: ClassVar[type[RunCallback]] = RunCallback
    training_only = {
        f"final/{SELFPLAY_WEIGHTS_FILE}": "the self-play pool of past snapshots: training plays "
                                           "against it, the finished policy does not",
        f"final/{SELFPLAY_STATE_FILE}": "the self-play schedule of that pool"}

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
        """Directory of a loaded checkpoint, whose model learn() loads again with the env."""
        self._checkpoint_state: dict = {}
        """Its ``state.json``."""
        self._boundary: dict | None = None
        """The last update boundary: ``{"continuation": ..., "selfplay": (state, weights) or
        None}``, what :meth:`save` writes (a loaded checkpoint's until training moves on)."""
        self._pending: dict | None = None
        """The boundary the next learn() goes on from (loaded, or where the last one ended)."""
        self._restore: dict | None = None
        """A continuation whose random states the first boundary of this learn() takes."""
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

    def _on_load(self, path: str, state: dict) -> None:
        """Called at the end of :meth:`load`; read (and so check) the files ``_save_extra``
        wrote, ``state`` being the checkpoint's ``state.json``."""

    def _externals(self) -> dict[str, Any]:
        """Objects the environment copies refer to that a continuation must not copy but
        find again in the run that goes on (by name): self-play's schedule."""
        return {"selfplay.schedule": self.selfplay.schedule} if self.selfplay is not None else {}

    # -- training ----------------------------------------------------------------------

    def _make_venv(self, task: Task, ctx: RunContext) -> SharedPolicyVecEnv:
        """``ctx.n_envs`` copies of the task; on a competitive one the learning team only."""
        make_env, team = self.make_env, {}
        if getattr(task, "competitive", False):
            if self.selfplay is None:
                self.selfplay = SelfPlay(SelfPlayConfig.from_prefixed(self.config), task.teams(),
                                         seed=self.seed)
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
            self.model = None  # the one load() built, without an env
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
        pending = self._pending
        going_on = pending["continuation"] if pending is not None else None
        if going_on is None or "random" not in going_on:
            # A new run (or a checkpoint from before continuations). set_random_seed, not the
            # model's seed=...: that also seeds the vec env's spaces and resets it in SB3's
            # own way; the vec env seeds its copies itself. A continued run takes the random
            # states of its checkpoint instead, at its first boundary.
            set_random_seed(self.seed)
        task = self.make_env(self.seed)  # what the task is: competitive? its spaces and layout?
        venv = self._make_venv(task, ctx)
        if pending is not None and pending["selfplay"] is not None and self.selfplay is not None:
            self.selfplay.schedule.load_state(*pending["selfplay"])
        self._build_model(task, venv, ctx)
        task.close()
        if going_on is not None:
            self._go_on(venv, going_on, ctx)
        if self.selfplay is not None:
            self.selfplay.attach(self.model, self.steps_done)
        if self.venv is not None and self.venv is not venv:
            self.venv.close()
        self.venv = venv
        self._restore = going_on if going_on is not None and "random" in going_on else None
        callback = self.Callback(self, ctx)
        remaining = ctx.total_steps - self.steps_done
        if remaining > 0:
            # reset_num_timesteps=False: the budget counts from steps_done on resume.
            self.model.learn(total_timesteps=remaining, callback=callback, reset_num_timesteps=False,
                             tb_log_name=self.name, progress_bar=False, **self._learn_kwargs(venv))
            if callback.stopped:
                # The rollout under way is dropped: the run is where its last update left it.
                self.steps_done = self._boundary["continuation"]["steps_done"]
                ctx.log(f"{self.name}: stopped at {self.steps_done} agent-steps (its last update); "
                        "saving a checkpoint")
                self.save(ctx.checkpoint_dir)
            else:
                self._at_boundary(self.model.num_timesteps)  # training ends on an update
                if ctx.checkpoint_due(self.steps_done):
                    self.save(ctx.checkpoint_dir)
        self._pending = self._boundary

    def _go_on(self, venv: SharedPolicyVecEnv, going_on: dict, ctx: RunContext) -> None:
        """Set ``venv`` and the model where the continuation ``going_on`` left them: the
        episode counters (no episode seed twice) and, where the copies were pickled and
        still fit, the copies mid-episode with SB3's last observations; else the copies
        start new episodes."""
        self.steps_done = int(going_on["steps_done"])
        self.model.num_timesteps = self.steps_done
        counts = going_on.get("episode_counts")
        if counts is not None and len(counts) == venv.n_copies:
            venv.episode_counts = list(counts)
        blob = going_on.get("copies")
        if blob is not None and venv.copies_pickle():
            saved = cont.loads(blob, self._externals())
            if len(saved["venv"]["envs"]) == venv.n_copies:
                venv.restore_copies(saved["venv"])
                if self.selfplay is not None:
                    self.selfplay.adopt(venv.envs)
                self.model._last_obs = saved["last_obs"]
                self.model._last_episode_starts = saved["episode_starts"]
                return
            ctx.log(f"{self.name}: run.n_envs is not the checkpoint's; the episodes in flight "
                    "there start again")
        self.model._last_obs = None  # SB3 resets the copies before its first rollout

    def _at_boundary(self, step: int, capture: bool = True) -> None:
        """An update boundary at agent-step ``step``: the first of a continued learn() takes
        the checkpoint's random states; with ``capture``, it is the continuation
        :meth:`save` writes (every boundary a stop or a checkpoint may need)."""
        if self._restore is not None:
            self._set_random(self._restore)
            self._restore = None
        self.steps_done = int(step)
        if capture:
            self._boundary = self._capture(int(step))

    def _capture(self, step: int) -> dict:
        model, venv = self.model, self.venv
        going_on: dict[str, Any] = {
            "steps_done": step, "episode_counts": list(venv.episode_counts),
            "random": cont.rng_states(model.device), "act_rng": cont.generator_state(self._act_rng)}
        space = model.action_space
        if getattr(space, "_np_random", None) is not None:  # DQN's warm-up actions
            going_on["action_space"] = cont.generator_state(space.np_random)
        if venv.copies_pickle():
            going_on["copies"] = cont.dumps(
                {"venv": venv.copies_state(), "last_obs": model._last_obs,
                 "episode_starts": model._last_episode_starts}, self._externals())
        return {"continuation": going_on,
                "selfplay": self.selfplay.snapshot() if self.selfplay is not None else None}

    def _set_random(self, going_on: dict) -> None:
        cont.set_rng_states(going_on["random"])
        space = self.model.action_space
        if "action_space" in going_on:
            cont.set_generator_state(space.np_random, going_on["action_space"])
        if "act_rng" in going_on:
            cont.set_generator_state(self._act_rng, going_on["act_rng"])

    # -- acting ------------------------------------------------------------------------

    def act(self, env: Task, observations: dict[str, Any]) -> dict[str, Any]:
        return self.act_batch([env], [observations])[0]

    def act_batch(self, envs, observations) -> list[dict[str, Any]]:
        """The live agents of every copy in one ``predict``: the most probable actions, or,
        where the config says ``deterministic=false``, actions drawn from the policy (torch's
        draws then come from this algorithm's own generator, so neither training's random
        numbers nor anyone else's move, and a run's evaluation is reproducible)."""
        if self.model is None:
            raise RuntimeError(f"{self.name}: act() before learn() or load()")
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
                seed_draws(device, int(self._act_rng.integers(2 ** 63)))
                actions, _ = self.model.predict(batch, deterministic=False)
        discrete = isinstance(self.model.action_space, spaces.Discrete)
        for (c, a), u in zip(members, actions.tolist() if discrete else actions):
            out[c][a] = u
        return out

    # -- checkpoints -------------------------------------------------------------------

    def save(self, path: str) -> None:
        """The model and the last boundary's continuation (:class:`RunCallback`): mid-rollout
        the model is still the boundary's, as no update came since."""
        if self.model is None:
            raise RuntimeError(f"{self.name}: nothing to save before learn() or load()")
        boundary = self._boundary or {"continuation": {"steps_done": int(self.steps_done)},
                                      "selfplay": None}
        going_on = dict(boundary["continuation"])
        os.makedirs(path, exist_ok=True)
        cont.drop_manifest(path)
        tmp = os.path.join(path, "model.tmp.zip")
        _save_deflated(self.model, tmp)
        os.replace(tmp, os.path.join(path, MODEL_FILE))
        extra = self._save_extra(path)
        if boundary["selfplay"] is not None:  # snapshots and opponent, so a resume plays on as before
            save_schedule(path, *boundary["selfplay"])
        if "copies" in going_on:
            going_on["copies"] = cont.encode(going_on["copies"])
        state = {"algorithm": self.name, "steps_done": int(going_on["steps_done"]),
                 "episode_counts": going_on.get("episode_counts"), **extra, "continuation": going_on}
        files = sorted(f for f in os.listdir(path) if f != STATE_FILE and ".tmp" not in f
                       and f != cont.MANIFEST and os.path.isfile(os.path.join(path, f)))
        tmp = os.path.join(path, "state.tmp.json")
        with open(tmp, "w") as f:
            json.dump(cont.sign(state, path, files), f)
        os.replace(tmp, os.path.join(path, STATE_FILE))

    def load(self, path: str) -> None:
        """Read and check everything :meth:`save` wrote: the model is built from
        ``model.zip`` here (so a damaged checkpoint raises now, and the runner falls back
        to the previous one), and it can be saved again or act before any training."""
        with open(os.path.join(path, STATE_FILE)) as f:
            state = json.load(f)
        model_path = os.path.join(path, MODEL_FILE)
        if not os.path.exists(model_path):
            raise FileNotFoundError(f"{self.name} checkpoint {path!r} has {STATE_FILE} but no {MODEL_FILE}")
        # A finished run's archive leaves out what only training reads (Algorithm.training_only).
        cont.check_signed(state, path, STATE_FILE, may_lack={
            p.removeprefix("final/") for p in self.training_only if p.startswith("final/")})
        model = self.sb3_class.load(model_path, device=self.config.device)
        use_fast_distribution(model.policy)
        schedule = SelfPlay.read(path) if SelfPlay.saved_in(path) else None
        going_on = dict(state.get("continuation") or {})
        going_on.setdefault("steps_done", state["steps_done"])
        going_on.setdefault("episode_counts", state.get("episode_counts"))
        if int(going_on["steps_done"]) != int(state["steps_done"]):
            raise ValueError(f"{STATE_FILE} says {state['steps_done']} agent-steps, its continuation "
                             f"{going_on['steps_done']}")
        if "copies" in going_on:
            going_on["copies"] = cont.decode(going_on["copies"])
        if "act_rng" in going_on:  # training never draws from it: it is the acting one now
            cont.set_generator_state(self._act_rng, going_on["act_rng"])
        self.model, self.venv, self.selfplay = model, None, None
        self.steps_done = int(state["steps_done"])
        self._checkpoint, self._checkpoint_state = path, state
        self._boundary = self._pending = {"continuation": going_on, "selfplay": schedule}
        self._on_load(path, state)
