"""Algorithm plugin ``ppo``: Stable-Baselines3 PPO with one policy shared by all robots.

Every robot of every environment copy is one sub-env of a
:class:`plugins.sb3.vec.SharedPolicyVecEnv`, so a step of the vec env is
``n_envs * n_agents`` agent-steps, which is what SB3 counts in
``num_timesteps`` and what ML-Agents (and so the thesis) counts as steps.

Defaults are the thesis's Table 5.2 (task 3) where it gives a value and Unity
ML-Agents' PPO defaults where it does not. On volleyball the defaults are Table
4.3's instead (:data:`TABLE_4_3`: buffer 20480, batch 2048, learning rate 2e-4,
gamma 0.96, clip 0.15), a preset (``Algorithm.presets``) that ``--set`` still
overrides; ``harness options ppo --task volleyball`` shows the effective values
and where each comes from. As in ML-Agents the actor and the critic are
separate networks.

The training loop, checkpoints and acting are
:class:`plugins.sb3.base.SB3Algorithm`'s; this file says what is PPO's.

On a competitive task (``Task.competitive``) PPO trains by self-play
(:mod:`harness.selfplay`, ML-Agents' semantics): the policy controls the
learning team only, a frozen snapshot plays the other, and the ``ppo.selfplay_*``
options are Table 4.1's. Each game's summary gains the learner's ``elo``.
``ppo.attention=true`` puts an entity self-attention layer
(:mod:`plugins.attention`, SPEC 4.2.3) in front of the actor and of the critic,
splitting observations by the task's ``entity_layout()``.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3 import PPO

from harness.api import Task
from harness.config import ConfigError, Range, option
from harness.hookspecs import hookimpl
from harness.selfplay import SelfPlayConfig, option_of
from plugins.nets import ACTIVATIONS
from plugins.sb3.base import RunCallback, SB3Algorithm

# SB3 warns when batch_size does not divide the rollout (2048 agent-steps over 36 sub-envs
# is 2016): it only means one smaller mini-batch per epoch, so keep the logs readable.
warnings.filterwarnings("ignore", message="You have specified a mini-batch size", category=UserWarning)


@dataclass
class Config:
    learning_rate: float = option(3e-4, "Adam learning rate (Table 5.2: 0.0003; Table 4.3: 0.0002).",
                                  domain="positive")
    buffer_size: int = option(
        2048, "Agent-steps collected per update, summed over all robots and env copies "
              "(ML-Agents buffer_size; Table 5.2: 2048, Table 4.3: 20480). SB3's per-sub-env "
              "n_steps is max(1, buffer_size // num_envs), num_envs = n_envs * robots. At most "
              "2**20 (51x Table 4.3's): the rollout holds every observation of it in memory.",
              domain=Range(1, 2**20))
    batch_size: int = option(128, "Agent-steps per gradient mini-batch (Table 5.2: 128; Table 4.3: 2048); "
                                  "at most buffer_size.", domain=Range(1, 2**20))
    n_epochs: int = option(3, "Passes over the buffer per update (ML-Agents num_epoch default).",
                           domain="at_least_one")
    gamma: float = option(0.95, "Discount factor (Table 5.2: 0.95; Table 4.3: 0.96).",
                          domain="probability")
    gae_lambda: float = option(0.95, "GAE lambda (ML-Agents lambd default).", domain="probability")
    clip_range: float = option(0.2, "PPO clip epsilon (Table 5.2: 0.2; Table 4.3: 0.15).",
                               domain="positive")
    ent_coef: float = option(0.005, "Entropy bonus coefficient (ML-Agents beta default).",
                             domain="non_negative")
    hidden_units: int = option(256, "Units per hidden layer of the actor and of the critic (Tables 4.3, 5.2).",
                               domain="at_least_one")
    num_layers: int = option(2, "Hidden layers of the actor and of the critic (Tables 4.3, 5.2).",
                             domain="non_negative")
    activation: str = option("tanh", "Hidden-layer activation (SB3 uses tanh; ML-Agents uses swish).",
                             choices=tuple(ACTIVATIONS))
    device: str = option("cpu", "Torch device: cpu, cuda or auto.", domain="torch_device")
    deterministic: bool = option(
        True, "Act with each agent's most probable action when evaluating, in matches and renders "
              "(SB3's convention); false: draw actions from the policy, as ML-Agents' inference does "
              "(its deterministic_inference: false), from a generator seeded by the run's seed.")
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
                                      "Query/Key/Value.", domain="at_least_one")
    impl: str = option("sb3", "Implementation: sb3 (Stable-Baselines3, the reference) or lean "
                              "(plugins/lean_ppo.py: the same PPO in plain torch, several times "
                              "faster at batch 128; Discrete actions, no self-play, no cameras).",
                       choices=("sb3", "lean"))

    def __post_init__(self):
        SelfPlayConfig.from_prefixed(self)  # a bad selfplay_* value is a ConfigError before training
        if self.batch_size > self.buffer_size:
            raise ConfigError(f"bad value for ppo.batch_size: {self.batch_size}; expected at most "
                              f"ppo.buffer_size ({self.buffer_size}): a mini-batch is drawn from "
                              "one rollout")


THESIS_KEYS = ("hidden_units", "num_layers", "batch_size", "buffer_size", "learning_rate",
               "gamma", "clip_range")
"""The options the thesis's PPO tables give."""
TABLE_5_2 = {f.name: f.default for f in sorted(
    (f for f in dataclasses.fields(Config) if f.name in THESIS_KEYS),
    key=lambda f: THESIS_KEYS.index(f.name))}
