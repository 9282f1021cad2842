"""numba kernels of :mod:`harness.sim.compiled` (imported only when that renderer is asked for).

Module-level functions, so numba caches their machine code on disk (``cache=True``) and a
new process loads it instead of compiling again.
"""

import math

import numba
import numpy as np

# error_model="numpy": x / 0 is IEEE inf or NaN, as in numpy, not an exception
jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@jit
def npmin(a, b):
    # np.minimum: NaN if either is NaN
    if a != a or b != b:
        return math.nan
    return a if a <= b else b


@jit
def npmax(a, b):
    if a != a or b != b:
        return math.nan
    return a if a >= b else b


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def column_hits(o0, o1, d0, d1, box_uv, box_cuv, box_h, edges, circ_c, circ_q, exclude, t,
                same_origin, p_buf, cc_buf, hit_idx):
    """Distance along one ray to every shape, in ray_hits' group order (boxes, edges,
    circles), into t; each as geometry.ray_boxes / ray_segments / ray_circles computes it.
    Returns how many are finite, their indices (ascending) in hit_idx. The terms that
    depend on the origin alone (p_buf, cc_buf) are kept from the previous ray when
    ``same_origin`` (a camera's columns share their robot's origin): the same numbers."""
    nb = box_h.shape[0] // 2
    if not same_origin:
        for c in range(2 * nb):
            p_buf[c] = (o0 * box_uv[0, c] + o1 * box_uv[1, c]) - box_cuv[c]
        oo = o0 * o0 + o1 * o1
        for j in range(circ_c.shape[1]):
            cc = oo - 2.0 * (o0 * circ_c[0, j] + o1 * circ_c[1, j])
            cc += circ_q[j]
            cc_buf[j] = cc
    k = 0
    for j in range(nb):
        near0 = 0.0
        far0 = 0.0
        near1 = 0.0
        far1 = 0.0
        for s in range(2):
            c = j + s * nb
            p = p_buf[c]
            inv = 1.0 / (d0 * box_uv[0, c] + d1 * box_uv[1, c])
            lo = (-box_h[c] - p) * inv
            hi = (box_h[c] - p) * inv
            if s == 0:
                near0, far0 = npmin(lo, hi), npmax(lo, hi)
            else:
                near1, far1 = npmin(lo, hi), npmax(lo, hi)
        tt = npmax(npmax(near0, near1), 0.0)
        t_far = npmin(far0, far1)
        t[k] = tt if t_far >= tt else math.inf
        k += 1
    ne = edges.shape[0]
    first = k
    best = math.inf
    jbest = -1
    for j in range(ne):
        a0, a1 = edges[j, 0, 0], edges[j, 0, 1]
        e0, e1 = edges[j, 1, 0] - a0, edges[j, 1, 1] - a1
        denom = d0 * e1 + d1 * (-e0)
        t_num = (a0 * e1 - a1 * e0) - (o0 * e1 + o1 * (-e0))
        u_num = (a0 * d1 + a1 * (-d0)) - (o0 * d1 - o1 * d0)
        inv = 1.0 / denom
        tt = t_num * inv
        u = u_num * inv
        ok = tt >= 0 and u >= 0 and u <= 1 and math.isfinite(inv)
        t[k] = tt if ok else math.inf
        if t[k] < best:
            best, jbest = t[k], j
        k += 1
    if jbest >= 0:
        # the first edge met is an exit: the ray started inside the body (reads 0)
        e0 = edges[jbest, 1, 0] - edges[jbest, 0, 0]
        e1 = edges[jbest, 1, 1] - edges[jbest, 0, 1]
        if d0 * e1 - d1 * e0 > 0:
            t[first + jbest] = 0.0
    nc = circ_c.shape[1]
    od = o0 * d0 + o1 * d1
    # selects, not branches, so the loop over the circles vectorises (circ_c is (2, c))
    for j in range(nc):
        b = od - (d0 * circ_c[0, j] + d1 * circ_c[1, j])
        cc = cc_buf[j]
        disc = b * b
        disc -= cc
        tt = -(b + math.sqrt(max(disc, 0.0)))
        tt = tt if (disc >= 0) & (tt >= 0) else math.inf
        tt = 0.0 if cc < 0 else tt
        t[k + j] = math.inf if j == exclude else tt
    n_hit = 0
    for k in range(t.shape[0]):
        if t[k] < math.inf:
            hit_idx[n_hit] = k
            n_hit += 1
    return n_hit


