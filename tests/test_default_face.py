"""Tests of the built-in default face: topology, symmetry, lips, mouth bag, landmarks."""

import time

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from facerig import PolyMesh
from rigs import default_face, default_landmarks


@pytest.fixture(scope="module")
def face() -> PolyMesh:
    return default_face()


@pytest.fixture(scope="module")
def landmarks(face):
    return default_landmarks(face)


def _face_lists(m: PolyMesh) -> list[np.ndarray]:
    off = m.face_offsets
    return [m.face_indices[off[i]:off[i + 1]] for i in range(m.n_faces)]


def _half_edges(m: PolyMesh) -> np.ndarray:
    """(C, 2) the directed edge leaving each face corner."""
    return np.stack([m.face_indices, m.face_indices[m.corner_next]], axis=1)


def _edge_faces(m: PolyMesh):
    """Undirected edge keys of every half-edge and the face it belongs to."""
    he = _half_edges(m)
    n = m.n_points
    key = np.minimum(he[:, 0], he[:, 1]) * n + np.maximum(he[:, 0], he[:, 1])
    return key, m.corner_face


def _vertex_id(m: PolyMesh, p) -> int:
    d = np.linalg.norm(m.points - np.asarray(p), axis=1)
    i = int(np.argmin(d))
    assert d[i] == 0.0, f"{p} is not a vertex of the mesh"
    return i


def _seam_paths(m: PolyMesh, lm):
    """Shortest edge paths corner -> lip centre -> other corner, for each lip."""
    e = m.edges
    w = np.linalg.norm(m.points[e[:, 0]] - m.points[e[:, 1]], axis=1)
    g = sp.coo_matrix((w, (e[:, 0], e[:, 1])), shape=(m.n_points,) * 2).tocsr()

    def path(a, b):
        _, pred = dijkstra(g, directed=False, indices=a, return_predecessors=True)
        out = [b]
        while out[-1] != a:
            out.append(int(pred[out[-1]]))
        return out[::-1]

    cl, cr = _vertex_id(m, lm["mouth_corner_l"]), _vertex_id(m, lm["mouth_corner_r"])
    up, lo = _vertex_id(m, lm["upper_lip_center"]), _vertex_id(m, lm["lower_lip_center"])
    upper = path(cl, up) + path(up, cr)[1:]
    lower = path(cl, lo) + path(lo, cr)[1:]
    return np.array(upper), np.array(lower)


@pytest.mark.parametrize("target", [1000, 5000, 50000])
def test_point_count_near_target(target):
    m = default_face(target)
    assert abs(m.n_points - target) <= 0.1 * target


def test_large_mesh_is_fast_and_sized():
    t0 = time.perf_counter()
    m = default_face(400_000)
    assert time.perf_counter() - t0 < 10.0
    assert abs(m.n_points - 400_000) <= 0.1 * 400_000
    assert (m.face_counts == 4).mean() >= 0.9


def test_too_small_target_is_refused():
    with pytest.raises(ValueError, match="at least"):
        default_face(10)


def test_only_boundary_is_the_neck(face, landmarks):
    loops = face.boundary_loops
    assert len(loops) == 1
    neck = face.points[loops[0]]
    mouth_y = min(landmarks["mouth_corner_l"][1], landmarks["lower_lip_bottom"][1])
    assert neck[:, 1].max() < mouth_y - 5.0
    assert np.isclose(neck[:, 1].max(), face.points[:, 1].min())
    assert face.n_components == 3          # the head, and two rows of teeth


def test_two_manifold_and_consistently_oriented(face):
    he = _half_edges(face)
    n = face.n_points
    directed = he[:, 0] * n + he[:, 1]
    assert len(np.unique(directed)) == len(directed), "a half-edge is used twice"
    key, _ = _edge_faces(face)
    _, uses = np.unique(key, return_counts=True)
    assert uses.max() <= 2
    # A single-use edge is a boundary edge; those must be exactly the neck loop.
    loop = face.boundary_loops[0]
    assert (uses == 1).sum() == len(loop)
    # Every interior edge appears once in each direction.
    reverse = he[:, 1] * n + he[:, 0]
    interior = np.isin(key, np.unique(key)[uses == 2])
    assert np.isin(reverse[interior], directed).all()


