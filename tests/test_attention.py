"""plugins/attention.py: layouts, permutation symmetry, and PPO with ``attention=true``."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces

from plugins.attention import EntityAttention, layout_of, normalise_layout

pytestmark = pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")



N_RAYS, BASE, RAY = 5, 11, 6
VOLLEYBALL_LIKE = [(0, BASE)] + [(BASE + RAY * i, RAY) for i in range(N_RAYS)]


def _extractor(layout=VOLLEYBALL_LIKE, dim=BASE + RAY * N_RAYS, units=16):
    torch.manual_seed(0)
    return EntityAttention(spaces.Box(-1, 1, (dim,), np.float32), layout, units=units)


def _permute_rays(obs: torch.Tensor, order: list[int]) -> torch.Tensor:
    rays = obs[:, BASE:].reshape(len(obs), N_RAYS, RAY)[:, order]
    return torch.cat([obs[:, :BASE], rays.reshape(len(obs), -1)], dim=1)


def test_layout_forms_and_errors():
    assert normalise_layout([(0, 11), (11, 6), (17, 6)]) == [
        (0, 11, "size11"), (11, 6, "size6"), (17, 6, "size6")]
    assert normalise_layout([(0, 2, "self"), {"start": 2, "size": 2, "type": "ray"}, slice(4, 6)]) == [
        (0, 2, "self"), (2, 2, "ray"), (4, 2, "size2")]
    # volleyball's form: named (kind, start, stop) slices
    assert normalise_layout([("base", 0, 11), ("ray", 11, 17), ("ray", 17, 23)], obs_dim=23) == [
        (0, 11, "base"), (11, 6, "ray"), (17, 6, "ray")]
    with pytest.raises(ValueError, match="does not fit"):
        normalise_layout([(0, 11), (11, 6)], obs_dim=12)
    with pytest.raises(ValueError, match="overlap"):
        normalise_layout([(0, 4), (3, 4)])
    with pytest.raises(ValueError, match="sizes 2 and 3"):
        normalise_layout([(0, 2, "ray"), (2, 3, "ray")])

    class NoLayout:
        name = "plain"
    with pytest.raises(ValueError, match="no entity_layout"):
        layout_of(NoLayout())


def test_per_entity_outputs_permute_with_the_entities_and_pooled_output_does_not_change():
    net = _extractor()
    assert net.features_dim == 2 * 16 and net.counts == [1, N_RAYS]
    obs = torch.rand(7, BASE + RAY * N_RAYS) * 2 - 1
    order = [3, 0, 4, 1, 2]
    with torch.no_grad():
        per_entity = net.entity_outputs(obs)
        permuted = net.entity_outputs(_permute_rays(obs, order))
        pooled, pooled_permuted = net(obs), net(_permute_rays(obs, order))
    assert per_entity.shape == (7, 1 + N_RAYS, 16)
    # equivariance: entity 0 is the base vector; rays come after it, in the new order
    assert torch.allclose(permuted[:, 0], per_entity[:, 0], atol=1e-6)
    assert torch.allclose(permuted[:, 1:], per_entity[:, 1:][:, order], atol=1e-6)
    # invariance of the pooled features
    assert torch.allclose(pooled, pooled_permuted, atol=1e-6)
    # ... but the features do depend on the rays' contents
    changed = obs.clone()
    changed[:, BASE] += 0.5
    with torch.no_grad():
        assert not torch.allclose(net(changed), pooled, atol=1e-4)


@pytest.mark.parametrize("chunk", [None, 36 * 2])
def test_forward_is_the_type_mean_of_the_entity_outputs_and_has_their_gradients(chunk, monkeypatch):
    # forward() computes in a cheaper order (Q Kᵀ as E W_qᵀ W_k Eᵀ, the Values after pooling),
    # in pieces of rows where the batch is large (chunk: 2 rows of 6 entities a piece here);
    # it must be the same function as pooling entity_outputs(), value and gradients (of the
    # weights and of the input, which GAIL's gradient penalty takes), also with three types
    # whose entities are interleaved in the observation.
    if chunk is not None:
        import plugins.attention

        monkeypatch.setattr(plugins.attention, "CHUNK_WEIGHTS", chunk)
    layout = [(0, 3, "self"), (3, 2, "ray"), (5, 4, "food"), (9, 2, "ray"), (11, 4, "food"),
              (15, 2, "ray")]
    net = _extractor(layout, dim=17, units=8)
    obs = torch.rand(6, 17) * 2 - 1

    assert net.counts == [1, 3, 2]
    fast, slow = net(obs), net.reference_features(obs)
    assert fast.shape == (6, 3 * 8)
    assert torch.allclose(fast, slow, atol=1e-5)
    target = torch.randn_like(fast)
    grads = []
    for forward in (net, net.reference_features):
        net.zero_grad()
        x = obs.clone().requires_grad_(True)
        ((forward(x) - target) ** 2).sum().backward()
        grads.append({"input": x.grad.clone(),
                      **{name: p.grad.clone() for name, p in net.named_parameters()}})
    assert grads[0].keys() == grads[1].keys() and "value.weight" in grads[0]
    for name in grads[0]:
        assert torch.allclose(grads[0][name], grads[1][name], atol=1e-4), name


def test_entities_of_different_types_are_not_interchangeable():
    # Two entities of one size but different declared types get different embeddings.
    layout = [(0, 3, "self"), (3, 3, "ray"), (6, 3, "ray")]
    net = _extractor(layout, dim=9, units=8)
    obs = torch.rand(4, 9)
    swapped = torch.cat([obs[:, 3:6], obs[:, 0:3], obs[:, 6:9]], dim=1)  # self <-> first ray
    with torch.no_grad():
        assert not torch.allclose(net(obs), net(swapped), atol=1e-4)
        rays_swapped = torch.cat([obs[:, 0:3], obs[:, 6:9], obs[:, 3:6]], dim=1)
        assert torch.allclose(net(obs), net(rays_swapped), atol=1e-6)


def test_ppo_with_attention_trains_saves_and_loads(tmp_path):
    from harness.config import build
    from plugins.ppo import PPOAlgorithm

    from toy_task import FakeContext, ToyTug

    config = build(PPOAlgorithm.Config, {"attention": "true", "attention_units": "8",
                                         "hidden_units": "16", "buffer_size": "128",
                                         "batch_size": "64", "n_epochs": "1"}, "ppo")
    algo = PPOAlgorithm(config, lambda seed: ToyTug(), seed=0)
    algo.learn(FakeContext(tmp_path, total_steps=256, n_envs=1))
    policy = algo.model.policy
    assert isinstance(policy.pi_features_extractor, EntityAttention)
    assert policy.vf_features_extractor is not policy.pi_features_extractor  # actor and critic each
    assert policy.pi_features_extractor.types == ["self", "agent"]
    algo.save(str(tmp_path / "final"))
    restored = PPOAlgorithm(config, lambda seed: ToyTug(), seed=0)
    restored.load(str(tmp_path / "final"))
    env = ToyTug()
    obs, _ = env.reset(seed=0)
    assert {a: list(u) for a, u in restored.act(env, obs).items()} == {
        a: list(u) for a, u in algo.act(env, obs).items()}