@jit
def zone_interval(o0, o1, d0, d1, zc, zr, zh):
    """Zone.ray_interval for one ray: (t_in, t_out), t_in > t_out where it misses;
    a disc zone when zr >= 0, else a box of half extents zh."""
    f0, f1 = o0 - zc[0], o1 - zc[1]
    if zr >= 0:
        b = f0 * d0 + f1 * d1
        disc = b * b - ((f0 * f0 + f1 * f1) - zr ** 2)
        if disc >= 0:
            root = math.sqrt(disc)
            return -b - root, -b + root
        return math.inf, -math.inf
    near = -math.inf
    far = math.inf
    for k in range(2):
        inv = 1.0 / (d0 if k == 0 else d1)
        fk = f0 if k == 0 else f1
        lo = (-zh[k] - fk) * inv
        hi = (zh[k] - fk) * inv
        a, b = npmin(lo, hi), npmax(lo, hi)
        near = max(near, -math.inf if a != a else a)   # nan_to_num(nan=-inf), then max
        far = min(far, math.inf if b != b else b)
    return near, far


@jit
def render(o, d, cos_w, y, cam_z, max_range, n_layers,
           box_uv, box_cuv, box_h, edges, circ_c, circ_q, exclude,
           label, top, zone_c, zone_r, zone_h, zone_label, sky, floor_label, palette, lab, rgb):
    """Columns r = robot * W + w (robot-major, as the numpy renderer lays them out)."""
    m = o.shape[0]
    n, H, W = lab.shape
    K = label.shape[0]
    t = np.empty(K)
    hit_idx = np.empty(K, np.int64)
    p_buf = np.empty(box_h.shape[0])
    cc_buf = np.empty(circ_c.shape[1])
    n_seen = np.zeros(m, np.int64)
    # per layer, then column (a row's columns lie side by side: the pixel loop vectorises)
    ll = np.zeros((n_layers, m), np.int8)
    llo = np.full((n_layers, m), math.inf)
    lhi = np.full((n_layers, m), -math.inf)
    for r in range(m):
        same = r > 0 and o[r, 0] == o[r - 1, 0] and o[r, 1] == o[r - 1, 1]
        n_hit = column_hits(o[r, 0], o[r, 1], d[r, 0], d[r, 1], box_uv, box_cuv, box_h, edges,
                            circ_c, circ_q, exclude[r], t, same, p_buf, cc_buf, hit_idx)
        # layers: the nearest, then the nearest taller than all before, ... (over the
        # finite hits, in the same order: the same first minimum)
        floor_of_last = 0.0
        for layer in range(n_layers):
            best = math.inf
            jb = -1
            for q in range(n_hit):
                k = hit_idx[q]
                if top[k] > floor_of_last and t[k] < best:
                    best, jb = t[k], k
            if jb < 0 or not best <= max_range:
                break
            # the rows the layer covers: y in [lo, hi] (the numpy renderer's test)
            s = n_seen[r]
            depth = best * cos_w[r % W]
            ll[s, r] = label[jb]
            llo[s, r] = (0.0 - cam_z) / depth
            lhi[s, r] = math.inf if top[jb] == math.inf else (top[jb] - cam_z) / depth
            n_seen[r] = s + 1
            floor_of_last = max(floor_of_last, top[jb])
    # where each row below the horizon meets the floor, along column w's ray (as the
    # numpy renderer: depth cam_z / -y, then / cos of the column's angle)
    dist = np.empty((H, W))
    for i in range(H):
        if y[i] < 0:
            depth = cam_z / -y[i]
            for w in range(W):
                dist[i, w] = depth / cos_w[w]
    # the zones' stretch of each column's ray (Zone.ray_interval)
    nz = zone_label.shape[0]
    z_in = np.empty((nz, m))
    z_out = np.empty((nz, m))
    for r in range(m):
        for z in range(nz):
            z_in[z, r], z_out[z, r] = zone_interval(o[r, 0], o[r, 1], d[r, 0], d[r, 1],
                                                    zone_c[z], zone_r[z], zone_h[z])
    # Every pixel painted in the numpy renderer's order: sky; below the horizon the
    # floor, its zones and sky beyond the range; then the layers, farthest first. Each
    # step is one pass of selects over a row's columns (contiguous: they vectorise;
    # indices rather than slices, which would cost a view each).
    row = np.empty(W, np.int8)
    for a in range(n):
        base = a * W
        for i in range(H):
            yi = y[i]
            if yi < 0 and cam_z > 0:
                for w in range(W):
                    row[w] = floor_label
                for z in range(nz):
                    zl = zone_label[z]
                    for w in range(W):
                        dw = dist[i, w]
                        inside = (dw >= z_in[z, base + w]) & (dw <= z_out[z, base + w])
                        row[w] = zl if inside else row[w]
                for w in range(W):
                    row[w] = sky if dist[i, w] > max_range else row[w]
            else:
                for w in range(W):
                    row[w] = sky
            for s in range(n_layers - 1, -1, -1):
                # layers a column does not see have lo = +inf: never covered
                for w in range(W):
                    cover = (yi >= llo[s, base + w]) & (yi <= lhi[s, base + w])
                    row[w] = ll[s, base + w] if cover else row[w]
            for w in range(W):
                v = row[w]
                lab[a, i, w] = v
                for c in range(3):
                    rgb[a, i, w, c] = palette[v, c]


