"""Triangle–triangle intersections within one mesh (compiled, numba).

Two triangles of a surface intersect when an edge of one crosses the other.
Triangles that share an edge are neighbours and never count; triangles that
share one corner count when the edge of either opposite that corner crosses
the other (the rule of VCG's ``SelfIntersections``, which pymeshlab's
``compute_selection_by_self_intersections_per_face`` runs). Coplanar
overlaps, a measure-zero case on a posed surface, are not reported.

The broad phase hashes the triangles' boxes into a uniform grid of cells
about twice a typical box, so a query costs a sort and the pairs that share
a cell; ``active`` restricts it to pairs with at least one triangle that can
have changed.

Example
-------
Two triangles crossing like the links of a chain:

>>> import numpy as np
>>> P = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0.5, 0.5, -1], [0.5, 0.5, 1], [3, 3, 0]], float)
>>> triangle_pairs(P, np.array([[0, 1, 2], [3, 4, 5]])).tolist()
[[0, 1]]
"""

from __future__ import annotations

import numba
import numpy as np

from .errors import MeshError


@numba.njit(cache=True, inline="always")
def _crosses(P, a, b, p0, p1, p2):
    """Does segment P[a]P[b] cross triangle P[p0]P[p1]P[p2] (edges included, parallel excluded)?"""
    ax, ay, az = P[a, 0], P[a, 1], P[a, 2]
    dx, dy, dz = P[b, 0] - ax, P[b, 1] - ay, P[b, 2] - az
    ox, oy, oz = P[p0, 0], P[p0, 1], P[p0, 2]
    e1x, e1y, e1z = P[p1, 0] - ox, P[p1, 1] - oy, P[p1, 2] - oz
    e2x, e2y, e2z = P[p2, 0] - ox, P[p2, 1] - oy, P[p2, 2] - oz
    hx, hy, hz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
    det = e1x * hx + e1y * hy + e1z * hz
    # Relative to the three lengths, so the test does not depend on the mesh's units.
    scale = ((dx * dx + dy * dy + dz * dz) * (e1x * e1x + e1y * e1y + e1z * e1z)
             * (e2x * e2x + e2y * e2y + e2z * e2z)) ** 0.5
    if abs(det) <= 1e-12 * scale:
        return False
    inv = 1.0 / det
    sx, sy, sz = ax - ox, ay - oy, az - oz
    u = inv * (sx * hx + sy * hy + sz * hz)
    if u < 0.0 or u > 1.0:
        return False
    qx, qy, qz = sy * e1z - sz * e1y, sz * e1x - sx * e1z, sx * e1y - sy * e1x
    v = inv * (dx * qx + dy * qy + dz * qz)
    if v < 0.0 or u + v > 1.0:
        return False
    t = inv * (e2x * qx + e2y * qy + e2z * qz)
    return 0.0 <= t <= 1.0


@numba.njit(cache=True, inline="always")
def _apart(P, i0, i1, i2, T, j, skip):
    """Are the corners of triangle T[j] but ``skip`` strictly on one side of the plane of P[i0] P[i1] P[i2]?"""
    ox, oy, oz = P[i0, 0], P[i0, 1], P[i0, 2]
    ux, uy, uz = P[i1, 0] - ox, P[i1, 1] - oy, P[i1, 2] - oz
    vx, vy, vz = P[i2, 0] - ox, P[i2, 1] - oy, P[i2, 2] - oz
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    pos, neg = 0, 0
    for q in range(3):
        if q == skip:
            continue
        k = T[j, q]
        d = nx * (P[k, 0] - ox) + ny * (P[k, 1] - oy) + nz * (P[k, 2] - oz)
        if d > 0.0:
            pos += 1
        elif d < 0.0:
            neg += 1
    need = 3 if skip < 0 else 2
    return pos == need or neg == need


@numba.njit(cache=True)
def _intersect(P, T, i, j):
    a0, a1, a2 = T[i, 0], T[i, 1], T[i, 2]
    b0, b1, b2 = T[j, 0], T[j, 1], T[j, 2]
    shared = 0
    sa, sb = -1, -1
    for p in range(3):
        for q in range(3):
            if T[i, p] == T[j, q]:
                shared += 1
                sa, sb = p, q
    if shared >= 2:
        return False
    # A triangle whose other corners lie strictly on one side of the other's
    # plane meets it at most in the shared corner: most near pairs end here.
    if _apart(P, a0, a1, a2, T, j, sb) or _apart(P, b0, b1, b2, T, i, sa):
        return False
    if shared == 1:
        # Only the edges opposite the shared corner: the others meet the
        # other triangle at that corner.
        return (_crosses(P, T[i, (sa + 1) % 3], T[i, (sa + 2) % 3], b0, b1, b2)
                or _crosses(P, T[j, (sb + 1) % 3], T[j, (sb + 2) % 3], a0, a1, a2))
    return (_crosses(P, a0, a1, b0, b1, b2) or _crosses(P, a1, a2, b0, b1, b2)
            or _crosses(P, a2, a0, b0, b1, b2) or _crosses(P, b0, b1, a0, a1, a2)
            or _crosses(P, b1, b2, a0, a1, a2) or _crosses(P, b2, b0, a0, a1, a2))


