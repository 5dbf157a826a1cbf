"""Untangle: relaxes skin that a pose folds through itself.

A pose that moves neighbouring skin by very different amounts (a mouth
corner pulled far while the skin beside it stays, a lip sheared by the jaw)
can fold the surface, one patch through another. :class:`Untangle` runs
last. It finds the triangles that cross in the posed mesh and did not at
rest (:func:`facerig.intersect.triangle_pairs`, on the triangles the pose
moved), and smooths the pose's displacement on their points and one ring
around: each round moves a point's displacement half-way to the mean of its
neighbours' (damped Jacobi on the graph Laplacian), then tests the
triangles it moved again (:class:`facerig.intersect.MovingPairs`: against
grids of the pose built once, the unmoved skin's answers kept; the same
pairs as testing everything afresh). Where a round makes no progress the region grows
by a ring instead, since a local fixed point holds it. It stops when nothing
new crosses, or after ``patience`` rounds without a new best, and returns the
round with the fewest new crossings: never worse than the pose. Each round
changes only what still crosses, so the fix stays local: on the ICT face
rig's library it moves points by 0.034 mouth half-widths at most.

Skin that already crosses at rest is the sculpt's own (a mouth corner whose
lips overlap); sliding one of those layers along the other would spread
the crossing. Its points are tied to the other skin points within a mean
edge of them at rest, and a tie counts as a neighbour in the smoothing
while its ends stay within a mean edge, so layers still in contact move
together and layers the pose pulls apart (an opening mouth) go free. A pose
with nothing new crossing comes back unchanged, exactly: the rest pose and
any rigid motion of it among them.

Example
-------
A strip at rest comes back as it is:

>>> import numpy as np
>>> from facerig.mesh import PolyMesh
>>> xs, ys = np.meshgrid(np.linspace(0, 1, 11), np.linspace(0, 1, 4))
>>> P = np.stack([xs.ravel(), ys.ravel(), np.zeros(44)], 1)
>>> q = [[j * 11 + i, j * 11 + i + 1, j * 11 + i + 12, j * 11 + i + 11] for j in range(3) for i in range(10)]
>>> m = PolyMesh(P, [4] * 30, np.ravel(q))
>>> u = Untangle(m)
>>> bool((u.apply(m.points) == m.points).all())
True
"""

from __future__ import annotations

from collections.abc import Mapping

import numba
import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from facerig.errors import RigError
from facerig.graph import Node, Port, context_mesh, loading, register_node
from facerig.intersect import MovingPairs, changed_points, incidence, touching, triangle_pairs
from facerig.mesh import PolyMesh


