"""Compiled inner loops of the receiver-hand search (`metrics.hand_surface`, `metrics.take`),
of the hand's surface sampling (`robot.hand`) and of the grasp executor's finger check
(`sim.grasp_execution.points_in_fingers`).

Each kernel is the loop form of one NumPy expression evaluated on arrays of (hands x samples
x boxes or contacts, or points x points): the same arithmetic, point by point, so no
temporaries of that size are built and a loop stops as soon as its answer is known (a
contact found covered, a box too far to matter). They are compiled once per machine by
Numba (``cache=True``: the compiled code is kept beside this file, or in Numba's user cache
when that is not writable) and take plain arrays only; the callers check their inputs.
`tests/test_kernels.py` checks each against a brute-force NumPy form.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def box_clearance(
    points, centre_box, R_box, half_box, diag_box, centres, radius_m
):  # pragma: no cover
    """(U,) float64: the least signed distance (metres, negative inside) from each hand's
    points (U, N, 3) to B boxes (world centres (B, 3), rotations world <- box (B, 3, 3), half
    extents (B, 3), half diagonals (B,)); a box farther than ``radius_m`` plus its half
    diagonal from a hand's centre (U, 3) gives that hand the lower bound instead. A point that
    cannot come nearer than the best so far is not tested: the same minimum, to the bit."""
    U, N, B = points.shape[0], points.shape[1], centre_box.shape[0]
    out = np.full(U, np.inf)
    for u in range(U):
        best = np.inf
        for b in range(B):
            dx = centres[u, 0] - centre_box[b, 0]
            dy = centres[u, 1] - centre_box[b, 1]
            dz = centres[u, 2] - centre_box[b, 2]
            gap = np.sqrt(dx * dx + dy * dy + dz * dz) - radius_m - diag_box[b]
            if gap > 0.0:
                best = min(best, gap)
                continue
            for n in range(N):
                px = np.float64(points[u, n, 0]) - centre_box[b, 0]
                py = np.float64(points[u, n, 1]) - centre_box[b, 1]
                pz = np.float64(points[u, n, 2]) - centre_box[b, 2]
                # a point's signed distance is at least its distance to the centre less the
                # half diagonal, so one farther than the best so far plus the half diagonal
                # (and a margin far above rounding) cannot lower the minimum
                reach = best + diag_box[b] + 1e-9
                if px * px + py * py + pz * pz > reach * reach:
                    continue
                lx = abs(px * R_box[b, 0, 0] + py * R_box[b, 1, 0] + pz * R_box[b, 2, 0])
                ly = abs(px * R_box[b, 0, 1] + py * R_box[b, 1, 1] + pz * R_box[b, 2, 1])
                lz = abs(px * R_box[b, 0, 2] + py * R_box[b, 1, 2] + pz * R_box[b, 2, 2])
                lx -= half_box[b, 0]
                ly -= half_box[b, 1]
                lz -= half_box[b, 2]
                ox, oy, oz = max(lx, 0.0), max(ly, 0.0), max(lz, 0.0)
                sd = np.sqrt(ox * ox + oy * oy + oz * oz) + min(max(max(lx, ly), lz), 0.0)
                best = min(best, sd)
        out[u] = best
    return out


@njit(cache=True)
def _grid_value(x, y, z, origin, inv_cell, cell, shape, values):  # pragma: no cover
    """The field's float32 value at one float32 point (`grid_distance`'s definition)."""
    zero, half = np.float32(0.0), np.float32(0.5)
    idx = 0
    lo = zero
    hi = zero
    for a in range(3):
        p = x if a == 0 else (y if a == 1 else z)
        f = (p - origin[a]) * inv_cell
        fc = min(max(f, zero), np.float32(shape[a] - 1))
        i = np.int64(np.int32(fc + half))
        idx = idx * shape[a] + i
        r = abs(f - fc)
        lo = max(lo, r)
        hi = hi + r
    v = values[idx]
    if hi != zero:
        v = max(cell * lo, v - cell * hi)
    return v


@njit(cache=True)
def grid_distance(points, origin, inv_cell, cell, shape, values):  # pragma: no cover
    """(M,) float32 signed distances of the (M, 3) float32 points on a grid field (float32
    ``origin`` (3,), ``inv_cell`` = 1 / ``cell``, ``shape`` (3,) int, ``values`` flat): the
    nearest cell's value; outside the grid the larger of ``cell`` times the L-inf offset
    beyond it and the border value less ``cell`` times the L1 offset (float32 throughout,
    as `hand_surface.ObjectField.distance` defines it)."""
    M = points.shape[0]
    out = np.empty(M, np.float32)
    for m in range(M):
        out[m] = _grid_value(
            points[m, 0], points[m, 1], points[m, 2], origin, inv_cell, cell, shape, values
        )
    return out


@njit(cache=True)
def sphere_trace(
    rel, start, normal, s_max, iters, eps, origin, inv_cell, cell, shape, values
):  # pragma: no cover
    """(U,) float64 standoffs of `hand_surface.approach`, hand by hand: from ``s_max`` each
    step moves hand u in by its nearest sample's field value less ``eps`` (at least 0, at
    most what is left), until a step is under a tenth of ``eps`` or ``iters`` steps are
    done. The samples sit at float32(``start`` + s ``normal``) + ``rel`` (float32 (U, N,
    3)); the arithmetic is the NumPy form's, precision for precision."""
    U, N = rel.shape[0], rel.shape[1]
    out = np.full(U, s_max)
    eps32 = np.float32(eps)
    zero = np.float32(0.0)
    for u in range(U):
        s = s_max
        for _ in range(iters):
            x = np.float32(start[u, 0] + s * normal[u, 0])
            y = np.float32(start[u, 1] + s * normal[u, 1])
            z = np.float32(start[u, 2] + s * normal[u, 2])
            d = np.float32(np.inf)
            for n in range(N):
                v = _grid_value(
                    x + rel[u, n, 0],
                    y + rel[u, n, 1],
                    z + rel[u, n, 2],
                    origin,
                    inv_cell,
                    cell,
                    shape,
                    values,
                )
                d = min(d, v)
            step = min(np.float64(max(d - eps32, zero)), s)
            s -= step
            if not step > 0.1 * eps:
                break
        out[u] = s
    return out


