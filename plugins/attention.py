"""Entity self-attention (SPEC 4.2.3, thesis Fig. 4.12) as an SB3 features extractor.

An observation vector is split into entities by a layout (for volleyball: the
11 base values, then one 6-value entity per IR ray). Each entity type has its
own linear embedding to a common width ``units``; the embeddings are layer-
normalised, and a single attention head learns Query, Key and Value:

    weights = softmax(Q Kᵀ / √units)        (one row per entity)
    output_i = e_i + Σ_j weights_ij V_j      (residual, as ML-Agents' RSA block)

The features handed to the actor or critic MLP are, per entity type, the mean
of that type's outputs, concatenated in layout order (``units × types``
values). Per-entity outputs permute with the entities (the layer is
permutation-equivariant) and the pooled features do not change when entities
of one type are permuted (invariant), so an IR ray's index carries no
meaning the network must learn around.

``--set ppo.attention=true`` (width ``ppo.attention_units``) uses it in front
of both the actor and the critic, each with its own copy, since in ML-Agents
every network gets the layer. The layout comes from the task's
``entity_layout()``; :func:`normalise_layout` lists the accepted forms.
"""

from __future__ import annotations

import math
from typing import Any, Iterable

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

Entity = tuple[int, int, str]
"""(start, size, type) of one entity in the flat observation."""
CHUNK_WEIGHTS = 1 << 20
"""At most this many attention weights (rows x entities²) in one piece: a larger batch goes
through the layer in pieces of rows, each piece's tensors (and those autograd keeps of it)
small enough for the CPU's cache. Rows are independent, so the pieces give the same output
and gradients; at 101 entities a 2,048 batch is 21 pieces of 102 rows."""


def normalise_layout(layout: Iterable[Any], obs_dim: int | None = None) -> list[Entity]:
    """A layout as ``[(start, size, type), ...]``.

    Accepted entries: ``(start, size)``, ``(start, size, type)``,
    ``(type, start, stop)`` (a named slice, what ``Volleyball.entity_layout``
    gives), ``slice(start, stop)``, or a dict with ``start``, ``size`` and
    optionally ``type``. Without a type, entities of one size
    share a type (``'size6'``). Entities must lie within ``obs_dim``, must not
    overlap, and entities of one type must have one size; values outside every
    entity are not seen by the layer.
    """
    out: list[Entity] = []
    for entry in layout:
        if isinstance(entry, slice):
            start, size, kind = entry.start or 0, entry.stop - (entry.start or 0), None
        elif isinstance(entry, dict):
            start, size, kind = entry["start"], entry["size"], entry.get("type")
        elif len(entry) == 3 and isinstance(entry[0], str):
            kind, start, stop = entry
            size = int(stop) - int(start)
        elif len(entry) in (2, 3):
            start, size, kind = entry[0], entry[1], (entry[2] if len(entry) == 3 else None)
        else:
            raise ValueError(f"bad entity {entry!r}: expected (start, size[, type])")
        start, size = int(start), int(size)
        if size < 1 or start < 0 or (obs_dim is not None and start + size > obs_dim):
            raise ValueError(f"entity {entry!r} does not fit an observation of {obs_dim} values")
        out.append((start, size, str(kind) if kind is not None else f"size{size}"))
    if not out:
        raise ValueError("an entity layout needs at least one entity")
    covered = sorted((s, s + n) for s, n, _ in out)
    for (_, end), (start, _) in zip(covered, covered[1:]):
        if start < end:
            raise ValueError(f"entities overlap at observation index {start}")
    sizes: dict[str, int] = {}
    for _, n, kind in out:
        if sizes.setdefault(kind, n) != n:
            raise ValueError(f"entities of type {kind!r} have sizes {sizes[kind]} and {n}")
    return out


def layout_of(env) -> list[Entity]:
    """The entity layout a task declares (``env.entity_layout()``), normalised."""
    getter = getattr(env, "entity_layout", None)
    name = getattr(env, "name", type(env).__name__)
    if getter is None:
        raise ValueError(f"attention needs the task to split its observation into entities, "
                         f"but task {name!r} has no entity_layout()")
    space = env.observation_space(env.possible_agents[0])
    return normalise_layout(getter(), int(space.shape[0]))