@numba.njit(cache=True)
def _boxes(P, T):
    """Per triangle box corners; the mean box size, the largest extent of all and
    the first triangle with a non-finite corner (−1: none)."""
    n = len(T)
    lo = np.empty((n, 3))
    hi = np.empty((n, 3))
    size = 0.0
    a_lo = np.full(3, np.inf)
    a_hi = np.full(3, -np.inf)
    bad = -1
    for t in range(n):
        for k in range(3):
            a, b, c = P[T[t, 0], k], P[T[t, 1], k], P[T[t, 2], k]
            if bad < 0 and not (np.isfinite(a) and np.isfinite(b) and np.isfinite(c)):
                bad = t
            lo[t, k] = min(a, b, c)
            hi[t, k] = max(a, b, c)
            a_lo[k] = min(a_lo[k], lo[t, k])
            a_hi[k] = max(a_hi[k], hi[t, k])
        size += max(hi[t, 0] - lo[t, 0], hi[t, 1] - lo[t, 1], hi[t, 2] - lo[t, 2])
    extent = max(a_hi[0] - a_lo[0], a_hi[1] - a_lo[1], a_hi[2] - a_lo[2]) if n else 0.0
    return lo, hi, size / max(n, 1), extent, bad


@numba.njit(cache=True)
def _near_active(lo, hi, active, h):
    """Triangles whose box touches a cell (of size ``h``) that an active triangle's box touches."""
    n = len(lo)
    o0, o1, o2 = lo[:, 0].min(), lo[:, 1].min(), lo[:, 2].min()
    d0 = int((hi[:, 0].max() - o0) / h) + 1
    d1 = int((hi[:, 1].max() - o1) / h) + 1
    d2 = int((hi[:, 2].max() - o2) / h) + 1
    marked = np.zeros((d0, d1, d2), dtype=np.bool_)
    for t in range(n):
        if active[t]:
            for x in range(int((lo[t, 0] - o0) / h), int((hi[t, 0] - o0) / h) + 1):
                for y in range(int((lo[t, 1] - o1) / h), int((hi[t, 1] - o1) / h) + 1):
                    for z in range(int((lo[t, 2] - o2) / h), int((hi[t, 2] - o2) / h) + 1):
                        marked[x, y, z] = True
    near = np.zeros(n, dtype=np.bool_)
    for t in range(n):
        if active[t]:
            near[t] = True
            continue
        for x in range(int((lo[t, 0] - o0) / h), int((hi[t, 0] - o0) / h) + 1):
            for y in range(int((lo[t, 1] - o1) / h), int((hi[t, 1] - o1) / h) + 1):
                for z in range(int((lo[t, 2] - o2) / h), int((hi[t, 2] - o2) / h) + 1):
                    if marked[x, y, z]:
                        near[t] = True
    return near


