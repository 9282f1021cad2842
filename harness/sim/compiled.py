"""Ray casts compiled with numba: the camera renderer ``CameraSpec.renderer="compiled"`` and
:func:`ray_cast` (collective_transport's ``task.ray_casts=compiled`` uses both).

The same scene, the same rules and the same formulas as
:func:`harness.sim.camera.render_raycast` and :meth:`harness.sim.physics.World.ray_cast`,
written as one loop per ray (:mod:`harness.sim._kernels`) instead of array operations over
all rays and shapes: each ray is tested against every wall, door, polygon edge and disc
(nothing (rays, shapes)-sized is built); a camera column then keeps its layers and fills
its pixel rows. The numpy path stays the default and the reference.

What may differ, and why: numpy forms the ray–shape products (o·c, d·c) as matrix
products, which BLAS may round with fused multiply-adds; here each is the plain two-term
sum. Distances agree to about 1e-12 m, not always to the bit, so a pixel could differ
where a ray grazes an edge or two shapes lie at the same distance. None has in any scene
tried: the conformance suite (test_compiled_renderer_draws_what_raycast_draws, every
backend and body shape) asserts equal images, and ``benchmarks/perf/compiled_ray_casts.py``
and ``benchmarks/checks/obs_digest.py --compiled`` compare whole episodes. Everything else (which
shape a ray meets, layers, floor zones, the camera's range, the row tests) is numpy's
arithmetic, operation for operation. A backend whose ``ray_cast`` asks its engine
(pybullet) keeps it: :func:`ray_cast` then calls it unchanged.

numba is an optional dependency (the ``fast`` extra: ``pip install
'harness-marl[fast]'``); asking for these without it raises a
:class:`harness.config.ConfigError` that says so. The kernels compile on first use in a
new install (several seconds) and are cached on disk (numba's ``cache=True``) after.
"""

from __future__ import annotations

import functools
import importlib.util

import numpy as np

from harness.config import ConfigError

_KERNELS = None


def available() -> bool:
    """Whether numba is installed (the compiled ray casts' one dependency)."""
    return importlib.util.find_spec("numba") is not None


def require():
    """Raise a ConfigError that says how to install numba, where it is missing."""
    if not available():
        raise ConfigError("the compiled ray casts (task.ray_casts=compiled, camera renderer 'compiled') "
                          "need numba, which is not installed: pip install 'harness-marl[fast]' "
                          "(or numba>=0.60), or use the numpy ones")


def _kernels():
    """The numba kernels (harness.sim._kernels), imported on first use."""
    global _KERNELS
    if _KERNELS is None:
        require()
        from harness.sim import _kernels as k

        _KERNELS = {"render": k.render, "disc_tops": k.disc_tops, "ray_cast_worlds": k.ray_cast_worlds}
    return _KERNELS


@functools.lru_cache(maxsize=64)
def _columns(width: int, height: int, fov_deg: float):
    """The pinhole's column angles, their cosines and the row slopes (camera._pinhole), cached."""
    from harness.sim.camera import CameraSpec, _pinhole

    x, y = _pinhole(CameraSpec(width=width, height=height, fov_deg=fov_deg))
    col_off = np.arctan(x)
    out = (col_off, np.cos(col_off), y)
    for a in out:
        a.flags.writeable = False
    return out


def _zone_arrays(zones):
    """Zones as arrays for the kernels: centres (z, 2), radii (z,; -1 for boxes), half extents (z, 2)."""
    c = np.array([z.center for _, z in zones], float).reshape(-1, 2)
    r = np.array([-1.0 if z.radius is None else z.radius for _, z in zones], float)
    h = np.array([(0.0, 0.0) if z.half_extents is None else z.half_extents for _, z in zones],
                 float).reshape(-1, 2)
    return c, r, h


