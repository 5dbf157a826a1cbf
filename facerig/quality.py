"""Measures of a posed face's visible defects: new creases and mirror asymmetry.

A *crease* is a kink a pose puts into smooth skin: an edge whose two faces
meet at a sharp angle in the pose although they were nearly flat at rest.
Counting them (:func:`new_creases`) is how the face rig's jaw and corner
deformations are checked for kinks; an artist's sculpt of the same pose
makes next to none. :func:`mirror_error` measures how far a left control
is from mirroring its right counterpart on a mirror-symmetric face.

Example
-------
>>> import numpy as np
>>> from facerig.mesh import PolyMesh
>>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [3, 3], [0, 1, 3, 0, 3, 2])
>>> folded = m.points.copy(); folded[2] = [0.5, 0.5, 0.9]      # fold about the diagonal
>>> int(new_creases(m, folded).sum())
1
"""

from __future__ import annotations

import numpy as np

from .errors import RigError
from .mesh import PolyMesh

#: The default angles (degrees): sharper than FOLD in the pose, flatter than REST at rest.
FOLD = 60.0
REST = 30.0


def edge_faces(mesh: PolyMesh, faces: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The manifold interior edges and the two polygons on either side of each.

    Parameters
    ----------
    mesh : PolyMesh
    faces : (F,) bool array, optional
        Only edges whose two polygons are both in this set.

    Returns
    -------
    edges : (E, 2) int
        Point indices ``(low, high)`` of each edge.
    pairs : (E, 2) int
        The polygons on its two sides.

    Examples
    --------
    >>> from facerig.mesh import PolyMesh
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [3, 3], [0, 1, 3, 0, 3, 2])
    >>> edge_faces(m)[0].tolist(), edge_faces(m)[1].tolist()
    ([[0, 3]], [[0, 1]])
    """
    idx = mesh.face_indices
    a, b = idx, idx[mesh.corner_next]
    lo, hi = np.minimum(a, b).astype(np.int64), np.maximum(a, b).astype(np.int64)
    key = lo * max(mesh.n_points, 1) + hi
    order = np.argsort(key, kind="stable")
    k = key[order]
    uniq, start, count = np.unique(k, return_index=True, return_counts=True)
    two = count == 2
    first, second = order[start[two]], order[start[two] + 1]
    edges = np.stack([lo[first], hi[first]], axis=1)
    pairs = np.stack([mesh.corner_face[first], mesh.corner_face[second]], axis=1)
    if faces is not None:
        faces = np.asarray(faces, bool)
        if faces.shape != (mesh.n_faces,):
            raise RigError(f"edge_faces: the face mask has shape {faces.shape}, the mesh has {mesh.n_faces} faces")
        keep = faces[pairs].all(axis=1)
        edges, pairs = edges[keep], pairs[keep]
    return edges, pairs


def dihedral_turn(mesh: PolyMesh, points, pairs: np.ndarray) -> np.ndarray:
    """The angle (degrees) between the normals of each pair of polygons at ``points``.

    0 where the two polygons are coplanar and equally oriented, 180 where one
    is folded flat onto the other; a degenerate polygon (no area) counts 0.

    Parameters
    ----------
    mesh : PolyMesh
    points : (N, 3) array
    pairs : (E, 2) int
        Polygon pairs, e.g. from :func:`edge_faces`.

    Returns
    -------
    (E,) float

    Examples
    --------
    >>> from facerig.mesh import PolyMesh
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [3, 3], [0, 1, 3, 0, 3, 2])
    >>> float(dihedral_turn(m, m.points, edge_faces(m)[1])[0])
    0.0
    """
    P = np.asarray(points, float)
    if P.shape != (mesh.n_points, 3):
        raise RigError(f"dihedral_turn: points have shape {P.shape}, the mesh has {mesh.n_points} points")
    n = mesh.with_points(P).face_vector_areas()
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)
    c = np.einsum("ij,ij->i", n[pairs[:, 0]], n[pairs[:, 1]])
    c = np.where((norm[pairs[:, 0], 0] > 0) & (norm[pairs[:, 1], 0] > 0), c, 1.0)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def new_creases(mesh: PolyMesh, posed, faces: np.ndarray | None = None, rest=None,
                fold: float = FOLD, flat: float = REST) -> np.ndarray:
    """Edges a pose creases: faces meeting at more than ``fold`` degrees, under ``flat`` at rest.

    Parameters
    ----------
    mesh : PolyMesh
        The rest mesh (its points are the rest unless ``rest`` is given).
    posed : (N, 3) array
    faces : (F,) bool array, optional
        The polygons to look at (e.g. the skin); all by default.
    rest : (N, 3) array, optional
    fold, flat : float
        Degrees between the two face normals in the pose / at rest.

    Returns
    -------
    (E,) bool
        Over :func:`edge_faces` ``(mesh, faces)``: which edges are new creases.

    Examples
    --------
    >>> from facerig.mesh import PolyMesh
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [3, 3], [0, 1, 3, 0, 3, 2])
    >>> bent = m.points.copy(); bent[2] = [0.3, 0.7, 0.1]          # a gentle bend: no crease
    >>> int(new_creases(m, bent).sum())
    0
    """
    if not 0.0 <= flat <= fold <= 180.0:
        raise RigError(f"new_creases: need 0 <= flat ({flat}) <= fold ({fold}) <= 180 degrees")
    _, pairs = edge_faces(mesh, faces)
    before = dihedral_turn(mesh, mesh.points if rest is None else rest, pairs)
    after = dihedral_turn(mesh, posed, pairs)
    return (after > fold) & (before < flat)


def mirror_partner(points, tol: float) -> np.ndarray:
    """Each point's mirror image across ``x = 0``, as a point index (−1 where there is none).

    Parameters
    ----------
    points : (N, 3) array
    tol : float
        The farthest a mirrored point may lie from its partner.

    Returns
    -------
    (N,) int

    Examples
    --------
    >>> mirror_partner([[1.0, 0, 0], [-1.0, 0, 0], [0, 2.0, 0]], 1e-9).tolist()
    [1, 0, 2]
    """
    from scipy.spatial import cKDTree
    P = np.asarray(points, float)
    d, k = cKDTree(P).query(P * [-1.0, 1.0, 1.0])
    return np.where(d <= tol, k, -1)


def mirror_error(rest, left, right, partner: np.ndarray) -> float:
    """How far a left pose is from mirroring a right one, as a fraction of the motion.

    The largest ``|mirror(Δleft)[partner] − Δright|`` over points with a
    partner, divided by the largest displacement of the left pose.

    Parameters
    ----------
    rest, left, right : (N, 3) arrays
        Rest points and the two poses.
    partner : (N,) int
        From :func:`mirror_partner` (−1 = no partner, ignored).

    Returns
    -------
    float
        0 for an exactly mirrored pair.

    Examples
    --------
    >>> import numpy as np
    >>> rest = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    >>> mirror_error(rest, rest + [[0.1, 0, 0], [0, 0, 0]], rest + [[0, 0, 0], [-0.1, 0, 0]], np.array([1, 0]))
    0.0
    """
    rest = np.asarray(rest, float)
    dl = np.asarray(left, float) - rest
    dr = np.asarray(right, float) - rest
    ok = np.flatnonzero(np.asarray(partner) >= 0)
    scale = np.linalg.norm(dl, axis=1).max()
    if scale == 0:
        raise RigError("mirror_error: the left pose does not move the mesh")
    # Point i of the right pose is the mirror of point partner[i] of the left.
    diff = dl[partner[ok]] * [-1.0, 1.0, 1.0] - dr[ok]
    return float(np.linalg.norm(diff, axis=1).max() / scale)
