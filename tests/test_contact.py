"""Lip contact (deformers.contact): sheets pressed into each other are pushed apart."""

import numpy as np
import pytest

from deformers.contact import INNER, LIPS, LOWER, UPPER, WALLS, LipContact, LipContactNode, lip_flags
from facerig.errors import FormatError, MeshError, RigError
from facerig.graph import Graph
from facerig.mesh import PolyMesh
from tests.conftest import grid_mesh, self_intersecting_faces


def _two_sheets(gap, kind="quad", lower_faces_up=True, upper_faces_up=False):
    """A grid at z = 0 and a copy at z = gap, as one mesh, each facing +z or -z.

    The copy is shifted a little sideways: a ray along a grid line would meet
    the other sheet exactly on an edge, where round-off decides hit or miss.
    """
    g = grid_mesh(12, 12, kind)
    n = g.n_points
    faces = np.split(g.face_indices, g.face_offsets[1:-1])
    lower = [f if lower_faces_up else f[::-1] for f in faces]
    upper = [f + n if upper_faces_up else f[::-1] + n for f in faces]
    mesh = PolyMesh(np.vstack([g.points, g.points + [0.031, 0.017, gap]]), np.r_[g.face_counts, g.face_counts],
                    np.concatenate(lower + upper))
    return mesh, g.n_faces, n


def _bump(P, height):
    r2 = ((P[:, 0] - 0.47) ** 2 + (P[:, 1] - 0.52) ** 2) / 0.08
    return height * np.exp(-r2)


@pytest.fixture(scope="module")
def lips():
    """Two facing sheets (the lips) 0.05 apart, and the upper pressed 0.1 into the lower."""
    mesh, nf, n = _two_sheets(0.05)
    flags = np.r_[np.full(nf, LOWER | LIPS), np.full(nf, UPPER | LIPS)]
    pressed = np.array(mesh.points)
    pressed[n:, 2] -= _bump(pressed[n:], 0.15)
    return mesh, flags, pressed, n


def test_pressed_sheets_are_separated(lips):
    mesh, flags, pressed, n = lips
    assert self_intersecting_faces(mesh, pressed).any()
    out = LipContact(mesh, flags, depth=0.3, margin=0.005).apply(pressed)
    assert not self_intersecting_faces(mesh, out).any()
    # Both sheets gave way, by about half the overlap each.
    assert out[:n, 2].min() < -0.02 and (out[n:, 2] - pressed[n:, 2]).max() > 0.02
    # Far from the bump nothing moved.
    far = np.hypot(mesh.points[:, 0] - 0.47, mesh.points[:, 1] - 0.52) > 0.45
    assert np.array_equal(out[far], pressed[far])


def test_sheets_apart_are_untouched_exactly(lips):
    mesh, flags, pressed, n = lips
    c = LipContact(mesh, flags, depth=0.3, margin=0.005)
    assert np.array_equal(c.apply(mesh.points), mesh.points)
    near = np.array(mesh.points)
    near[n:, 2] -= _bump(near[n:], 0.04)          # closer, still apart
    assert np.array_equal(c.apply(near), near)


def test_rigid_motion_moves_the_result_rigidly(lips):
    mesh, flags, pressed, n = lips
    out = LipContact(mesh, flags, depth=0.3, margin=0.005).apply(pressed)
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    t = np.array([3.0, -1.0, 0.5])
    moved = mesh.with_points(mesh.points @ R.T + t)
    out2 = LipContact(moved, flags, depth=0.3, margin=0.005).apply(pressed @ R.T + t)
    assert abs(out2 - (out @ R.T + t)).max() < 1e-9


def test_deterministic(lips):
    mesh, flags, pressed, n = lips
    a = LipContact(mesh, flags, depth=0.3, margin=0.005).apply(pressed)
    b = LipContact(mesh, flags, depth=0.3, margin=0.005).apply(pressed)
    assert np.array_equal(a, b)


def test_triangle_sheets_too():
    mesh, nf, n = _two_sheets(0.05, kind="mixed")
    flags = np.r_[np.full(nf, LOWER | LIPS), np.full(nf, UPPER | LIPS)]
    pressed = np.array(mesh.points)
    pressed[n:, 2] -= _bump(pressed[n:], 0.12)
    assert self_intersecting_faces(mesh, pressed).any()
    out = LipContact(mesh, flags, depth=0.3, margin=0.005).apply(pressed)
    assert not self_intersecting_faces(mesh, out).any()


