"""Algorithm plugin ``dqn``: Stable-Baselines3 DQN with the camera network, one Q-network for all robots.

Every robot of every environment copy is one sub-env of a
:class:`plugins.sb3.vec.SharedPolicyVecEnv` (Dict observations: a dict of arrays
stacked per key, images kept ``uint8``), so every vec step adds
``n_envs * robots`` transitions to one replay buffer and one Q-network learns
from all of them. The Q-network is :class:`plugins.nets.CameraFeatures` (4 conv
layers, 4×4, stride 2, 64 channels, tanh; concatenated with the sensors) under
SB3's ``net_arch=[hidden_units] * 2`` ReLU head: SPEC 3.3.4's network, the same
as DNE's. On a Box observation (key_to_door) the features are the raw vector
and the network is an MLP.

Thesis (3.3.5): mini-batch 32; ε-greedy with ε = 1 during the first episode,
then ε = 0.1; optimiser RMSpropGraves. Choices where it says nothing:

- ε is drawn per robot (SB3's ``DQN.predict`` draws one coin for the whole
  batch, which would make all 144 robots of 4 copies explore at once), and it
  drops from 1 to 0.1 as soon as every env copy has finished
  ``exploration_episodes`` episodes (one by default), however long they were —
  not SB3's linear schedule over a fraction of the budget.
- RMSpropGraves (Graves 2013, as in Chainer/ChainerRL) is torch's RMSprop with
  ``centered=True``; ChainerRL's Atari DQN uses lr 2.5e-4, alpha 0.95,
  momentum 0, eps 1e-2 inside the square root. Torch adds eps after the square
  root, so the default here is eps = 0.1 = sqrt(1e-2), equal where the gradient
  variance is small.
- Gamma 0.99, Huber loss, gradient-norm clip 10 and a hard target update
  (SB3/ChainerRL defaults). Counts: ``buffer_size``, ``learning_starts`` and
  ``target_update_interval`` are in agent-steps (transitions), ``train_freq``
  in vec steps (``n_envs * robots`` transitions each).

Memory: SB3's Dict replay buffer keeps observation and next observation
(``optimize_memory_usage`` is unsupported for Dict spaces), about
2 × (12·H·W + 40) bytes per transition: 24.7 kB at 32×32 (the default
50,000 transitions: 1.2 GB), 393 kB at the thesis's 128×128 (50,000: 19.7 GB).
So by default (``dqn.compact_buffer``) the camera frames go into
:class:`plugins.sb3.replay.CompactFrameReplayBuffer` instead: each frame once, one
byte a pixel, about H·W + 150 bytes a transition (1.2 kB at 32×32, 16.5 kB at
128×128: 100,000 transitions in 1.65 GB), with the same samples.
Timeouts are bootstrapped (``handle_timeout_termination``): a 2000-step
truncation is not a terminal state.

Checkpoints hold the replay buffer by default (``dqn.save_replay_buffer``), gzipped
(``replay_buffer.pkl.gz``, level 1): the camera frames are mostly floor, so the default
50,000 transitions on collective_transport at 32×32 take about 4 MB instead of 76 MB (measured
2026-12-24, 0.6 s to compress, on the checkpoint of ``harness run --task collective_transport
--algo dqn --steps 60000 --set task.ray_casts=compiled --set run.checkpoint_every=55000``,
its buffer full), small enough for an unfinished run's archive. A resumed run
then samples from the buffer it had, not from an empty one refilled from the checkpoint on.
A checkpoint of an older version (plain ``replay_buffer.pkl``) still loads. A finished run's
archive leaves the buffer of its ``final/`` out (``training_only``): acting never reads it.
"""

from __future__ import annotations

import gzip
import os
import pickle
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.save_util import load_from_pkl

from harness.api import RunContext, Task
from harness.config import ConfigError, Range, option
from harness.hookspecs import hookimpl
from plugins.nets import CameraFeatures
from plugins.sb3.base import RunCallback, SB3Algorithm
from plugins.sb3.replay import CompactFrameReplayBuffer, image_keys
from plugins.sb3.vec import SharedPolicyVecEnv


