"""Top-view drawing of any :class:`harness.sim.physics.World` into a numpy image.

Pure numpy rasterisation (no engine, no window), so every backend draws the
same picture and ``render_mode="rgb_array"`` works headless. Not a hot path.
The world comes as an argument (``World.render_top`` calls :func:`draw_top`);
this module imports only the geometry, never the world interface.
"""

from __future__ import annotations

import numpy as np

from harness.sim import geometry

DEFAULT_COLOURS = {
    "floor": (235, 232, 222),
    "wall": (60, 60, 60),
    "barrier": (170, 60, 40),
    "robot": (40, 90, 200),
    "robot_heading": (250, 250, 250),
    "body": (220, 160, 30),
    "zone": {"button": (230, 80, 80), "goal": (90, 190, 90), "nest": (150, 150, 210)},
}


def _grid(world, px_per_m):
    x0, y0, x1, y1 = world.bounds
    w = max(1, int(round((x1 - x0) * px_per_m)))
    h = max(1, int(round((y1 - y0) * px_per_m)))
    xs = x0 + (np.arange(w) + 0.5) / px_per_m
    ys = y1 - (np.arange(h) + 0.5) / px_per_m  # row 0 is the top: y up
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], axis=1), (h, w)


def _fill_polygons(img, pts, polys, colour):
    if len(polys) == 0:
        return
    inside = geometry.points_in_polygons(pts, np.asarray(polys)).any(axis=1)
    img[inside] = colour


def _fill_discs(img, pts, centers, radii, colour):
    for c, r in zip(np.asarray(centers).reshape(-1, 2), np.broadcast_to(radii, (len(centers),))):
        d = pts - c
        img[np.einsum("nk,nk->n", d, d) <= r * r] = colour


def draw_top(world, px_per_m: float, colours: dict) -> np.ndarray:
    col = {**DEFAULT_COLOURS, **colours}
    pts, shape = _grid(world, px_per_m)
    img = np.empty((len(pts), 3), np.uint8)
    img[:] = col["floor"]
    for name, z in world.zones.items():
        c = col["zone"].get(name, (200, 200, 120)) if isinstance(col["zone"], dict) else col["zone"]
        img[z.contains(pts)] = c
    _fill_polygons(img, pts, [w[:, 0] for w in world._walls], col["wall"])
    _fill_polygons(img, pts, [b[:, 0] for b, p in zip(world._barriers, world._barrier_present) if p],
                   col["barrier"])
    if world.body_specs:
        pos, ang = world.body_positions(), world.body_angles()
        for i, spec in enumerate(world.body_specs):
            v = geometry.outline(spec.shape, spec.size)
            if v is None:
                _fill_discs(img, pts, pos[i:i + 1], spec.size / 2, col["body"])
            else:
                for piece in geometry.convex_pieces(spec.shape, spec.size):
                    poly = geometry.transform(piece[None], pos[i:i + 1], ang[i:i + 1])[0]
                    _fill_polygons(img, pts, [poly], col["body"])
    if world.n_robots:
        rp, rh = world.robot_positions(), world.robot_headings()
        r = world.robot_spec.radius
        _fill_discs(img, pts, rp, r, col["robot"])
        tips = rp + 0.6 * r * np.stack([np.cos(rh), np.sin(rh)], axis=1)
        _fill_discs(img, pts, tips, 0.3 * r, col["robot_heading"])
    return img.reshape(shape + (3,))