def test_contact_at_rest_is_kept():
    # Sheets that already pass through each other at rest (a sculpt's own
    # contact) are left so: the rest pose, and a pose moving them rigidly together.
    mesh, nf, n = _two_sheets(0.05)
    P = np.array(mesh.points)
    P[n:, 2] -= _bump(P[n:], 0.1)
    mesh = mesh.with_points(P)
    flags = np.r_[np.full(nf, LOWER | LIPS), np.full(nf, UPPER | LIPS)]
    c = LipContact(mesh, flags, depth=0.3, margin=0.005)
    assert np.array_equal(c.apply(P), P)
    assert np.array_equal(c.apply(P + [0.0, 0.0, 1.0]), P + [0.0, 0.0, 1.0])


def test_walls_pushed_through_each_other_are_pushed_back():
    # One lip: an outer wall (z = 0.06, facing +z) and an inner wall (z = 0,
    # facing -z) around its flesh; the inner wall is pushed out through the outer.
    mesh, nf, n = _two_sheets(0.06, lower_faces_up=False, upper_faces_up=True)
    flags = np.r_[np.full(nf, UPPER | INNER | WALLS), np.full(nf, UPPER | WALLS)]
    c = LipContact(mesh, flags, depth=0.3, margin=0.005)
    assert np.array_equal(c.apply(mesh.points), mesh.points)
    bulged = np.array(mesh.points)
    bulged[:n, 2] += _bump(bulged[:n], 0.12)
    assert self_intersecting_faces(mesh, bulged).any()
    out = c.apply(bulged)
    assert not self_intersecting_faces(mesh, out).any()
    # Lips flags on the same walls would not test them.
    with pytest.raises(RigError, match="no two flagged patches"):
        LipContact(mesh, np.full(2 * nf, UPPER | LIPS), depth=0.3)


def test_node_round_trip(lips):
    mesh, flags, pressed, n = lips
    g = Graph()
    g.add(LipContactNode(LipContact(mesh, flags, depth=0.3, margin=0.005, proximity=0.2)), "contact")
    g.set("contact.posed", pressed)
    arrays = {}
    data = g.to_json(arrays)
    back = Graph.from_json(data, arrays, {"mesh": mesh})
    back.set("contact.posed", pressed)
    assert np.array_equal(back.get("contact.points"), g.get("contact.points"))
    with pytest.raises(FormatError, match="needs the mesh"):
        Graph.from_json(data, arrays, None)


def test_bad_input(lips):
    mesh, flags, pressed, n = lips
    with pytest.raises(RigError, match="one per face"):
        LipContact(mesh, flags[:-1], depth=0.3)
    with pytest.raises(RigError, match="one per face"):
        LipContact(mesh, flags.astype(float), depth=0.3)
    for bad in (0.0, -1.0, np.nan, "1"):
        with pytest.raises(RigError, match="depth"):
            LipContact(mesh, flags, depth=bad)
    with pytest.raises(RigError, match="margin"):
        LipContact(mesh, flags, depth=0.3, margin=-0.1)
    with pytest.raises(RigError, match="iterations"):
        LipContact(mesh, flags, depth=0.3, iterations=0)
    with pytest.raises(RigError, match="no two flagged patches"):
        LipContact(mesh, np.zeros(mesh.n_faces, int), depth=0.3)
    c = LipContact(mesh, flags, depth=0.3)
    with pytest.raises(MeshError, match="shape"):
        c.apply(pressed[:-1])
    P = pressed.copy()
    P[5, 1] = np.nan
    with pytest.raises(MeshError, match="point 5"):
        c.apply(P)


def test_lip_flags_bad_seams():
    m = grid_mesh(6, 6)
    side = np.zeros(m.n_points)
    with pytest.raises(RigError, match="same mouth corners"):
        lip_flags(m, [0, 1, 2], [3, 4, 5], side, 1.0, 1.0)
    with pytest.raises(RigError, match="point indices"):
        lip_flags(m, [0, 999], [0, 999], side, 1.0, 1.0)
    with pytest.raises(RigError, match="one value per point"):
        lip_flags(m, [0, 1, 2], [0, 8, 2], side[:-1], 1.0, 1.0)


