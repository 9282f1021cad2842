"""N worlds of one layout as stacked arrays: what :func:`harness.sim.physics.ray_cast_worlds`
and its compiled twin (:mod:`harness.sim.compiled`) sweep in one set of array calls.

Like the camera renderer, this takes worlds as arguments and uses their queries; it imports
nothing of :mod:`harness.sim.physics` (which imports it), so the compiled kernels need not.
"""

from __future__ import annotations

import numpy as np

from harness.sim import geometry
from harness.sim.hits import HIT_BODY


def sweeps_together(worlds) -> bool:
    """Whether :func:`harness.sim.physics.ray_cast_worlds` casts these worlds in one set of
    array calls: more than one world, all of one layout (``World.same_layout``), with the
    geometric ray cast (``World.geometric_ray_cast``: not an engine's own, as pybullet's)."""
    first = worlds[0]
    return (len(worlds) > 1 and first.geometric_ray_cast
            and all(first.same_layout(w) for w in worlds[1:]))


def ray_shapes_worlds(worlds, robot_positions=None) -> dict:
    """``World.ray_shapes`` of N worlds of one layout, stacked on a leading world axis:
    ``{"boxes": ((uv (N, 2, 2b), c_uv (N, 2b), h (N, 2b)), class, id, absent (N, b)),
    "edges": (edges (N, e, 2, 2), class, body id), "circles": (centers (N, c, 2), radii, class,
    id)}``. Every barrier is in every world's boxes; ``absent`` marks those a world has
    removed (never hit). ``robot_positions`` (N, n, 2) overrides the robots' positions."""
    first = worlds[0]
    n_w = len(worlds)
    n_barriers = len(first._barrier_frames)
    tables = [w._box_table((True,) * n_barriers) for w in worlds]
    b_cls, b_ids = tables[0][1], tables[0][2]
    stacked = tuple(np.array([t[0][k] for t in tables]) for k in range(3))
    absent = np.zeros((n_w, len(b_cls)), bool)
    if n_barriers:
        absent[:, len(b_cls) - n_barriers:] = ~np.array([w._barrier_present for w in worlds])
    g = first._bodies_geometry()
    if first.body_specs:
        bpos = np.array([w.body_positions() for w in worlds])
        bang = np.array([w.body_angles() for w in worlds])
    eb = g["edge_body"]
    if len(eb):
        edges = np.stack([geometry.transform(g["edge_local"], bpos[i][eb], bang[i][eb])
                          for i in range(n_w)])                          # (N, e, 2, 2)
    else:
        edges = np.zeros((n_w, 0, 2, 2))
    radii, c_cls, c_ids, _ = first._circle_table()
    rp = (np.array([w.robot_positions() for w in worlds]) if robot_positions is None
          else np.asarray(robot_positions, float).reshape(n_w, -1, 2))
    centers = (np.concatenate([rp, bpos[:, g["disc_ids"]]], axis=1) if len(g["disc_ids"])
               else rp)
    return {"boxes": (stacked, b_cls, b_ids, absent),
            "edges": (edges, np.full(len(eb), HIT_BODY), eb),
            "circles": (np.asarray(centers, float).reshape(n_w, -1, 2), radii, c_cls, c_ids)}