@numba.njit(cache=True)
def _grid_pairs(P, T, active, lo, hi, h):
    n = len(T)
    o0, o1, o2 = lo[:, 0].min(), lo[:, 1].min(), lo[:, 2].min()
    clo = np.empty((n, 3), dtype=np.int64)
    chi = np.empty((n, 3), dtype=np.int64)
    for t in range(n):
        for k, o in ((0, o0), (1, o1), (2, o2)):
            clo[t, k] = int((lo[t, k] - o) / h)
            chi[t, k] = int((hi[t, k] - o) / h)
    d1 = chi[:, 1].max() + 1
    d2 = chi[:, 2].max() + 1
    count = 0
    for t in range(n):
        count += (chi[t, 0] - clo[t, 0] + 1) * (chi[t, 1] - clo[t, 1] + 1) * (chi[t, 2] - clo[t, 2] + 1)
    keys = np.empty(count, dtype=np.int64)
    owner = np.empty(count, dtype=np.int64)
    k = 0
    for t in range(n):
        for x in range(clo[t, 0], chi[t, 0] + 1):
            for y in range(clo[t, 1], chi[t, 1] + 1):
                for z in range(clo[t, 2], chi[t, 2] + 1):
                    keys[k] = (x * d1 + y) * d2 + z
                    owner[k] = t
                    k += 1
    cells = (chi[:, 0].max() + 1) * d1 * d2
    if cells <= 8 * count:
        # A counting sort by cell: linear in the entries and the cells.
        start = np.zeros(cells + 1, dtype=np.int64)
        for e in range(count):
            start[keys[e] + 1] += 1
        for c in range(cells):
            start[c + 1] += start[c]
        sk = np.empty(count, dtype=np.int64)
        so = np.empty(count, dtype=np.int64)
        for e in range(count):
            c = keys[e]
            sk[start[c]] = c
            so[start[c]] = owner[e]
            start[c] += 1
        keys, owner = sk, so
    else:
        order = np.argsort(keys, kind="mergesort")
        keys, owner = keys[order], owner[order]
    # The entries' boxes in cell order, so the pair loop reads memory in sequence.
    elo, ehi, eact = lo[owner], hi[owner], active[owner]
    out = []
    g = 0
    m = len(keys)
    while g < m:
        e = g
        any_active = False
        while e < m and keys[e] == keys[g]:
            any_active |= eact[e]
            e += 1
        if any_active:
            for a in range(g, e):
                for b in range(a + 1, e):
                    if not (eact[a] or eact[b]):
                        continue
                    if (elo[b, 0] > ehi[a, 0] or elo[a, 0] > ehi[b, 0] or elo[b, 1] > ehi[a, 1]
                            or elo[a, 1] > ehi[b, 1] or elo[b, 2] > ehi[a, 2] or elo[a, 2] > ehi[b, 2]):
                        continue
                    i, j = owner[a], owner[b]
                    # A pair shares every cell its boxes' overlap touches; test it
                    # in one, the cell of the overlap's lowest corner.
                    cx = max(clo[i, 0], clo[j, 0])
                    cy = max(clo[i, 1], clo[j, 1])
                    cz = max(clo[i, 2], clo[j, 2])
                    if (cx * d1 + cy) * d2 + cz != keys[g]:
                        continue
                    if _intersect(P, T, i, j):
                        out.append((min(i, j), max(i, j)))
        g = e
    return out