class Untangle:
    """Local smoothing of a pose's displacement where it makes the surface cross itself.

    Parameters
    ----------
    mesh : PolyMesh
        The rest mesh.
    faces : (F,) bool array, optional
        The faces tested against each other (all by default): the skin, not
        the teeth inside it.
    rings : int
        Rings of points the region grows by each round.
    iterations : int
        Rounds at most.
    patience : int
        Rounds without a new best before it stops. The result is the round
        with the fewest faces crossing that did not at rest, never more than
        the pose had.

    Raises
    ------
    RigError
        For a ``faces`` mask of the wrong shape or non-positive settings.

    Example
    -------
    >>> from rigs import default_face
    >>> m = default_face(2000)
    >>> u = Untangle(m, faces=m.face_components == 0)
    >>> bool((u.apply(m.points + 1.0) == m.points + 1.0).all())    # a translation
    True
    """

    def __init__(self, mesh: PolyMesh, faces=None, rings: int = 1, iterations: int = 60, patience: int = 24):
        faces = np.ones(mesh.n_faces, dtype=bool) if faces is None else np.asarray(faces)
        if faces.shape != (mesh.n_faces,) or faces.dtype != bool:
            raise RigError(f"faces must be a boolean mask over the {mesh.n_faces} faces, got "
                           f"{faces.dtype} of shape {faces.shape}")
        # Bounded, since they may come from an edited rig file: a billion rings
        # or rounds would hang a pose.
        for name, v, most in (("rings", rings, 64), ("iterations", iterations, 10_000),
                              ("patience", patience, 10_000)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= most:
                raise RigError(f"{name} must be an integer from 1 to {most}, got {v!r}")
        self.mesh, self.faces = mesh, faces
        self.rings, self.iterations, self.patience = int(rings), int(iterations), int(patience)
        tri, tri_face = mesh.triangles
        keep = faces[tri_face]
        self.tri, self.tri_face = tri[keep], tri_face[keep]
        self.rest = np.array(mesh.points, dtype=np.float64)
        pairs = triangle_pairs(self.rest, self.tri)
        self.rest_faces = np.zeros(mesh.n_faces, dtype=bool)
        self.rest_faces[self.tri_face[pairs.ravel()]] = True
        self.graph = self._graph()
        self._degree = np.asarray(self.graph.sum(axis=1), dtype=np.float64).ravel()
        self._tie_length = mesh.mean_edge_length()
        self.ties = self._ties()
        self._ptr, self._tris = incidence(self.tri, mesh.n_points)
        g = self.graph
        self._csr = (g.indptr.astype(np.int64), g.indices.astype(np.int64), g.data.astype(np.float64))
        # Per point, the other end of each tie: ties where it is the first end, then
        # where it is the second, each in the ties' order (the order _smooth adds them in).
        t = self.ties
        ends, other = np.r_[t[:, 0], t[:, 1]], np.r_[t[:, 1], t[:, 0]]
        order = np.argsort(ends, kind="stable")
        self._tie_ptr = np.searchsorted(ends[order], np.arange(mesh.n_points + 1)).astype(np.int64)
        self._tie_other = other[order].astype(np.int64)

    def _graph(self) -> sp.csr_matrix:
        """Point adjacency: the mesh's edges between points of tested faces."""
        n = self.mesh.n_points
        used = np.zeros(n, dtype=bool)
        used[self.tri.ravel()] = True
        e = self.mesh.edges
        e = e[used[e].all(axis=1)]
        return sp.csr_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n))

    def _ties(self) -> np.ndarray:
        """Pairs (i, j) of points of faces crossing at rest and other points within a mean edge."""
        tangled = np.unique(self.mesh.face_indices[self.rest_faces[self.mesh.corner_face]])
        if not len(tangled):
            return np.zeros((0, 2), dtype=np.int64)
        used = np.unique(self.tri)
        near = cKDTree(self.rest[used]).query_ball_point(self.rest[tangled], r=self._tie_length)
        a = np.repeat(tangled, [len(k) for k in near])
        b = used[np.concatenate(near).astype(np.int64)]
        pairs = np.unique(np.sort(np.stack([a, b], axis=1), axis=1), axis=0)
        pairs = pairs[pairs[:, 0] != pairs[:, 1]]
        return pairs[~np.asarray(self.graph[pairs[:, 0], pairs[:, 1]]).ravel().astype(bool)]

    def _smooth(self, D: np.ndarray, r: np.ndarray) -> None:
        """Move ``D`` on points ``r`` half-way to their neighbours' mean, in place.

        Neighbours are the mesh's and, for tied points, the other end of each
        tie still in contact (a mean edge apart at most).
        """
        _smooth(D, np.ascontiguousarray(r, dtype=np.int64), *self._csr, self._degree, self._tie_ptr,
                self._tie_other, self.rest, self._tie_length ** 2)

    def crossing(self, points) -> np.ndarray:
        """Faces that intersect another in ``points`` and did not at rest, or that cross one that did.

        Parameters
        ----------
        points : (N, 3) array

        Returns
        -------
        (F,) bool array
        """
        P = self._check(points)
        return self._new(P, self._moved(P))

    def _moved(self, P) -> np.ndarray:
        """Triangles with a point off its rest position: only those can cross anew."""
        out = np.zeros(len(self.tri), dtype=bool)
        touching(changed_points(P, self.rest), self._ptr, self._tris, out)
        return out

    def _new(self, P, active) -> np.ndarray:
        return self._faces(triangle_pairs(P, self.tri, active))

    def _faces(self, pairs) -> np.ndarray:
        """Faces of crossing triangle pairs, but pairs of faces that both cross at rest."""
        f = self.tri_face[pairs]
        f = f[~(self.rest_faces[f[:, 0]] & self.rest_faces[f[:, 1]])]
        out = np.zeros(self.mesh.n_faces, dtype=bool)
        out[f.ravel()] = True
        return out

    def _check(self, points) -> np.ndarray:
        P = np.asarray(points, dtype=np.float64)
        if P.shape != self.rest.shape:
            raise RigError(f"Untangle: expected {self.rest.shape} points, got shape {P.shape}")
        if not np.isfinite(P).all():
            raise RigError(f"Untangle: point {int(np.flatnonzero(~np.isfinite(P).all(axis=1))[0])} "
                           "has a non-finite coordinate")
        return P

    def _grow(self, region: np.ndarray) -> np.ndarray:
        """``region`` and ``rings`` rings of points around it."""
        return _grow(region, self._csr[0], self._csr[1], self.rings)

    def apply(self, points) -> np.ndarray:
        """The posed points with their new self-intersections relaxed.

        Parameters
        ----------
        points : (N, 3) array
            The posed mesh.

        Returns
        -------
        (N, 3) float array
            ``points`` itself (as a new array) where nothing new crosses.
        """
        P = self._check(points).copy()
        active = self._moved(P)
        if not active.any():
            return P
        bad = self._new(P, active)
        if not bad.any():
            return P
        D = P - self.rest
        # The rounds re-test only what they move: pairs of unmoved triangles keep their answer.
        tester = MovingPairs(self.rest + D, self.tri, (self._ptr, self._tris))
        region = np.zeros(len(P), dtype=bool)
        left = np.inf
        # Scored as the faces crossing now that did not at rest.
        best, best_D, since = int((bad & ~self.rest_faces).sum()), D.copy(), 0
        for _ in range(self.iterations):
            # Around what still crosses; where a round made no progress, the
            # region keeps growing instead, since a local fixed point holds it.
            if bad.sum() < left:
                region = np.zeros(len(P), dtype=bool)
            left = bad.sum()
            m = self.mesh
            region[m.face_indices[_corners(np.flatnonzero(bad), m.face_offsets)]] = True
            region = self._grow(region)
            r = np.flatnonzero(region)
            self._smooth(D, r)
            tester.move(r, self.rest[r] + D[r])
            active = bad[self.tri_face]
            touching(r, self._ptr, self._tris, active)
            bad = self._faces(tester.pairs(active))
            score = int((bad & ~self.rest_faces).sum())
            if score < best:
                best, best_D, since = score, D.copy(), 0
            else:
                since += 1
            # Done, or a grown region undoing more than it mends (smoothing
            # away the contact node's pushes): keep the best round.
            if not best or since >= self.patience:
                break
        return self.rest + best_D


