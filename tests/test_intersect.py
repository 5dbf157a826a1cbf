"""facerig.intersect: triangle pairs against libigl's pair test and pymeshlab's selection."""

import igl
import numpy as np
import pytest

from facerig.errors import MeshError
from facerig.intersect import MovingPairs, first_hits, triangle_pairs
from tests.conftest import grid_mesh, self_intersecting_faces


def _soup(n=160, seed=3):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 1, (n, 1, 3))
    P = (centres + 0.15 * rng.normal(size=(n, 3, 3))).reshape(-1, 3)
    return P, np.arange(3 * n).reshape(n, 3)


def test_soup_matches_libigl_pair_test():
    P, T = _soup()
    ref = {(i, j) for i in range(len(T)) for j in range(i + 1, len(T))
           if igl.tri_tri_intersection_test_3d(*(P[T[i, k]][None] for k in range(3)),
                                               *(P[T[j, k]][None] for k in range(3)))[0]}
    got = {tuple(p) for p in triangle_pairs(P, T).tolist()}
    assert len(ref) > 50 and got == ref


def test_neighbours_and_shared_corners():
    # Sharing an edge never counts, however folded.
    P = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, 0.0]], float)
    assert len(triangle_pairs(P, np.array([[0, 1, 2], [1, 0, 3]]))) == 0
    # Sharing one corner: counts only when an edge opposite it crosses the other.
    P = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, -0.5], [0.3, 0.3, 0.5], [2, 2, 0.5]], float)
    assert triangle_pairs(P, np.array([[0, 1, 2], [0, 3, 4]])).tolist() == [[0, 1]]
    assert len(triangle_pairs(P, np.array([[0, 1, 2], [0, 4, 5]]))) == 0


def test_scale_and_translation_do_not_change_the_answer():
    P, T = _soup(seed=5)
    ref = triangle_pairs(P, T)
    for s, t in ((1e-4, 0.0), (1e4, 0.0), (1.0, 1e3)):
        np.testing.assert_array_equal(triangle_pairs(s * P + t, T), ref)


def test_active_keeps_the_pairs_that_touch_an_active_triangle():
    P, T = _soup(seed=7)
    every = triangle_pairs(P, T)
    active = np.zeros(len(T), dtype=bool)
    active[::4] = True
    keep = every[active[every[:, 0]] | active[every[:, 1]]]
    np.testing.assert_array_equal(triangle_pairs(P, T, active), keep)
    assert len(triangle_pairs(P, T, np.zeros(len(T), dtype=bool))) == 0
    with pytest.raises(ValueError, match="one flag per triangle"):
        triangle_pairs(P, T, active[:-1])


@pytest.mark.parametrize("kind", ["quad", "tri"])
def test_folded_sheet_matches_pymeshlab_faces(kind):
    # A bump pushed sideways past itself, rippled so its layers cross.
    m = grid_mesh(30, 30, kind, jitter=0.2)
    x, y = m.points[:, 0], m.points[:, 1]
    b = np.exp(-((x - 0.5) ** 2 + (y - 0.5) ** 2) / 0.02)
    P = m.points + np.stack([-0.25 * b * (x > 0.5), 0 * x, 0.04 * np.sin(40 * x) * b], axis=1)
    tri, tri_face = m.triangles
    mine = np.zeros(m.n_faces, dtype=bool)
    mine[tri_face[triangle_pairs(P, tri).ravel()]] = True
    ref = self_intersecting_faces(m, P)
    assert ref.sum() > 20
    np.testing.assert_array_equal(mine, ref)
    assert not triangle_pairs(m.points, tri).size


def test_posed_face_matches_pymeshlab_faces():
    from rigs import default_face, default_landmarks
    from rigs.face import build
    m = default_face(2000)
    rig = build(m, default_landmarks(m), contact=False, untangle=False)
    skin = rig.mesh.face_components == 0
    tri, tri_face = rig.mesh.triangles
    keep = skin[tri_face]
    for pose in ({"funnel": 1.0}, {"jaw_side": 1.0, "mouth_side": -1.0}, {"jaw_open": 1.0, "smile_l": 1.0}):
        P = rig.pose(**pose)
        mine = np.zeros(rig.mesh.n_faces, dtype=bool)
        mine[tri_face[keep][triangle_pairs(P, tri[keep]).ravel()]] = True
        np.testing.assert_array_equal(mine, self_intersecting_faces(rig.mesh, P, faces=skin))


