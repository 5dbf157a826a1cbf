"""Closest points on a polygon mesh, with barycentric coordinates.

Queries go through libigl's AABB tree over the mesh's fan triangulation; a hit
on a fan triangle is mapped back to the polygon it came from, so weights are
over the polygon's own corners.
"""

from __future__ import annotations

from dataclasses import dataclass

import igl
import numpy as np
import scipy.sparse as sp

from .errors import MeshError
from .mesh import PolyMesh


@dataclass(frozen=True)
class SurfacePoints:
    """Points on a mesh surface, each on one polygon.

    Attributes
    ----------
    face : (K,) int
        The polygon each point lies on.
    vertices : (K, 3) int
        The three mesh points whose triangle holds the point.
    weights : (K, 3) float
        Barycentric weights over ``vertices`` (non-negative, sum 1).
    positions : (K, 3) float
        The points themselves.
    distance : (K,) float
        Distance from each query to its closest point.
    """

    face: np.ndarray
    vertices: np.ndarray
    weights: np.ndarray
    positions: np.ndarray
    distance: np.ndarray

    def matrix(self, n_points: int) -> sp.csr_matrix:
        """The K×N sparse matrix whose row k interpolates point k from the mesh points."""
        k = len(self.face)
        return sp.csr_matrix(
            (self.weights.ravel(), (np.repeat(np.arange(k), 3), self.vertices.ravel())),
            shape=(k, n_points))


class SurfaceLocator:
    """An AABB tree over a mesh for closest-point queries.

    Parameters
    ----------
    mesh : PolyMesh
        The surface; its positions are copied, later changes are not seen.
    faces : (F,) bool array, optional
        Restrict queries to these polygons (e.g. one connected part).

    Examples
    --------
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
    >>> hit = SurfaceLocator(m).project([[0.25, 0.5, 2.0]])
    >>> hit.positions.round(6).tolist(), hit.face.tolist()
    ([[0.25, 0.5, 0.0]], [0])
    """

    def __init__(self, mesh: PolyMesh, faces: np.ndarray | None = None):
        tri, tri_face = mesh.triangles
        if faces is not None:
            keep = np.asarray(faces, dtype=bool)[tri_face]
            tri, tri_face = tri[keep], tri_face[keep]
        if len(tri) == 0:
            raise MeshError("cannot find closest points on a mesh with no faces")
        self._V = np.ascontiguousarray(mesh.points)
        self._F = np.ascontiguousarray(tri, dtype=np.int64)
        self._tri_face = tri_face
        self._tree = igl.AABB()
        self._tree.init(self._V, self._F)
        self._ray_tree = None

    def project(self, queries) -> SurfacePoints:
        """Closest surface point of each query.

        Parameters
        ----------
        queries : (K, 3) array_like

        Returns
        -------
        SurfacePoints
        """
        P = np.ascontiguousarray(np.atleast_2d(np.asarray(queries, dtype=np.float64)))
        if P.ndim != 2 or P.shape[1] != 3:
            raise MeshError(f"query points must have shape (K, 3), got {P.shape}")
        if not np.isfinite(P).all():
            i = int(np.flatnonzero(~np.isfinite(P).all(axis=1))[0])
            raise MeshError(f"query point {i} has a non-finite coordinate")
        if len(P) == 0:
            z = np.zeros((0, 3))
            return SurfacePoints(np.zeros(0, int), np.zeros((0, 3), int), z, z, np.zeros(0))
        d2, tri, C = self._tree.squared_distance(self._V, self._F, P)
        vid = self._F[tri]
        A, B, Cc = (self._V[vid[:, i]] for i in range(3))
        w = igl.barycentric_coordinates(np.ascontiguousarray(C), A, B, Cc)
        # A zero-area triangle has no barycentrics: put the point on its nearest corner.
        bad = ~np.isfinite(w).all(axis=1)
        if bad.any():
            d = np.linalg.norm(self._V[vid[bad]] - C[bad, None, :], axis=2)
            w[bad] = np.eye(3)[d.argmin(axis=1)]
        # The closest point lies in the triangle; clean round-off so weights stay convex.
        w = np.clip(w, 0.0, None)
        w /= w.sum(axis=1, keepdims=True)
        return SurfacePoints(self._tri_face[tri], vid, w, C, np.sqrt(np.maximum(d2, 0.0)))

    def cast(self, origins, directions) -> tuple[np.ndarray, np.ndarray]:
        """First surface hit of each ray.

        Parameters
        ----------
        origins, directions : (K, 3) array_like
            Ray origins and directions (need not be unit).

        Returns
        -------
        hit : (K,) bool
            Whether the ray meets the surface.
        positions : (K, 3) array
            The hit points (NaN where there is none).

        Examples
        --------
        >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
        >>> ok, p = SurfaceLocator(m).cast([[0.5, 0.25, 3.0]], [[0, 0, -1]])
        >>> ok.tolist(), p.round(6).tolist()
        ([True], [[0.5, 0.25, 0.0]])
        """
        O = np.ascontiguousarray(np.atleast_2d(np.asarray(origins, dtype=np.float64)))
        D = np.ascontiguousarray(np.atleast_2d(np.asarray(directions, dtype=np.float64)))
        if O.shape != D.shape or O.ndim != 2 or O.shape[1] != 3:
            raise MeshError(f"ray origins and directions must both be (K, 3), got {O.shape} and {D.shape}")
        if self._ray_tree is None:
            # libigl's ray test has an absolute tolerance, so the same face in
            # metres and in centimetres got different hits: cast in coordinates
            # scaled to about unit size, by a power of two (an exact scaling).
            size = float(np.abs(self._V).max(initial=0.0)) or 1.0
            self._ray_scale = 2.0 ** np.round(np.log2(size))
            self._ray_V = np.ascontiguousarray(self._V / self._ray_scale)
            self._ray_tree = igl.AABB()
            self._ray_tree.init(self._ray_V, self._F)
        k = self._ray_scale
        U = D / np.maximum(np.linalg.norm(D, axis=1, keepdims=True), 1e-300)
        # A ray exactly along an edge (a symmetric face's mid-plane) can slip
        # between its two triangles: cast it and four neighbours a hair
        # apart, and keep the nearest hit.
        e1 = np.cross(U, np.where(np.abs(U[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(U, e1)
        On = O / k
        best = np.full(len(O), np.inf)
        for off in (0.0 * e1, e1, -e1, e2, -e2):
            tri, t, _ = self._ray_tree.intersect_ray_first(
                self._ray_V, self._F, np.ascontiguousarray(On + 1e-9 * off), np.ascontiguousarray(U))
            best = np.where((tri >= 0) & (t < best), t, best)
        hit = np.isfinite(best)
        pos = np.full(O.shape, np.nan)
        pos[hit] = O[hit] + (k * best[hit, None]) * U[hit]
        return hit, pos

