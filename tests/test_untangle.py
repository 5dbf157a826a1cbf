"""deformers.untangle: folds relaxed locally, rest crossings kept, nothing else touched."""

import numpy as np
import pytest

from deformers.untangle import Untangle, UntangleNode
from facerig.errors import FormatError, RigError
from facerig.graph import Graph
from facerig.mesh import PolyMesh
from tests.conftest import grid_mesh, self_intersecting_faces


def _folded(m):
    x, y = m.points[:, 0], m.points[:, 1]
    b = np.exp(-((x - 0.5) ** 2 + (y - 0.5) ** 2) / 0.02)
    return m.points + np.stack([-0.25 * b * (x > 0.5), 0 * x, 0.04 * np.sin(40 * x) * b], axis=1)


def _crossed_sheets():
    """Two rippled sheets through each other (the sculpt's own crossing)."""
    g = grid_mesh(20, 20, "quad")
    A = g.points.copy()
    A[:, 2] = 0.02 * np.sin(7 * A[:, 0] + 3 * A[:, 1])
    B = np.stack([0.513 + 0.02 * np.sin(9 * A[:, 0]), A[:, 0], A[:, 1] - 0.5], axis=1)
    n = len(A)
    return PolyMesh(np.vstack([A, B]), np.r_[g.face_counts, g.face_counts],
                    np.r_[g.face_indices, g.face_indices + n]), n


def test_fold_is_relaxed_locally():
    m = grid_mesh(30, 30, "quad")
    P = _folded(m)
    assert self_intersecting_faces(m, P).sum() > 40
    u = Untangle(m)
    assert u.crossing(P).sum() > 40
    out = u.apply(P)
    assert not self_intersecting_faces(m, out).any() and not u.crossing(out).any()
    # Only points around the fold move, and by less than the fold's own size.
    changed = (out != P).any(axis=1)
    assert 0 < changed.sum() < 0.25 * m.n_points
    assert np.linalg.norm(out - P, axis=1).max() < 0.25
    far = np.hypot(m.points[:, 0] - 0.5, m.points[:, 1] - 0.5) > 0.4
    assert not changed[far].any()


def test_rest_and_rigid_motion_come_back_exactly():
    m = grid_mesh(12, 10, "mixed")
    u = Untangle(m)
    assert np.array_equal(u.apply(m.points), m.points)
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    moved = m.points @ R.T + [3.0, -1.0, 2.0]
    assert np.array_equal(u.apply(moved), moved)


def test_crossing_at_rest_is_kept_and_carried_along():
    m, n = _crossed_sheets()
    u = Untangle(m)
    rest = self_intersecting_faces(m)
    np.testing.assert_array_equal(u.rest_faces, rest)
    assert rest.sum() > 20 and len(u.ties) > 0
    assert np.array_equal(u.apply(m.points), m.points)
    # Slide one sheet along itself near the crossing: new faces cross the other.
    x, y = m.points[:n, 0], m.points[:n, 1]
    P = m.points.copy()
    P[:n, 0] += 0.04 * np.exp(-((x - 0.5) ** 2 + (y - 0.5) ** 2) / 0.05)
    assert (self_intersecting_faces(m, P) & ~rest).any()
    out = u.apply(P)
    assert not (self_intersecting_faces(m, out) & ~rest).any()
    # The tied sheet is carried along with the slide rather than the slide undone.
    assert np.abs(out[n:] - m.points[n:]).max() > 0.005


def test_never_more_crossings_than_the_pose():
    # Whatever a round does, the result is the round with the fewest new
    # crossings: with a step that only scrambles, that is the pose itself.
    class Scrambling(Untangle):
        def _smooth(self, D, r):
            D[r] += np.random.default_rng(len(r)).normal(scale=0.2, size=(len(r), 3))

    m = grid_mesh(30, 30, "quad")
    P = _folded(m)
    u = Scrambling(m, iterations=5, patience=5)
    assert np.array_equal(u.apply(P), P)


def test_tested_faces_only():
    m = grid_mesh(30, 30, "quad")
    P = _folded(m)
    untested = np.hypot(*(np.add.reduceat(m.points[m.face_indices], m.face_offsets[:-1])[:, :2].T
                          / m.face_counts) - 0.5) < 0.3
    assert np.array_equal(Untangle(m, faces=~untested).apply(P), P)


def test_node_round_trip_and_bad_input():
    m = grid_mesh(30, 30, "quad")
    g = Graph()
    g.add(UntangleNode(Untangle(m, rings=2, iterations=5)), "u")
    arrays = {}
    data = g.to_json(arrays)
    back = Graph.from_json(data, arrays, context={"mesh": m})
    node = back.nodes["u"]
    assert (node.untangle.rings, node.untangle.iterations) == (2, 5)
    P = _folded(m)
    np.testing.assert_array_equal(node.compute(P)["points"], g.nodes["u"].compute(P)["points"])
    with pytest.raises(FormatError, match="mesh"):
        Graph.from_json(data, arrays)
    with pytest.raises(RigError, match="boolean mask"):
        Untangle(m, faces=np.ones(3, dtype=bool))
    with pytest.raises(RigError, match="rings"):
        Untangle(m, rings=0)
    with pytest.raises(RigError, match="expected"):
        Untangle(m).apply(m.points[:-1])
    P = np.array(m.points)
    P[17, 0] = np.nan
    with pytest.raises(RigError, match="point 17 has a non-finite coordinate"):
        Untangle(m).apply(P)