@njit(cache=True)
def covered(hand, near, contacts, radius_m):  # pragma: no cover
    """(U, K) bool: which contacts (K, 3) lie within ``radius_m`` of each hand's points
    (U, N, 3) flagged ``near`` (U, N), all in one frame (differences taken in float64)."""
    U, N, K = hand.shape[0], hand.shape[1], contacts.shape[0]
    r2 = radius_m * radius_m
    out = np.zeros((U, K), np.bool_)
    idx = np.empty(N, np.int64)
    for u in range(U):
        P = 0
        for n in range(N):
            if near[u, n]:
                idx[P] = n
                P += 1
        for k in range(K):
            cx, cy, cz = contacts[k, 0], contacts[k, 1], contacts[k, 2]
            for p in range(P):
                n = idx[p]
                dx = np.float64(hand[u, n, 0]) - cx
                dy = np.float64(hand[u, n, 1]) - cy
                dz = np.float64(hand[u, n, 2]) - cz
                if dx * dx + dy * dy + dz * dz <= r2:
                    out[u, k] = True
                    break
    return out


@njit(cache=True)
def posed_points(T_hand_link, A, origin, link, points_link):  # pragma: no cover
    """(U, N, 3) float32 world points ``A (T_hand_link[link] p) + origin`` of N samples
    (``points_link`` (N, 3) in their link's frame, ``link`` (N,) their link index) for U hand
    poses: link transforms (U, L, 4, 4), linear maps ``A`` (U, 3, 3), offsets (U, 3);
    products in float64, rounded once (`hand_surface.surface_world`)."""
    U, L, N = T_hand_link.shape[0], T_hand_link.shape[1], link.shape[0]
    out = np.empty((U, N, 3), np.float32)
    G = np.empty((L, 3, 3))
    g = np.empty((L, 3))
    for u in range(U):
        for m in range(L):
            for i in range(3):
                for j in range(3):
                    G[m, i, j] = (
                        A[u, i, 0] * T_hand_link[u, m, 0, j]
                        + A[u, i, 1] * T_hand_link[u, m, 1, j]
                        + A[u, i, 2] * T_hand_link[u, m, 2, j]
                    )
                g[m, i] = (
                    A[u, i, 0] * T_hand_link[u, m, 0, 3]
                    + A[u, i, 1] * T_hand_link[u, m, 1, 3]
                    + A[u, i, 2] * T_hand_link[u, m, 2, 3]
                    + origin[u, i]
                )
        for n in range(N):
            m = link[n]
            x, y, z = points_link[n, 0], points_link[n, 1], points_link[n, 2]
            for i in range(3):
                out[u, n, i] = G[m, i, 0] * x + G[m, i, 1] * y + G[m, i, 2] * z + g[m, i]
    return out


@njit(cache=True)
def farthest_points(points, centroid, n):  # pragma: no cover
    """(n,) int64 indices of farthest-point selection on (M, 3) float64 points (n <= M),
    starting from the point farthest from ``centroid`` (3,); Euclidean distances summed in
    x, y, z order, the first maximum on ties (as `numpy.argmax`)."""
    M = points.shape[0]
    c0, c1, c2 = centroid[0], centroid[1], centroid[2]
    out = np.empty(n, np.int64)
    best, k = -1.0, 0
    for m in range(M):
        dx, dy, dz = points[m, 0] - c0, points[m, 1] - c1, points[m, 2] - c2
        d = np.sqrt(dx * dx + dy * dy + dz * dz)
        if d > best:
            best, k = d, m
    out[0] = k
    d = np.empty(M)
    for m in range(M):
        dx = points[m, 0] - points[k, 0]
        dy = points[m, 1] - points[k, 1]
        dz = points[m, 2] - points[k, 2]
        d[m] = np.sqrt(dx * dx + dy * dy + dz * dz)
    for i in range(1, n):
        best, k = -1.0, 0
        for m in range(M):
            if d[m] > best:
                best, k = d[m], m
        out[i] = k
        for m in range(M):
            dx = points[m, 0] - points[k, 0]
            dy = points[m, 1] - points[k, 1]
            dz = points[m, 2] - points[k, 2]
            e = np.sqrt(dx * dx + dy * dy + dz * dz)
            if e < d[m]:
                d[m] = e
    return out


