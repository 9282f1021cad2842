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
Timeouts are bootstrapped (``handle_timeout_termination``): a 2000-step
truncation is not a terminal state.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.utils import set_random_seed

from harness.api import Algorithm, RunContext, Task
from harness.config import option
from harness.hookspecs import hookimpl
from plugins.nets import CameraFeatures
from plugins.sb3.vec import RunCallback, SharedPolicyVecEnv


@dataclass
class Config:
    learning_rate: float = option(2.5e-4, "RMSprop learning rate (ChainerRL's Atari DQN: 2.5e-4).")
    buffer_size: int = option(
        50_000, "Replay buffer size in transitions (agent-steps) over all robots and copies; "
                "about 25 kB each at 32x32 images, 393 kB at 128x128.")
    learning_starts: int = option(10_000, "Agent-steps of random actions before the first update.")
    batch_size: int = option(32, "Transitions per gradient mini-batch (thesis: 32).")
    gamma: float = option(0.99, "Discount factor.")
    train_freq: int = option(1, "Vec steps (n_envs x robots transitions each) between updates.")
    gradient_steps: int = option(1, "Gradient steps per update.")
    target_update_interval: int = option(10_000, "Agent-steps between hard target-network updates.")
    exploration_initial_eps: float = option(1.0, "Epsilon during the first episode(s) (thesis: 1).")
    exploration_final_eps: float = option(0.1, "Epsilon afterwards (thesis: 0.1).")
    exploration_episodes: int = option(1, "Episodes every env copy plays at the initial epsilon (thesis: 1).")
    rmsprop_alpha: float = option(0.95, "RMSprop smoothing constant (RMSpropGraves alpha).")
    rmsprop_eps: float = option(0.1, "RMSprop eps, added after the square root (RMSpropGraves' 1e-2 inside it).")
    max_grad_norm: float = option(10.0, "Gradient-norm clip.")
    hidden_units: int = option(256, "Units of each of the 2 fully connected layers (thesis: not given).")
    conv_channels: int = option(64, "Channels of each of the 4 conv layers (thesis: 64).")
    save_replay_buffer: bool = option(False, "Checkpoints include the replay buffer (buffer_size x ~25 kB).")
    device: str = option("cpu", "Torch device: cpu, cuda or auto.")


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


class _RunCallback(RunCallback):
    """The runner's callback; each episode's report also carries the epsilon it ended with."""

    def episode_metrics(self, summary: dict) -> dict:
        return {**summary, "exploration_rate": self.model.exploration_rate}