def test_face_rig_contact_separates_lips_driven_into_each_other():
    # On the built-in face, sealing the lips (mouth_close) a little with the jaw
    # closed drives lip skin into lip skin (about 60 faces cross); the contact
    # node removes it.
    from rigs import default_face, default_landmarks
    from rigs.face import build
    mesh = default_face(3000)
    rig = build(mesh, default_landmarks(mesh))
    m = rig.mesh
    skin = m.face_components == m.components[rig.metadata["seam_upper"][0]]
    rig.pose(mouth_close=0.2)
    before = self_intersecting_faces(m, rig.graph.get("out.points"), faces=skin).sum()
    after = self_intersecting_faces(m, rig.graph.get("contact.points"), faces=skin).sum()
    assert before > 20 and after < 0.5 * before
    assert ("contact.points", "untangle.posed") in rig.graph.connections and rig.output == "untangle.points"


class _LibiglContact(LipContact):
    """The contact node as first written: a libigl AABB tree per patch and pass."""

    def _cast(self, p, P, N, tri, idx):
        import igl
        tree = igl.AABB()
        tree.init(P, tri)
        O = np.ascontiguousarray(P[p.q[idx]])
        D = np.ascontiguousarray(-p.mode * N[self._qi[p.q[idx]]])
        ti, t, uv = tree.intersect_ray_first(P, tri, O, D)
        k = np.flatnonzero(ti >= 0)
        f = tri[ti[k]]
        nf = np.cross(P[f[:, 1]] - P[f[:, 0]], P[f[:, 2]] - P[f[:, 0]])
        nf /= np.linalg.norm(nf, axis=1, keepdims=True)
        cos = (D[k] * nf).sum(axis=1)
        ok = (p.mode * cos > 0) & (t[k] <= self.depth)
        k, f, nf, cos, uv = k[ok], f[ok], nf[ok], cos[ok], uv[k[ok]]
        return idx[k], t[k] * np.abs(cos), p.mode * nf, f, np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], 1)

    def _cross(self, p, P, tri, eidx, eps=1e-6):
        import igl
        tree = igl.AABB()
        tree.init(P, tri)
        a, b = p.edges[eidx, 0], p.edges[eidx, 1]
        d = P[b] - P[a]
        ti, t, uv = tree.intersect_ray_first(P, tri, np.ascontiguousarray(P[a] + eps * d),
                                             np.ascontiguousarray((1 - 2 * eps) * d))
        k = np.flatnonzero((ti >= 0) & (t <= 1.0))
        return eidx[k], ti[k], np.stack([1 - uv[k, 0] - uv[k, 1], uv[k, 0], uv[k, 1]], axis=1)


def test_compiled_rays_match_libigl_trees(lips):
    # facerig.intersect.first_hits replaced libigl's AABB trees (rebuilt per
    # patch and pass): the same points move, and they agree to round-off
    # (libigl intersects in single precision).
    from rigs import default_face, default_landmarks
    from rigs.face import build
    mesh, flags, pressed, n = lips
    cases = [(LipContact(mesh, flags, depth=0.3, margin=0.005), pressed, 1.0)]
    walls, nf, n = _two_sheets(0.06, lower_faces_up=False, upper_faces_up=True)
    bulged = np.array(walls.points)
    bulged[:n, 2] += _bump(bulged[:n], 0.12)
    cases.append((LipContact(walls, np.r_[np.full(nf, UPPER | INNER | WALLS), np.full(nf, UPPER | WALLS)],
                             depth=0.3, margin=0.005), bulged, 1.0))
    face = default_face(3000)
    rig = build(face, default_landmarks(face), untangle=False)
    c = rig.graph.nodes["contact"].contact
    for pose in ({"mouth_close": 0.2}, {"mouth_close": 0.15, "jaw_side": 0.5}, {"mouth_close": 0.2, "smile_l": 0.6}):
        rig.pose(**pose)
        cases.append((c, rig.graph.get("out.points"), rig.frame.half_width))
    moved = 0
    for c, P, scale in cases:
        ref = _LibiglContact(c.mesh, c.flags, c.depth, c.margin, c.proximity, c.iterations, c.rings)
        out, want = c.apply(P), ref.apply(P)
        moved += not np.array_equal(out, P)
        assert np.array_equal(out != P, want != P)
        assert np.abs(out - want).max() < 1e-6 * scale
    assert moved >= 3