def test_skin_faces_outward(face, landmarks):
    m = face
    a = m.face_vector_areas()
    cen = np.add.reduceat(m.points[m.face_indices], m.face_offsets[:-1], axis=0) / m.face_counts[:, None]
    # The crown faces up, the nose tip forward, the back of the head backward.
    nrm = m.vertex_normals()
    top = int(np.argmax(m.points[:, 1]))
    assert nrm[top, 1] > 0.99
    assert nrm[_vertex_id(m, landmarks["nose_tip"]), 2] > 0.5
    back = int(np.argmin(m.points[:, 2]))
    assert nrm[back, 2] < -0.9
    # Away from the mouth, faces look away from the head's central axis.
    far = np.linalg.norm(cen - np.array([0.0, -3.4, 10.0]), axis=1) > 3.0
    radial = cen[:, [0, 2]] - np.array([0.0, -0.5])
    assert (np.einsum("ij,ij->i", a[far][:, [0, 2]], radial[far]) > 0).mean() > 0.97


def test_quad_dominant_and_no_degenerate_faces(face):
    assert (face.face_counts == 4).mean() >= 0.9
    assert set(np.unique(face.face_counts)) <= {3, 4}
    area = np.linalg.norm(face.face_vector_areas(), axis=1)
    assert area.min() > 1e-6 * area.mean()


def test_mirror_symmetric_exactly(face):
    p = face.points
    q = p * np.array([-1.0, 1.0, 1.0])
    d, mirror = cKDTree(p).query(q)
    assert d.max() <= 1e-12
    assert len(np.unique(mirror)) == len(p)
    # Connectivity: the mirror of each face, reversed, is a face.
    def canon(f):
        r = int(np.argmin(f))
        return tuple(np.roll(f, -r))
    faces = {canon(f) for f in _face_lists(face)}
    assert all(canon(mirror[f][::-1]) in faces for f in _face_lists(face))


def test_deterministic():
    a, b = default_face(3000), default_face(3000)
    assert np.array_equal(a.points, b.points)
    assert np.array_equal(a.face_counts, b.face_counts)
    assert np.array_equal(a.face_indices, b.face_indices)


def test_no_self_intersections(face):
    pymeshlab = pytest.importorskip("pymeshlab")
    tri, _ = face.triangles
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=face.points, face_matrix=tri))
    ms.compute_selection_by_self_intersections_per_face()
    assert ms.current_mesh().selected_face_number() == 0


def test_landmarks_are_vertices_in_place(face, landmarks):
    names = {"mouth_corner_l", "mouth_corner_r", "upper_lip_center", "lower_lip_center",
             "upper_lip_top", "lower_lip_bottom", "chin", "nose_tip"}
    assert set(landmarks) == names
    for p in landmarks.values():
        _vertex_id(face, p)
    lm = {k: np.array(v) for k, v in landmarks.items()}
    assert np.array_equal(lm["mouth_corner_l"], lm["mouth_corner_r"] * [-1, 1, 1])
    assert 2.0 < lm["mouth_corner_l"][0] < 2.8
    for k in names - {"mouth_corner_l", "mouth_corner_r"}:
        assert lm[k][0] == 0.0, k
    assert lm["upper_lip_top"][1] > lm["upper_lip_center"][1] > lm["lower_lip_center"][1] > lm["lower_lip_bottom"][1]
    assert 0.0 < lm["upper_lip_center"][1] - lm["lower_lip_center"][1] <= 0.1
    assert lm["chin"][1] < lm["lower_lip_bottom"][1] - 1.0
    # The nose tip is the frontmost point of the whole mesh, above the mouth.
    assert lm["nose_tip"][2] == face.points[:, 2].max()
    assert lm["nose_tip"][1] > lm["upper_lip_top"][1] + 1.0
    # Lips stand in front of the seam; mouth corners sit back; ICT-like scale.
    assert lm["upper_lip_top"][2] > lm["upper_lip_center"][2]
    assert lm["lower_lip_bottom"][2] > lm["lower_lip_center"][2]
    assert lm["mouth_corner_l"][2] < lm["upper_lip_center"][2] - 0.5
    assert 9.0 < lm["upper_lip_center"][2] < 11.5


def test_landmarks_do_not_depend_on_resolution(landmarks):
    fine = default_landmarks(default_face(30000))
    for k in ("mouth_corner_l", "mouth_corner_r", "upper_lip_center", "lower_lip_center"):
        assert np.allclose(fine[k], landmarks[k], atol=1e-9), k
    for k in ("upper_lip_top", "lower_lip_bottom", "chin", "nose_tip"):
        assert np.linalg.norm(np.subtract(fine[k], landmarks[k])) < 0.4, k
    assert default_landmarks() == landmarks