@njit(cache=True)
def points_in_boxes(points, centre_box, R_box, half_box):  # pragma: no cover
    """(K,) int64: per pose k, the number of the (N, 3) points inside each of its B boxes
    (world centres (K, B, 3), rotations world <- box (K, B, 3, 3), half extents (K, B, 3)),
    summed over the boxes (a point in two boxes counts twice); a point farther from a box's
    centre than its half diagonal is skipped before the box test."""
    K, B, N = centre_box.shape[0], centre_box.shape[1], points.shape[0]
    out = np.zeros(K, np.int64)
    for k in range(K):
        n_in = 0
        for b in range(B):
            hx, hy, hz = half_box[k, b, 0], half_box[k, b, 1], half_box[k, b, 2]
            diag2 = hx * hx + hy * hy + hz * hz
            for n in range(N):
                px = points[n, 0] - centre_box[k, b, 0]
                py = points[n, 1] - centre_box[k, b, 1]
                pz = points[n, 2] - centre_box[k, b, 2]
                if px * px + py * py + pz * pz > diag2:
                    continue
                lx = px * R_box[k, b, 0, 0] + py * R_box[k, b, 1, 0] + pz * R_box[k, b, 2, 0]
                if abs(lx) > hx:
                    continue
                ly = px * R_box[k, b, 0, 1] + py * R_box[k, b, 1, 1] + pz * R_box[k, b, 2, 1]
                if abs(ly) > hy:
                    continue
                lz = px * R_box[k, b, 0, 2] + py * R_box[k, b, 1, 2] + pz * R_box[k, b, 2, 2]
                if abs(lz) <= hz:
                    n_in += 1
        out[k] = n_in
    return out


@njit(cache=True)
def within_radius(points, queries, radius_m):  # pragma: no cover
    """(Q,) bool: which of the (Q, 3) float64 ``queries`` have one of the (P, 3) float64
    ``points`` within ``radius_m``: a squared distance (summed in x, y, z order) below
    ``radius_m ** 2``, the test of SciPy's KD-tree nearest-neighbour query with that
    ``distance_upper_bound`` (a point at exactly the radius is out). The points
    are binned into cubic cells a hair wider than the radius (counting sort), so each query
    scans only the 27 cells around its own and stops at its first point within reach."""
    P, Q = points.shape[0], queries.shape[0]
    out = np.zeros(Q, np.bool_)
    if P == 0 or Q == 0:
        return out
    r2 = radius_m * radius_m
    cell = radius_m * (1.0 + 1e-9)
    lo = np.empty(3)
    n = np.empty(3, np.int64)
    for a in range(3):
        lo[a] = points[0, a]
        hi = points[0, a]
        for p in range(P):
            lo[a] = min(lo[a], points[p, a])
            hi = max(hi, points[p, a])
        n[a] = np.int64(np.floor((hi - lo[a]) / cell)) + 1
    cell_of = np.empty(P, np.int64)
    start = np.zeros(n[0] * n[1] * n[2] + 1, np.int64)
    for p in range(P):
        i = np.int64(np.floor((points[p, 0] - lo[0]) / cell))
        j = np.int64(np.floor((points[p, 1] - lo[1]) / cell))
        k = np.int64(np.floor((points[p, 2] - lo[2]) / cell))
        c = (i * n[1] + j) * n[2] + k
        cell_of[p] = c
        start[c + 1] += 1
    for c in range(len(start) - 1):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(P, np.int64)
    for p in range(P):
        c = cell_of[p]
        order[fill[c]] = p
        fill[c] += 1
    for q in range(Q):
        x, y, z = queries[q, 0], queries[q, 1], queries[q, 2]
        fi = np.floor((x - lo[0]) / cell)
        fj = np.floor((y - lo[1]) / cell)
        fk = np.floor((z - lo[2]) / cell)
        if fi < -1 or fj < -1 or fk < -1 or fi > n[0] or fj > n[1] or fk > n[2]:
            continue
        i0, j0, k0 = np.int64(fi), np.int64(fj), np.int64(fk)
        found = False
        for i in range(max(i0 - 1, 0), min(i0 + 2, n[0])):
            for j in range(max(j0 - 1, 0), min(j0 + 2, n[1])):
                for k in range(max(k0 - 1, 0), min(k0 + 2, n[2])):
                    c = (i * n[1] + j) * n[2] + k
                    for s in range(start[c], start[c + 1]):
                        p = order[s]
                        dx = points[p, 0] - x
                        dy = points[p, 1] - y
                        dz = points[p, 2] - z
                        if dx * dx + dy * dy + dz * dz < r2:
                            found = True
                            break
                    if found:
                        break
                if found:
                    break
            if found:
                break
        out[q] = found
    return out
