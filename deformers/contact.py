"""Lip contact: pushes lip skin that a pose drives through other lip skin back out.

The lips of a neutral face touch along their inner seam, so a rig that moves
them against each other (pressing, sliding the jaw, pulling the corners)
drives one lip's skin into the other's; a strongly moved lip can also push
its inner wall (the skin behind the seam, toward the teeth) out through its
own outer skin. :class:`LipContact` runs after the rig has posed the mesh:
it tests patches of the skin against each other and moves each side half-way
out of the other.

Patches are faces flagged in a per-face integer (:data:`UPPER`,
:data:`LOWER`, :data:`INNER`, :data:`LIPS`, :data:`WALLS`);
:func:`lip_flags` derives them for a face from its lip seam. Two tests run:

- *lips apart* (faces flagged ``LIPS``): the upper and lower lips are two
  bodies, so a point of one must not be inside the other. A ray from the
  point into its own lip that leaves the other lip through its skin (the hit
  face turned away from the ray) says it is inside, by the hit's depth along
  the hit face's normal. Rays, not closest points: the closest point on an
  open patch of skin says nothing about inside near the patch's edge.
- *walls* (faces flagged ``WALLS``): a lip's inner wall and outer skin bound
  one body, so a point of the inner wall must stay behind the outer skin. A
  ray from the point out of its lip that meets the skin's front says it
  crossed.

Once those points are out, every patch edge near what moved is cast against
the other patch too, which catches an edge through a face with both ends
outside. A detection pushes the offending point along the hit face's normal
by half the depth (plus up to ``margin``) and the hit face's corners the
other way by the other half, weighted by where it was hit; a point's pushes
are averaged. Passes repeat on the neighbourhood of what moved until nothing
is detected. Whatever is already inside at rest is the sculpt's own contact
and is kept (depths count from the rest ones), so the rest pose comes back
unchanged, exactly.

Example
-------
Two sheets facing each other, the upper one pressed 0.2 into the lower:

>>> import numpy as np
>>> from facerig.mesh import PolyMesh
>>> xs, ys = np.meshgrid(np.linspace(0, 1, 6), np.linspace(0, 1, 6))
>>> P = np.stack([xs.ravel(), ys.ravel(), np.zeros(36)], 1)
>>> q = [[j * 6 + i, j * 6 + i + 1, j * 6 + i + 7, j * 6 + i + 6] for j in range(5) for i in range(5)]
>>> top = [f[::-1] for f in np.array(q) + 36]          # faces down, toward the lower sheet
>>> m = PolyMesh(np.vstack([P, P + [0, 0, 0.1]]), [4] * 50, np.concatenate([np.ravel(q), np.ravel(top)]))
>>> c = LipContact(m, np.r_[[LOWER | LIPS] * 25, [UPPER | LIPS] * 25], depth=0.5, margin=0.01)
>>> bool((c.apply(m.points) == m.points).all())      # apart at rest: untouched
True
>>> pressed = m.points - [0, 0, 0.3] * (np.arange(72) >= 36)[:, None]
>>> out = c.apply(pressed)
>>> bool(out[36:, 2].min() >= out[:36, 2].max())     # pushed back apart
True
"""

from __future__ import annotations

from collections.abc import Mapping

import igl
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra

from facerig.errors import MeshError, RigError
from facerig.graph import Node, Port, context_mesh, is_real_number, loading, register_node
from facerig.intersect import first_hits
from facerig.mesh import PolyMesh, cross_rows

#: Face flags: upper lip, lower lip, inner wall (behind the seam), tested lip
#: against lip, tested inner wall against outer skin (within the same lip).
UPPER, LOWER, INNER, LIPS, WALLS = 1, 2, 4, 8, 16


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)


def _tri_normals(P: np.ndarray, tri: np.ndarray) -> np.ndarray:
    return _unit(cross_rows(P[tri[:, 1]] - P[tri[:, 0]], P[tri[:, 2]] - P[tri[:, 0]]))


