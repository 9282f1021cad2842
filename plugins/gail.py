"""GAIL as a reward signal for Stable-Baselines3's PPO, after Unity ML-Agents' GAIL provider.

The ``imitation`` package cannot be installed next to current stable-baselines3
and gymnasium, so this is a port of what ML-Agents (the thesis's framework) does:

- a **discriminator** D(s[, a]) → (0, 1), "the probability that this pair is the
  expert's", an MLP (``hidden_units`` × ``num_layers``, swish as in ML-Agents), with
  the task's entity attention layer in front when ``attention`` is on (SPEC Fig. 4.12);
- trained after every rollout, ``n_epochs`` passes over the rollout in mini-batches
  of PPO's ``batch_size``, each against an expert batch of the same size drawn from
  the demonstrations: loss −[log D(expert) + log(1 − D(policy))] plus a gradient
  penalty (weight 10) on points interpolated between the two batches;
- its **reward** −log(1 − D(s, a)·(1 − 1e-7)) × ``strength``, computed with the
  discriminator as it was when the rollout was collected, before it is trained on it;
- its **own discount** ``gamma`` with its **own value estimate** (ML-Agents keeps a
  value head per reward signal): a critic of the GAIL reward alone gives GAE
  advantages with GAIL's gamma, which are added to the environment reward's
  advantages (PPO's own critic and gamma); PPO's value loss stays on the
  environment return. The GAIL critic is fitted to its λ-returns after each rollout.

All of this happens in :class:`GAILRolloutBuffer.compute_returns_and_advantage`,
which SB3 calls at the end of ``collect_rollouts``, i.e. inside the rollout and
before the advantages are used. Truncated episodes: SB3 adds γ·V(final state) to
the environment reward; the GAIL critic's bootstrap at a truncation is not added
(the GAIL reward is dense, so the difference is one step's discounted value).

Metrics per rollout (:meth:`GAILReward.stats`): ``gail_reward`` (mean, before
``strength``), ``gail_expert_accuracy`` and ``gail_policy_accuracy`` (share of
each batch the discriminator classifies right), ``gail_loss``,
``gail_value_loss``, and ``env_reward`` (mean environment reward per agent-step in
the rollout buffer, which holds SB3's γ·V(final state) at truncations too).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from torch import nn

EPSILON = 1e-7
"""ML-Agents' epsilon in the reward −log(1 − D·(1 − ε))."""
GRADIENT_PENALTY_WEIGHT = 10.0


@dataclass
class GAILSettings:
    strength: float = 1.0
    gamma: float = 0.99
    learning_rate: float = 3e-4
    use_actions: bool = False
    hidden_units: int = 128
    num_layers: int = 2
    batch_size: int = 128
    n_epochs: int = 3
    gae_lambda: float = 0.95
    attention: bool = False
    attention_units: int = 64


def action_width(space: spaces.Space) -> int:
    """Width of the discriminator's action input: one-hot per discrete dimension."""
    if isinstance(space, spaces.Discrete):
        return int(space.n)
    if isinstance(space, spaces.MultiDiscrete):
        return int(np.sum(space.nvec))
    if isinstance(space, spaces.Box):
        return int(np.prod(space.shape))
    raise TypeError(f"GAIL cannot take actions of a {type(space).__name__} space")


def encode_actions(actions: torch.Tensor, space: spaces.Space) -> torch.Tensor:
    """Actions as the discriminator sees them: one-hot per discrete dimension, else as is."""
    if isinstance(space, spaces.Discrete):
        return nn.functional.one_hot(actions.long().reshape(-1), int(space.n)).float()
    if isinstance(space, spaces.MultiDiscrete):
        a = actions.long().reshape(actions.shape[0], -1)
        return torch.cat([nn.functional.one_hot(a[:, i], int(n)).float()
                          for i, n in enumerate(space.nvec)], dim=1)
    return actions.float().reshape(actions.shape[0], -1)


def _mlp(width_in: int, units: int, layers: int, out: int) -> nn.Sequential:
    parts: list[nn.Module] = []
    for _ in range(layers):
        parts += [nn.Linear(width_in, units), nn.SiLU()]
        width_in = units
    parts.append(nn.Linear(width_in, out))
    return nn.Sequential(*parts)


class Discriminator(nn.Module):
    """D(s[, a]) as a logit; ``front`` (an entity attention layer) encodes s when given."""

    def __init__(self, obs_dim: int, act_dim: int, units: int, layers: int,
                 front: nn.Module | None = None):
        super().__init__()
        self.front = front
        width = (front.features_dim if front is not None else obs_dim) + act_dim
        self.body = _mlp(width, units, layers, 1)

    def forward(self, obs: torch.Tensor, act: torch.Tensor | None) -> torch.Tensor:
        x = self.front(obs) if self.front is not None else obs
        if act is not None:
            x = torch.cat([x, act], dim=1)
        return self.body(x).squeeze(-1)