def test_bad_input_is_refused_by_name():
    # The compiled loops do not check bounds, so this is the only guard.
    from facerig.errors import MeshError
    P, T = _soup(n=20)
    for bad in (np.nan, np.inf):
        Q = P.copy()
        Q[7, 2] = bad
        with pytest.raises(MeshError, match="triangle 2: point 7 has a non-finite coordinate"):
            triangle_pairs(Q, T)
    with pytest.raises(MeshError, match="triangle 19 refers to point 60, but there are 60 points"):
        triangle_pairs(P, T + 1)
    with pytest.raises(MeshError, match=r"triangles must be a \(T, 3\) array"):
        triangle_pairs(P, T[:, :2])
    with pytest.raises(MeshError, match=r"points must be an \(N, 3\) array"):
        triangle_pairs(P[:, :2], T)


def test_moving_pairs_equal_a_fresh_test_after_every_move():
    # A folded sheet of very unequal triangles (a fine patch beside coarse
    # ones, so several grid levels), its points moved in patches: after every
    # move the answer is triangle_pairs of the current points.
    m = grid_mesh(40, 40, "tri", jitter=0.2)
    P = m.points.copy()
    x, y = P[:, 0], P[:, 1]
    P[:, :2] = np.where((x < 0.3)[:, None], P[:, :2] * [0.3, 1.0], P[:, :2])
    b = np.exp(-((x - 0.5) ** 2 + (y - 0.5) ** 2) / 0.02)
    P += np.stack([-0.25 * b * (x > 0.5), 0 * x, 0.04 * np.sin(40 * x) * b], axis=1)
    T, _ = m.triangles
    mp = MovingPairs(P, T)
    rng = np.random.default_rng(2)
    seen = 0
    for step in range(12):
        centre = P[rng.integers(len(P))]
        idx = np.flatnonzero(np.linalg.norm(P - centre, axis=1) < rng.uniform(0.05, 0.3))
        X = P[idx] + rng.normal(scale=0.03, size=(len(idx), 3))
        P[idx] = X
        mp.move(idx, X)
        active = rng.random(len(T)) < 0.2
        active |= np.isin(T, idx).any(axis=1)
        got = mp.pairs(active)
        np.testing.assert_array_equal(got, triangle_pairs(P, T, active))
        seen += len(got)
    assert seen > 100
    assert len(mp.pairs(np.zeros(len(T), dtype=bool))) == 0


def test_moving_pairs_bad_input():
    P, T = _soup(20)
    mp = MovingPairs(P, T)
    with pytest.raises(MeshError, match="one flag per triangle"):
        mp.pairs(np.ones(3, dtype=bool))
    with pytest.raises(MeshError, match="out of range"):
        mp.move(np.array([len(P)]), np.zeros((1, 3)))
    with pytest.raises(MeshError, match="point 4 has a non-finite"):
        mp.move(np.array([4]), np.full((1, 3), np.nan))
    with pytest.raises(MeshError, match="refers to point"):
        MovingPairs(P, T + len(P))


def test_first_hits_match_libigl_rays():
    P, T = _soup(400, seed=11)
    rng = np.random.default_rng(4)
    O = rng.uniform(0, 1, (2000, 3))
    D = rng.normal(size=(2000, 3))
    tree = igl.AABB()
    tree.init(P, T)
    ti, t, uv = tree.intersect_ray_first(P, T, O, D)
    for t_max in (0.05, 0.3, 10.0):
        want = np.where((ti >= 0) & (t <= t_max), ti, -1)
        got, gt, guv = first_hits(P, T, O, D, t_max)
        k = got >= 0
        assert 50 < k.sum() and np.array_equal(got, want)
        # libigl's hits are single precision; ours double.
        np.testing.assert_allclose(gt[k], t[k], atol=1e-6)
        np.testing.assert_allclose(guv[k], uv[k], atol=1e-6)
        assert np.isnan(gt[~k]).all()
    with pytest.raises(MeshError, match="two \\(R, 3\\) arrays"):
        first_hits(P, T, O, D[:-1], 1.0)
    with pytest.raises(MeshError, match="t_max"):
        first_hits(P, T, O, D, 0.0)
    O[5, 1] = np.inf
    with pytest.raises(MeshError, match="origins: row 5"):
        first_hits(P, T, O, D, 1.0)