class _Pair:
    """One directed test: points of patch A against the triangles of patch B."""

    def __init__(self, query, tri, own, mode, n):
        self.q = query                                      # A's points tested (not on B)
        self.tri = np.ascontiguousarray(tri, dtype=np.int64)  # B's triangles
        self.mode = mode                                    # +1 lips apart, -1 walls
        e = np.concatenate([own[:, [0, 1]], own[:, [1, 2]], own[:, [2, 0]]])
        e = np.unique(np.sort(e, axis=1), axis=0)
        on_b = np.zeros(n, dtype=bool)
        on_b[self.tri.ravel()] = True
        self.edges = e[~on_b[e].any(axis=1)]                 # A's edges not touching B


class LipContact:
    """Pushes apart flagged skin patches that the pose drives through each other.

    Parameters
    ----------
    mesh : PolyMesh
        The rest mesh (its points are the rest pose; consistently oriented).
    flags : (F,) int array
        Per face, an OR of :data:`UPPER` / :data:`LOWER`, :data:`INNER` and
        :data:`LIPS` / :data:`WALLS` (0: not tested); see :func:`lip_flags`.
    depth : float
        The deepest penetration resolved; anything deeper is taken as
        intended (one lip folded far behind the other), not contact.
    margin : float
        Gap left between pushed-apart surfaces (at most the depth pushed).
    proximity : float, optional
        Only points and faces within this distance of the other patch at
        rest are tested (a speed-up; lips far apart at rest cannot meet
        within ``depth`` unless the rig moves them that far).
    iterations : int
        Most passes; each re-tests the neighbourhood of what moved.
    rings : int
        How many edge rings around moved points a later pass re-tests.

    Raises
    ------
    RigError
        For flags of the wrong shape or type, no two patches to test, or a
        bad ``depth``, ``margin``, ``proximity``, ``iterations`` or ``rings``.

    Example
    -------
    A lower triangle facing up and a smaller upper one facing down, pressed
    0.05 through it, come out 0.01 (the margin) apart:

    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [.2, .2, .1], [.6, .2, .1], [.2, .6, .1]],
    ...              [3, 3], [0, 1, 2, 3, 5, 4])
    >>> c = LipContact(m, [LOWER | LIPS, UPPER | LIPS], depth=0.5, margin=0.01)
    >>> out = c.apply(m.points - [0, 0, 0.15] * (np.arange(6) >= 3)[:, None])
    >>> (out[3:, 2] - out[0, 2]).round(6).tolist()
    [0.01, 0.01, 0.01]
    """

    def __init__(self, mesh: PolyMesh, flags, depth: float, margin: float = 0.0,
                 proximity: float | None = None, iterations: int = 4, rings: int = 2):
        if not isinstance(mesh, PolyMesh):
            raise RigError(f"LipContact needs a PolyMesh, got {type(mesh).__name__}")
        flags = np.asarray(flags)
        if flags.shape != (mesh.n_faces,) or (flags.size and not np.issubdtype(flags.dtype, np.integer)):
            raise RigError(f"flags must be {mesh.n_faces} integers (one per face), got {flags.dtype} "
                           f"array of shape {flags.shape}")

        def number(name, x, zero_ok=False):
            if not is_real_number(x) or not np.isfinite(x) or x < 0 or (x == 0 and not zero_ok):
                raise RigError(f"{name} must be a finite {'non-negative' if zero_ok else 'positive'} "
                               f"number, got {x!r}")
        number("depth", depth)
        number("margin", margin, zero_ok=True)
        if proximity is not None:
            number("proximity", proximity)
        # Bounded, since they may come from an edited rig file.
        for name, k, least, most in (("iterations", iterations, 1, 1000), ("rings", rings, 0, 64)):
            if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not least <= k <= most:
                raise RigError(f"{name} must be an integer from {least} to {most}, got {k!r}")
        self.mesh, self.flags = mesh, flags.astype(np.int64)
        self.depth, self.margin = float(depth), float(margin)
        self.proximity = None if proximity is None else float(proximity)
        self.iterations, self.rings = int(iterations), int(rings)
        n = mesh.n_points
        rest = np.ascontiguousarray(mesh.points)
        tri, tf = mesh.triangles
        ft = self.flags[tf]
        has = lambda bits: (ft & bits) == bits  # noqa: E731
        up, lo, inner = has(UPPER) & ~has(LOWER), has(LOWER) & ~has(UPPER), has(INNER)
        self._pairs: list[_Pair] = []
        tests = [(has(LIPS) & up, has(LIPS) & lo, 1), (has(LIPS) & lo, has(LIPS) & up, 1)]
        for side in (up, lo):
            outer_w, inner_w = has(WALLS) & side & ~inner, has(WALLS) & side & inner
            # The inner wall is what a strong pose drives through: its points are
            # tested against the outer skin (the reaction moves the skin too).
            tests.append((inner_w, outer_w, -1))
        for a, b, mode in tests:
            if a.any() and b.any():
                self._add(tri[a], tri[b], mode, rest)
        if not self._pairs:
            raise RigError("no two flagged patches to test against each other (need UPPER and LOWER "
                           "faces flagged LIPS, or outer and INNER faces flagged WALLS)")
        self._localize(tri, n)
        # What is already inside at rest is kept: depths count from the rest ones.
        rest = np.ascontiguousarray(rest[self._pts])
        N = self._normals(rest)
        for p in self._pairs:
            idx = np.arange(len(p.q))
            p.h0 = np.zeros(len(p.q))
            hit, h, *_ = self._cast(p, rest, N, p.tri, idx)
            p.h0[hit] = h
            k, t = self._cross(p, rest, p.tri, np.arange(len(p.edges)))[:2]
            p.rest_keys = np.sort(k * len(p.tri) + t)

    def _localize(self, tri, n):
        """Renumber the tested points locally and build their normals and adjacency."""
        # Passes work on the tested points only: the arrays they allocate and
        # scan are a few thousand long, not N.
        tested = np.zeros(n, dtype=bool)
        tested[np.concatenate([p.q for p in self._pairs])] = True
        fan = tri[tested[tri].any(axis=1)]               # the triangles around them, for normals
        pts = np.unique(np.concatenate([fan.ravel()] + [np.r_[p.tri.ravel(), p.edges.ravel()]
                                                        for p in self._pairs]))
        local = np.full(n, -1)
        local[pts] = np.arange(len(pts))
        self._pts = pts
        for p in self._pairs:
            p.q, p.tri, p.edges = local[p.q], np.ascontiguousarray(local[p.tri]), local[p.edges]
        # Point normals of the tested points, from every triangle around them.
        q = np.unique(np.concatenate([p.q for p in self._pairs]))
        qi = np.full(len(pts), -1)
        qi[q] = np.arange(len(q))
        self._ntri = local[fan]
        r = qi[self._ntri].ravel()
        c = np.repeat(np.arange(len(self._ntri)), 3)
        self._S = sp.csr_matrix((np.ones(int((r >= 0).sum())), (r[r >= 0], c[r >= 0])),
                                shape=(len(q), len(self._ntri)))
        self._qi = qi
        e = self.mesh.edges
        e = local[e[(local[e] >= 0).all(axis=1)]]
        k = len(pts)
        self._A = sp.csr_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                                shape=(k, k)) + sp.identity(k, format="csr")

    def _add(self, ta, tb, mode, rest):
        """Add the test of patch A's points (triangles ``ta``) against patch B (``tb``)."""
        n = self.mesh.n_points
        q = np.unique(ta)
        q = q[~np.isin(q, tb)]
        if self.proximity is not None:
            near = lambda X, T: igl.point_mesh_squared_distance(  # noqa: E731
                np.ascontiguousarray(X), rest, np.ascontiguousarray(T))[0] <= self.proximity ** 2
            q = q[near(rest[q], tb)] if len(q) else q
            tb = tb[near(rest[tb].mean(axis=1), ta)]
        if len(q) and len(tb):
            p = _Pair(q, tb, ta, mode, n)
            if self.proximity is not None:
                # Only edges with an end among the tested points.
                keep = np.zeros(n, dtype=bool)
                keep[q] = True
                p.edges = p.edges[keep[p.edges].any(axis=1)]
            self._pairs.append(p)

    def _normals(self, P):
        t = self._ntri
        return _unit(self._S @ cross_rows(P[t[:, 1]] - P[t[:, 0]], P[t[:, 2]] - P[t[:, 0]]))

    def _cast(self, p, P, N, tri, idx):
        """Point tests of ``p.q[idx]`` against ``tri``: (which, depth, push direction, face, weights)."""
        O = np.ascontiguousarray(P[p.q[idx]])
        # Lips apart: into the point's own lip; walls: out of it.
        D = np.ascontiguousarray(-p.mode * N[self._qi[p.q[idx]]])
        # Only hits within the depth count, so the first of those is all a ray needs.
        ti, t, uv = first_hits(P, tri, O, D, self.depth)
        k = np.flatnonzero(ti >= 0)
        f = tri[ti[k]]
        nf = _tri_normals(P, f)
        cos = (D[k] * nf).sum(axis=1)
        # Lips apart: leaving the other lip (inside it); walls: meeting the other wall's front.
        ok = (p.mode * cos > 0) & (t[k] <= self.depth)
        k, f, nf, cos, uv = k[ok], f[ok], nf[ok], cos[ok], uv[k[ok]]
        w = np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)
        return idx[k], t[k] * np.abs(cos), p.mode * nf, f, w

    def _cross(self, p, P, tri, eidx, eps=1e-6):
        """Edges ``p.edges[eidx]`` through a triangle of ``tri``: (edge, triangle index, weights)."""
        a, b = p.edges[eidx, 0], p.edges[eidx, 1]
        d = P[b] - P[a]
        # Start and stop just inside the edge, so faces at its ends do not count.
        ti, t, uv = first_hits(P, tri, P[a] + eps * d, (1 - 2 * eps) * d, 1.0)
        k = np.flatnonzero(ti >= 0)
        return eidx[k], ti[k], np.stack([1 - uv[k, 0] - uv[k, 1], uv[k, 0], uv[k, 1]], axis=1)

    def apply(self, points) -> np.ndarray:
        """The points with the tested patches pushed out of each other.

        Parameters
        ----------
        points : (N, 3) array_like
            The posed mesh points.

        Returns
        -------
        (N, 3) ndarray
            A new array; equal to ``points`` where nothing is in contact.

        Raises
        ------
        MeshError
            For points of the wrong shape or a non-finite coordinate.
        """
        P = np.array(points, dtype=np.float64)
        if P.shape != (self.mesh.n_points, 3):
            raise MeshError(f"points must have shape ({self.mesh.n_points}, 3), got {P.shape}")
        if not np.isfinite(P).all():
            raise MeshError(f"point {int(np.flatnonzero(~np.isfinite(P).all(axis=1))[0])} is not finite")
        out, P = P, np.ascontiguousarray(P[self._pts])
        n = len(P)
        zone = None                      # the first pass tests every point
        moved = np.zeros(n, dtype=bool)
        edges, points = False, True
        for it in range(self.iterations):
            # Edges join once the points are out (or half the passes are spent):
            # an edge through a face usually has an end inside, which the point
            # test pushes out along a better direction.
            edges = edges or it >= self.iterations // 2
            acc, weight, found = self._pass(P, zone, edges, points)
            points = True
            if not found:
                if edges or zone is None:
                    break
                # The points are out; the next pass tests only the edges near
                # what moved (nothing moved, so the points would find nothing).
                edges, points = True, False
                continue
            hit = weight > 1e-9
            P[hit] += acc[hit] / weight[hit, None]
            # Later passes re-test only near what has moved.
            moved |= hit
            zone = moved
            for _ in range(self.rings):
                zone = (self._A @ zone.astype(np.float64)) > 0
        out[self._pts] = P
        return out

    def _pass(self, P, zone, edges, points=True):
        """One round of tests (points unless ``points`` is False, edges if ``edges``):
        summed pushes, their weights and how many were found."""
        n = len(P)
        N = self._normals(P)
        acc = np.zeros((n, 3))
        weight = np.zeros(n)
        found = 0
        for p in self._pairs:
            if zone is None:
                tsel, qsel = np.arange(len(p.tri)), np.arange(len(p.q))
            else:
                tsel, qsel = np.flatnonzero(zone[p.tri].any(axis=1)), np.flatnonzero(zone[p.q])
            esel = np.flatnonzero(zone[p.edges].any(axis=1)) if edges and zone is not None else qsel[:0]
            if not points:
                qsel = qsel[:0]
            if not len(tsel) or not (len(qsel) or len(esel)):
                continue
            tri = p.tri[tsel]
            i, h, g, f, w = self._cast(p, P, N, tri, qsel)
            v = h - p.h0[i]
            ok = v > 0
            movers, amount, dirs, faces, wts = [p.q[i[ok]]], [v[ok]], [g[ok]], [f[ok]], [w[ok]]
            if len(esel):
                e, t, we = self._cross(p, P, tri, esel)
                new = ~np.isin(e * len(p.tri) + tsel[t], p.rest_keys)
                e, t, we = e[new], t[new], we[new]
                fe = tri[t]
                ne = p.mode * _tri_normals(P, fe)
                x = np.einsum("ij,ijk->ik", we, P[fe])
                a, b = p.edges[e, 0], p.edges[e, 1]
                sa, sb = ((P[a] - x) * ne).sum(axis=1), ((P[b] - x) * ne).sum(axis=1)
                # The end on the wrong side of the face is pushed, by its depth there.
                movers.append(np.where(sa < sb, a, b))
                amount.append(np.minimum(-np.minimum(sa, sb), self.depth))
                dirs.append(ne)
                faces.append(fe)
                wts.append(we)
            mv = np.concatenate(movers)
            if not len(mv):
                continue
            found += len(mv)
            am = np.concatenate(amount)
            # Half the depth (plus the margin) each way: the point out, the face back.
            push = (0.5 * (am + np.minimum(am, self.margin)))[:, None] * np.concatenate(dirs)
            fa = np.concatenate(faces).ravel()
            bw = np.clip(np.concatenate(wts), 0.0, 1.0)
            at = np.r_[mv, fa]
            vec = np.concatenate([push, (-push[:, None, :] * bw[:, :, None]).reshape(-1, 3)])
            acc += np.stack([np.bincount(at, vec[:, j], n) for j in range(3)], axis=1)
            weight += np.bincount(at, np.r_[np.ones(len(mv)), bw.ravel()], n)
        return acc, weight, found



