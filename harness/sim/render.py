"""Top-view drawing of any :class:`harness.sim.physics.World` into a numpy image.

Pure numpy rasterisation (no engine, no window), so every backend draws the
same picture and ``render_mode="rgb_array"`` works headless; a few ms a frame, so
``render_mode="human"`` (:mod:`harness.sim.window`) can show it live.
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


class _Canvas:
    """The image and its pixel centres in world metres (row 0 at the top: y up). Each shape
    is tested against the pixels of its bounding box only, so a frame costs about the
    shapes' area rather than shapes x image: collective_transport's 600 x 600 view took
    1.6 s when every shape met every pixel, 9 ms so (benchmarks/perf/bench_top_view.py,
    docs/notes/2026-12-speed.md), and a live window at 10 frames a second needs under 100 ms."""

    def __init__(self, bounds, px_per_m: float, floor):
        self.x0, self.y0, x1, self.y1 = bounds
        self.px = px_per_m
        self.w = max(1, int(round((x1 - self.x0) * px_per_m)))
        self.h = max(1, int(round((self.y1 - self.y0) * px_per_m)))
        self.img = np.empty((self.h, self.w, 3), np.uint8)
        self.img[:] = floor

    def window(self, low, high):
        """(row slice, column slice, (n, 2) pixel centres) of the pixels whose centres may
        lie in the box ``low``..``high`` (world x, y); None when it misses the image."""
        c0 = max(0, int(np.floor((low[0] - self.x0) * self.px - 0.5)))
        c1 = min(self.w, int(np.ceil((high[0] - self.x0) * self.px + 0.5)))
        r0 = max(0, int(np.floor((self.y1 - high[1]) * self.px - 0.5)))
        r1 = min(self.h, int(np.ceil((self.y1 - low[1]) * self.px + 0.5)))
        if c0 >= c1 or r0 >= r1:
            return None
        xs = self.x0 + (np.arange(c0, c1) + 0.5) / self.px
        ys = self.y1 - (np.arange(r0, r1) + 0.5) / self.px
        gx, gy = np.meshgrid(xs, ys)
        return slice(r0, r1), slice(c0, c1), np.stack([gx.ravel(), gy.ravel()], axis=1)

    def paint(self, low, high, inside, colour) -> None:
        """Colour the pixels of the box ``low``..``high`` where ``inside(points)`` holds."""
        found = self.window(np.asarray(low, float), np.asarray(high, float))
        if found is None:
            return
        rows, cols, pts = found
        mask = inside(pts).reshape(rows.stop - rows.start, cols.stop - cols.start)
        self.img[rows, cols][mask] = colour  # a view of img: the assignment lands there

    def polygons(self, polys, colour) -> None:
        for poly in polys:
            poly = np.asarray(poly, float)
            self.paint(poly.min(axis=0), poly.max(axis=0),
                       lambda p, q=poly: geometry.points_in_polygons(p, q[None])[:, 0], colour)

    def discs(self, centers, radii, colour) -> None:
        centers = np.asarray(centers, float).reshape(-1, 2)
        for c, r in zip(centers, np.broadcast_to(radii, (len(centers),))):
            self.paint(c - r, c + r,
                       lambda p, c=c, r=r: np.einsum("nk,nk->n", p - c, p - c) <= r * r, colour)


def _zone_box(zone, bounds):
    if zone.radius is not None:
        return zone.center - zone.radius, zone.center + zone.radius
    if zone.half_extents is not None:
        return zone.center - zone.half_extents, zone.center + zone.half_extents
    return np.asarray(bounds[:2], float), np.asarray(bounds[2:], float)


def draw_top(world, px_per_m: float, colours: dict) -> np.ndarray:
    col = {**DEFAULT_COLOURS, **colours}
    canvas = _Canvas(world.bounds, px_per_m, col["floor"])
    for name, z in world.zones.items():
        c = col["zone"].get(name, (200, 200, 120)) if isinstance(col["zone"], dict) else col["zone"]
        low, high = _zone_box(z, world.bounds)
        canvas.paint(low, high, z.contains, c)
    canvas.polygons([w[:, 0] for w in world._walls], col["wall"])
    canvas.polygons([b[:, 0] for b, p in zip(world._barriers, world._barrier_present) if p],
                    col["barrier"])
    if world.body_specs:
        pos, ang = world.body_positions(), world.body_angles()
        for i, spec in enumerate(world.body_specs):
            v = geometry.outline(spec.shape, spec.size)
            if v is None:
                canvas.discs(pos[i:i + 1], spec.size / 2, col["body"])
            else:
                for piece in geometry.convex_pieces(spec.shape, spec.size):
                    poly = geometry.transform(piece[None], pos[i:i + 1], ang[i:i + 1])[0]
                    canvas.polygons([poly], col["body"])
    if world.n_robots:
        rp, rh = world.robot_positions(), world.robot_headings()
        r = world.robot_spec.radius
        canvas.discs(rp, r, col["robot"])
        tips = rp + 0.6 * r * np.stack([np.cos(rh), np.sin(rh)], axis=1)
        canvas.discs(tips, 0.3 * r, col["robot_heading"])
    return canvas.img