def _shape_arrays(world, robot_positions):
    """The world's shapes (World.ray_shapes) as the kernels' contiguous arrays: (geometry,
    class, id, top). What does not move (walls, barriers, classes, ids, tops, radii) is
    built once per layout: kept in the world's body-geometry cache, and rebuilt when the
    world's box table is a new one (a wall or barrier added, a barrier removed or restored)."""
    s = world.ray_shapes(robot_positions=robot_positions)
    table = s["boxes"]
    cache = world._bodies_geometry()   # replaced when a body is added
    st = cache.get("compiled")
    if st is None or st["table"] is not table:
        (uv, c_uv, h), box_cls, box_ids, box_top = table
        _, edge_cls, edge_ids, edge_top = s["edges"]
        _, radii, circ_cls, circ_ids, circ_top = s["circles"]
        c = np.ascontiguousarray
        st = cache["compiled"] = {
            "table": table,
            "boxes": (c(uv, float).reshape(2, -1), c(c_uv, float), c(h, float)),
            "cls": np.concatenate([box_cls, edge_cls, circ_cls]).astype(np.int64),
            "ids": np.concatenate([box_ids, edge_ids, circ_ids]).astype(np.int64),
            "top": np.concatenate([box_top, edge_top, circ_top]).astype(float),
            "r2": radii * radii}
    edges = s["edges"][0]
    centers = np.asarray(s["circles"][0], float).reshape(-1, 2)
    geometry = st["boxes"] + (np.ascontiguousarray(edges, float).reshape(-1, 2, 2),
                              np.ascontiguousarray(centers.T), (centers * centers).sum(-1) - st["r2"])
    return geometry, st["cls"], st["ids"], st["top"]


