"""Backend-free 2D geometry: body outlines, convex pieces, batched ray casts.

Everything here is numpy over arrays of rays and shapes, so a sensor sweep over
all robots is a handful of array operations, not a Python loop per ray. The
physics backends use these functions for their fast path and keep their own
engine queries as the reference the tests compare against.
"""

from __future__ import annotations

import math

import numpy as np

SHAPES = ("disc", "box", "triangle", "pentagram")


def outline(shape: str, size: float) -> np.ndarray | None:
    """Outline vertices (k, 2), counter-clockwise, in the body frame; None for a disc.

    ``size`` is the shape's width across: the diameter of a disc, the side of a
    box, and the diameter of the circle through the corners of a triangle or
    pentagram (so every shape of one ``size`` fits the same footprint).
    """
    if shape == "disc":
        return None
    r = size / 2.0
    if shape == "box":
        return np.array([[-r, -r], [r, -r], [r, r], [-r, r]], dtype=np.float64)
    if shape == "triangle":
        a = np.pi / 2 + np.arange(3) * 2 * np.pi / 3
        return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    if shape == "pentagram":
        # Ten vertices alternating outer points and inner corners; the inner
        # radius of a regular {5/2} star is r * cos(72°) / cos(36°).
        inner = r * math.cos(math.radians(72)) / math.cos(math.radians(36))
        a = np.pi / 2 + np.arange(10) * np.pi / 5
        rad = np.where(np.arange(10) % 2 == 0, r, inner)
        return np.stack([rad * np.cos(a), rad * np.sin(a)], axis=1)
    raise ValueError(f"unknown shape {shape!r}; valid shapes: {', '.join(SHAPES)}")


def convex_pieces(shape: str, size: float) -> list[np.ndarray]:
    """Convex polygons whose union is the shape (for engines that need convex parts)."""
    v = outline(shape, size)
    if v is None:
        return []
    if shape != "pentagram":
        return [v]
    inner = v[1::2]
    pieces = [inner]  # the central pentagon
    for i in range(5):  # one triangle per point
        pieces.append(np.stack([v[(2 * i - 1) % 10], v[2 * i], v[2 * i + 1]]))
    return pieces