@numba.njit(cache=True)
def _smooth(D, r, ptr, idx, val, degree, tie_ptr, tie_other, rest, reach2):
    """Damped Jacobi step on points ``r``: every new value from the old ones.

    Sums in the order of a sparse product over the rows ``r`` followed by
    the ties, so the result is the same to the last bit as that product.
    """
    total = np.zeros((len(r), 3))
    count = np.empty(len(r))
    for k in range(len(r)):
        i = r[k]
        for e in range(ptr[i], ptr[i + 1]):
            j = idx[e]
            for c in range(3):
                total[k, c] += val[e] * D[j, c]
        count[k] = degree[i]
        for e in range(tie_ptr[i], tie_ptr[i + 1]):
            j = tie_other[e]
            g0 = (rest[i, 0] + D[i, 0]) - (rest[j, 0] + D[j, 0])
            g1 = (rest[i, 1] + D[i, 1]) - (rest[j, 1] + D[j, 1])
            g2 = (rest[i, 2] + D[i, 2]) - (rest[j, 2] + D[j, 2])
            # A tie holds while its ends stay in contact.
            if g0 * g0 + g1 * g1 + g2 * g2 <= reach2:
                for c in range(3):
                    total[k, c] += D[j, c]
                count[k] += 1.0
    for k in range(len(r)):
        i = r[k]
        n = max(count[k], 1.0)
        for c in range(3):
            # Half-way: a full step overshoots where two layers pull each other,
            # and oscillates instead of settling.
            D[i, c] += 0.5 * (total[k, c] / n - D[i, c])


@numba.njit(cache=True)
def _grow(region, ptr, idx, rings):
    out = region.copy()
    for _ in range(rings):
        now = np.flatnonzero(out)
        for i in now:
            for e in range(ptr[i], ptr[i + 1]):
                out[idx[e]] = True
    return out


def _corners(faces: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Corner (face_indices) positions of ``faces``."""
    start, stop = offsets[faces], offsets[faces + 1]
    n = stop - start
    return np.repeat(start - np.r_[0, np.cumsum(n)[:-1]], n) + np.arange(n.sum())


@register_node
class UntangleNode(Node):
    """Graph node: posed points → points with new self-intersections relaxed.

    Input ``posed`` ((N, 3), required); output ``points``. Saved as its
    settings and the tested-face mask (in the ``arrays`` sidecar); the mesh
    comes from the load context (``{"mesh": PolyMesh}``).

    Parameters
    ----------
    untangle : Untangle

    Example
    -------
    >>> from rigs import default_face
    >>> m = default_face(2000)
    >>> node = UntangleNode(Untangle(m))
    >>> bool((node.compute(m.points)["points"] == m.points).all())
    True
    """

    inputs = {"posed": Port("points")}
    outputs = {"points": Port("points")}

    def __init__(self, untangle: Untangle):
        super().__init__()
        self.untangle = untangle

    def compute(self, posed: np.ndarray) -> dict:
        return {"points": self.untangle.apply(posed)}

    def to_json(self, arrays: dict[str, np.ndarray]) -> dict:
        u = self.untangle
        arrays["faces"] = u.faces.astype(np.uint8)
        return {"faces": {"$array": "faces"}, "rings": u.rings, "iterations": u.iterations,
                "patience": u.patience}

    @classmethod
    def from_json(cls, data: dict, arrays: Mapping[str, np.ndarray], context=None) -> UntangleNode:
        """Rebuild on the load context's mesh."""
        mesh = context_mesh(context, cls.type_name)
        with loading(cls.type_name):
            return cls(Untangle(mesh, np.asarray(arrays["faces"]).astype(bool), data["rings"], data["iterations"],
                                data.get("patience", 24)))
