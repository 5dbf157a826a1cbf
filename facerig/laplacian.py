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
    for n in np.unique(counts):
        faces = np.flatnonzero(counts == n)
        idx = mesh.face_indices[offsets[faces][:, None] + np.arange(n)]   # (F, n)
        groups.append((faces, idx, face_stiffness(mesh.points[idx], lam, area_eps)))
    n_degenerate = int((np.linalg.norm(mesh.face_vector_areas(), axis=1) <= area_eps).sum())
    if n_degenerate:
        warnings.warn(
            f"{n_degenerate} face(s) have zero area; they contribute only their "
            "edge-difference term to the Laplacian", stacklevel=3)
    return groups


def assemble_laplacian(blocks, n_points: int) -> sp.csr_matrix:
    """Sum per-face blocks (from :func:`face_blocks`) into the N×N Laplacian.

    Examples
    --------
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3], [0, 1, 2])
    >>> assemble_laplacian(face_blocks(m), 3).shape
    (3, 3)
    """
    if not blocks:
        return sp.csr_matrix((n_points, n_points))
    rows = [np.repeat(idx, idx.shape[1], axis=1).ravel() for _, idx, _ in blocks]
    cols = [np.tile(idx, (1, idx.shape[1])).ravel() for _, idx, _ in blocks]
    vals = [Lf.ravel() for _, _, Lf in blocks]
    L = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n_points, n_points)).tocsr()
    # Summation order leaves ~1e-17 asymmetry; make it exact so Cholesky sees a symmetric matrix.
    return ((L + L.T) * 0.5).tocsr()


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