@jit
def disc_tops(labels, rgb, colour, pos, dcos, dsin, cos_col, neg_depth, below, food_pos, food_r2,
              food_label, floor_label, first_zone):
    """Paint ``food_label`` (and ``colour`` into rgb) where a row below the horizon meets a
    disc's top plane inside the disc and shows sky, floor or a floor zone (the task's
    _paint_food_tops). dcos, dsin (n, W): the columns' directions, computed by numpy."""
    n, W = dcos.shape
    nk = food_pos.shape[0]
    hb = below.shape[0]
    for i in range(n):
        for w in range(W):
            d0, d1 = dcos[i, w], dsin[i, w]
            for k in range(nk):
                f0 = pos[i, 0] - food_pos[k, 0]
                f1 = pos[i, 1] - food_pos[k, 1]
                b = d0 * f0 + d1 * f1
                disc = b * b - ((f0 * f0 + f1 * f1) - food_r2)
                if not disc > 0:
                    continue
                root = math.sqrt(disc)
                d_in = max(-b - root, 0.0) * cos_col[w]
                d_out = (-b + root) * cos_col[w]
                for j in range(hb):
                    if neg_depth[j] >= -d_out and neg_depth[j] <= -d_in:
                        v = labels[i, below[j], w]
                        if v <= floor_label or v >= first_zone:
                            labels[i, below[j], w] = food_label
                            for c in range(3):
                                rgb[i, below[j], w, c] = colour[c]


@jit
def ray_cast_worlds(o, d, max_range, box_uv, box_cuv, box_h, box_absent, edges, circ_c, circ_q,
                    exclude, cls, ids, dist, hit_cls, hit_id):
    """World.ray_cast's nearest hit per ray (strict < from max_range, in group order), for N
    worlds of one layout (one world: N = 1): o, d (N, m, 2); the shapes stacked per world
    (box_uv (N, 2, 2b), box_cuv and box_h (N, 2b), edges (N, e, 2, 2), circ_c (N, 2, c),
    circ_q (N, c)); boxes with box_absent[i, j] (removed barriers) are never hit. Results
    (N, m) into dist, hit_cls, hit_id."""
    n_w, m = o.shape[0], o.shape[1]
    nb = box_h.shape[1] // 2
    K = cls.shape[0]
    t = np.empty(K)
    hit_idx = np.empty(K, np.int64)
    p_buf = np.empty(box_h.shape[1])
    cc_buf = np.empty(circ_c.shape[2])
    for i in range(n_w):
        uv, cuv, h, e, cc, cq = box_uv[i], box_cuv[i], box_h[i], edges[i], circ_c[i], circ_q[i]
        for r in range(m):
            same = r > 0 and o[i, r, 0] == o[i, r - 1, 0] and o[i, r, 1] == o[i, r - 1, 1]
            n_hit = column_hits(o[i, r, 0], o[i, r, 1], d[i, r, 0], d[i, r, 1], uv, cuv, h, e,
                                cc, cq, exclude[r], t, same, p_buf, cc_buf, hit_idx)
            best = max_range
            jb = -1
            for q in range(n_hit):
                k = hit_idx[q]
                if k < nb and box_absent[i, k]:
                    continue
                if t[k] < best:
                    best, jb = t[k], k
            dist[i, r] = best
            hit_cls[i, r] = cls[jb] if jb >= 0 else 0   # HIT_NONE
            hit_id[i, r] = ids[jb] if jb >= 0 else -1
