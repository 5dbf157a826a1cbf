"""The polygonal Laplacian of de Goes, Butts and Desbrun (2020).

For a face with corners ``X_f`` (n×3) in order, ``E_f = D_f X_f`` are its edge
vectors, ``a_f`` its vector area, ``G_f`` its gradient and ``Q_f = D_f - E_f G_f``
the projector onto what the gradient cannot see. The face's stiffness is
``L_f = |a_f| G_fᵀ G_f + λ Q_fᵀ Q_f``; summing over faces gives a symmetric
positive semi-definite matrix with zero row sums that has linear precision on
planar polygons and equals the cotangent Laplacian on triangles.
"""

from __future__ import annotations

import warnings

import numba
import numpy as np
import scipy.sparse as sp

from .mesh import PolyMesh


def _skew(v: np.ndarray) -> np.ndarray:
    """(…,3) vectors → (…,3,3) cross-product matrices."""
    z = np.zeros(v.shape[:-1])
    return np.stack([
        np.stack([z, -v[..., 2], v[..., 1]], -1),
        np.stack([v[..., 2], z, -v[..., 0]], -1),
        np.stack([-v[..., 1], v[..., 0], z], -1),
    ], -2)


@numba.njit(cache=True)
def _face_stiffness_kernel(points, idx, lam, area_eps):
    # One face at a time, in registers: the whole-array form spent most of its
    # time allocating (F, n, n) temporaries for n = 3 or 4.
    F, n = idx.shape
    out = np.empty((F, n, n))
    degenerate = 0
    X = np.empty((n, 3))
    G = np.empty((n, 3))
    E = np.empty((n, 3))
    Q = np.empty((n, n))
    for f in range(F):
        for i in range(n):
            for d in range(3):
                X[i, d] = points[idx[f, i], d]
        ax = ay = az = 0.0
        for i in range(n):
            j = (i + 1) % n
            ax += X[i, 1] * X[j, 2] - X[i, 2] * X[j, 1]
            ay += X[i, 2] * X[j, 0] - X[i, 0] * X[j, 2]
            az += X[i, 0] * X[j, 1] - X[i, 1] * X[j, 0]
        ax *= 0.5
        ay *= 0.5
        az *= 0.5
        area = np.sqrt(ax * ax + ay * ay + az * az)
        if area > area_eps:
            nx, ny, nz, inv = ax / area, ay / area, az / area, 1.0 / area
        else:
            nx = ny = nz = inv = 0.0
            degenerate += 1
        for j in range(n):
            jn, jp = (j + 1) % n, (j - 1) % n
            # Column j of E_fᵀ A_f, then G_j = -(1/|a|) n × c_j.
            cx = 0.5 * (X[jn, 0] - X[jp, 0])
            cy = 0.5 * (X[jn, 1] - X[jp, 1])
            cz = 0.5 * (X[jn, 2] - X[jp, 2])
            G[j, 0] = -inv * (ny * cz - nz * cy)
            G[j, 1] = -inv * (nz * cx - nx * cz)
            G[j, 2] = -inv * (nx * cy - ny * cx)
            for d in range(3):
                E[j, d] = X[jn, d] - X[j, d]
        for i in range(n):
            for j in range(n):
                Q[i, j] = -(E[i, 0] * G[j, 0] + E[i, 1] * G[j, 1] + E[i, 2] * G[j, 2])
            Q[i, i] -= 1.0
            Q[i, (i + 1) % n] += 1.0
        for j in range(n):
            for k in range(j, n):
                s = 0.0
                for i in range(n):
                    s += Q[i, j] * Q[i, k]
                v = area * (G[j, 0] * G[k, 0] + G[j, 1] * G[k, 1] + G[j, 2] * G[k, 2]) + lam * s
                out[f, j, k] = v
                out[f, k, j] = v
    return out, degenerate


@numba.njit(cache=True)
def _pattern_kernel(n_points, offsets, corners):
    # Row i of the pattern: i itself and every corner of every face at i,
    # each once, sorted.
    deg = np.zeros(n_points + 1, np.int64)
    for f in range(len(offsets) - 1):
        n = offsets[f + 1] - offsets[f]
        for a in range(offsets[f], offsets[f + 1]):
            deg[corners[a] + 1] += n
    start = np.cumsum(deg)
    cand = np.empty(start[-1], np.int64)
    fill = start[:-1].copy()
    for f in range(len(offsets) - 1):
        for a in range(offsets[f], offsets[f + 1]):
            i = corners[a]
            for b in range(offsets[f], offsets[f + 1]):
                cand[fill[i]] = corners[b]
                fill[i] += 1
    indptr = np.zeros(n_points + 1, np.int64)
    indices = np.empty(start[-1] + n_points, np.int64)
    k = 0
    for i in range(n_points):
        # Rows hold a few dozen candidates: insertion sort in place, then keep
        # each value once (the diagonal is always kept).
        lo, hi = start[i], start[i + 1]
        for a in range(lo + 1, hi):
            v = cand[a]
            b = a - 1
            while b >= lo and cand[b] > v:
                cand[b + 1] = cand[b]
                b -= 1
            cand[b + 1] = v
        placed = False
        last = -1
        for a in range(lo, hi + 1):
            j = cand[a] if a < hi else n_points
            if not placed and j >= i:
                if i != last:
                    indices[k] = i
                    k += 1
                    last = i
                placed = True
            if a < hi and j != last:
                indices[k] = j
                k += 1
                last = j
        indptr[i + 1] = k
    return indptr, indices[:k]


