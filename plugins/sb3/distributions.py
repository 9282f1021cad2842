"""Lean Discrete and MultiDiscrete action distributions for SB3 policies.

SB3's ``MultiCategoricalDistribution`` builds one ``torch.distributions.Categorical``
per action branch on every call, with argument validation: for a batch of four
agents that costs more than the network (≈9 s of a 53 s volleyball self-play run).
:class:`FastMultiCategorical` is the same distribution — independent categoricals,
one per branch, over the same logits from the same ``action_net`` — held as one
padded ``(batch, branches, max_choices)`` tensor of log-probabilities, so sampling,
``log_prob`` and ``entropy`` are a few tensor operations.

:func:`use_fast_distribution` swaps it into a built or loaded policy (the network and
its weights are untouched; SB3 rebuilds its own distribution when it loads a model,
so the swap is made again after every load).

:class:`FastCategorical` does the same for a Discrete action space (key_to_door's 7
actions): SB3 builds a validated ``torch.distributions.Categorical`` on every rollout
step and every mini-batch, and at Table 5.2's batch of 128 that is a visible share of
an update. It computes exactly what ``Categorical(logits=...)`` computes — the same
normalised logits, the same softmax, the same ``multinomial`` draw, ``gather`` and
entropy — so a run gives the same numbers, bit for bit, with it or without it.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from stable_baselines3.common.distributions import CategoricalDistribution, MultiCategoricalDistribution


class FastMultiCategorical(MultiCategoricalDistribution):
    """Independent categoricals over ``action_dims`` branches, in one padded tensor."""

    def __init__(self, action_dims: list[int]):
        super().__init__(action_dims)
        dims = torch.as_tensor(list(action_dims))
        # Choices beyond a branch's own count get probability 0.
        self._pad = torch.arange(int(dims.max()))[None, :] >= dims[:, None]   # (branches, max)
        self.log_p: torch.Tensor | None = None

    def proba_distribution(self, action_logits: torch.Tensor) -> FastMultiCategorical:
        padded = torch.full((*action_logits.shape[:-1], len(self.action_dims), self._pad.shape[1]),
                            -torch.inf, dtype=action_logits.dtype, device=action_logits.device)
        pad = self._pad.to(action_logits.device)
        padded[..., ~pad] = action_logits
        self.log_p = torch.log_softmax(padded, dim=-1)
        return self

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        picked = self.log_p.gather(-1, actions.long().unsqueeze(-1)).squeeze(-1)
        return picked.sum(dim=-1)

    def entropy(self) -> torch.Tensor:
        # Padding has p = 0 and log p = -inf; 0 there (not 0 * -inf) keeps gradients finite.
        p = self.log_p.exp()
        log_p = torch.where(p > 0, self.log_p, torch.zeros_like(self.log_p))
        return -(p * log_p).sum(dim=(-1, -2))

    def sample(self) -> torch.Tensor:
        flat = self.log_p.exp().reshape(-1, self.log_p.shape[-1])
        return torch.multinomial(flat, 1).reshape(self.log_p.shape[:-1])

    def mode(self) -> torch.Tensor:
        return self.log_p.argmax(dim=-1)


class FastCategorical(CategoricalDistribution):
    """``torch.distributions.Categorical(logits=...)``'s arithmetic, without the object."""

    def __init__(self, action_dim: int):
        super().__init__(action_dim)
        self.logits: torch.Tensor | None = None
        self._probs: torch.Tensor | None = None

    def proba_distribution(self, action_logits: torch.Tensor) -> FastCategorical:
        self.logits = action_logits - action_logits.logsumexp(dim=-1, keepdim=True)
        self._probs = None
        return self

    @property
    def probs(self) -> torch.Tensor:
        if self._probs is None:
            self._probs = F.softmax(self.logits, dim=-1)
        return self._probs

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        value = actions.long().unsqueeze(-1)
        value, log_pmf = torch.broadcast_tensors(value, self.logits)
        return log_pmf.gather(-1, value[..., :1]).squeeze(-1)

    def entropy(self) -> torch.Tensor:
        logits = torch.clamp(self.logits, min=torch.finfo(self.logits.dtype).min)
        return -(logits * self.probs).sum(-1)

    def sample(self) -> torch.Tensor:
        probs_2d = self.probs.reshape(-1, self.logits.shape[-1])
        return torch.multinomial(probs_2d, 1, True).T.reshape(self.logits.shape[:-1])

    def mode(self) -> torch.Tensor:
        return torch.argmax(self.probs, dim=1)


def use_fast_distribution(policy) -> None:
    """Give an SB3 policy with a Discrete or MultiDiscrete action space the lean distribution."""
    dist = getattr(policy, "action_dist", None)
    if type(dist) is MultiCategoricalDistribution:
        policy.action_dist = FastMultiCategorical(dist.action_dims)
    elif type(dist) is CategoricalDistribution:
        policy.action_dist = FastCategorical(dist.action_dim)