class DQNAlgorithm(Algorithm):
    name = "dqn"
    description = "DQN (Stable-Baselines3) with the camera network, one Q-network shared by all robots."
    Config = Config
    action_kinds = ("discrete",)
    competitive_ok = False

    def __init__(self, config: Config, make_env, seed: int):
        super().__init__(config, make_env, seed)
        self.model: EpsilonStepDQN | None = None
        self.venv: SharedPolicyVecEnv | None = None
        self._checkpoint: str | None = None
        """Directory of a loaded checkpoint, read when training or acting needs it."""
        self._episode_counts: list[int] | None = None
        self._saved_buffer = False

    # -- training -------------------------------------------------------------------

    def _hyperparameters(self) -> dict[str, Any]:
        c = self.config
        return dict(learning_rate=c.learning_rate, buffer_size=c.buffer_size, learning_starts=c.learning_starts,
                    batch_size=c.batch_size, gamma=c.gamma, train_freq=c.train_freq,
                    gradient_steps=c.gradient_steps, target_update_interval=c.target_update_interval,
                    exploration_initial_eps=c.exploration_initial_eps,
                    exploration_final_eps=c.exploration_final_eps, exploration_episodes=c.exploration_episodes,
                    max_grad_norm=c.max_grad_norm)

    def _policy_kwargs(self) -> dict[str, Any]:
        c = self.config
        return dict(features_extractor_class=CameraFeatures,
                    features_extractor_kwargs=dict(conv_channels=c.conv_channels),
                    net_arch=[c.hidden_units, c.hidden_units], normalize_images=False,  # the net scales
                    optimizer_class=torch.optim.RMSprop,
                    optimizer_kwargs=dict(alpha=c.rmsprop_alpha, eps=c.rmsprop_eps, momentum=0.0, centered=True))

    @staticmethod
    def _check_images(space: spaces.Space) -> None:
        entries = space.spaces.items() if isinstance(space, spaces.Dict) else [("observation", space)]
        for key, s in entries:
            if is_image_space(s) and not is_image_space_channels_first(s):
                raise ValueError(f"dqn: image {key!r} of shape {s.shape} must be channel-first with fewer "
                                 "channels than pixels a side (SB3 would transpose it)")

    def _learn(self, ctx: RunContext) -> None:
        set_random_seed(self.seed)
        venv = SharedPolicyVecEnv(self.make_env, n_envs=getattr(ctx, "n_envs", 4), seed=self.seed)
        venv.action_space.seed(self.seed)  # SB3's random warm-up actions
        self._check_images(venv.observation_space)
        if self._episode_counts is not None and len(self._episode_counts) == venv.n_copies:
            venv.episode_counts = list(self._episode_counts)  # resume: no episode seed twice, epsilon phase kept
        tensorboard_log = os.path.join(ctx.run_dir, "tensorboard")
        if self._checkpoint is not None:
            self.model = EpsilonStepDQN.load(os.path.join(self._checkpoint, "model.zip"), env=venv,
                                             device=self.config.device, tensorboard_log=tensorboard_log,
                                             **self._hyperparameters())
            self.model.num_timesteps = self.steps_done
            self._load_replay_buffer(ctx)
            self._checkpoint = None
        elif self.model is not None:  # learn() again on the same object
            self.model.set_env(venv)
        else:
            policy = "MultiInputPolicy" if isinstance(venv.observation_space, spaces.Dict) else "MlpPolicy"
            self.model = EpsilonStepDQN(policy, venv, policy_kwargs=self._policy_kwargs(),
                                        replay_buffer_kwargs=dict(handle_timeout_termination=True),
                                        optimize_memory_usage=False, tensorboard_log=tensorboard_log,
                                        device=self.config.device, verbose=0, **self._hyperparameters())
        if self.venv is not None:
            self.venv.close()
        self.venv = venv
        callback = _RunCallback(self, ctx)
        remaining = ctx.total_steps - self.steps_done
        if remaining > 0:
            # log_interval counts finished sub-env episodes: one log line per round of copies
            self.model.learn(total_timesteps=remaining, callback=callback, log_interval=venv.num_envs,
                             reset_num_timesteps=False, tb_log_name="dqn", progress_bar=False)
        self.steps_done = self.model.num_timesteps
        if callback.stopped:
            ctx.log(f"dqn: stopped at {self.steps_done} agent-steps; saving a checkpoint")
            self.save(os.path.join(ctx.run_dir, "checkpoints", "latest"))

    def _load_replay_buffer(self, ctx: RunContext) -> None:
        path = os.path.join(self._checkpoint, "replay_buffer.pkl")
        if not (self._saved_buffer and os.path.exists(path)):
            ctx.log("dqn: the checkpoint has no replay buffer; it fills again from here")
            return
        buffer = self.model.replay_buffer
        self.model.load_replay_buffer(path)
        if self.model.replay_buffer.n_envs != buffer.n_envs:  # run.n_envs changed: shapes differ
            ctx.log("dqn: the saved replay buffer has another number of sub-envs; starting an empty one")
            self.model.replay_buffer = buffer

    # -- acting ------------------------------------------------------------------------

    def act(self, env: Task, observations: dict[str, Any]) -> dict[str, Any]:
        if self.model is None:
            if self._checkpoint is None:
                raise RuntimeError("dqn: act() before learn() or load()")
            self.model = EpsilonStepDQN.load(os.path.join(self._checkpoint, "model.zip"), device=self.config.device)
        agents = [a for a in env.agents if a in observations]
        if not agents:
            return {}
        space = self.model.observation_space
        if isinstance(space, spaces.Dict):
            batch = {k: np.stack([np.asarray(observations[a][k], dtype=s.dtype) for a in agents])
                     for k, s in space.spaces.items()}
        else:
            batch = np.stack([np.asarray(observations[a], dtype=np.float32) for a in agents])
        actions, _ = self.model.predict(batch, deterministic=True)
        return {a: int(u) for a, u in zip(agents, actions)}

    # -- checkpoints -------------------------------------------------------------------

    def save(self, path: str) -> None:
        if self.model is None:
            raise RuntimeError("dqn: nothing to save before learn() or load()")
        os.makedirs(path, exist_ok=True)
        tmp = os.path.join(path, "model.tmp.zip")  # a Ctrl-C mid-write keeps the old model
        self.model.save(tmp)
        os.replace(tmp, os.path.join(path, "model.zip"))
        with_buffer = self.config.save_replay_buffer and self.model.replay_buffer is not None
        if with_buffer:
            tmp = os.path.join(path, "replay_buffer.tmp.pkl")
            self.model.save_replay_buffer(tmp)
            os.replace(tmp, os.path.join(path, "replay_buffer.pkl"))
        elif os.path.exists(os.path.join(path, "replay_buffer.pkl")):
            os.remove(os.path.join(path, "replay_buffer.pkl"))  # stale: from an older step
        counts = self.venv.episode_counts if self.venv is not None else self._episode_counts
        state = {"algorithm": self.name, "steps_done": int(self.steps_done), "episode_counts": counts,
                 "replay_buffer": bool(with_buffer)}
        tmp = os.path.join(path, "state.tmp.json")
        with open(tmp, "w") as f:
            json.dump(state, f)
        os.replace(tmp, os.path.join(path, "state.json"))

    def load(self, path: str) -> None:
        with open(os.path.join(path, "state.json")) as f:
            state = json.load(f)
        if not os.path.exists(os.path.join(path, "model.zip")):
            raise FileNotFoundError(f"dqn checkpoint {path!r} has state.json but no model.zip")
        self.steps_done = int(state["steps_done"])
        self._episode_counts = state.get("episode_counts")
        self._saved_buffer = bool(state.get("replay_buffer"))
        self._checkpoint = path
        self.model = None  # read lazily: learn() needs the env to build the replay buffer


@hookimpl
def harness_register(registry) -> None:
    registry.add_algorithm(DQNAlgorithm)