def test_lips_are_separate_sheets(face, landmarks):
    upper, lower = _seam_paths(face, landmarks)
    # Each lip's inner edge runs corner to corner along mesh edges.
    edges = {tuple(e) for e in face.edges.tolist()}
    for path in (upper, lower):
        assert len(path) >= 5
        assert all(tuple(sorted(e)) in edges for e in zip(path[:-1].tolist(), path[1:].tolist()))
    ui, li = set(upper[1:-1].tolist()), set(lower[1:-1].tolist())
    assert not ui & li, "the lips share a seam vertex between the corners"
    # No face and no edge bridges the slit.
    for f in _face_lists(face):
        s = set(f.tolist())
        assert not (s & ui and s & li)
    assert not any((a in ui and b in li) or (a in li and b in ui) for a, b in edges)


def test_mouth_bag_is_a_closed_sack_behind_the_lips(face, landmarks):
    upper, lower = _seam_paths(face, landmarks)
    n = face.n_points
    seam = np.concatenate([upper, lower[::-1]])
    seam_keys = set((np.minimum(seam[:-1], seam[1:]) * n + np.maximum(seam[:-1], seam[1:])).tolist())
    # Cut the face graph along the seam: it must fall into the skin and the bag.
    key, fid = _edge_faces(face)
    order = np.argsort(key, kind="stable")
    k, f = key[order], fid[order]
    pair = np.flatnonzero(k[1:] == k[:-1])
    keep = ~np.isin(k[pair], list(seam_keys))
    a, b = f[pair][keep], f[pair + 1][keep]
    adj = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(face.n_faces,) * 2)
    ncomp, label = connected_components(adj, directed=False)
    neck_face = face.corner_face[np.flatnonzero(np.isin(face.face_indices, face.boundary_loops[0]))[0]]
    head = face.face_components == face.face_components[neck_face]
    assert len(np.unique(label[head])) == 2
    bag_faces = np.flatnonzero(head & (label != label[neck_face]))
    off = face.face_offsets
    bag_pts = np.unique(np.concatenate([face.face_indices[off[i]:off[i + 1]] for i in bag_faces]))
    depth = face.points[bag_pts, 2].min()
    lips_z = min(landmarks["upper_lip_center"][2], landmarks["lower_lip_center"][2])
    assert depth <= lips_z - 4.0
    # The bag stays inside the head: between the cheeks, above the neck opening.
    bag = face.points[bag_pts]
    assert np.abs(bag[:, 0]).max() < 4.0
    assert bag[:, 1].min() > face.points[:, 1].min() + 5.0


def test_teeth_are_closed_rows_inside_the_bag(face, landmarks):
    # Two closed, outward-facing rows, the upper above the seam and the lower
    # below, inside the mouth bag (rays from them up and down meet the bag
    # before anything else, and nothing intersects: test_no_self_intersections).
    from facerig.closest import SurfaceLocator
    comps = face.components
    head = comps[face.boundary_loops[0][0]]
    rows = [c for c in range(face.n_components) if c != head]
    assert len(rows) == 2
    seam_y = landmarks["mouth_corner_l"][1]
    a = face.face_vector_areas()
    cen = np.add.reduceat(face.points[face.face_indices], face.face_offsets[:-1]) / face.face_counts[:, None]
    heights = []
    for c in rows:
        f = face.face_components == c
        assert np.einsum("ij,ij->i", a[f], cen[f]).sum() > 0          # outward
        heights.append(face.points[comps == c, 1].mean())
    upper, lower = (rows[0], rows[1]) if heights[0] > heights[1] else (rows[1], rows[0])
    assert face.points[comps == upper, 1].min() > seam_y > face.points[comps == lower, 1].max()
    loc = SurfaceLocator(face, face.face_components == head)
    for c, d in ((upper, [0.0, 1.0, 0.0]), (lower, [0.0, -1.0, 0.0])):
        P = face.points[comps == c]
        hit, _ = loc.cast(P, np.tile(d, (len(P), 1)))
        assert hit.all()
        # The lips' front is far in front of them: they are inside the mouth.
        assert P[:, 2].max() < min(landmarks["upper_lip_center"][2], landmarks["lower_lip_center"][2]) - 0.5
