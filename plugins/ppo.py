"""Algorithm plugin ``ppo``: Stable-Baselines3 PPO with one policy shared by all robots.

Every robot of every environment copy is one sub-env of a
:class:`plugins.sb3.vec.SharedPolicyVecEnv`, so a step of the vec env is
``n_envs * n_agents`` agent-steps, which is what SB3 counts in
``num_timesteps`` and what ML-Agents (and so the thesis) counts as steps.

Defaults are the thesis's Table 5.2 (task 3) where it gives a value and Unity
ML-Agents' PPO defaults where it does not; Table 4.3 (task 2) is
``--set ppo.buffer_size=20480 ppo.batch_size=2048 ppo.learning_rate=2e-4
ppo.gamma=0.96 ppo.clip_range=0.15``. As in ML-Agents the actor and the critic
are separate networks.

On a competitive task (``Task.competitive``) PPO trains by self-play
(:mod:`harness.selfplay` and :mod:`plugins.sb3.selfplay`, ML-Agents'
semantics): the policy controls the learning team only, a frozen snapshot plays
the other, and the ``ppo.selfplay_*`` options are Table 4.1's. Each game's summary gains the learner's ``elo``.
``ppo.attention=true`` puts an entity self-attention layer
(:mod:`plugins.attention`, SPEC 4.2.3) in front of the actor and of the critic,
splitting observations by the task's ``entity_layout()``.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.utils import set_random_seed

from harness.api import Algorithm, RunContext, Task
from harness.config import option
from harness.hookspecs import hookimpl
from harness.selfplay import SelfPlayConfig, option_of
from plugins.sb3.selfplay import SelfPlay
from plugins.sb3.vec import RunCallback, SharedPolicyVecEnv

# SB3 warns when batch_size does not divide the rollout (2048 agent-steps over 36 sub-envs
# is 2016): it only means one smaller mini-batch per epoch, so keep the logs readable.
warnings.filterwarnings("ignore", message="You have specified a mini-batch size", category=UserWarning)

ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "swish": torch.nn.SiLU}


@dataclass
class Config:
    learning_rate: float = option(3e-4, "Adam learning rate (Table 5.2: 0.0003; Table 4.3: 0.0002).")
    buffer_size: int = option(
        2048, "Agent-steps collected per update, summed over all robots and env copies "
              "(ML-Agents buffer_size; Table 5.2: 2048, Table 4.3: 20480). SB3's per-sub-env "
              "n_steps is max(1, buffer_size // num_envs), num_envs = n_envs * robots.")
    batch_size: int = option(128, "Agent-steps per gradient mini-batch (Table 5.2: 128; Table 4.3: 2048).")
    n_epochs: int = option(3, "Passes over the buffer per update (ML-Agents num_epoch default).")
    gamma: float = option(0.95, "Discount factor (Table 5.2: 0.95; Table 4.3: 0.96).")
    gae_lambda: float = option(0.95, "GAE lambda (ML-Agents lambd default).")
    clip_range: float = option(0.2, "PPO clip epsilon (Table 5.2: 0.2; Table 4.3: 0.15).")
    ent_coef: float = option(0.005, "Entropy bonus coefficient (ML-Agents beta default).")
    hidden_units: int = option(256, "Units per hidden layer of the actor and of the critic (Tables 4.3, 5.2).")
    num_layers: int = option(2, "Hidden layers of the actor and of the critic (Tables 4.3, 5.2).")
    activation: str = option("tanh", "Hidden-layer activation (SB3 uses tanh; ML-Agents uses swish).",
                             choices=tuple(ACTIVATIONS))
    device: str = option("cpu", "Torch device: cpu, cuda or auto.")
    # Self-play, used on competitive tasks only; help texts from harness.selfplay.
    selfplay_save_steps: int = option_of("save_steps")
    selfplay_team_change: int = option_of("team_change")
    selfplay_swap_steps: int = option_of("swap_steps")
    selfplay_play_against_latest_model_ratio: float = option_of("play_against_latest_model_ratio")
    selfplay_window: int = option_of("window")
    selfplay_elo_k: float = option_of("elo_k")
    attention: bool = option(False, "Entity self-attention layer before the hidden layers of the "
                                    "actor and the critic (SPEC 4.2.3); needs the task's "
                                    "entity_layout().")
    attention_units: int = option(64, "Width of the attention layer's entity embeddings and "
                                      "Query/Key/Value.")

    def __post_init__(self):
        SelfPlayConfig.from_prefixed(self)  # a bad selfplay_* value is a ConfigError before training


class _RunCallback(RunCallback):
    """The runner's callback, plus self-play's clock and a per-rollout reward report."""

    def on_agent_step(self, step: int) -> None:
        if self.algo.selfplay is not None:
            self.algo.selfplay.on_step(step)

    def _on_rollout_end(self) -> None:
        # A learning signal even before the first (possibly 4000-step) episode ends.
        rewards = self.model.rollout_buffer.rewards
        self.ctx.report(self.num_timesteps, {"reward_per_agent_step": float(np.mean(rewards))})


class PPOAlgorithm(Algorithm):
    name = "ppo"
    description = "PPO (Stable-Baselines3), one policy shared by all robots."
    Config = Config
    action_kinds = ("discrete", "continuous")
    competitive_ok = True

    def __init__(self, config: Config, make_env, seed: int):
        super().__init__(config, make_env, seed)
        self.model: PPO | None = None
        self.venv: SharedPolicyVecEnv | None = None
        self._checkpoint: str | None = None
        """model.zip of a loaded checkpoint, read when training or acting needs it."""
        self._episode_counts: list[int] | None = None
        self.selfplay: SelfPlay | None = None
        """Self-play state on a competitive task (snapshots, opponent, Elo)."""
        self._selfplay_checkpoint: str | None = None

    # -- training -------------------------------------------------------------------

    def _hyperparameters(self, num_envs: int) -> dict[str, Any]:
        c = self.config
        return dict(
            learning_rate=c.learning_rate,
            # SB3 counts n_steps per sub-env; the thesis's buffer counts all agent-steps.
            n_steps=max(1, c.buffer_size // num_envs),
            batch_size=c.batch_size,
            n_epochs=c.n_epochs,
            gamma=c.gamma,
            gae_lambda=c.gae_lambda,
            clip_range=c.clip_range,
            ent_coef=c.ent_coef,
        )

    def _policy_kwargs(self, env: Task) -> dict[str, Any]:
        layers = [self.config.hidden_units] * self.config.num_layers
        kwargs = dict(net_arch=dict(pi=layers, vf=list(layers)), activation_fn=ACTIVATIONS[self.config.activation])
        if isinstance(env.observation_space(env.possible_agents[0]), spaces.Dict):
            # Camera tasks: the thesis's convolutional front end (SPEC 3.3.4), which scales
            # images itself; actor and critic heads as configured above.
            from plugins.nets import CameraFeatures

            kwargs.update(features_extractor_class=CameraFeatures, normalize_images=False)
        if self.config.attention:
            from plugins.attention import EntityAttention, layout_of

            # One attention layer each for the actor and the critic, as in ML-Agents.
            kwargs.update(features_extractor_class=EntityAttention, share_features_extractor=False,
                          features_extractor_kwargs=dict(layout=layout_of(env),
                                                         units=self.config.attention_units))
        return kwargs

    def _learn(self, ctx: RunContext) -> None:
        # set_random_seed, not PPO(seed=...): the latter also seeds the vec env's spaces
        # and resets it in SB3's own way; the vec env seeds its copies itself.
        set_random_seed(self.seed)
        probe = self.make_env(self.seed)  # what the task is: competitive? its entity layout?
        make_env, team_kwargs = self.make_env, {}
        if getattr(probe, "competitive", False):
            if self.selfplay is None:
                self.selfplay = SelfPlay(SelfPlayConfig.from_prefixed(self.config), probe.teams(),
                                         seed=self.seed)
                if self._selfplay_checkpoint is not None:
                    self.selfplay.load(self._selfplay_checkpoint)
            self.selfplay.log = ctx.log
            make_env = self.selfplay.wrap(self.make_env)
            team_kwargs = dict(agents=self.selfplay.learner_agents,
                               other_actions=self.selfplay.opponent_actions)
        venv = SharedPolicyVecEnv(make_env, n_envs=getattr(ctx, "n_envs", 4), seed=self.seed,
                                  **team_kwargs)
        if self._episode_counts is not None and len(self._episode_counts) == venv.n_copies:
            venv.episode_counts = list(self._episode_counts)  # resume: no episode seed twice
        hyper = self._hyperparameters(venv.num_envs)
        tensorboard_log = os.path.join(ctx.run_dir, "tensorboard")
        if self._checkpoint is not None:
            # PPO.load with the env, not set_env: the number of sub-envs (so n_steps) may
            # differ from the saved run's; the current config's hyperparameters win.
            self.model = PPO.load(self._checkpoint, env=venv, device=self.config.device,
                                  tensorboard_log=tensorboard_log, **hyper)
            self.model.num_timesteps = self.steps_done
            self._checkpoint = None
        elif self.model is not None:  # learn() again on the same object
            self.model.set_env(venv)
        else:
            policy = "MultiInputPolicy" if isinstance(venv.observation_space, spaces.Dict) else "MlpPolicy"
            self.model = PPO(policy, venv, policy_kwargs=self._policy_kwargs(probe),
                             tensorboard_log=tensorboard_log, device=self.config.device, verbose=0, **hyper)
        probe.close()
        if self.selfplay is not None:
            self.selfplay.attach(self.model, self.steps_done)
        if self.venv is not None:
            self.venv.close()
        self.venv = venv
        callback = _RunCallback(self, ctx)
        remaining = ctx.total_steps - self.steps_done
        if remaining > 0:
            # reset_num_timesteps=False: the budget counts from steps_done on resume.
            self.model.learn(total_timesteps=remaining, callback=callback,
                             reset_num_timesteps=False, tb_log_name="ppo", progress_bar=False)
        self.steps_done = self.model.num_timesteps
        if callback.stopped:
            ctx.log(f"ppo: stopped at {self.steps_done} agent-steps; saving a checkpoint")
            self.save(os.path.join(ctx.run_dir, "checkpoints", "latest"))

    # -- acting ------------------------------------------------------------------------

    def act(self, env: Task, observations: dict[str, np.ndarray]) -> dict[str, Any]:
        if self.model is None:
            if self._checkpoint is None:
                raise RuntimeError("ppo: act() before learn() or load()")
            self.model = PPO.load(self._checkpoint, device=self.config.device)
        agents = list(observations)
        if not agents:
            return {}
        if isinstance(self.model.observation_space, spaces.Dict):
            stacked = {k: np.stack([np.asarray(observations[a][k]) for a in agents])
                       for k in self.model.observation_space.spaces}
        else:
            stacked = np.stack([np.asarray(observations[a], dtype=np.float32) for a in agents])
        actions, _ = self.model.predict(stacked, deterministic=True)
        if isinstance(self.model.action_space, spaces.Discrete):
            return {a: int(u) for a, u in zip(agents, actions)}
        return {a: u for a, u in zip(agents, actions)}

    # -- checkpoints -------------------------------------------------------------------

    def _save_model(self, path: str) -> str:
        os.makedirs(path, exist_ok=True)
        target = os.path.join(path, "model.zip")
        tmp = os.path.join(path, "model.tmp.zip")  # a Ctrl-C mid-write keeps the old model
        self.model.save(tmp)
        os.replace(tmp, target)
        return target

    def save(self, path: str) -> None:
        if self.model is None:
            raise RuntimeError("ppo: nothing to save before learn() or load()")
        self._save_model(path)
        counts = self.venv.episode_counts if self.venv is not None else self._episode_counts
        state = {"algorithm": self.name, "steps_done": int(self.steps_done), "episode_counts": counts}
        tmp = os.path.join(path, "state.tmp.json")
        with open(tmp, "w") as f:
            json.dump(state, f)
        os.replace(tmp, os.path.join(path, "state.json"))
        if self.selfplay is not None:
            self.selfplay.save(path)  # snapshots and opponent, so a resume plays on as before

    def load(self, path: str) -> None:
        with open(os.path.join(path, "state.json")) as f:
            state = json.load(f)
        self.steps_done = int(state["steps_done"])
        self._episode_counts = state.get("episode_counts")
        self._checkpoint = os.path.join(path, "model.zip")
        self.selfplay = None
        self._selfplay_checkpoint = path if SelfPlay.saved_in(path) else None
        if not os.path.exists(self._checkpoint):
            raise FileNotFoundError(f"ppo checkpoint {path!r} has state.json but no model.zip")
        self.model = None  # read lazily: learn() needs the env to size the rollout buffer


@hookimpl
def harness_register(registry) -> None:
    registry.add_algorithm(PPOAlgorithm)
