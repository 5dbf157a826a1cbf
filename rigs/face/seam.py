"""Finding a face's inner lip seam between its landmarks, and opening a shut mouth.

The seam is two edge paths on the mesh, each from the right mouth corner to
the left one: the upper through ``upper_lip_center``, the lower through
``lower_lip_center``. Where the mouth is triangulated shut (faces spanning
the slit, every corner on the seam), those faces are removed so the lips
separate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra

from facerig.errors import RigError
from facerig.mesh import PolyMesh

SEAM_LANDMARKS = ("mouth_corner_r", "mouth_corner_l", "upper_lip_center", "lower_lip_center")


@dataclass(frozen=True)
class LipSeam:
    """The inner lip seam of a mesh.

    Attributes
    ----------
    upper, lower : (K,) int arrays
        Point indices along the upper and lower seam, right corner to left corner
        (the corners are shared: ``upper[0] == lower[0]``, ``upper[-1] == lower[-1]``).
    """

    upper: np.ndarray
    lower: np.ndarray


def landmark_vertices(mesh: PolyMesh, landmarks: dict, names=SEAM_LANDMARKS,
                      tolerance: float | None = None) -> dict[str, int]:
    """The mesh point nearest each named landmark.

    Parameters
    ----------
    mesh : PolyMesh
    landmarks : dict of name → (3,) position
    names : sequence of str
        Landmarks required.
    tolerance : float, optional
        Largest allowed distance; 3 mean edge lengths by default.

    Returns
    -------
    dict of name → point index

    Raises
    ------
    RigError
        A landmark is missing, not a 3-vector, or farther than ``tolerance``
        from every mesh point.
    """
    tol = 3.0 * mesh.mean_edge_length() if tolerance is None else tolerance
    out = {}
    used = mesh.face_indices
    pts = mesh.points[np.unique(used)]
    ids = np.unique(used)
    for name in names:
        if name not in landmarks:
            raise RigError(f"landmark '{name}' is missing; needed: {', '.join(names)}")
        p = np.asarray(landmarks[name], dtype=float)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise RigError(f"landmark '{name}' must be three finite numbers, got {landmarks[name]!r}")
        d = np.linalg.norm(pts - p, axis=1)
        k = int(d.argmin())
        if d[k] > tol:
            raise RigError(f"landmark '{name}' at {p.tolist()} is {d[k]:.3g} from the mesh "
                           f"(more than {tol:.3g}); is it in the mesh's units?")
        out[name] = int(ids[k])
    seen = {}
    for name, v in out.items():
        if v in seen:
            raise RigError(f"landmarks '{seen[v]}' and '{name}' fall on the same mesh point {v}")
        seen[v] = name
    return out


def _path(G: sp.csr_matrix, a: int, b: int, what: str) -> np.ndarray:
    dist, pred = dijkstra(G, indices=a, return_predecessors=True)
    if not np.isfinite(dist[b]):
        raise RigError(f"no edge path joins the {what}: the mouth landmarks lie on different parts")
    path = [b]
    while path[-1] != a:
        path.append(int(pred[path[-1]]))
    return np.array(path[::-1], dtype=np.int64)


def find_lip_seam(mesh: PolyMesh, landmarks: dict) -> LipSeam:
    """Find the inner lip seam as two edge paths through the seam landmarks.

    Parameters
    ----------
    mesh : PolyMesh
    landmarks : dict
        Must hold the mouth corners and lip centres (on the seam).

    Returns
    -------
    LipSeam

    Examples
    --------
    >>> from rigs import default_face, default_landmarks
    >>> m = default_face(2000)
    >>> seam = find_lip_seam(m, default_landmarks(m))
    >>> bool(seam.upper[0] == seam.lower[0]), bool(seam.upper[-1] == seam.lower[-1])
    (True, True)
    """
    v = landmark_vertices(mesh, landmarks)
    G = mesh.edge_graph
    r, l, uc, lc = (v[k] for k in SEAM_LANDMARKS)
    upper = np.concatenate([_path(G, r, uc, "right corner and upper lip centre")[:-1],
                            _path(G, uc, l, "upper lip centre and left corner")])
    # The lower path must not reuse the upper's interior: block those points.
    keep = np.ones(mesh.n_points)
    keep[upper[1:-1]] = 0.0
    H = (sp.diags(keep) @ G @ sp.diags(keep)).tocsr()
    H.eliminate_zeros()
    try:
        lower = np.concatenate([_path(H, r, lc, "right corner and lower lip centre")[:-1],
                                _path(H, lc, l, "lower lip centre and left corner")])
    except RigError:
        raise RigError("the lower lip seam cannot be traced apart from the upper one; "
                       "the lips are fused along the mouth (no separate lower seam)") from None
    if len(set(upper.tolist())) != len(upper) or len(set(lower.tolist())) != len(lower):
        raise RigError("the lip seam path crosses itself; check the mouth landmarks")
    return LipSeam(upper, lower)


def open_mouth(mesh: PolyMesh, seam: LipSeam) -> tuple[PolyMesh, np.ndarray]:
    """Remove faces that span the mouth slit (every corner on the seam).

    Parameters
    ----------
    mesh : PolyMesh
    seam : LipSeam

    Returns
    -------
    mesh : PolyMesh
        The mesh with the slit faces removed (same points, so the seam's
        indices stay valid); the input itself when nothing spans the slit.
    removed : (R,) int
        Indices of the removed faces in the input.

    Examples
    --------
    >>> from rigs import default_face, default_landmarks
    >>> m = default_face(2000)
    >>> opened, removed = open_mouth(m, find_lip_seam(m, default_landmarks(m)))
    >>> opened is m, len(removed)        # the built-in face's lips are already apart
    (True, 0)
    """
    on_seam = np.zeros(mesh.n_points, dtype=bool)
    on_seam[seam.upper] = True
    on_seam[seam.lower] = True
    upper_in = np.zeros(mesh.n_points, dtype=bool)
    upper_in[seam.upper[1:-1]] = True
    lower_in = np.zeros(mesh.n_points, dtype=bool)
    lower_in[seam.lower[1:-1]] = True
    all_on = np.logical_and.reduceat(on_seam[mesh.face_indices], mesh.face_offsets[:-1])
    has_up = np.logical_or.reduceat(upper_in[mesh.face_indices], mesh.face_offsets[:-1])
    has_lo = np.logical_or.reduceat(lower_in[mesh.face_indices], mesh.face_offsets[:-1])
    # A slit face touches both lips, or sits at a corner with all its corners on the seam.
    span = all_on & (has_up | has_lo)
    # Lip faces proper always have a corner off the seam; only slit faces are all-seam.
    removed = np.flatnonzero(span)
    if len(removed) == 0:
        return mesh, removed
    return mesh.keep_faces(~span), removed


def check_mouth_open(mesh: PolyMesh, seam: LipSeam, forward: np.ndarray, width: float) -> None:
    """Refuse a "mouth" that is closed skin between the lip centres.

    Cut along the seam, a real mouth leaves nothing inside the seam loop (the
    lips end there) or a mouth bag or socket reaching back into the head. On
    a face without a mouth, or with lip landmarks off the mouth, the cut
    frees a shallow patch of skin: the loop enclosed skin.

    Parameters
    ----------
    mesh : PolyMesh
        The face, mouth already opened (:func:`open_mouth`).
    seam : LipSeam
    forward : (3,) array
        Unit direction out of the face.
    width : float
        The mouth's half width: a part inside the loop must reach this far
        behind the seam to count as a mouth bag.

    Raises
    ------
    RigError
    """
    on_seam = np.zeros(mesh.n_points, dtype=bool)
    on_seam[seam.upper] = True
    on_seam[seam.lower] = True
    e = mesh.edges[~on_seam[mesh.edges].any(axis=1)]
    n = mesh.n_points
    G = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, label = connected_components(G, directed=False)
    part = mesh.components == mesh.components[seam.upper[0]]
    labels, counts = np.unique(label[part & ~on_seam], return_counts=True)
    depth = mesh.points @ forward
    seam_depth = depth[on_seam].min()
    # Left-right position across the mouth, from its corners.
    r, l = mesh.points[seam.upper[0]], mesh.points[seam.upper[-1]]
    across = (mesh.points - 0.5 * (r + l)) @ ((l - r) / np.linalg.norm(l - r))
    for lab in labels[np.argsort(counts)[:-1]]:        # every piece but the outer skin
        piece = label == lab
        touches = np.isin(mesh.edges, np.flatnonzero(piece)).any(axis=1) & on_seam[mesh.edges].any(axis=1)
        # Pockets of lip skin at the corners (landmarks at the outer corners) are
        # not the mouth: closed skin spans its middle.
        central = (np.abs(across[piece]) < 0.3 * width).any()
        if touches.any() and central and depth[piece].min() > seam_depth - width:
            raise RigError(
                "no mouth opening between upper_lip_center and lower_lip_center: the lip seam "
                "encloses skin, not a mouth (is this a face with a mouth, and are the lip "
                "landmarks on its seam?)")


def mouth_interior(mesh: PolyMesh, seam: LipSeam) -> np.ndarray:
    """The faces inside the mouth: skin the lip seam cuts off from the outer face.

    Cut along the seam, the seam's part falls into the outer skin (its
    largest piece) and, where the lips turn inward into a mouth bag, the
    bag. Those are the faces to shade dark, as the inside of a mouth is.

    Parameters
    ----------
    mesh : PolyMesh
        The face, mouth opened (:func:`open_mouth`).
    seam : LipSeam

    Returns
    -------
    (F,) bool
        True on the faces of the seam's part that the seam separates from
        its largest piece (none for a face whose lips end at the seam).

    Examples
    --------
    >>> from rigs import default_face, default_landmarks
    >>> m = default_face(2000)
    >>> inside = mouth_interior(m, find_lip_seam(m, default_landmarks(m)))
    >>> 0 < int(inside.sum()) < m.n_faces // 4
    True
    """
    from facerig.quality import edge_faces
    part = mesh.face_components == mesh.components[seam.upper[0]]
    edges, pairs = edge_faces(mesh, part)
    n = mesh.n_points
    cut = np.concatenate([np.minimum(s[:-1], s[1:]) * n + np.maximum(s[:-1], s[1:])
                          for s in (np.asarray(seam.upper), np.asarray(seam.lower))])
    keep = ~np.isin(edges[:, 0] * n + edges[:, 1], cut)
    a, b = pairs[keep, 0], pairs[keep, 1]
    G = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(mesh.n_faces, mesh.n_faces))
    _, label = connected_components(G, directed=False)
    pieces, size = np.unique(label[part], return_counts=True)
    return part & (label != pieces[np.argmax(size)])
