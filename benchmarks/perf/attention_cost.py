"""What the entity attention layer (plugins/attention.py) costs per sample, against its
reference order of computation.

    python -m benchmarks.perf.attention_cost [--rays 6 20 100] [--batch 2048] [--repeats 3]

For volleyball's layouts (the 11 base values, then one 6-value entity per IR ray: 7, 21 or
101 entities, Simulation 2's 6 / 20 / 100 rays) it times one forward and backward pass of a
``batch`` of observations (Table 4.3's mini-batch is 2,048) through ``EntityAttention``'s
``forward`` (Q Kᵀ as E W_qᵀ W_k Eᵀ, the Values applied after pooling) and through the
reference order (``entity_outputs``: Query, Key and Value of every entity, then each type's
mean), on one torch thread, alternated, and prints each one's median, their ratio and the
largest difference of their outputs. PPO-GAIL with ``ppo.attention=true`` runs the layer in
the actor, the critic and the discriminator, each pass of each update epoch, so this is most
of what attention adds to a Simulation 2 run. Run it alone on the machine: it is a timing.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from gymnasium import spaces


def _layer(rays: int):
    from plugins.attention import EntityAttention

    dim = 11 + 6 * rays
    layout = [("base", 0, 11)] + [("ray", 11 + 6 * i, 17 + 6 * i) for i in range(rays)]
    torch.manual_seed(0)
    return EntityAttention(spaces.Box(-np.inf, np.inf, (dim,), np.float32), layout), dim


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rays", type=int, nargs="+", default=[6, 20, 100])
    ap.add_argument("--batch", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"| rays (entities) | forward + backward, batch {args.batch:,} (ms, median) | reference order (ms) | "
          "ratio | largest output difference |")
    print("|---|---|---|---|---|")
    for rays in args.rays:
        net, dim = _layer(rays)
        x = torch.rand(args.batch, dim) * 2 - 1

        def reference(obs):
            out = net.entity_outputs(obs)
            return torch.cat([part.mean(dim=1) for part in torch.split(out, net.counts, dim=1)], -1)

        times: dict[str, list[float]] = {"fast": [], "reference": []}
        for _ in range(args.repeats + 1):  # the first round warms up
            for name, fn in (("fast", net), ("reference", reference)):
                start = time.perf_counter()
                fn(x).sum().backward()
                times[name].append(time.perf_counter() - start)
        fast, ref = (1e3 * float(np.median(times[k][1:] or times[k])) for k in ("fast", "reference"))
        with torch.no_grad():
            diff = float((net(x) - reference(x)).abs().max())
        print(f"| {rays} ({rays + 1}) | {fast:.0f} | {ref:.0f} | {fast / ref:.2f} | {diff:.1e} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