class GAILReward:
    """The GAIL reward signal: discriminator, its critic, expert data, and the update."""

    def __init__(self, settings: GAILSettings, observation_space: spaces.Box,
                 action_space: spaces.Space, expert_obs: np.ndarray, expert_actions: np.ndarray,
                 *, seed: int, layout: Any = None, device: str = "cpu"):
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(f"GAIL here takes flat vector observations, not {observation_space}")
        if len(expert_obs) == 0:
            raise ValueError("GAIL needs at least one expert transition")
        self.settings, self.action_space, self.device = settings, action_space, torch.device(device)
        obs_dim = int(observation_space.shape[0])
        act_dim = action_width(action_space) if settings.use_actions else 0
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)

        def front():
            if not settings.attention:
                return None
            from plugins.attention import EntityAttention

            return EntityAttention(observation_space, layout, units=settings.attention_units)

        self.discriminator = Discriminator(obs_dim, act_dim, settings.hidden_units,
                                           settings.num_layers, front()).to(self.device)
        critic_front = front()
        critic_in = critic_front.features_dim if critic_front is not None else obs_dim
        self.critic = nn.Sequential(*(m for m in (critic_front,) if m is not None),
                                    _mlp(critic_in, settings.hidden_units, settings.num_layers, 1)
                                    ).to(self.device)
        self.d_optimizer = torch.optim.Adam(self.discriminator.parameters(), lr=settings.learning_rate)
        self.v_optimizer = torch.optim.Adam(self.critic.parameters(), lr=settings.learning_rate)
        self.expert_obs = torch.as_tensor(np.asarray(expert_obs, dtype=np.float32), device=self.device)
        self.expert_act = (encode_actions(torch.as_tensor(np.asarray(expert_actions)), action_space)
                           .to(self.device) if settings.use_actions else None)
        self._stats: dict[str, float] = {}

    # -- the reward ----------------------------------------------------------------------

    def _act(self, actions: np.ndarray | torch.Tensor) -> torch.Tensor | None:
        if not self.settings.use_actions:
            return None
        return encode_actions(torch.as_tensor(np.asarray(actions)), self.action_space).to(self.device)

    @torch.no_grad()
    def reward(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """−log(1 − D·(1 − ε)) per row (before ``strength``)."""
        d = torch.sigmoid(self.discriminator(torch.as_tensor(obs, dtype=torch.float32,
                                                             device=self.device), self._act(actions)))
        return (-torch.log(1.0 - d * (1.0 - EPSILON))).cpu().numpy()

    @torch.no_grad()
    def value(self, obs: np.ndarray) -> np.ndarray:
        return self.critic(torch.as_tensor(obs, dtype=torch.float32, device=self.device)).squeeze(-1).cpu().numpy()

    # -- the update -----------------------------------------------------------------------

    def _penalty(self, expert_obs, expert_act, policy_obs, policy_act) -> torch.Tensor:
        """ML-Agents' gradient penalty: (‖∇D‖ − 1)² at points between expert and policy."""
        alpha = torch.rand(policy_obs.shape[0], 1, device=self.device)
        obs = (alpha * expert_obs + (1 - alpha) * policy_obs).requires_grad_(True)
        inputs = [obs]
        act = None
        if policy_act is not None:
            act = (alpha * expert_act + (1 - alpha) * policy_act).requires_grad_(True)
            inputs.append(act)
        estimate = torch.sigmoid(self.discriminator(obs, act)).sum()
        grads = torch.autograd.grad(estimate, inputs, create_graph=True)
        norm = torch.sqrt(sum((g ** 2).sum(dim=1) for g in grads) + EPSILON)
        return torch.mean((norm - 1.0) ** 2)

    def update(self, obs: np.ndarray, actions: np.ndarray, returns: np.ndarray) -> None:
        """Train the discriminator on the rollout (policy) against expert batches of the
        same size, and the GAIL critic on the GAIL λ-returns ``returns``."""
        s = self.settings
        obs_t = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        act_t = self._act(actions)
        ret_t = torch.as_tensor(returns, dtype=torch.float32, device=self.device)
        n = obs_t.shape[0]
        batch = max(1, min(s.batch_size, n))
        losses, v_losses, exp_acc, pol_acc = [], [], [], []
        for _ in range(s.n_epochs):
            order = torch.as_tensor(self.rng.permutation(n), device=self.device)
            for start in range(0, n, batch):
                idx = order[start:start + batch]
                e_idx = torch.as_tensor(self.rng.integers(0, len(self.expert_obs), len(idx)),
                                        device=self.device)
                p_obs, e_obs = obs_t[idx], self.expert_obs[e_idx]
                p_act = act_t[idx] if act_t is not None else None
                e_act = self.expert_act[e_idx] if self.expert_act is not None else None
                p_logit, e_logit = self.discriminator(p_obs, p_act), self.discriminator(e_obs, e_act)
                # −[log D(expert) + log(1 − D(policy))], in the stable logit form
                loss = (nn.functional.binary_cross_entropy_with_logits(e_logit, torch.ones_like(e_logit))
                        + nn.functional.binary_cross_entropy_with_logits(p_logit, torch.zeros_like(p_logit)))
                loss = loss + GRADIENT_PENALTY_WEIGHT * self._penalty(e_obs, e_act, p_obs, p_act)
                self.d_optimizer.zero_grad()
                loss.backward()
                self.d_optimizer.step()
                v_loss = nn.functional.mse_loss(self.critic(p_obs).squeeze(-1), ret_t[idx])
                self.v_optimizer.zero_grad()
                v_loss.backward()
                self.v_optimizer.step()
                losses.append(loss.item())
                v_losses.append(v_loss.item())
                exp_acc.append(float((e_logit > 0).float().mean()))
                pol_acc.append(float((p_logit < 0).float().mean()))
        self._stats.update(gail_loss=float(np.mean(losses)), gail_value_loss=float(np.mean(v_losses)),
                           gail_expert_accuracy=float(np.mean(exp_acc)),
                           gail_policy_accuracy=float(np.mean(pol_acc)))

    def stats(self) -> dict[str, float]:
        return dict(self._stats)

    # -- checkpoints ----------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return {"discriminator": self.discriminator.state_dict(), "critic": self.critic.state_dict(),
                "d_optimizer": self.d_optimizer.state_dict(), "v_optimizer": self.v_optimizer.state_dict(),
                "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.discriminator.load_state_dict(state["discriminator"])
        self.critic.load_state_dict(state["critic"])
        self.d_optimizer.load_state_dict(state["d_optimizer"])
        self.v_optimizer.load_state_dict(state["v_optimizer"])
        self.rng.bit_generator.state = state["rng"]


def gae(rewards: np.ndarray, values: np.ndarray, last_values: np.ndarray, episode_starts: np.ndarray,
        last_dones: np.ndarray, gamma: float, lam: float) -> np.ndarray:
    """GAE(λ) advantages over a (steps, envs) rollout, as SB3's buffer computes them."""
    advantages = np.zeros_like(rewards)
    last = np.zeros(rewards.shape[1], dtype=np.float32)
    for step in reversed(range(rewards.shape[0])):
        if step == rewards.shape[0] - 1:
            non_terminal, next_values = 1.0 - last_dones.astype(np.float32), last_values
        else:
            non_terminal, next_values = 1.0 - episode_starts[step + 1], values[step + 1]
        delta = rewards[step] + gamma * next_values * non_terminal - values[step]
        last = delta + gamma * lam * non_terminal * last
        advantages[step] = last
    return advantages


class GAILRolloutBuffer(RolloutBuffer):
    """SB3's rollout buffer with the GAIL reward signal added before advantages are used.

    ``gail`` (a :class:`GAILReward`) and ``last_obs`` (a callable giving the observations
    after the rollout's last step, SB3's ``model._last_obs``) are attached after the
    model is built; until then it is SB3's buffer. ``on_stats`` receives the metrics.
    """

    gail: GAILReward | None = None
    last_obs: Callable[[], np.ndarray] | None = None
    on_stats: Callable[[dict], None] | None = None

    def compute_returns_and_advantage(self, last_values: torch.Tensor, dones: np.ndarray) -> None:
        super().compute_returns_and_advantage(last_values, dones)  # the environment reward's
        if self.gail is None:
            return
        steps, envs = self.rewards.shape
        obs = self.observations.reshape(steps * envs, -1)
        actions = self.actions.reshape(steps * envs, -1)
        s = self.gail.settings
        raw = self.gail.reward(obs, actions).reshape(steps, envs)
        values = self.gail.value(obs).reshape(steps, envs)
        last = self.gail.value(np.asarray(self.last_obs(), dtype=np.float32).reshape(envs, -1))
        advantages = gae(s.strength * raw, values, last, self.episode_starts, dones, s.gamma,
                         s.gae_lambda)
        env_reward = float(self.rewards.mean())
        self.advantages = self.advantages + advantages
        self.gail.update(obs, actions, (advantages + values).reshape(-1))
        if self.on_stats is not None:
            self.on_stats({**self.gail.stats(), "gail_reward": float(raw.mean()),
                           "env_reward": env_reward})