"""The thesis's PPO settings for key-to-door (Table 5.2): the built-in defaults, read from
:class:`Config` (256 units, 2 layers, batch 128, buffer 2048, learning rate 3e-4, gamma
0.95, clip 0.2)."""
TABLE_4_3 = dict(hidden_units=256, num_layers=2, batch_size=2048, buffer_size=20480,
                 learning_rate=2e-4, gamma=0.96, clip_range=0.15)
"""The thesis's PPO settings for volleyball (Table 4.3)."""
THESIS_PRESETS = {"volleyball": ("Table 4.3", TABLE_4_3), "key_to_door": ("Table 5.2", TABLE_5_2)}


class PPOCallback(RunCallback):
    """The runner's callback, plus a per-rollout reward report."""

    def _on_rollout_end(self) -> None:
        # A learning signal even before the first (possibly 4000-step) episode ends.
        rewards = self.model.rollout_buffer.rewards
        self.ctx.report(self.num_timesteps, {"reward_per_agent_step": float(np.mean(rewards))})


class PPOAlgorithm(SB3Algorithm):
    name = "ppo"
    description = "PPO (Stable-Baselines3), one policy shared by all robots."
    Config = Config
    action_kinds = ("discrete", "continuous", "multi_discrete")
    competitive_ok = True
    sb3_class = PPO
    Callback = PPOCallback
    presets = THESIS_PRESETS

    @classmethod
    def supports(cls, task_cls, task_config=None, config=None):
        why = super().supports(task_cls, task_config, config)
        if why is None and config is not None and config.attention and not hasattr(
                task_cls, "entity_layout"):
            why = (f"ppo.attention=true needs a task that splits its observation into entities "
                   f"(entity_layout()), and task {task_cls.name!r} does not; drop the option "
                   f"or pick a task that has one (volleyball)")
        if why is None and config is not None and getattr(config, "impl", "sb3") == "lean":
            from plugins.lean_ppo import refusal

            why = refusal(task_cls, task_config, config)
        return why

    # -- ppo.impl: the implementation that trains, acts, saves and loads -------------------

    def _engine(self):
        """The implementation ``ppo.impl`` picks, made once: SB3's life cycle (``sb3``) or
        plugins/lean_ppo.py (``lean``); the methods below hand their work to it."""
        if self.__dict__.get("_impl") is None:
            self._impl = IMPLEMENTATIONS[getattr(self.config, "impl", "sb3")](self)
        return self._impl

    def _learn(self, ctx) -> None:
        engine = self._engine()
        engine.learn(ctx)
        self.steps_done = engine.steps_done

    def act_batch(self, envs, observations):
        return self._engine().act_batch(envs, observations)

    def save(self, path: str) -> None:
        return self._engine().save(path)

    def load(self, path: str) -> None:
        engine = self._engine()
        engine.load(path)
        self.steps_done = engine.steps_done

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

    def _policy_kwargs(self, task: Task) -> dict[str, Any]:
        layers = [self.config.hidden_units] * self.config.num_layers
        kwargs = dict(net_arch=dict(pi=layers, vf=list(layers)), activation_fn=ACTIVATIONS[self.config.activation])
        if isinstance(task.observation_space(task.possible_agents[0]), spaces.Dict):
            # Camera tasks: the thesis's convolutional front end (SPEC 3.3.4), which scales
            # images itself; actor and critic heads as configured above.
            from plugins.nets import CameraFeatures

            kwargs.update(features_extractor_class=CameraFeatures, normalize_images=False)
        if self.config.attention:
            from plugins.attention import EntityAttention, layout_of

            # One attention layer each for the actor and the critic, as in ML-Agents.
            kwargs.update(features_extractor_class=EntityAttention, share_features_extractor=False,
                          features_extractor_kwargs=dict(layout=layout_of(task),
                                                         units=self.config.attention_units))
        return kwargs


class SB3Engine:
    """``ppo.impl=sb3``: Stable-Baselines3's PPO through :class:`SB3Algorithm`'s life cycle,
    on the algorithm itself (its model, callbacks and checkpoints)."""

    def __init__(self, algo: PPOAlgorithm):
        self.algo = algo

    @property
    def steps_done(self) -> int:
        return self.algo.steps_done

    def learn(self, ctx) -> None:
        SB3Algorithm._learn(self.algo, ctx)

    def act_batch(self, envs, observations):
        return SB3Algorithm.act_batch(self.algo, envs, observations)

    def save(self, path: str) -> None:
        SB3Algorithm.save(self.algo, path)

    def load(self, path: str) -> None:
        SB3Algorithm.load(self.algo, path)


def _lean_engine(algo: PPOAlgorithm):
    """``ppo.impl=lean``: plugins/lean_ppo.py, the same PPO in plain torch (imported only
    when asked for)."""
    from plugins.lean_ppo import LeanPPO

    return LeanPPO(algo.config, algo.make_env, algo.seed)


IMPLEMENTATIONS = {"sb3": SB3Engine, "lean": _lean_engine}
"""``ppo.impl`` -> what makes its implementation of an algorithm: an object with
``steps_done``, ``learn(ctx)``, ``act_batch(envs, observations)``, ``save(path)`` and
``load(path)``. The option's choices are these names (tests/test_lean_ppo.py checks)."""


@hookimpl
def harness_register(registry) -> None:
    registry.add_algorithm(PPOAlgorithm)