def lip_flags(mesh: PolyMesh, seam_upper, seam_lower, side, reach: float, wall_reach: float,
              tau: float = 0.03) -> np.ndarray:
    """Per-face :class:`LipContact` flags of a face from its lip seam.

    Parameters
    ----------
    mesh : PolyMesh
        The face (mouth open along the seam).
    seam_upper, seam_lower : (K,) int arrays
        The inner lip seam, corner to corner (corners shared), as in
        ``rigs.face.LipSeam``.
    side : (N,) array
        Per point, 1 on the upper lip and 0 on the lower (the face rig's
        ``v`` map); faces within ``tau`` of 0.5 are on neither lip.
    reach, wall_reach : float
        Geodesic distance from the seam of the faces flagged ``LIPS`` and
        ``WALLS``.
    tau : float
        Half width of the undecided band of ``side``.

    Returns
    -------
    (F,) int64 array

    Raises
    ------
    RigError
        For seams that are not index paths of the mesh sharing their
        corners, or a ``side`` of the wrong shape.

    Example
    -------
    >>> from rigs import default_face, default_landmarks
    >>> from rigs.face import find_lip_seam
    >>> m = default_face(2000)
    >>> s = find_lip_seam(m, default_landmarks(m))
    >>> side = (m.points[:, 1] > m.points[s.upper, 1].mean()).astype(float)
    >>> f = lip_flags(m, s.upper, s.lower, side, reach=2.0, wall_reach=2.0)
    >>> bool((f & UPPER).any() and (f & LOWER).any() and (f & INNER).any())
    True
    """
    n = mesh.n_points
    up, lo = (np.asarray(s) for s in (seam_upper, seam_lower))
    for name, s in (("seam_upper", up), ("seam_lower", lo)):
        if s.ndim != 1 or len(s) < 2 or not np.issubdtype(s.dtype, np.integer) or s.min() < 0 or s.max() >= n:
            raise RigError(f"{name} must be at least two point indices of the mesh, got {s!r}")
    if up[0] != lo[0] or up[-1] != lo[-1]:
        raise RigError("seam_upper and seam_lower must start and end at the same mouth corners")
    side = np.asarray(side, dtype=np.float64)
    if side.shape != (n,):
        raise RigError(f"side must have one value per point ({n}), got shape {side.shape}")
    G = mesh.edge_graph
    far = max(reach, wall_reach)
    d, _, src = dijkstra(G, indices=np.unique(np.r_[up, lo]), min_only=True, limit=1.01 * far,
                         return_predecessors=True)
    du, dl = (np.nan_to_num(dijkstra(G, indices=s[1:-1], min_only=True, limit=3 * far), posinf=1e30)
              if len(s) > 2 else np.full(n, 1e30) for s in (up, lo))
    fi, off = mesh.face_indices, mesh.face_offsets[:-1]
    every = lambda x: np.logical_and.reduceat(x[fi], off)  # noqa: E731
    comp = mesh.components
    skin = mesh.face_components == comp[up[0]]
    # Upper and lower by the map and by which seam is nearer; at the corners,
    # where the two disagree or tie, the lips are one body and neither is tested.
    nearer = np.add.reduceat(np.clip(du - dl, -1e9, 1e9)[fi], off)
    upper = skin & every(side >= 0.5 + tau) & (nearer < 0)
    lower = skin & every(side <= 0.5 - tau) & (nearer > 0)
    # Past the corners (nearest seam point is a corner) the skin is one body too.
    beyond = np.logical_or.reduceat(np.isin(src, [up[0], up[-1]])[fi], off)
    # Inner wall: cut the skin along the seam; everything but the largest piece.
    he = np.sort(np.stack([fi, fi[mesh.corner_next]], axis=1), axis=1) @ np.array([n, 1])
    cut = np.concatenate([np.sort(np.stack([s[:-1], s[1:]], axis=1), axis=1) @ np.array([n, 1]) for s in (up, lo)])
    keys, inv = np.unique(he, return_inverse=True)
    inc = sp.csr_matrix((np.ones(len(he)), (mesh.corner_face, inv)), shape=(mesh.n_faces, len(keys)))
    inc = inc[:, np.flatnonzero(~np.isin(keys, cut))]
    _, piece = connected_components((inc @ inc.T).tocsr(), directed=False)
    outer = piece == np.bincount(piece[skin]).argmax()
    dmax = np.maximum.reduceat(d[fi], off)
    flags = np.where(upper, UPPER, 0) | np.where(lower, LOWER, 0) | np.where(skin & ~outer, INNER, 0)
    flags |= np.where((upper | lower) & (dmax <= reach) & ~beyond, LIPS, 0)
    flags |= np.where((upper | lower) & (dmax <= wall_reach), WALLS, 0)
    return flags.astype(np.int64)


