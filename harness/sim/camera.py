"""Robot cameras: a backend-free ray-cast column renderer (the fast path).

Each robot carries a pinhole camera on its top, looking along its heading. One
batched ray cast per image column (all robots' columns in one call) finds what
the column sees in the plane; each pixel row then shows, nearest first, the
first object whose vertical extent covers it. Objects lower than what stands
behind them do not hide it (food 0.7 m high does not hide a wall behind it), so
up to ``layers`` hits per column are kept, each taller than the one before.
Rows below the horizon that no object covers show the floor at the point they
look at, coloured by the floor zone there (nest, goal, button). Rows above show
the sky. Every pixel carries a label (LABELS), so rewards can count food or
nest pixels exactly; colours come from the labels.

Units: images are (n_robots, height, width, 3) uint8, row 0 at the top, column
0 at the left of the robot's view.

The renderer takes the world as an argument and uses only its public queries
(``ray_hits``, poses, zones); it imports the hit classes from
:mod:`harness.sim.hits`, not the world interface, which calls it from
``World.robot_cameras`` (see :mod:`harness.sim` for the import order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.config import option
from harness.sim.hits import HIT_BARRIER, HIT_BODY, HIT_NONE, HIT_ROBOT, HIT_WALL

# Pixel labels. Zones get labels from ZONE_LABELS by name; other zones are "zone".
SKY, FLOOR, WALL, DOOR, ROBOT, FOOD, NEST, GOAL, BUTTON, ZONE = range(10)
LABELS = ("sky", "floor", "wall", "door", "robot", "food", "nest", "goal", "button", "zone")
ZONE_LABELS = {"nest": NEST, "goal": GOAL, "button": BUTTON}
_LABEL_OF_HIT = np.array([SKY, WALL, DOOR, ROBOT, FOOD])   # indexed by HIT_* class
assert (HIT_NONE, HIT_WALL, HIT_BARRIER, HIT_ROBOT, HIT_BODY) == (0, 1, 2, 3, 4)

PALETTE = np.array([
    (135, 190, 235),   # sky
    (200, 195, 180),   # floor
    (90, 90, 90),      # wall
    (170, 60, 40),     # door
    (40, 90, 200),     # robot
    (240, 170, 20),    # food
    (150, 150, 210),   # nest
    (90, 190, 90),     # goal
    (230, 80, 80),     # button
    (200, 200, 120),   # other zone
], dtype=np.uint8)


@dataclass
class CameraSpec:
    """A robot camera (``--set task.camera_*`` in tasks that use one)."""

    width: int = option(128, "Image width in pixels (thesis: 128).")
    height: int = option(128, "Image height in pixels (thesis: 128).")
    fov_deg: float = option(90.0, "Horizontal field of view, degrees (thesis: 90).")
    max_range: float = option(60.0, "Farthest distance seen, m (beyond it: sky/floor).")
    mount_height: float | None = option(None, "Camera height above the floor, m (default: the robot's top).")
    layers: int = option(3, "Objects kept per column, each taller than the nearer one.")
    renderer: str = option("raycast", "raycast (fast path, every backend), compiled (the same ray cast "
                           "compiled with numba, the 'fast' extra; agrees with raycast to the last digits) "
                           "or native (engine renderer, backends with the camera_native feature).",
                           choices=("raycast", "compiled", "native"))


def _pinhole(spec: CameraSpec):
    """Horizontal offsets x_j and vertical slopes y_i of the pixel centres on the image plane."""
    tan_h = math.tan(math.radians(spec.fov_deg) / 2)
    x = (1 - 2 * (np.arange(spec.width) + 0.5) / spec.width) * tan_h      # + is left
    y = (1 - 2 * (np.arange(spec.height) + 0.5) / spec.height) * tan_h * spec.height / spec.width
    return x, y


def render_raycast(world, spec: CameraSpec, labels: bool = False):
    n = world.n_robots
    W, H = spec.width, spec.height
    pos, head = world.robot_positions(), world.robot_headings()
    cam_z = spec.mount_height if spec.mount_height is not None else world.robot_spec.height
    x, y = _pinhole(spec)
    col_off = np.arctan(x)                                   # (W,)
    ang = (head[:, None] + col_off[None, :]).reshape(-1)     # (n*W,)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    o = np.repeat(pos, W, axis=0)
    owner = np.repeat(np.arange(n), W)
    cos_off = np.tile(np.cos(col_off), n)                    # depth = distance * cos_off
    m = len(o)

    # Gather every hit of every column; keep the nearest, then the nearest taller one, ...
    groups = world.ray_hits(o, d, exclude_robot=owner, robot_positions=pos)
    if groups:
        t = np.concatenate([g[0] for g in groups], axis=1)
        klass = np.concatenate([g[1] for g in groups])
        top = np.concatenate([g[3] for g in groups])
    else:
        t, klass, top = np.full((m, 0), np.inf), np.zeros(0, int), np.zeros(0)
    rows = np.arange(m)
    layer_t, layer_label, layer_top = [], [], []
    floor_of_last = np.zeros(m)
    for layer in range(spec.layers):
        if t.shape[1] == 0:
            break
        # Every object stands above the floor, so the first layer sees them all.
        masked = t if layer == 0 and (top > 0).all() else np.where(
            top[None, :] > floor_of_last[:, None], t, np.inf)
        j = np.argmin(masked, axis=1)
        tj = masked[rows, j]
        # Beyond max_range nothing is seen: when the nearest candidate lies beyond it, so
        # do all the others (the same as masking t beyond max_range first).
        hit = tj <= spec.max_range
        if not hit.any():
            break
        layer_t.append(np.where(hit, tj, np.inf))
        layer_label.append(np.where(hit, _LABEL_OF_HIT[klass[j]], SKY))
        layer_top.append(np.where(hit, top[j], 0.0))
        # The next layer must be taller than this one to be seen over it.
        floor_of_last = np.where(hit, np.maximum(floor_of_last, top[j]), np.inf)

    # Floor: each row below the horizon looks at the floor at depth cam_z / -y.
    img = np.full((m, H), SKY, np.int8)
    below = y < 0
    if below.any() and cam_z > 0:
        depth = cam_z / -y[below]                            # (Hb,)
        dist = depth[None, :] / cos_off[:, None]             # (m, Hb) along the column
        floor = np.full(dist.shape, FLOOR, np.int8)
        for name, zone in world.zones.items():
            # A zone covers one interval of each column's floor: compare, no points.
            t_in, t_out = zone.ray_interval(o, d)
            inside = (dist >= t_in[:, None]) & (dist <= t_out[:, None])
            floor[inside] = ZONE_LABELS.get(name, ZONE)
        floor[dist > spec.max_range] = SKY
        img[:, below] = floor
    # Objects, farthest layer first so nearer ones paint over it.
    for lt, ll, ltop in reversed(list(zip(layer_t, layer_label, layer_top))):
        depth = lt * cos_off
        with np.errstate(divide="ignore", invalid="ignore"):
            lo = (0.0 - cam_z) / depth
            hi = np.where(np.isinf(ltop), np.inf, (ltop - cam_z) / depth)
        cover = (y[None, :] >= lo[:, None]) & (y[None, :] <= hi[:, None]) & np.isfinite(depth)[:, None]
        img = np.where(cover, ll[:, None].astype(np.int8), img)
    lab = img.reshape(n, W, H).transpose(0, 2, 1)            # (n, H, W)
    rgb = np.take(PALETTE, lab, axis=0)                      # as PALETTE[lab], faster
    return (rgb, lab) if labels else rgb


def pixel_fractions(label_images: np.ndarray, label: int) -> np.ndarray:
    """(n,) share of each robot's pixels with ``label`` (e.g. FOOD, NEST)."""
    return (label_images == label).mean(axis=(1, 2))