def area(shape: str, size: float) -> float:
    v = outline(shape, size)
    if v is None:
        return math.pi * (size / 2) ** 2
    x, y = v[:, 0], v[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


_RECT_EDGES: dict[tuple, np.ndarray] = {}
"""rect_edges' answers by argument: a task builds the same walls every episode."""


def rect_edges(start, end, thickness: float) -> np.ndarray:
    """The four edges (4, 2, 2) of a wall of ``thickness`` centred on start→end (a new array
    each call; the arithmetic is done once per distinct wall)."""
    a, b = np.asarray(start, float).reshape(2), np.asarray(end, float).reshape(2)
    key = (a.tobytes(), b.tobytes(), float(thickness))   # bytes: -0.0 and 0.0 stay apart
    edges = _RECT_EDGES.get(key)
    if edges is None:
        if len(_RECT_EDGES) >= 4096:  # bounded: a generator of random walls cannot fill memory
            _RECT_EDGES.clear()
        edges = _RECT_EDGES[key] = _rect_edges(a, b, thickness)
    return edges.copy()


def _rect_edges(a: np.ndarray, b: np.ndarray, thickness: float) -> np.ndarray:
    d = b - a
    n = np.array([-d[1], d[0]]) / (np.linalg.norm(d) + 1e-12) * thickness / 2
    c = np.array([a + n, b + n, b - n, a - n])
    return np.stack([c, np.roll(c, -1, axis=0)], axis=1)


def box_frame(start, end, thickness: float):
    """Centre, first unit axis and half extents of a wall of ``thickness`` along start→end."""
    a, b = np.asarray(start, float), np.asarray(end, float)
    d = b - a
    length = float(np.linalg.norm(d))
    return (a + b) / 2, d / (length + 1e-12), np.array([length / 2, thickness / 2])


def transform(local: np.ndarray, pos: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Local points (n, k, 2) of n bodies to world frame with poses pos (n, 2), angle (n,)."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    x, y = local[..., 0], local[..., 1]
    return np.stack([c * x - s * y + pos[:, None, 0], s * x + c * y + pos[:, None, 1]], axis=-1)


def ray_circles(o: np.ndarray, d: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Distance along each ray (m) to each circle (c): (m, c), inf where missed.

    ``d`` holds unit directions. A ray that starts inside a circle reads 0.
    Written with matrix products instead of (m, c, 2) broadcasts: this is the
    sensor hot path, and the products are several times faster at these sizes.
    Leading batch dimensions (one per world: o, d (N, m, 2), centers (N, c, 2),
    radii (c,) or (N, c)) give (N, m, c), each world's block computed as alone.
    """
    if centers.shape[-2] == 0:
        return np.full((*o.shape[:-1], 0), np.inf)
    ct = np.swapaxes(centers, -1, -2)
    # b = (o - c)·d ; cc = |o - c|^2 - r^2 (two-term dot products written out: the same
    # sums as .sum(-1), without a reduction over an axis of 2)
    b = (o[..., 0] * d[..., 0] + o[..., 1] * d[..., 1])[..., None] - d @ ct
    cc = (o[..., 0] * o[..., 0] + o[..., 1] * o[..., 1])[..., None] - 2.0 * (o @ ct)
    cc += ((centers * centers).sum(-1) - radii * radii)[..., None, :]
    disc = b * b
    disc -= cc
    # t = -b - sqrt(max(disc, 0)), in place (fewer temporaries: the same numbers)
    t = np.maximum(disc, 0.0)
    np.sqrt(t, out=t)
    np.add(b, t, out=t)
    np.negative(t, out=t)
    t[~((disc >= 0) & (t >= 0))] = np.inf
    t[cc < 0] = 0.0
    return t


def ray_segments(o: np.ndarray, d: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance along each ray (m) to each segment a→b (s): (m, s), inf where missed.

    With e = b - a and cross(u, v) = u_x v_y - u_y v_x, the hit is at
    t = cross(a - o, e) / cross(d, e) along the ray and
    u = cross(a - o, d) / cross(d, e) along the segment; each cross product
    of a ray quantity with a segment quantity is one matrix product. Leading
    batch dimensions (o, d (N, m, 2), a, b (N, s, 2)) give (N, m, s).
    """
    if a.shape[-2] == 0:
        return np.full((*o.shape[:-1], 0), np.inf)
    e = b - a
    e_perp = np.stack([e[..., 1], -e[..., 0]], axis=-2)   # (2, s): cross(u, e) = u @ e_perp
    denom = d @ e_perp
    t_num = (a[..., 0] * e[..., 1] - a[..., 1] * e[..., 0])[..., None, :] - o @ e_perp
    d_perp = np.stack([d[..., 1], -d[..., 0]], axis=-1)  # (m, 2): cross(u, d) = u @ d_perp.T
    u_num = a @ np.swapaxes(d_perp, -1, -2) - (o[..., 0] * d[..., 1] - o[..., 1] * d[..., 0])[..., None, :]
    u_num = np.swapaxes(u_num, -1, -2)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / denom
        t = t_num * inv
        u = u_num * inv
    t[~((t >= 0) & (u >= 0) & (u <= 1) & np.isfinite(inv))] = np.inf
    return t


def box_table(centers: np.ndarray, axes: np.ndarray, half: np.ndarray):
    """Precomputed form of b oriented boxes for :func:`ray_boxes`: (uv (2, 2b), c_uv (2b,), h (2b,))."""
    u = axes.T
    v = np.stack([-axes[:, 1], axes[:, 0]])
    uv = np.concatenate([u, v], axis=1)
    return uv, np.einsum("bk,kb->b", np.concatenate([centers, centers]), uv), half.T.reshape(-1)


def ray_boxes(o: np.ndarray, d: np.ndarray, table) -> np.ndarray:
    """Distance along each ray (m) to each oriented rectangle (b): (m, b), inf where missed.

    ``table`` comes from :func:`box_table`. Slab test in each box's frame, both
    axes in one array: walls and doors are boxes, and one slab test per box is a
    fraction of the work of four segment tests. A ray starting inside reads 0.
    Leading batch dimensions (o, d (N, m, 2) and a table of stacked parts,
    uv (N, 2, 2b), c_uv and h (N, 2b)) give (N, m, b).
    """
    uv, c_uv, h = table
    b = h.shape[-1] // 2
    if b == 0:
        return np.full((*o.shape[:-1], 0), np.inf)
    c_uv, h = c_uv[..., None, :], h[..., None, :]
    # (the arithmetic in place where it can be: fewer temporaries, the same numbers)
    p = o @ uv
    p -= c_uv                              # ray origins in the box frames, (m, 2b)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = d @ uv
        np.divide(1.0, inv, out=inv)
        lo = -h - p
        lo *= inv
        hi = h - p
        hi *= inv
    # nan (a ray along a slab's edge) compares false below: a miss.
    near = np.minimum(lo, hi)
    far = np.maximum(lo, hi, out=lo)
    t = np.maximum(near[..., :b], near[..., b:])
    np.maximum(t, 0.0, out=t)
    t_far = np.minimum(far[..., :b], far[..., b:])
    t[~(t_far >= t)] = np.inf
    return t


def points_in_polygons(p: np.ndarray, polys: np.ndarray) -> np.ndarray:
    """(n, q) mask: point n inside polygon q (polys (q, k, 2), even-odd rule)."""
    x, y = p[:, None, None, 0], p[:, None, None, 1]
    x1, y1 = polys[None, :, :, 0], polys[None, :, :, 1]
    x2, y2 = np.roll(polys, -1, axis=1)[None, :, :, 0], np.roll(polys, -1, axis=1)[None, :, :, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = ((y1 > y) != (y2 > y)) & (x < (x2 - x1) * (y - y1) / (y2 - y1) + x1)
    return (cross.sum(axis=2) % 2) == 1