def triangle_pairs(points: np.ndarray, triangles: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
    """Pairs of triangles that intersect each other.

    Parameters
    ----------
    points : (N, 3) float array
    triangles : (T, 3) int array
        Point indices; neighbours sharing an edge never count.
    active : (T,) bool array, optional
        Test only pairs with at least one active triangle (all by default).

    Returns
    -------
    (K, 2) int64 array
        Triangle indices ``i < j``, sorted.

    Raises
    ------
    MeshError
        For arrays of the wrong shape, a triangle naming a missing point, a
        non-finite corner, or an ``active`` mask of the wrong length.

    Example
    -------
    >>> import numpy as np
    >>> P = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    >>> triangle_pairs(P, np.array([[0, 1, 2], [1, 3, 2]])).shape   # neighbours
    (0, 2)
    """
    P, T = _checked(points, triangles)
    if len(T) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    lo, hi, size, extent, bad = _boxes(P, T)
    if bad >= 0:
        p = int(T[bad][~np.isfinite(P[T[bad]]).all(axis=1)][0])
        raise MeshError(f"triangle {bad}: point {p} has a non-finite coordinate")
    if active is None:
        act = np.ones(len(T), dtype=np.bool_)
    else:
        act = np.asarray(active, dtype=np.bool_)
        if act.shape != (len(T),):
            raise MeshError(f"active must have one flag per triangle ({len(T)}), got shape {act.shape}")
        if not act.any():
            return np.zeros((0, 2), dtype=np.int64)
        # Only triangles in reach of an active one can pair with it: those
        # sharing a coarse cell (four typical boxes) with one.
        cell = 4.0 * size
        if extent / max(cell, 1e-300) < 200:
            near = np.flatnonzero(_near_active(lo, hi, act, max(cell, 1e-300)))
            if len(near) < len(T):
                T, lo, hi, act = T[near], lo[near], hi[near], act[near]
                size = float(_sizes(lo, hi).mean())
                return near[_sorted(_grid_pairs(P, T, act, lo, hi, max(2.0 * size, 1e-300)))]
    # Cells about twice a typical box: most triangles fall in one to eight.
    return _sorted(_grid_pairs(P, T, act, lo, hi, max(2.0 * size, 1e-300)))


@numba.njit(cache=True)
def _sizes(lo, hi):
    """Each box's largest extent."""
    out = np.empty(len(lo))
    for t in range(len(lo)):
        out[t] = max(hi[t, 0] - lo[t, 0], hi[t, 1] - lo[t, 1], hi[t, 2] - lo[t, 2])
    return out


@numba.njit(cache=True)
def _meeting(lo, hi, zlo, zhi):
    """Boxes that meet the box ``zlo``/``zhi``."""
    out = []
    for t in range(len(lo)):
        if (lo[t, 0] <= zhi[0] and lo[t, 1] <= zhi[1] and lo[t, 2] <= zhi[2]
                and hi[t, 0] >= zlo[0] and hi[t, 1] >= zlo[1] and hi[t, 2] >= zlo[2]):
            out.append(t)
    return np.array(out, dtype=np.int64)


@numba.njit(cache=True)
def changed_points(P, Q):
    """Indices of the rows of ``P`` that differ from ``Q`` in any coordinate.

    Examples
    --------
    >>> import numpy as np
    >>> changed_points(np.array([[0.0, 1, 2], [3, 4, 5]]), np.array([[0.0, 1, 2], [3, 4, 6]])).tolist()
    [1]
    """
    out = []
    for i in range(len(P)):
        if P[i, 0] != Q[i, 0] or P[i, 1] != Q[i, 1] or P[i, 2] != Q[i, 2]:
            out.append(i)
    return np.array(out, dtype=np.int64)


def _checked(points, triangles) -> tuple[np.ndarray, np.ndarray]:
    """Contiguous float64 points and int64 triangles; the compiled loops do not check
    bounds, so bad input is refused here."""
    P = np.ascontiguousarray(points, dtype=np.float64)
    T = np.ascontiguousarray(triangles, dtype=np.int64)
    if P.ndim != 2 or P.shape[1] != 3:
        raise MeshError(f"points must be an (N, 3) array, got shape {P.shape}")
    if T.ndim != 2 or T.shape[1] != 3:
        raise MeshError(f"triangles must be a (T, 3) array, got shape {T.shape}")
    out = (T < 0) | (T >= len(P))
    if out.any():
        t = int(np.flatnonzero(out.any(axis=1))[0])
        raise MeshError(f"triangle {t} refers to point {int(T[t][out[t]][0])}, but there are {len(P)} points")
    return P, T


def _sorted(found) -> np.ndarray:
    pairs = np.array(found, dtype=np.int64).reshape(-1, 2)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


@numba.njit(cache=True, inline="always")
def _bucket(key, m):
    """Hash bucket of a cell key among ``m`` (a power of two): Fibonacci hashing."""
    return ((key * 0x9E3779B97F4A7C15) & 0x7FFFFFFFFFFFFFFF) >> 20 & (m - 1)


@numba.njit(cache=True)
def _cells(lo, hi, level, h0, levels):
    """Grids of boxes ``lo``/``hi``, box k in the grid of cells h0 2^level[k].

    Returns per grid its origin, dims (0: empty) and first key; per box its
    low cell; and the (key, box) entries in hash buckets of their key (bucket
    b holds entries ``start[b]:start[b + 1]``), keys of one grid following the
    previous grid's.
    """
    n = len(lo)
    o = np.full((levels, 3), np.inf)
    top = np.full((levels, 3), -np.inf)
    for t in range(n):
        for k in range(3):
            o[level[t], k] = min(o[level[t], k], lo[t, k])
            top[level[t], k] = max(top[level[t], k], hi[t, k])
    d = np.zeros((levels, 3), dtype=np.int64)
    base = np.zeros(levels + 1, dtype=np.int64)
    for v in range(levels):
        if o[v, 0] <= top[v, 0]:
            h = h0 * 2.0 ** v
            for k in range(3):
                d[v, k] = int((top[v, k] - o[v, k]) / h) + 1
        base[v + 1] = base[v] + d[v, 0] * d[v, 1] * d[v, 2]
    clo = np.empty((n, 3), dtype=np.int64)
    chi = np.empty((n, 3), dtype=np.int64)
    count = 0
    for t in range(n):
        v = level[t]
        h = h0 * 2.0 ** v
        for k in range(3):
            clo[t, k] = int((lo[t, k] - o[v, k]) / h)
            chi[t, k] = min(int((hi[t, k] - o[v, k]) / h), d[v, k] - 1)
        count += (chi[t, 0] - clo[t, 0] + 1) * (chi[t, 1] - clo[t, 1] + 1) * (chi[t, 2] - clo[t, 2] + 1)
    keys = np.empty(count, dtype=np.int64)
    owner = np.empty(count, dtype=np.int64)
    e = 0
    for t in range(n):
        v = level[t]
        for x in range(clo[t, 0], chi[t, 0] + 1):
            for y in range(clo[t, 1], chi[t, 1] + 1):
                for z in range(clo[t, 2], chi[t, 2] + 1):
                    keys[e] = base[v] + (x * d[v, 1] + y) * d[v, 2] + z
                    owner[e] = t
                    e += 1
    # Entries by a hash of their cell (a counting sort over about as many
    # buckets as entries), so sparse grids cost no more than dense ones.
    m = 1
    while m < count:
        m *= 2
    start = np.zeros(m + 1, dtype=np.int64)
    for e in range(count):
        start[_bucket(keys[e], m) + 1] += 1
    for c in range(m):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    sk = np.empty(count, dtype=np.int64)
    so = np.empty(count, dtype=np.int64)
    for e in range(count):
        c = _bucket(keys[e], m)
        sk[fill[c]] = keys[e]
        so[fill[c]] = owner[e]
        fill[c] += 1
    return o, d, base, clo, start, sk, so


@numba.njit(cache=True)
def _query(P, T, queries, qlo, qhi, is_act, skip, gid, glo, ghi, h0, o, d, base, gclo, start, keys, owner):
    """The intersecting pairs (query triangle, grid triangle) whose boxes overlap.

    The grids' entries are local indices (triangle ``gid[g]``, box ``glo[g]``,
    ``ghi[g]``, low cell ``gclo[g]``); triangles flagged in ``skip`` are
    passed over, and so are active partners of a lower index, whose own
    query finds the pair.
    """
    out = []
    c0 = np.empty(3, dtype=np.int64)
    c1 = np.empty(3, dtype=np.int64)
    for a in queries:
        for v in range(len(d)):
            if d[v, 0] == 0:
                continue
            h = h0 * 2.0 ** v
            empty = False
            for k in range(3):
                c0[k] = int(np.floor((qlo[a, k] - o[v, k]) / h))
                c1[k] = int(np.floor((qhi[a, k] - o[v, k]) / h))
                if c1[k] < 0 or c0[k] >= d[v, k]:
                    empty = True
            if empty:
                continue
            for x in range(max(c0[0], 0), min(c1[0], d[v, 0] - 1) + 1):
                for y in range(max(c0[1], 0), min(c1[1], d[v, 1] - 1) + 1):
                    for z in range(max(c0[2], 0), min(c1[2], d[v, 2] - 1) + 1):
                        key = base[v] + (x * d[v, 1] + y) * d[v, 2] + z
                        b = _bucket(key, len(start) - 1)
                        for e in range(start[b], start[b + 1]):
                            if keys[e] != key:
                                continue
                            g = owner[e]
                            j = gid[g]
                            if j == a or skip[j] or (is_act[j] and j < a):
                                continue
                            if (glo[g, 0] > qhi[a, 0] or qlo[a, 0] > ghi[g, 0] or glo[g, 1] > qhi[a, 1]
                                    or qlo[a, 1] > ghi[g, 1] or glo[g, 2] > qhi[a, 2] or qlo[a, 2] > ghi[g, 2]):
                                continue
                            # Once per pair: in the cell of the overlap's lowest corner.
                            if (max(c0[0], gclo[g, 0]) != x or max(c0[1], gclo[g, 1]) != y
                                    or max(c0[2], gclo[g, 2]) != z):
                                continue
                            if _intersect(P, T, a, j):
                                out.append((min(a, j), max(a, j)))
    return out


@numba.njit(cache=True)
def _refresh(P, T, tris, lo, hi):
    """Boxes of triangles ``tris`` from the current points, in place."""
    for t in tris:
        for k in range(3):
            a, b, c = P[T[t, 0], k], P[T[t, 1], k], P[T[t, 2], k]
            lo[t, k] = min(a, b, c)
            hi[t, k] = max(a, b, c)


@numba.njit(cache=True)
def incidence(T, n):
    """Point → triangle incidence of triangles ``T`` over ``n`` points, as CSR (ptr, triangles).

    Examples
    --------
    >>> import numpy as np
    >>> ptr, tris = incidence(np.array([[0, 1, 2], [1, 2, 3]]), 4)
    >>> tris[ptr[1]:ptr[2]].tolist()
    [0, 1]
    """
    ptr = np.zeros(n + 1, dtype=np.int64)
    for t in range(len(T)):
        for k in range(3):
            ptr[T[t, k] + 1] += 1
    for p in range(n):
        ptr[p + 1] += ptr[p]
    fill = ptr[:-1].copy()
    tris = np.empty(3 * len(T), dtype=np.int64)
    for t in range(len(T)):
        for k in range(3):
            tris[fill[T[t, k]]] = t
            fill[T[t, k]] += 1
    return ptr, tris


@numba.njit(cache=True)
def touching(points, ptr, tris, flag):
    """Flag the triangles around ``points`` (incidence ``ptr``/``tris``) in ``flag``; return the newly flagged.

    Examples
    --------
    >>> import numpy as np
    >>> ptr, tris = incidence(np.array([[0, 1, 2], [1, 2, 3], [3, 4, 5]]), 6)
    >>> flag = np.zeros(3, dtype=np.bool_)
    >>> touching(np.array([1]), ptr, tris, flag).tolist(), flag.tolist()
    ([0, 1], [True, True, False])
    """
    new = []
    for p in points:
        for e in range(ptr[p], ptr[p + 1]):
            t = tris[e]
            if not flag[t]:
                flag[t] = True
                new.append(t)
    return np.array(new, dtype=np.int64)


@numba.njit(cache=True)
def _levels(lo, hi, h0):
    """The grid of each box: sizes in (h/2, h] go to the grid of cells h = h0 2^k, so a box
    touches at most 8 cells and a cell holds a few boxes, however unequal the mesh's
    triangles (a dense mouth beside a coarse scalp)."""
    out = np.zeros(len(lo), dtype=np.int64)
    for t in range(len(lo)):
        size = max(hi[t, 0] - lo[t, 0], hi[t, 1] - lo[t, 1], hi[t, 2] - lo[t, 2])
        h = h0
        while size > h:
            h *= 2.0
            out[t] += 1
    return out


class MovingPairs:
    """Triangle pairs of one mesh, re-tested as some of its points move.

    Built once on a pose: grids of every triangle's box (one per size class).
    After :meth:`move` changes some points, :meth:`pairs` tests only pairs
    with an active triangle, against the built grids for triangles that kept
    their points and against grids rebuilt from the moved ones. The answer is
    :func:`triangle_pairs` of the current points, exactly (the same pair test
    on the same pairs), at a cost that grows with the triangles moved and
    tested, not with the mesh.

    Parameters
    ----------
    points : (N, 3) float array
    triangles : (T, 3) int array
    around : (ptr, tris), optional
        :func:`incidence` of ``triangles``, if the caller holds it.

    Raises
    ------
    MeshError
        As :func:`triangle_pairs`.

    Example
    -------
    Two crossing triangles, then one moved away:

    >>> import numpy as np
    >>> P = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0.5, 0.5, -1], [0.5, 0.5, 1], [3, 3, 0]], float)
    >>> m = MovingPairs(P, np.array([[0, 1, 2], [3, 4, 5]]))
    >>> m.pairs(np.array([True, False])).tolist()
    [[0, 1]]
    >>> m.move(np.array([3, 4]), P[[3, 4]] + [0, 0, 5])
    >>> m.pairs(np.array([False, True])).tolist()
    []
    """

    def __init__(self, points: np.ndarray, triangles: np.ndarray, around: tuple | None = None):
        P, T = _checked(points, triangles)
        self.points, self.triangles = P.copy(), T
        if len(T):
            lo, hi, _, _, bad = _boxes(P, T)
        else:
            lo, hi, bad = np.zeros((0, 3)), np.zeros((0, 3)), -1
        if bad >= 0:
            p = int(T[bad][~np.isfinite(P[T[bad]]).all(axis=1)][0])
            raise MeshError(f"triangle {bad}: point {p} has a non-finite coordinate")
        size = _sizes(lo, hi)
        # The finest cells: a tenth of the triangles are smaller.
        self._h0 = max(float(np.partition(size, len(size) // 10)[len(size) // 10]) if len(T) else 1.0, 1e-300)
        # Each triangle keeps its grid level as it moves: a grown box only touches more cells.
        self._level = _levels(lo, hi, self._h0) if len(T) else np.zeros(0, dtype=np.int64)
        self._n_levels = int(self._level.max()) + 1 if len(T) else 1
        # The built boxes; the grids of those within a zone around the queries
        # are made when a query first leaves the zone (most rounds stay local).
        self._glo, self._ghi = lo, hi
        self._zone = self._grid = None
        self._lo, self._hi = lo.copy(), hi.copy()
        # Point → triangle incidence, to find the triangles a move touches.
        self._ptr, self._tris = incidence(T, len(P)) if around is None else around
        self._moved = np.zeros(len(T), dtype=np.bool_)
        self._moved_list = np.zeros(0, dtype=np.int64)
        # Moved since the last pairs(): the rest of the moved hold still meanwhile.
        self._recent = np.zeros(len(T), dtype=np.bool_)
        self._recent_list = np.zeros(0, dtype=np.int64)
        self._none = np.zeros(len(T), dtype=np.bool_)

    def move(self, index: np.ndarray, points: np.ndarray) -> None:
        """Set ``points[k]`` as the position of point ``index[k]``.

        Parameters
        ----------
        index : (K,) int array
        points : (K, 3) float array

        Raises
        ------
        MeshError
            For an index out of range, a shape mismatch or a non-finite coordinate.
        """
        index = np.asarray(index, dtype=np.int64)
        X = np.asarray(points, dtype=np.float64)
        if index.ndim != 1 or X.shape != (len(index), 3):
            raise MeshError(f"move needs K indices and (K, 3) points, got shapes {index.shape} and {X.shape}")
        if len(index) and (index.min() < 0 or index.max() >= len(self.points)):
            raise MeshError(f"move: point index out of range 0..{len(self.points) - 1}")
        if not np.isfinite(X).all():
            raise MeshError(f"move: point {int(index[~np.isfinite(X).all(axis=1)][0])} has a non-finite coordinate")
        self.points[index] = X
        new = touching(index, self._ptr, self._tris, self._moved)
        if len(new):
            self._moved_list = np.concatenate([self._moved_list, new])
        new = touching(index, self._ptr, self._tris, self._recent)
        if len(new):
            self._recent_list = np.concatenate([self._recent_list, new])
        _refresh(self.points, self.triangles, self._moved_list, self._lo, self._hi)

    def pairs(self, active: np.ndarray) -> np.ndarray:
        """Intersecting pairs with at least one active triangle, at the current points.

        Parameters
        ----------
        active : (T,) bool array

        Returns
        -------
        (K, 2) int64 array
            Triangle indices ``i < j``, sorted, as :func:`triangle_pairs`.

        Raises
        ------
        MeshError
            For an ``active`` mask of the wrong length.
        """
        act = np.asarray(active, dtype=np.bool_)
        if act.shape != (len(self.triangles),):
            raise MeshError(f"active must have one flag per triangle ({len(self.triangles)}), got shape {act.shape}")
        q = np.flatnonzero(act)
        if not len(q):
            return np.zeros((0, 2), dtype=np.int64)
        P, T, m = self.points, self.triangles, self._moved_list
        lo, hi = self._lo[q].min(axis=0), self._hi[q].max(axis=0)
        leaves = self._zone is None or (lo < self._zone[0]).any() or (hi > self._zone[1]).any()
        still = len(m) - len(self._recent_list)
        if leaves or still > max(len(self._recent_list), 256):
            if still:
                # Triangles that moved before but not since the last call join the
                # built grids at their current boxes, so they are not swept again.
                s = m[~self._recent[m]]
                self._glo[s], self._ghi[s] = self._lo[s], self._hi[s]
                self._moved[s] = False
                m = self._moved_list = m[self._recent[m]]
            if leaves:
                # A zone with room around the queries, holding every unmoved box that
                # meets it: a box meeting a query inside the zone is in the zone's grids.
                pad = max(0.5 * float((hi - lo).max()), 8.0 * self._h0)
                self._zone = (lo - pad, hi + pad)
            sel = _meeting(self._glo, self._ghi, *self._zone)
            sel = sel[~self._moved[sel]]
            glo, ghi = self._glo[sel], self._ghi[sel]
            self._grid = (sel, glo, ghi, self._h0, *_cells(glo, ghi, self._level[sel], self._h0, self._n_levels))
        self._recent[self._recent_list] = False
        self._recent_list = self._recent_list[:0]
        # Unmoved partners from the built grids (those moved since are skipped: their
        # boxes there are stale); pairs among moved triangles from a grid of their current boxes.
        found = [_sorted(_query(P, T, q, self._lo, self._hi, act, self._moved, *self._grid))]
        if len(m):
            lo, hi = self._lo[m], self._hi[m]
            mq = self._moved[q]
            if mq.any():
                # Pairs among the moved triangles, cell by cell in a grid of their own.
                size = float(_sizes(lo, hi).mean())
                local = _sorted(_grid_pairs(P, T[m], act[m], lo, hi, max(2.0 * size, 1e-300)))
                found.append(np.sort(m[local], axis=1))
                q = q[~mq]
            if len(q):
                # The other tested triangles, against the moved ones.
                found.append(_sorted(_query(P, T, q, self._lo, self._hi, act, self._none, m, lo, hi, self._h0,
                                            *_cells(lo, hi, self._level[m], self._h0, self._n_levels))))
        pairs = np.concatenate(found)
        return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


@numba.njit(cache=True)
def _first_hits(P, T, O, D, t_max):
    n = len(O)
    ti = np.full(n, -1, dtype=np.int64)
    tt = np.full(n, np.nan)
    uv = np.zeros((n, 2))
    if len(T) == 0 or n == 0:
        return ti, tt, uv
    lo = np.empty((len(T), 3))
    hi = np.empty((len(T), 3))
    size = 0.0
    for t in range(len(T)):
        for k in range(3):
            a, b, c = P[T[t, 0], k], P[T[t, 1], k], P[T[t, 2], k]
            lo[t, k] = min(a, b, c)
            hi[t, k] = max(a, b, c)
        size += max(hi[t, 0] - lo[t, 0], hi[t, 1] - lo[t, 1], hi[t, 2] - lo[t, 2])
    h = max(2.0 * size / len(T), 1e-300)
    o, d, base, clo, start, keys, owner = _cells(lo, hi, np.zeros(len(T), dtype=np.int64), h, 1)
    m = len(start) - 1
    c0 = np.empty(3, dtype=np.int64)
    c1 = np.empty(3, dtype=np.int64)
    for r in range(n):
        for k in range(3):
            e = O[r, k] + t_max * D[r, k]
            c0[k] = max(int(np.floor((min(O[r, k], e) - o[0, k]) / h)), 0)
            c1[k] = min(int(np.floor((max(O[r, k], e) - o[0, k]) / h)), d[0, k] - 1)
        best = np.inf
        for x in range(c0[0], c1[0] + 1):
            for y in range(c0[1], c1[1] + 1):
                for z in range(c0[2], c1[2] + 1):
                    key = (x * d[0, 1] + y) * d[0, 2] + z
                    bk = _bucket(key, m)
                    for e in range(start[bk], start[bk + 1]):
                        if keys[e] != key:
                            continue
                        t = owner[e]
                        # Möller–Trumbore, both sides.
                        ox, oy, oz = P[T[t, 0], 0], P[T[t, 0], 1], P[T[t, 0], 2]
                        e1x, e1y, e1z = P[T[t, 1], 0] - ox, P[T[t, 1], 1] - oy, P[T[t, 1], 2] - oz
                        e2x, e2y, e2z = P[T[t, 2], 0] - ox, P[T[t, 2], 1] - oy, P[T[t, 2], 2] - oz
                        dx, dy, dz = D[r, 0], D[r, 1], D[r, 2]
                        px, py, pz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
                        det = e1x * px + e1y * py + e1z * pz
                        scale = ((dx * dx + dy * dy + dz * dz) * (e1x * e1x + e1y * e1y + e1z * e1z)
                                 * (e2x * e2x + e2y * e2y + e2z * e2z)) ** 0.5
                        if abs(det) <= 1e-12 * scale:
                            continue
                        inv = 1.0 / det
                        sx, sy, sz = O[r, 0] - ox, O[r, 1] - oy, O[r, 2] - oz
                        u = inv * (sx * px + sy * py + sz * pz)
                        if u < 0.0 or u > 1.0:
                            continue
                        qx, qy, qz = sy * e1z - sz * e1y, sz * e1x - sx * e1z, sx * e1y - sy * e1x
                        v = inv * (dx * qx + dy * qy + dz * qz)
                        if v < 0.0 or u + v > 1.0:
                            continue
                        s = inv * (e2x * qx + e2y * qy + e2z * qz)
                        if s <= 0.0 or s > t_max:
                            continue
                        # The nearest hit; of equals, the lowest triangle (a ray through an edge).
                        if s < best or (s == best and t < ti[r]):
                            best = s
                            ti[r] = t
                            tt[r] = s
                            uv[r, 0] = u
                            uv[r, 1] = v
    return ti, tt, uv


def first_hits(points: np.ndarray, triangles: np.ndarray, origins: np.ndarray, directions: np.ndarray,
               t_max: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The first triangle each segment ``origin + t direction``, 0 < t <= t_max, meets.

    A grid of the triangles' boxes (cells about twice a typical box) is built
    per call, so a call costs about its triangles and the cells its segments
    cross; both faces of a triangle count.

    Parameters
    ----------
    points : (N, 3) float array
    triangles : (T, 3) int array
    origins, directions : (R, 3) float arrays
    t_max : float
        The segments' end, in units of ``directions``.

    Returns
    -------
    triangle : (R,) int64 array
        The triangle met first (−1: none).
    t : (R,) float array
        Where (NaN: none).
    uv : (R, 2) float array
        Its barycentric coordinates of corners 1 and 2 (corner 0 has 1 − u − v).

    Raises
    ------
    MeshError
        For arrays of the wrong shape, a triangle naming a missing point, a
        non-finite value or a bad ``t_max``.

    Example
    -------
    >>> import numpy as np
    >>> P = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    >>> tri, t, uv = first_hits(P, np.array([[0, 1, 2]]), np.array([[0.2, 0.3, 1.0]]), np.array([[0, 0, -1.0]]), 2.0)
    >>> tri.tolist(), t.tolist(), uv.round(6).tolist()
    ([0], [1.0], [[0.2, 0.3]])
    """
    P, T = _checked(points, triangles)
    O = np.ascontiguousarray(origins, dtype=np.float64)
    D = np.ascontiguousarray(directions, dtype=np.float64)
    if O.ndim != 2 or O.shape[1] != 3 or D.shape != O.shape:
        raise MeshError(f"origins and directions must be two (R, 3) arrays, got shapes {O.shape} and {D.shape}")
    for name, X in (("points", P), ("origins", O), ("directions", D)):
        if not np.isfinite(X).all():
            raise MeshError(f"{name}: row {int(np.flatnonzero(~np.isfinite(X).all(axis=1))[0])} is not finite")
    if not np.isfinite(t_max) or t_max <= 0:
        raise MeshError(f"t_max must be a finite positive number, got {t_max!r}")
    return _first_hits(P, T, O, D, float(t_max))