@register_node
class LipContactNode(Node):
    """Graph node: posed points → points with the lips kept out of each other.

    Input ``posed`` ((N, 3), required); output ``points``. Saved as the face
    flags (in the ``arrays`` sidecar) and the settings; the mesh comes from
    the load context (``{"mesh": PolyMesh}``).

    Parameters
    ----------
    contact : LipContact

    Example
    -------
    >>> from facerig.mesh import PolyMesh
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1]],
    ...              [3, 3], [0, 1, 2, 3, 5, 4])
    >>> node = LipContactNode(LipContact(m, [LOWER | LIPS, UPPER | LIPS], depth=0.5))
    >>> node.compute(posed=m.points)["points"].shape
    (6, 3)
    """

    inputs = {"posed": Port("points")}
    outputs = {"points": Port("points")}

    def __init__(self, contact: LipContact):
        super().__init__()
        self.contact = contact

    def compute(self, posed: np.ndarray) -> dict:
        """The posed points with the lips pushed out of each other."""
        return {"points": self.contact.apply(posed)}

    def to_json(self, arrays: dict[str, np.ndarray]) -> dict:
        """The flags (an array) and the settings."""
        c = self.contact
        arrays["flags"] = c.flags
        return {"flags": {"$array": "flags"}, "depth": c.depth, "margin": c.margin,
                "proximity": c.proximity, "iterations": c.iterations, "rings": c.rings}

    @classmethod
    def from_json(cls, data: dict, arrays: Mapping[str, np.ndarray], context=None) -> LipContactNode:
        """Rebuild on the load context's mesh."""
        mesh = context_mesh(context, cls.type_name)
        with loading(cls.type_name):
            return cls(LipContact(mesh, arrays["flags"], data["depth"], data["margin"], data["proximity"],
                                  data["iterations"], data["rings"]))
