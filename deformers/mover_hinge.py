"""Hinge curves of the Profile Mover: each side of the curve takes its own gradients.

The single-sided mover interpolates the net's deformation gradients over the
mesh with one Laplacian: across a curve the gradients of its two sides are
averaged, so a surface folded along the curve bows instead of creasing. For a
hinge curve (``Curvenet.add_curve(..., hinge=True)``), which follows the
mesh's edges between its points, the gradient interpolation runs on the mesh
cut open along those edges: the faces on either side get their corners'
values from their own side only, and the hinge's own samples (which sit on the
crease and belong to neither side) do not constrain it. The position solve is
unchanged, on the whole mesh, so the surface stays connected and folds along
the hinge. This is the cheap first form of the paper's two-sided (cut-cell)
mover: no face is split, so a hinge must run along mesh edges.

Example
-------
>>> import numpy as np
>>> from facerig.mesh import PolyMesh
>>> P = np.array([[x, y, 0.0] for y in range(3) for x in range(3)])
>>> m = PolyMesh(P, [4] * 4, [0, 1, 4, 3, 1, 2, 5, 4, 3, 4, 7, 6, 4, 5, 8, 7])
>>> cut, copies, _ = cut_along(m, [np.array([1, 4, 7])])
>>> cut.n_points, copies.tolist()          # cut boundary to boundary: 1, 4, 7 split
(12, [1, 4, 7])
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, shortest_path

from facerig.errors import CurvenetError
from facerig.mesh import PolyMesh


def hinge_paths(net, mesh: PolyMesh) -> list[tuple[str, np.ndarray, bool]]:
    """Each hinge curve of ``net`` as a chain of mesh vertices along edges.

    Consecutive control points (each on a mesh vertex) are joined by the
    shortest path along the mesh's edges.

    Returns
    -------
    list of (name, vertex chain, closed)

    Raises
    ------
    CurvenetError
        A hinge point not on a mesh vertex, or two that no edge path joins.
    """
    _, vids, wts = net.bindings()
    out = []
    graph = None
    for c in net.curves:
        if not c.hinge:
            continue
        verts = []
        for p in c.points:
            k = int(np.argmax(wts[p]))
            if wts[p][k] < 1.0 - 1e-9:
                raise CurvenetError(f"hinge curve '{c.name}': point {p} is not on a mesh vertex; "
                                    "a hinge follows the mesh's edges between vertices")
            verts.append(int(vids[p][k]))
        if graph is None:
            e = mesh.edges
            length = np.linalg.norm(mesh.points[e[:, 0]] - mesh.points[e[:, 1]], axis=1)
            graph = sp.csr_matrix((np.r_[length, length], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                                  shape=(mesh.n_points, mesh.n_points))
        pairs = list(zip(verts, verts[1:] + (verts[:1] if c.closed else [])))
        starts = sorted({a for a, _ in pairs})
        _, pred = shortest_path(graph, indices=starts, return_predecessors=True)
        row = {a: i for i, a in enumerate(starts)}
        chain = [verts[0]]
        for a, b in pairs:
            seg = [b]
            while seg[-1] != a:
                q = pred[row[a], seg[-1]]
                if q < 0:
                    raise CurvenetError(f"hinge curve '{c.name}': no mesh edges join vertices {a} and {b}")
                seg.append(int(q))
            chain += seg[::-1][1:]
        if c.closed:
            chain = chain[:-1]
        out.append((c.name, np.asarray(chain, dtype=np.int64), c.closed))
    return out


def cut_along(mesh: PolyMesh, chains, closed=None):
    """The mesh cut open along vertex chains that follow its edges.

    Faces touching a chain's inner vertices (all of a closed chain's, and an
    open chain's ends where they lie on the mesh boundary) are
    grouped into sides: faces sharing an edge that is not on the chain are on
    the same side. Every side but the first gets its own copies of the chain
    vertices it touches.

    Parameters
    ----------
    mesh : PolyMesh
    chains : list of (K,) int arrays
    closed : list of bool, optional
        Which chains are closed (default: none).

    Returns
    -------
    cut : PolyMesh
        Points: the mesh's, then the copies.
    copies : (C,) int array
        The original vertex of each copy.
    face_side : (F,) int array
        Each face's side index along the chains (0 if it touches none).

    Raises
    ------
    CurvenetError
        A chain whose two sides are not separated by it locally.
    """
    closed = closed if closed is not None else [False] * len(chains)
    idx = mesh.face_indices.copy()
    face_of = mesh.corner_face
    nxt = idx[mesh.corner_next]
    key = lambda a, b: np.minimum(a, b) * mesh.n_points + np.maximum(a, b)  # noqa: E731
    corner_edge = key(idx, nxt)
    face_side = np.zeros(mesh.n_faces, dtype=np.int64)
    loops = mesh.boundary_loops
    boundary = set(np.concatenate(loops).tolist()) if loops else set()
    copies: list[int] = []
    new_points = mesh.n_points
    for chain, is_closed in zip(chains, closed):
        ring_e = np.r_[chain, chain[:1]] if is_closed else chain
        cut_edges = np.unique(key(ring_e[:-1], ring_e[1:]))
        # An open chain's end on the mesh boundary is cut through too.
        inner = chain if is_closed else chain[[k for k in range(len(chain))
                                               if 0 < k < len(chain) - 1 or chain[k] in boundary]]
        if not len(inner):
            continue
        ring = np.unique(face_of[np.isin(idx, inner)])
        # Faces of the ring adjacent across an edge that is not cut.
        in_ring = np.isin(face_of, ring) & ~np.isin(corner_edge, cut_edges)
        ce, cf = corner_edge[in_ring], face_of[in_ring]
        order = np.argsort(ce, kind="stable")
        ce, cf = ce[order], cf[order]
        same = ce[1:] == ce[:-1]
        slot = {int(f): i for i, f in enumerate(ring)}
        a = np.array([slot[int(f)] for f in cf[:-1][same]], dtype=np.int64)
        b = np.array([slot[int(f)] for f in cf[1:][same]], dtype=np.int64)
        adj = sp.csr_matrix((np.ones(len(a)), (a, b)), shape=(len(ring), len(ring)))
        n_sides, label = connected_components(adj, directed=False)
        if n_sides < 2:
            raise CurvenetError("a hinge does not separate the faces on its two sides "
                                "(it must follow mesh edges)")
        face_side[ring] = label + 1
        for side in range(1, n_sides):
            faces = ring[label == side]
            corners = np.flatnonzero(np.isin(face_of, faces) & np.isin(idx, inner))
            verts = np.unique(idx[corners])
            remap = dict(zip(verts.tolist(), range(new_points, new_points + len(verts))))
            idx[corners] = [remap[int(v)] for v in idx[corners]]
            copies += verts.tolist()
            new_points += len(verts)
    copies_arr = np.asarray(copies, dtype=np.int64)
    points = np.vstack([mesh.points, mesh.points[copies_arr]]) if len(copies_arr) else mesh.points
    cut = PolyMesh(points, mesh.face_counts, idx)
    return cut, copies_arr, face_side