@numba.njit(cache=True)
def _slots_kernel(indptr, indices, idx):
    # Where each block entry (f, a, b) lands in the CSR data of the pattern.
    F, n = idx.shape
    out = np.empty((F, n, n), np.int64)
    for f in range(F):
        for a in range(n):
            i = idx[f, a]
            lo, hi = indptr[i], indptr[i + 1]
            for b in range(n):
                j = idx[f, b]
                s = lo
                while s < hi and indices[s] < j:   # rows are short: a linear scan
                    s += 1
                out[f, a, b] = s
    return out


@numba.njit(cache=True)
def _scatter_add(data, slots, values):
    for k in range(len(slots)):
        data[slots[k]] += values[k]


@numba.njit(cache=True)
def _symmetrized(indptr, indices, data):
    # (A + Aᵀ) / 2 on a symmetric pattern: entry (i, j) meets (j, i) found in row j.
    out = np.empty_like(data)
    for i in range(len(indptr) - 1):
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            t = indptr[j]
            while indices[t] != i:
                t += 1
            out[k] = 0.5 * (data[k] + data[t])
    return out


def face_stiffness(X: np.ndarray, lam: float = 1.0, area_eps: float = 0.0) -> np.ndarray:
    """Per-face stiffness matrices ``L_f`` for faces of equal corner count.

    Parameters
    ----------
    X : (F, n, 3) array
        Corner positions of F faces with n corners each, in order.
    lam : float
        Weight λ of the stabilisation term ``Q_fᵀ Q_f``.
    area_eps : float
        Faces whose vector area is at most this get no gradient term, only
        ``λ D_fᵀ D_f``: a zero-area face has no gradient, and this keeps L
        finite, symmetric and with zero row sums.

    Returns
    -------
    (F, n, n) array

    Examples
    --------
    >>> X = np.array([[[0., 0, 0], [1, 0, 0], [0, 1, 0]]])
    >>> np.round(face_stiffness(X)[0], 3)
    array([[ 1. , -0.5, -0.5],
           [-0.5,  0.5,  0. ],
           [-0.5,  0. ,  0.5]])
    """
    F, n, _ = X.shape
    Xn = np.roll(X, -1, axis=1)
    Xp = np.roll(X, 1, axis=1)
    E = Xn - X                                   # E_f = D_f X_f, row i = X_{i+1} - X_i
    a = 0.5 * np.cross(X, Xn).sum(axis=1)        # vector area (skew part of E_fᵀ A_f X_f)
    area = np.linalg.norm(a, axis=1)
    good = area > area_eps
    nrm = np.zeros_like(a)
    nrm[good] = a[good] / area[good, None]
    # Column j of E_fᵀ A_f is (X_{j+1} - X_{j-1}) / 2.
    EtA = 0.5 * (Xn - Xp).transpose(0, 2, 1)     # (F, 3, n)
    inv_area = np.zeros(F)
    inv_area[good] = 1.0 / area[good]
    G = -inv_area[:, None, None] * (_skew(nrm) @ EtA)   # (F, 3, n)
    D = np.roll(np.eye(n), 1, axis=1) - np.eye(n)
    Q = D[None] - E @ G                                  # (F, n, n)
    return area[:, None, None] * (G.transpose(0, 2, 1) @ G) + lam * (Q.transpose(0, 2, 1) @ Q)


