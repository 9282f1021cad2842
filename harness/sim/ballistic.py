"""The ball's free flight, shared by every backend (features "vertical" and "ball").

Pure functions on numpy arrays (this module imports nothing of the package): the exact constant-gravity flight of a sphere with
floor bounces solved at the time of impact (:func:`fly_ball`), and the distances
from the ball's centre to walls (oriented boxes with a top) and to robots (upright
cylinders) that say when the ball is in free flight. pymunk's 2.5D ball is built on
them; pybullet uses them for its analytic ballistic phase (the ball far from
everything but the floor), so a flight and a floor bounce are the same numbers on
both backends, and only contacts with robots, walls and bodies are the engines' own.
"""

from __future__ import annotations

import math

import numpy as np

def fly_ball(p: np.ndarray, v: np.ndarray, tau: float, g: float, r: float, e: float) -> bool:
    """Free flight of the ball for ``tau`` s in place, bouncing on the floor at the exact time
    of impact. Returns whether it touched the floor."""
    p[0] += v[0] * tau
    p[1] += v[1] * tau
    z0, vz0 = float(p[2]), float(v[2])
    z1 = z0 + vz0 * tau - 0.5 * g * tau * tau
    if z1 > r:
        p[2], v[2] = z1, vz0 - g * tau
        return False
    if z0 <= r:
        t = 0.0
    elif g > 0:
        t = (vz0 + math.sqrt(vz0 * vz0 + 2.0 * g * (z0 - r))) / g
    else:
        t = (z0 - r) / -vz0
    t = min(max(t, 0.0), tau)
    vz = vz0 - g * t
    if vz < 0:
        vz = -e * vz
    rest = tau - t
    z = r + vz * rest - 0.5 * g * rest * rest
    # A bounce too small to leave the floor within the step: the ball rests (and rolls) on it.
    p[2], v[2] = (z, vz - g * rest) if z >= r else (r, 0.0)
    return True


def box_gaps(walls, p: np.ndarray):
    """The ball centre against every box: (local coordinates (2b,), offsets from the closest
    point (2b,) and above the top (b,), squared distances (b,))."""
    (uv, c_uv, half), top = walls
    b = len(top)
    local = p[:2] @ uv - c_uv
    off = local - np.minimum(np.maximum(local, -half), half)   # np.clip's numbers, less its wrapper
    above = np.maximum(p[2] - top, 0.0)
    return local, off, above, off[:b] ** 2 + off[b:] ** 2 + above ** 2


def cylinder_gaps(pos: np.ndarray, z: np.ndarray, radius, height, p: np.ndarray):
    """The ball centre against upright cylinders at ``pos`` (n, 2) from ``z`` to ``z + height``:
    (planar offsets (n, 2), their lengths, distance outside the rim, vertical offset from the
    closest point, squared distances). ``radius`` and ``height`` are scalars or (n,)."""
    d = p[:2] - pos
    rho = np.hypot(d[:, 0], d[:, 1])
    out = np.maximum(rho - radius, 0.0)
    dz = p[2] - np.minimum(np.maximum(p[2], z), z + height)
    return d, rho, out, dz, out * out + dz * dz