@dataclass
class Config:
    learning_rate: float = option(2.5e-4, "RMSprop learning rate (ChainerRL's Atari DQN: 2.5e-4).",
                                  domain="positive")
    buffer_size: int = option(
        50_000, "Replay buffer size in transitions (agent-steps) over all robots and copies; "
                "about 25 kB each at 32x32 images, 393 kB at 128x128 (less with compact_buffer); "
                "at most 10**6, SB3's and ChainerRL's Atari default.", domain=Range(1, 10**6))
    learning_starts: int = option(10_000, "Agent-steps of random actions before the first update.",
                                  domain="non_negative")
    batch_size: int = option(32, "Transitions per gradient mini-batch (thesis: 32); at most "
                                 "buffer_size.", domain=Range(1, 10**6))
    gamma: float = option(0.99, "Discount factor.", domain="probability")
    train_freq: int = option(1, "Vec steps (n_envs x robots transitions each) between updates.",
                             domain="at_least_one")
    gradient_steps: int = option(1, "Gradient steps per update.", domain="at_least_one")
    target_update_interval: int = option(10_000, "Agent-steps between hard target-network updates.",
                                         domain="at_least_one")
    exploration_initial_eps: float = option(1.0, "Epsilon during the first episode(s) (thesis: 1).",
                                            domain="probability")
    exploration_final_eps: float = option(0.1, "Epsilon afterwards (thesis: 0.1).",
                                          domain="probability")
    exploration_episodes: int = option(1, "Episodes every env copy plays at the initial epsilon (thesis: 1).",
                                       domain="non_negative")
    rmsprop_alpha: float = option(0.95, "RMSprop smoothing constant (RMSpropGraves alpha).",
                                  domain="probability")
    rmsprop_eps: float = option(0.1, "RMSprop eps, added after the square root (RMSpropGraves' 1e-2 inside it).",
                                domain="positive")
    max_grad_norm: float = option(10.0, "Gradient-norm clip.", domain="positive")
    hidden_units: int = option(256, "Units of each of the 2 fully connected layers (thesis: not given).",
                               domain="at_least_one")
    conv_channels: int = option(64, "Channels of each of the 4 conv layers (thesis: 64).",
                                domain="at_least_one")
    save_replay_buffer: bool = option(
        True, "Checkpoints include the replay buffer, gzipped (collective_transport at 32x32: "
              "about 4 MB for 50,000 transitions); false: a resumed run refills it from empty.")
    device: str = option("cpu", "Torch device: cpu, cuda or auto.", domain="torch_device")
    compact_buffer: bool = option(
        True, "On a task that stacks camera frames (frame_stack: collective_transport), the "
              "replay buffer stores each frame once at one byte a pixel "
              "(plugins/sb3/replay.py: 16 kB a transition at 128x128x4 frames instead of 393 kB; "
              "the same samples bit for bit); false: SB3's DictReplayBuffer.")

    def __post_init__(self):
        if self.batch_size > self.buffer_size:
            raise ConfigError(f"bad value for dqn.batch_size: {self.batch_size}; expected at most "
                              f"dqn.buffer_size ({self.buffer_size}): a mini-batch is drawn from "
                              "the replay buffer")


REPLAY_FILE = "replay_buffer.pkl.gz"
OLD_REPLAY_FILE = "replay_buffer.pkl"
"""What checkpoints before the gzipped buffer wrote (SB3's ``save_replay_buffer``); still read."""


class EpsilonStepDQN(DQN):
    """SB3 DQN with the thesis's exploration: ε per robot, initial ε until the first episodes end."""

    def __init__(self, *args, exploration_episodes: int = 1, **kwargs):
        super().__init__(*args, **kwargs)
        self.exploration_episodes = exploration_episodes
        self.exploration_rate = self.exploration_initial_eps  # SB3 starts at 0 until its first _on_step

    def _on_step(self) -> None:
        super()._on_step()  # target-network updates
        # SharedPolicyVecEnv counts episodes started per copy (the running one included).
        finished = min(self.env.episode_counts) - 1
        exploring = finished < self.exploration_episodes
        self.exploration_rate = self.exploration_initial_eps if exploring else self.exploration_final_eps
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        actions, state = self.policy.predict(observation, state, episode_start, deterministic=True)
        if not deterministic and self.exploration_rate > 0:
            shape = np.shape(actions)
            flat = np.array(actions).reshape(-1)
            explore = np.random.rand(flat.size) < self.exploration_rate
            flat[explore] = np.random.randint(self.action_space.n, size=int(explore.sum()))
            actions = flat.reshape(shape)
        return actions, state


def _check_images(space: spaces.Space) -> None:
    entries = space.spaces.items() if isinstance(space, spaces.Dict) else [("observation", space)]
    for key, s in entries:
        if is_image_space(s) and not is_image_space_channels_first(s):
            raise ValueError(f"dqn: image {key!r} of shape {s.shape} must be channel-first with fewer "
                             "channels than pixels a side (SB3 would transpose it)")


class DQNCallback(RunCallback):
    """The runner's callback; each episode's report also carries the epsilon it ended with."""

    def episode_metrics(self, summary: dict) -> dict:
        return {**summary, "exploration_rate": self.model.exploration_rate}


