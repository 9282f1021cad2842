"""What the entity attention layer (plugins/attention.py) costs per sample, against its
reference order of computation.

    python -m benchmarks.perf.attention_cost [--rays 6 20 100] [--batch 2048] [--repeats 3] [--gail]

For volleyball's layouts (the 11 base values, then one 6-value entity per IR ray: 7, 21 or
101 entities, Simulation 2's 6 / 20 / 100 rays) it times one forward and backward pass of a
``batch`` of observations (Table 4.3's mini-batch is 2,048) through ``EntityAttention``'s
``forward`` (Q Kᵀ as E W_qᵀ W_k Eᵀ, the Values applied after pooling) and through the
reference order (``reference_features``: Query, Key and Value of every entity, then each
type's mean), on one torch thread, alternated, and prints each one's median, their ratio and
the largest difference of their outputs. PPO-GAIL with ``ppo.attention=true`` runs the layer
in the actor, the critic, the discriminator and GAIL's critic, each pass of each update
epoch, so this is most of what attention adds to a Simulation 2 run. ``--gail`` adds a
second table: one epoch of ``GAILReward.update`` (plugins/gail.py, one mini-batch of
``batch`` policy samples against as many expert ones, the gradient penalty differentiating
through the layer twice, GAIL's critic) per sample, with either order. Run it alone on the
machine: it is a timing.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from gymnasium import spaces


def _volleyball(rays: int) -> tuple[spaces.Box, list]:
    """Volleyball's observation space and entity layout at ``rays`` IR rays."""
    dim = 11 + 6 * rays
    layout = [("base", 0, 11)] + [("ray", 11 + 6 * i, 17 + 6 * i) for i in range(rays)]
    return spaces.Box(-np.inf, np.inf, (dim,), np.float32), layout


def _layer(rays: int):
    from plugins.attention import EntityAttention

    space, layout = _volleyball(rays)
    torch.manual_seed(0)
    return EntityAttention(space, layout), space.shape[0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rays", type=int, nargs="+", default=[6, 20, 100])
    ap.add_argument("--batch", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--gail", action="store_true", help="also time one epoch of GAIL's update")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"| rays (entities) | forward + backward, batch {args.batch:,} (ms, median) | reference order (ms) | "
          "ratio | largest output difference |")
    print("|---|---|---|---|---|")
    for rays in args.rays:
        net, dim = _layer(rays)
        x = torch.rand(args.batch, dim) * 2 - 1

        fast, ref = _alternated(lambda: net(x).sum().backward(),
                                lambda: net.reference_features(x).sum().backward(), args.repeats)
        with torch.no_grad():
            diff = float((net(x) - net.reference_features(x)).abs().max())
        print(f"| {rays} ({rays + 1}) | {1e3 * fast:.0f} | {1e3 * ref:.0f} | {fast / ref:.2f} | "
              f"{diff:.1e} |", flush=True)
    if args.gail:
        print(f"\n| rays (entities) | one epoch of GAIL's update, batch {args.batch:,} (ms a sample) | "
              "reference order (ms a sample) | ratio |")
        print("|---|---|---|---|")
        for rays in args.rays:
            fast, ref = _alternated(*_gail_updates(rays, args.batch), args.repeats)
            print(f"| {rays} ({rays + 1}) | {1e3 * fast / args.batch:.2f} | "
                  f"{1e3 * ref / args.batch:.2f} | {fast / ref:.2f} |", flush=True)
    return 0


def _alternated(fast, reference, repeats: int) -> tuple[float, float]:
    """Median seconds of ``fast()`` and ``reference()``, called in turn; the first round warms up."""
    times: dict[str, list[float]] = {"fast": [], "reference": []}
    for _ in range(repeats + 1):
        for name, fn in (("fast", fast), ("reference", reference)):
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return tuple(float(np.median(times[k][1:] or times[k])) for k in ("fast", "reference"))


def _gail_updates(rays: int, batch: int):
    """Two calls of one epoch of ``GAILReward.update`` on ``batch`` samples: with the layers'
    ``forward``, and with their ``reference_features`` in its place."""
    from plugins.attention import EntityAttention
    from plugins.gail import GAILReward, GAILSettings

    space, layout = _volleyball(rays)
    dim = space.shape[0]
    rng = np.random.default_rng(0)
    gail = GAILReward(GAILSettings(batch_size=batch, n_epochs=1, attention=True), space,
                      spaces.MultiDiscrete([3, 3, 3, 2]), rng.standard_normal((2 * batch, dim), np.float32),
                      rng.integers(0, 2, (2 * batch, 4)), seed=0, layout=layout)
    obs = rng.standard_normal((batch, dim), np.float32)
    actions, returns = rng.integers(0, 2, (batch, 4)), rng.standard_normal(batch, np.float32)
    layers = [m for m in (*gail.discriminator.modules(), *gail.critic.modules())
              if isinstance(m, EntityAttention)]

    def run(reference: bool):
        for layer in layers:  # an instance attribute shadows the class's forward
            if reference:
                layer.forward = layer.reference_features
            else:
                layer.__dict__.pop("forward", None)
        gail.update(obs, actions, returns)

    return (lambda: run(False)), (lambda: run(True))


if __name__ == "__main__":
    raise SystemExit(main())