def face_blocks(mesh: PolyMesh, lam: float = 1.0) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The per-face stiffness blocks ``L_f``, one group per corner count.

    Parameters
    ----------
    mesh : PolyMesh
    lam : float
        Stabilisation weight λ.

    Returns
    -------
    list of (faces, corners, blocks)
        ``faces`` (F,) face indices, ``corners`` (F, n) their point indices in
        order, ``blocks`` (F, n, n) their ``L_f``. The Laplacian is their sum;
        the Profile Mover's position solve uses them face by face.

    Examples
    --------
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], [4, 3], [0, 1, 2, 3, 1, 4, 2])
    >>> [(f.tolist(), b.shape) for f, _, b in face_blocks(m)]
    [([1], (1, 3, 3)), ([0], (1, 4, 4))]
    """
    offsets, counts = mesh.face_offsets, mesh.face_counts
    scale = mesh.mean_edge_length() if mesh.n_faces else 1.0
    area_eps = 1e-12 * scale * scale
    groups = []
    n_degenerate = 0
    P = np.ascontiguousarray(mesh.points, dtype=np.float64)
    for n in np.unique(counts):
        faces = np.flatnonzero(counts == n)
        idx = mesh.face_indices[offsets[faces][:, None] + np.arange(n)]   # (F, n)
        blocks, bad = _face_stiffness_kernel(P, np.ascontiguousarray(idx, dtype=np.int64),
                                             float(lam), float(area_eps))
        groups.append((faces, idx, blocks))
        n_degenerate += bad
    if n_degenerate:
        warnings.warn(
            f"{n_degenerate} face(s) have zero area; they contribute only their "
            "edge-difference term to the Laplacian", stacklevel=3)
    return groups


def laplacian_pattern(blocks, n_points: int) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """The Laplacian's sparsity pattern and where each block entry lands in it.

    The pattern holds every pair of corners of a face and the whole diagonal,
    whatever their values (a cotangent weight can be exactly 0): it is the
    structure of ``L + κBᵀB`` for every curvenet, since a sample's row of B
    couples corners of one face only.

    Parameters
    ----------
    blocks : list
        From :func:`face_blocks`.
    n_points : int

    Returns
    -------
    indptr, indices : arrays
        CSR structure (sorted rows).
    slots : list of (F, n, n) int arrays
        Per group, the data position of each block entry.

    Examples
    --------
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]], [3], [0, 1, 2])
    >>> indptr, indices, _ = laplacian_pattern(face_blocks(m), 4)
    >>> np.diff(indptr).tolist()
    [3, 3, 3, 1]
    """
    if blocks:
        idx = [np.ascontiguousarray(i, dtype=np.int64) for _, i, _ in blocks]
        counts = np.concatenate([np.full(len(i), i.shape[1]) for i in idx])
        offsets = np.concatenate([[0], np.cumsum(counts)])
        corners = np.concatenate([i.ravel() for i in idx])
    else:
        idx, offsets, corners = [], np.zeros(1, np.int64), np.zeros(0, np.int64)
    indptr, indices = _pattern_kernel(int(n_points), offsets, corners)
    return indptr, indices, [_slots_kernel(indptr, indices, i) for i in idx]


def assemble_laplacian(blocks, n_points: int, pattern=None) -> sp.csr_matrix:
    """Sum per-face blocks (from :func:`face_blocks`) into the N×N Laplacian.

    Parameters
    ----------
    blocks : list
        From :func:`face_blocks`.
    n_points : int
    pattern : tuple, optional
        :func:`laplacian_pattern` of the same blocks, if already computed.

    Returns
    -------
    (N, N) csr_matrix
        Exactly symmetric; its stored entries are the full pattern (explicit
        zeros included), so matrices built on it share one structure.

    Examples
    --------
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3], [0, 1, 2])
    >>> assemble_laplacian(face_blocks(m), 3).shape
    (3, 3)
    """
    indptr, indices, slots = laplacian_pattern(blocks, n_points) if pattern is None else pattern
    data = np.zeros(len(indices))
    for s, (_, _, Lf) in zip(slots, blocks):
        _scatter_add(data, s.ravel(), Lf.ravel())
    # Summation order can leave ~1e-17 asymmetry; make it exact so Cholesky sees a symmetric matrix.
    return sp.csr_matrix((_symmetrized(indptr, indices, data), indices, indptr),
                         shape=(n_points, n_points))


def polygon_laplacian(mesh: PolyMesh, lam: float = 1.0) -> sp.csr_matrix:
    """Assemble the polygonal Laplacian of a mesh (positive semi-definite).

    Parameters
    ----------
    mesh : PolyMesh
        Any polygon mesh; faces of different corner counts are handled in
        groups, so the work is vectorised.
    lam : float
        Stabilisation weight λ (1 in the 2022 paper, App. A).

    Returns
    -------
    scipy.sparse.csr_matrix
        N×N, symmetric, ``L @ ones = 0``. On a triangle mesh it equals
        ``-igl.cotmatrix``.

    Examples
    --------
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
    >>> L = polygon_laplacian(m)
    >>> float(abs(L @ np.ones(4)).max()) < 1e-12
    True
    """
    return assemble_laplacian(face_blocks(mesh, lam), mesh.n_points)