def _reference_apply(u, points):
    """The untangle rounds as first written: every round re-tests its triangles from
    scratch (``triangle_pairs``) and smooths with sparse products (``np.add.at`` for ties)."""
    from facerig.intersect import triangle_pairs

    def new(P, active):
        f = u.tri_face[triangle_pairs(P, u.tri, active)]
        f = f[~(u.rest_faces[f[:, 0]] & u.rest_faces[f[:, 1]])]
        out = np.zeros(u.mesh.n_faces, dtype=bool)
        out[f.ravel()] = True
        return out

    def smooth(D, r):
        total, count, t = u.graph[r] @ D, u._degree[r].copy(), u.ties
        if len(t):
            at = np.full(len(D), -1)
            at[r] = np.arange(len(r))
            t = t[(at[t[:, 0]] >= 0) | (at[t[:, 1]] >= 0)]
            gap = (u.rest[t[:, 0]] + D[t[:, 0]]) - (u.rest[t[:, 1]] + D[t[:, 1]])
            t = t[np.einsum("ij,ij->i", gap, gap) <= u._tie_length ** 2]
            for a, b in ((t[:, 0], t[:, 1]), (t[:, 1], t[:, 0])):
                k = at[a] >= 0
                np.add.at(total, at[a[k]], D[b[k]])
                np.add.at(count, at[a[k]], 1.0)
        D[r] += 0.5 * (total / np.maximum(count, 1.0)[:, None] - D[r])

    def grow(region):
        for _ in range(u.rings):
            region = region | (u.graph @ region.astype(np.float64) > 0)
        return region

    P = np.array(points, dtype=np.float64)
    active = (P != u.rest).any(axis=1)[u.tri].any(axis=1)
    bad = new(P, active) if active.any() else np.zeros(u.mesh.n_faces, dtype=bool)
    if not bad.any():
        return P
    D, region, left = P - u.rest, np.zeros(len(P), dtype=bool), np.inf
    best, best_D, since = int((bad & ~u.rest_faces).sum()), D.copy(), 0
    for _ in range(u.iterations):
        if bad.sum() < left:
            region = np.zeros(len(P), dtype=bool)
        left = bad.sum()
        region[u.mesh.face_indices[bad[u.mesh.corner_face]]] = True
        region = grow(region)
        smooth(D, np.flatnonzero(region))
        bad = new(u.rest + D, region[u.tri].any(axis=1) | bad[u.tri_face])
        score = int((bad & ~u.rest_faces).sum())
        if score < best:
            best, best_D, since = score, D.copy(), 0
        else:
            since += 1
        if not best or since >= u.patience:
            break
    return u.rest + best_D


def test_incremental_rounds_match_the_rebuilt_ones_exactly():
    # The rounds re-test only what they moved (MovingPairs) and smooth in a
    # compiled kernel; both must give the same points, to the last bit, as
    # re-testing everything with sparse products.
    from rigs import default_face, default_landmarks
    from rigs.face import build
    m = grid_mesh(30, 30, "quad")
    cases = [(Untangle(m), _folded(m)), (Untangle(m, rings=2, patience=3), _folded(m))]
    s, n = _crossed_sheets()
    x, y = s.points[:n, 0], s.points[:n, 1]
    P = s.points.copy()
    P[:n, 0] += 0.04 * np.exp(-((x - 0.5) ** 2 + (y - 0.5) ** 2) / 0.05)
    cases.append((Untangle(s), P))
    face = default_face(5000)
    rig = build(face, default_landmarks(face), contact=False, untangle=False)
    skin = rig.mesh.face_components == rig.mesh.components[rig.metadata["seam_upper"][0]]
    u = Untangle(rig.mesh, skin)
    # Poses that fold the built-in face's lips (found by random posing; the
    # lips driven into each other by a funnel and a pucker).
    for pose in ({"upper_lip_raise_r": 0.89, "jaw_side": 0.87, "lip_press": 0.36, "funnel": 0.57, "pucker": 0.32},
                 {"funnel": 1.0, "pucker": 1.0},
                 {"funnel": 1.0, "pucker": 1.0, "jaw_side": 0.5}):
        cases.append((u, rig.pose(**pose)))
    moved = 0
    for u, P in cases:
        out = u.apply(P)
        assert np.array_equal(out, _reference_apply(u, P))
        moved += not np.array_equal(out, P)
    assert moved >= 5
