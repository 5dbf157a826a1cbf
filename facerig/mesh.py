"""Polygon meshes in USD layout, and their topology.

A :class:`PolyMesh` keeps polygons as they are (triangles, quads, n-gons,
mixed) in the layout USD uses: ``points (N,3)``, ``face_counts (F,)`` and
``face_indices (sum(face_counts),)``. Topology (edges, boundary loops,
connected components) is derived on demand and cached, since the mesh is
immutable.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import MeshError
from .surface import Surface


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (K, 3) arrays, several times faster than ``np.cross``.

    Parameters
    ----------
    a, b : (K, 3) arrays

    Returns
    -------
    (K, 3) array

    Examples
    --------
    >>> cross_rows(np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]])).tolist()
    [[0.0, 0.0, 1.0]]
    """
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


class PolyMesh:
    """An immutable polygon mesh.

    Parameters
    ----------
    points : (N, 3) array_like of float
        Point positions.
    face_counts : (F,) array_like of int
        Number of corners of each face (at least 3).
    face_indices : (sum(face_counts),) array_like of int
        Point index of each face corner, faces one after another.
    surface : Surface, optional
        UVs, normals, face sets and subdivision to keep for export
        (:mod:`facerig.surface`); its per-corner and per-face arrays must
        fit this mesh.

    Raises
    ------
    MeshError
        If the arrays have the wrong shapes, a coordinate is not finite, a
        face has fewer than three corners, or a corner names a missing point.

    Examples
    --------
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
    >>> m.n_points, m.n_faces, len(m.edges)
    (4, 1, 4)
    """

    def __init__(self, points, face_counts, face_indices, surface: Surface | None = None):
        points = np.array(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise MeshError(f"points must have shape (N, 3), got {points.shape}")
        bad = ~np.isfinite(points).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise MeshError(
                f"point {i} has a non-finite coordinate {points[i].tolist()} "
                f"({int(bad.sum())} such points)"
            )
        counts = np.asarray(face_counts)
        indices = np.asarray(face_indices)
        if counts.ndim != 1 or indices.ndim != 1:
            raise MeshError("face_counts and face_indices must be one-dimensional")
        if counts.size and not np.issubdtype(counts.dtype, np.integer):
            raise MeshError("face_counts must be integers")
        if indices.size and not np.issubdtype(indices.dtype, np.integer):
            raise MeshError("face_indices must be integers")
        counts = counts.astype(np.int64)
        indices = indices.astype(np.int64)
        if (counts < 3).any():
            f = int(np.flatnonzero(counts < 3)[0])
            raise MeshError(f"face {f} has {counts[f]} corners; a face needs at least 3")
        if int(counts.sum()) != indices.size:
            raise MeshError(
                f"face_counts sum to {int(counts.sum())} but there are "
                f"{indices.size} face_indices"
            )
        if indices.size and (indices.min() < 0 or indices.max() >= len(points)):
            k = int(np.flatnonzero((indices < 0) | (indices >= len(points)))[0])
            f = int(np.searchsorted(np.cumsum(counts), k, side="right"))
            raise MeshError(
                f"face {f} refers to point {int(indices[k])}, but the mesh has "
                f"{len(points)} points"
            )
        self._points = points
        self._points.flags.writeable = False
        self._counts = counts
        self._counts.flags.writeable = False
        self._indices = indices
        self._indices.flags.writeable = False
        surface = Surface() if surface is None else surface
        surface.check(len(counts), indices.size)
        self._surface = surface

    # -- data ---------------------------------------------------------------

    @property
    def points(self) -> np.ndarray:
        """(N, 3) float64 point positions (read-only)."""
        return self._points

    @property
    def face_counts(self) -> np.ndarray:
        """(F,) int64 corner count per face (read-only)."""
        return self._counts

    @property
    def face_indices(self) -> np.ndarray:
        """(sum(face_counts),) int64 point index per corner (read-only)."""
        return self._indices

    @property
    def surface(self) -> Surface:
        """UVs, normals, face sets and subdivision kept for export (possibly empty)."""
        return self._surface

    def with_surface(self, surface: Surface | None) -> "PolyMesh":
        """The same mesh with another :class:`~facerig.surface.Surface` (None: none).

        Examples
        --------
        >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3], [0, 1, 2])
        >>> m.with_surface(Surface(uvs=[[0, 0]], uv_indices=[0, 0, 0])).surface.has_uvs
        True
        """
        surface = Surface() if surface is None else surface
        surface.check(self.n_faces, self._indices.size)
        out = self.with_points(self._points)
        out._surface = surface
        return out

    def keep_faces(self, keep) -> "PolyMesh":
        """The mesh with only the faces ``keep`` selects; points and surface tables kept.

        Parameters
        ----------
        keep : (F,) array_like of bool

        Returns
        -------
        PolyMesh

        Examples
        --------
        >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [3, 3], [0, 1, 2, 1, 3, 2])
        >>> m.keep_faces([False, True]).face_indices.tolist()
        [1, 3, 2]
        """
        keep = np.asarray(keep, dtype=bool)
        if keep.shape != (self.n_faces,):
            raise MeshError(f"keep must have shape ({self.n_faces},), got {keep.shape}")
        keep_c = keep[self.corner_face]
        return PolyMesh(self._points, self._counts[keep], self._indices[keep_c],
                        surface=self._surface.keep_faces(keep, keep_c))

    @property
    def n_points(self) -> int:
        """Number of points."""
        return len(self._points)

    @property
    def n_faces(self) -> int:
        """Number of faces."""
        return len(self._counts)

    def with_points(self, points) -> "PolyMesh":
        """Return a mesh of the same connectivity with other point positions.

        Parameters
        ----------
        points : (N, 3) array_like
            New positions, one per point.

        Returns
        -------
        PolyMesh

        Examples
        --------
        >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3], [0, 1, 2])
        >>> m.with_points(m.points * 2).points[1].tolist()
        [2.0, 0.0, 0.0]
        """
        points = np.asarray(points, dtype=np.float64)
        if points.shape != self._points.shape:
            raise MeshError(
                f"expected points of shape {self._points.shape}, got {points.shape}"
            )
        out = PolyMesh.__new__(PolyMesh)
        out._points = np.array(points)
        if not np.isfinite(out._points).all():
            i = int(np.flatnonzero(~np.isfinite(out._points).all(axis=1))[0])
            raise MeshError(f"point {i} has a non-finite coordinate")
        out._points.flags.writeable = False
        out._counts = self._counts
        out._indices = self._indices
        out._surface = self._surface
        # Topology does not depend on positions: share what is cached.
        for name in ("face_offsets", "corner_face", "corner_next", "edges", "_edge_keys",
                     "_half_edges", "boundary_loops", "components", "face_components"):
            if name in self.__dict__:
                out.__dict__[name] = self.__dict__[name]
        return out

    # -- topology -----------------------------------------------------------

    @cached_property
    def face_offsets(self) -> np.ndarray:
        """(F + 1,) start of each face in ``face_indices``, then the total."""
        return np.concatenate([[0], np.cumsum(self._counts)])

    @cached_property
    def corner_face(self) -> np.ndarray:
        """(C,) the face each corner belongs to."""
        return np.repeat(np.arange(self.n_faces), self._counts)

    @cached_property
    def corner_next(self) -> np.ndarray:
        """(C,) the index (into ``face_indices``) of each corner's successor."""
        local = np.arange(self._indices.size) - self.face_offsets[self.corner_face]
        return self.face_offsets[self.corner_face] + (local + 1) % self._counts[self.corner_face]

    @cached_property
    def _half_edges(self) -> np.ndarray:
        return np.stack([self._indices, self._indices[self.corner_next]], axis=1)

    @cached_property
    def _edge_keys(self) -> tuple[np.ndarray, np.ndarray]:
        """Unique undirected edge keys ``low · N + high`` and how many half-edges run each."""
        he = self._half_edges.astype(np.int64)
        n = max(self.n_points, 1)
        return np.unique(np.minimum(he[:, 0], he[:, 1]) * n + np.maximum(he[:, 0], he[:, 1]),
                         return_counts=True)

    @cached_property
    def edges(self) -> np.ndarray:
        """(E, 2) unique undirected edges, each as ``(low, high)`` point indices."""
        keys, _ = self._edge_keys
        n = max(self.n_points, 1)
        e = np.stack([keys // n, keys % n], axis=1)
        e.flags.writeable = False
        return e

    def edge_defects(self) -> dict[str, np.ndarray]:
        """Edges where the surface is not a consistently oriented manifold.

        Returns
        -------
        dict
            ``"non_manifold"``: (K, 2) edges shared by more than two faces;
            ``"misoriented"``: (K, 2) edges two faces traverse in the same
            direction (one of them is flipped). Each edge as ``(low, high)``.

        Examples
        --------
        >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [3, 3], [0, 1, 2, 0, 3, 2])
        >>> m.edge_defects()["misoriented"].tolist()
        [[0, 2]]
        """
        he = self._half_edges
        n = max(self.n_points, 1)
        # Directed keys repeat when two faces run an edge the same way;
        # undirected keys count how many faces share it.
        directed, dcount = np.unique(he[:, 0] * n + he[:, 1], return_counts=True)
        undirected, ucount = self._edge_keys
        non_manifold = undirected[ucount > 2]
        d = directed[dcount > 1]
        misoriented = np.unique(np.minimum(d // n, d % n) * n + np.maximum(d // n, d % n))
        misoriented = misoriented[~np.isin(misoriented, non_manifold)]
        pair = lambda k: np.stack([k // n, k % n], axis=1)  # noqa: E731
        return {"non_manifold": pair(non_manifold), "misoriented": pair(misoriented)}

    def mean_edge_length(self) -> float:
        """Mean length of the unique edges.

        Returns
        -------
        float

        Examples
        --------
        >>> m = PolyMesh([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]], [4], [0, 1, 2, 3])
        >>> m.mean_edge_length()
        2.0
        """
        return self._mean_edge

    @cached_property
    def _mean_edge(self) -> float:
        # Geometry, not topology: with_points does not share it.
        e = self.edges
        if len(e) == 0:
            raise MeshError("the mesh has no edges")
        return float(np.linalg.norm(self._points[e[:, 0]] - self._points[e[:, 1]], axis=1).mean())

    @cached_property
    def boundary_loops(self) -> list[np.ndarray]:
        """Boundary loops, each an ordered array of point indices.

        A boundary half-edge is one whose reverse is not in the mesh. Loops
        follow the faces' orientation. Longest loop first.
        """
        he = self._half_edges
        n = max(self.n_points, 1)
        key = he[:, 0] * n + he[:, 1]
        rkey = he[:, 1] * n + he[:, 0]
        bnd = he[~np.isin(key, rkey)]
        if len(bnd) == 0:
            return []
        nxt: dict[int, list[int]] = {}
        for a, b in bnd.tolist():
            nxt.setdefault(a, []).append(b)
        loops = []
        while nxt:
            start = next(iter(nxt))
            loop = [start]
            cur = start
            while True:
                outs = nxt.get(cur)
                if not outs:
                    break
                b = outs.pop()
                if not outs:
                    del nxt[cur]
                if b == start:
                    break
                loop.append(b)
                cur = b
            loops.append(np.array(loop, dtype=np.int64))
        loops.sort(key=len, reverse=True)
        return loops

    @cached_property
    def components(self) -> np.ndarray:
        """(N,) connected-component label of each point (an isolated point is its own)."""
        e = self.edges
        n = self.n_points
        adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
        _, labels = connected_components(adj, directed=False)
        labels.flags.writeable = False
        return labels

    @cached_property
    def edge_graph(self) -> sp.csr_matrix:
        """(N, N) symmetric sparse matrix of edge lengths, for shortest paths on the surface.

        Geometry, not topology: :meth:`with_points` does not share it.

        Examples
        --------
        >>> m = PolyMesh([[0, 0, 0], [3, 0, 0], [0, 4, 0]], [3], [0, 1, 2])
        >>> m.edge_graph.toarray()[1].tolist()
        [3.0, 0.0, 5.0]
        """
        e = self.edges
        w = np.linalg.norm(self._points[e[:, 0]] - self._points[e[:, 1]], axis=1)
        n = self.n_points
        return sp.csr_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n))

    @cached_property
    def face_components(self) -> np.ndarray:
        """(F,) connected-component label of each face (that of its first corner)."""
        return self.components[self._indices[self.face_offsets[:-1]]]

    @property
    def n_components(self) -> int:
        """Number of connected components."""
        return int(self.components.max()) + 1 if self.n_points else 0

    @cached_property
    def triangles(self) -> tuple[np.ndarray, np.ndarray]:
        """Triangulation: ``(T, 3)`` point indices and the ``(T,)`` source face.

        Face ``f`` with corners ``c0..c(n-1)`` gives the fan ``(cs, cs+k, cs+k+1)``
        from a start corner ``cs``: corner 0, except for quads, which are split
        along their shorter diagonal. That choice depends only on the geometry,
        so a mirror-symmetric mesh gets a mirror-symmetric surface (a fan from
        corner 0 would split mirrored quads along different diagonals).
        """
        counts = self._counts
        ntri = counts - 2
        face = np.repeat(np.arange(self.n_faces), ntri)
        k = np.arange(ntri.sum()) - np.repeat(np.cumsum(ntri) - ntri, ntri)
        base = self.face_offsets[:-1]
        shift = np.zeros(self.n_faces, dtype=np.int64)
        quad = np.flatnonzero(counts == 4)
        if len(quad):
            c = self._indices[base[quad][:, None] + np.arange(4)]
            d02 = np.linalg.norm(self._points[c[:, 0]] - self._points[c[:, 2]], axis=1)
            d13 = np.linalg.norm(self._points[c[:, 1]] - self._points[c[:, 3]], axis=1)
            # Near-ties keep the first diagonal, so rounding (a translated copy of
            # the mesh) cannot flip the choice.
            shift[quad] = (d13 < d02 * (1 - 1e-9)).astype(np.int64)
        n = counts[face]
        corner = lambda j: self._indices[base[face] + (shift[face] + j) % n]  # noqa: E731
        tri = np.stack([corner(0), corner(k + 1), corner(k + 2)], axis=1)
        return tri, face

    # -- geometry -----------------------------------------------------------

    def face_centroids(self) -> np.ndarray:
        """(F, 3) mean of each face's corners.

        Examples
        --------
        >>> PolyMesh([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]], [4], [0, 1, 2, 3]).face_centroids().tolist()
        [[1.0, 1.0, 0.0]]
        """
        return np.add.reduceat(self._points[self._indices], self.face_offsets[:-1]) / self._counts[:, None]

    def face_vector_areas(self) -> np.ndarray:
        """(F, 3) vector area of each polygon (half the sum of corner cross products).

        Its norm is the area of a planar polygon; its direction the normal.
        """
        p = self._points[self._indices]
        q = self._points[self._indices[self.corner_next]]
        cr = np.cross(p, q)
        return 0.5 * np.add.reduceat(cr, self.face_offsets[:-1], axis=0) if self.n_faces else np.zeros((0, 3))

    def vertex_normals(self) -> np.ndarray:
        """(N, 3) unit area-weighted point normals (zero at isolated points)."""
        a = self.face_vector_areas()
        acc = np.zeros((self.n_points, 3))
        np.add.at(acc, self._indices, a[self.corner_face])
        norm = np.linalg.norm(acc, axis=1, keepdims=True)
        return np.divide(acc, norm, out=np.zeros_like(acc), where=norm > 0)

    def bounding_box_diagonal(self) -> float:
        """Length of the axis-aligned bounding box's diagonal."""
        return float(np.linalg.norm(self._points.max(axis=0) - self._points.min(axis=0)))

    def __repr__(self) -> str:
        return f"PolyMesh({self.n_points} points, {self.n_faces} faces)"