def ray_cast(world, origins, angles, max_range: float, exclude_robot=None, robot_positions=None):
    """:meth:`harness.sim.physics.World.ray_cast`, compiled: (distance, hit class, hit index).

    Only the geometric ray cast is compiled: a backend that casts with its engine (pybullet's
    ``rayTestBatch``) keeps its own method, called here unchanged."""
    if not world.geometric_ray_cast:
        return world.ray_cast(origins, angles, max_range, exclude_robot, robot_positions)
    o = np.ascontiguousarray(origins, float).reshape(-1, 2)
    ang = np.asarray(angles, float).reshape(-1)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    m = len(o)
    geometry, cls, ids, _ = _shape_arrays(world, robot_positions)
    exclude = (np.full(m, -1) if exclude_robot is None or not world.n_robots
               else np.ascontiguousarray(exclude_robot, np.int64).reshape(-1))
    uv, c_uv, h, edges, circ_c, circ_q = (g[None] for g in geometry)   # one world: N = 1
    absent = np.zeros((1, h.shape[1] // 2), bool)                      # its barriers are as they are
    dist, hit_cls, hit_id = np.empty((1, m)), np.empty((1, m), np.int64), np.empty((1, m), np.int64)
    _kernels()["ray_cast_worlds"](o[None], d[None], float(max_range), uv, c_uv, h, absent, edges,
                                  circ_c, circ_q, exclude, cls, ids, dist, hit_cls, hit_id)
    return dist[0], hit_cls[0], hit_id[0]


def ray_cast_worlds(worlds, origins, angles, max_range: float, exclude_robot=None,
                    robot_positions=None):
    """:func:`harness.sim.physics.ray_cast_worlds`, compiled: one kernel call for N worlds.

    The same cases as there: worlds of different layouts, or a backend with its own ray
    cast, are cast one world at a time (here with :func:`ray_cast`)."""
    from harness.sim.batch import ray_shapes_worlds, sweeps_together

    first = worlds[0]
    o = np.ascontiguousarray(origins, float).reshape(len(worlds), -1, 2)
    ang = np.asarray(angles, float).reshape(len(worlds), -1)
    if not sweeps_together(worlds):
        rp = [None] * len(worlds) if robot_positions is None else robot_positions
        out = [ray_cast(w, o[i], ang[i], max_range, exclude_robot, rp[i]) for i, w in enumerate(worlds)]
        return tuple(np.stack(x) for x in zip(*out))
    n_w, m = ang.shape
    d = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    shapes = ray_shapes_worlds(worlds, robot_positions)
    (box_uv, box_cuv, box_h), b_cls, b_ids, absent = shapes["boxes"]
    edges, e_cls, e_ids = shapes["edges"]
    centers, radii, c_cls, c_ids = shapes["circles"]
    circ_q = (centers * centers).sum(-1) - radii * radii
    cls = np.concatenate([b_cls, e_cls, c_cls]).astype(np.int64)
    ids = np.concatenate([b_ids, e_ids, c_ids]).astype(np.int64)
    exclude = (np.full(m, -1) if exclude_robot is None or not first.n_robots or not len(radii)
               else np.ascontiguousarray(exclude_robot, np.int64).reshape(-1))
    dist = np.empty((n_w, m))
    hit_cls = np.empty((n_w, m), np.int64)
    hit_id = np.empty((n_w, m), np.int64)
    c = np.ascontiguousarray
    _kernels()["ray_cast_worlds"](o, d, float(max_range), c(box_uv, float).reshape(n_w, 2, -1),
                                  c(box_cuv, float).reshape(n_w, -1), c(box_h, float).reshape(n_w, -1),
                                  absent, c(edges, float), c(np.swapaxes(centers, 1, 2), float), c(circ_q),
                                  exclude, cls, ids, dist, hit_cls, hit_id)
    return dist, hit_cls, hit_id


def render_compiled(world, spec, labels: bool = False):
    """:func:`harness.sim.camera.render_raycast`'s images, from the compiled kernel."""
    from harness.sim.camera import _LABEL_OF_HIT, FLOOR, PALETTE, SKY, ZONE, ZONE_LABELS

    k = _kernels()
    n = world.n_robots
    W, H = spec.width, spec.height
    pos, head = world.robot_positions(), world.robot_headings()
    cam_z = spec.mount_height if spec.mount_height is not None else world.robot_spec.height
    col_off, cos_w, y = _columns(W, H, float(spec.fov_deg))
    ang = (head[:, None] + col_off[None, :]).reshape(-1)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    o = np.repeat(pos, W, axis=0)
    owner = np.repeat(np.arange(n), W)
    geometry, cls, _, top = _shape_arrays(world, pos)
    label = _LABEL_OF_HIT[cls].astype(np.int8)
    # each column ignores its own robot (circle index = robot index: robots come first)
    exclude = owner if (n and geometry[4].shape[1]) else np.full(len(o), -1)
    zones = list(world.zones.items())
    zone_c, zone_r, zone_h = _zone_arrays(zones)
    zone_label = np.array([ZONE_LABELS.get(name, ZONE) for name, _ in zones], np.int8)
    lab = np.empty((n, H, W), np.int8)
    rgb = np.empty((n, H, W, 3), np.uint8)
    k["render"](o, d, cos_w, y, float(cam_z), float(spec.max_range), int(spec.layers),
                *geometry, exclude, label, top, zone_c, zone_r, zone_h, zone_label,
                np.int8(SKY), np.int8(FLOOR), PALETTE, lab, rgb)
    return (rgb, lab) if labels else rgb


def paint_disc_tops(labels, rgb, pos, head, spec, cam_z, food_pos, food_radius, food_height):
    """The compiled form of collective_transport's ``_paint_food_tops`` (same rules), in
    place: FOOD into ``labels`` (n, H, W) and its colour into ``rgb`` (n, H, W, 3)."""
    from harness.sim.camera import FLOOR, FOOD, NEST, PALETTE

    col, cos_w, y = _columns(spec.width, spec.height, float(spec.fov_deg))
    below = np.flatnonzero(y < 0)
    if cam_z <= food_height or len(below) == 0 or len(food_pos) == 0:
        return labels
    ang = head[:, None] + col[None, :]
    neg_depth = -(cam_z - food_height) / -y[below]
    _kernels()["disc_tops"](labels, rgb, PALETTE[FOOD], np.ascontiguousarray(pos, float),
                            np.cos(ang), np.sin(ang), cos_w, neg_depth, below,
                            np.ascontiguousarray(food_pos, float), float(food_radius) ** 2,
                            np.int8(FOOD), np.int8(FLOOR), np.int8(NEST))
    return labels