class EntityAttention(BaseFeaturesExtractor):
    """Self-attention over the entities of a flat Box observation; see the module docstring."""

    def __init__(self, observation_space: spaces.Box, layout: Iterable[Any], units: int = 64):
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(f"EntityAttention needs a flat Box observation, got {observation_space}")
        entities = normalise_layout(layout, observation_space.shape[0])
        types = list(dict.fromkeys(kind for _, _, kind in entities))
        super().__init__(observation_space, features_dim=units * len(types))
        self.units = units
        self.types = types
        self.layout = entities
        # Entities are processed grouped by type, in layout order within a type.
        self.embed = nn.ModuleList()
        self.counts = []
        for k, kind in enumerate(types):
            members = [(s, n) for s, n, t in entities if t == kind]
            index = torch.tensor([[s + i for i in range(n)] for s, n in members], dtype=torch.long)
            self.register_buffer(f"index_{k}", index, persistent=False)
            self.embed.append(nn.Linear(members[0][1], units))
            self.counts.append(len(members))
        # (types, entities): row t averages the entities of type t (they are grouped by type).
        pool = torch.zeros(len(types), sum(self.counts))
        start = 0
        for k, count in enumerate(self.counts):
            pool[k, start:start + count] = 1.0 / count
            start += count
        self.register_buffer("pool", pool, persistent=False)
        self.norm = nn.LayerNorm(units)
        self.query = nn.Linear(units, units, bias=False)
        self.key = nn.Linear(units, units, bias=False)
        self.value = nn.Linear(units, units, bias=False)

    def _embedded(self, observations: torch.Tensor) -> torch.Tensor:
        """(batch, entities, units): the layer-normalised entity embeddings, grouped by type."""
        embedded = [torch.relu(self.embed[k](observations[:, getattr(self, f"index_{k}")]))
                    for k in range(len(self.types))]
        return self.norm(torch.cat(embedded, dim=1))

    def entity_outputs(self, observations: torch.Tensor) -> torch.Tensor:
        """(batch, entities, units): one attention output per entity, grouped by type."""
        e = self._embedded(observations)
        q, k, v = self.query(e), self.key(e), self.value(e)
        weights = torch.softmax(q @ k.transpose(1, 2) / math.sqrt(self.units), dim=-1)
        return e + weights @ v

    def reference_features(self, observations: torch.Tensor) -> torch.Tensor:
        """What :meth:`forward` computes, in the order the module docstring states it: per
        type, the mean of :meth:`entity_outputs`, concatenated (the peer of its tests and of
        ``benchmarks/perf/attention_cost.py``)."""
        outputs = self.entity_outputs(observations)
        return torch.cat([part.mean(dim=1) for part in torch.split(outputs, self.counts, dim=1)],
                         dim=-1)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """:meth:`reference_features`, computed in a cheaper order.

        Query, Key and Value have no bias, so ``Q Kᵀ = E (W_qᵀ W_k) Eᵀ`` and the type mean of
        ``weights @ V`` is ``W_v`` applied to (the type mean of ``weights``) ``@ E``: one
        ``units × units`` product instead of three embeddings by Query, Key and Value, and no
        ``entities × entities × units`` product for the Values. The same function (tested against
        :meth:`reference_features`), in pieces of rows (:data:`CHUNK_WEIGHTS`). Forward and backward
        at a 2,048 batch take 0.62 / 0.70 / 0.29 of the reference order's time at volleyball's
        7 / 21 / 101 entities (33 / 103 / 429 ms), one thread on a core of its own
        (``python -m benchmarks.perf.attention_cost``, 2026-12-25, DNE on the other core). Its
        ``--gail`` row times one epoch of GAIL's update with the layer (the discriminator,
        whose gradient penalty differentiates through the layer twice, and GAIL's critic).
        """
        similarity = (self.query.weight.t() @ self.key.weight) / math.sqrt(self.units)
        rows = max(1, CHUNK_WEIGHTS // self.pool.shape[1] ** 2)
        if observations.shape[0] <= rows:
            return self._pooled(observations, similarity)
        return torch.cat([self._pooled(part, similarity)
                          for part in torch.split(observations, rows)], dim=0)

    def _pooled(self, observations: torch.Tensor, similarity: torch.Tensor) -> torch.Tensor:
        e = self._embedded(observations)
        weights = torch.softmax((e @ similarity) @ e.transpose(1, 2), dim=-1)
        pooled = self.pool @ e + self.value((self.pool @ weights) @ e)  # (batch, types, units)
        return pooled.flatten(start_dim=1)