class DQNAlgorithm(SB3Algorithm):
    name = "dqn"
    description = "DQN (Stable-Baselines3) with the camera network, one Q-network shared by all robots."
    Config = Config
    action_kinds = ("discrete",)
    competitive_ok = False
    sb3_class = EpsilonStepDQN
    Callback = DQNCallback
    training_only = {
        **SB3Algorithm.training_only,
        f"final/{REPLAY_FILE}": "the replay buffer: training samples from it, acting does not",
        f"final/{OLD_REPLAY_FILE}": "the replay buffer (an older version's plain pickle)"}

    def _hyperparameters(self, num_envs: int) -> dict[str, Any]:
        c = self.config
        return dict(learning_rate=c.learning_rate, buffer_size=c.buffer_size, learning_starts=c.learning_starts,
                    batch_size=c.batch_size, gamma=c.gamma, train_freq=c.train_freq,
                    gradient_steps=c.gradient_steps, target_update_interval=c.target_update_interval,
                    exploration_initial_eps=c.exploration_initial_eps,
                    exploration_final_eps=c.exploration_final_eps, exploration_episodes=c.exploration_episodes,
                    max_grad_norm=c.max_grad_norm)

    def _policy_kwargs(self, task: Task) -> dict[str, Any]:
        c = self.config
        return dict(features_extractor_class=CameraFeatures,
                    features_extractor_kwargs=dict(conv_channels=c.conv_channels),
                    net_arch=[c.hidden_units, c.hidden_units], normalize_images=False,  # the net scales
                    optimizer_class=torch.optim.RMSprop,
                    optimizer_kwargs=dict(alpha=c.rmsprop_alpha, eps=c.rmsprop_eps, momentum=0.0, centered=True))

    def _model_kwargs(self) -> dict[str, Any]:
        # Timeouts are bootstrapped; Dict spaces cannot share observation and next observation.
        kwargs = dict(replay_buffer_kwargs=dict(handle_timeout_termination=True), optimize_memory_usage=False)
        if getattr(self, "_compact", False):  # camera frames: each stored once (plugins/sb3/replay.py)
            kwargs["replay_buffer_class"] = CompactFrameReplayBuffer
        return kwargs

    def _make_venv(self, task: Task, ctx: RunContext) -> SharedPolicyVecEnv:
        venv = super()._make_venv(task, ctx)
        venv.action_space.seed(self.seed)  # SB3's random warm-up actions
        _check_images(venv.observation_space)
        # Only a task that says it stacks frames the way the buffer rebuilds them (frame_stack).
        self._compact = (self.config.compact_buffer and getattr(type(task), "frame_stack", None) is not None
                         and bool(image_keys(venv.observation_space)))
        return venv

    def _learn_kwargs(self, venv: SharedPolicyVecEnv) -> dict[str, Any]:
        # log_interval counts finished sub-env episodes: one log line per round of copies
        return dict(log_interval=venv.num_envs)

    # -- the replay buffer in checkpoints ---------------------------------------------

    def _save_extra(self, path: str) -> dict[str, Any]:
        target = os.path.join(path, REPLAY_FILE)
        buffer = self.model.replay_buffer
        # An empty buffer (a model loaded without one) is not worth its zeros on disk.
        with_buffer = (self.config.save_replay_buffer and buffer is not None
                       and (buffer.full or buffer.pos > 0))
        if with_buffer:
            tmp = os.path.join(path, "replay_buffer.tmp.pkl.gz")
            with open(tmp, "wb") as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw,
                                                      compresslevel=1, mtime=0) as out:
                pickle.dump(buffer, out, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, target)
        for stale in ((OLD_REPLAY_FILE,) if with_buffer else (REPLAY_FILE, OLD_REPLAY_FILE)):
            if os.path.exists(os.path.join(path, stale)):
                os.remove(os.path.join(path, stale))  # from an older step or version
        return {"replay_buffer": bool(with_buffer)}

    def _on_load(self, path: str, state: dict) -> None:
        # Read now, so a damaged buffer fails the load (and the runner falls back), and so a
        # checkpoint saved again before any training keeps it.
        self._loaded_buffer = None
        name = next((n for n in (REPLAY_FILE, OLD_REPLAY_FILE)
                     if os.path.exists(os.path.join(path, n))), None)
        if state.get("replay_buffer") and name is not None:
            if name == REPLAY_FILE:
                with gzip.open(os.path.join(path, name), "rb") as f:
                    self._loaded_buffer = pickle.load(f)
            else:
                self._loaded_buffer = load_from_pkl(os.path.join(path, name))
            if not isinstance(self._loaded_buffer, ReplayBuffer):
                raise TypeError(f"{name} holds a {type(self._loaded_buffer).__name__}, "
                                "not a replay buffer")
            self.model.replay_buffer = self._loaded_buffer

    def _on_resume(self, ctx: RunContext, path: str, state: dict) -> None:
        buffer, self._loaded_buffer = getattr(self, "_loaded_buffer", None), None
        if buffer is None:
            ctx.log("dqn: the checkpoint has no replay buffer; it fills again from here")
            return
        if buffer.n_envs != self.model.replay_buffer.n_envs:  # run.n_envs changed: shapes differ
            ctx.log("dqn: the saved replay buffer has another number of sub-envs; starting an empty one")
            return
        buffer.device = self.model.device
        self.model.replay_buffer = buffer


@hookimpl
def harness_register(registry) -> None:
    registry.add_algorithm(DQNAlgorithm)
