"""Tests of facerig.quality: the crease count and the mirror error."""

import numpy as np
import pytest

from facerig.errors import RigError
from facerig.mesh import PolyMesh
from facerig.quality import dihedral_turn, edge_faces, mirror_error, mirror_partner, new_creases
from tests.conftest import grid_mesh


def _square():
    return PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [3, 3], [0, 1, 3, 0, 3, 2])


def test_edge_faces_are_the_interior_edges_of_a_grid():
    m = grid_mesh(6, 5, "quad")
    edges, pairs = edge_faces(m)
    # A 6 x 5 grid of quads has 5 * 5 + 6 * 4 interior edges.
    assert len(edges) == 5 * 5 + 6 * 4
    assert (pairs[:, 0] != pairs[:, 1]).all()
    mask = np.zeros(m.n_faces, bool)
    mask[:6] = True                                   # the first row of quads
    assert len(edge_faces(m, mask)[0]) == 5


@pytest.mark.parametrize("angle", [10.0, 45.0, 90.0, 135.0])
def test_dihedral_turn_is_the_fold_angle(angle):
    m = _square()
    # Rotate the triangle (0, 3, 2) about the diagonal 0-3 by `angle`.
    axis = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    p = np.array([0.0, 1.0, 0.0])
    foot = (p @ axis) * axis
    r = p - foot
    t = np.radians(angle)
    P = m.points.copy()
    P[2] = foot + np.cos(t) * r + np.sin(t) * np.cross(axis, r)
    assert dihedral_turn(m, P, edge_faces(m)[1])[0] == pytest.approx(angle, abs=1e-9)


def test_new_creases_counts_only_edges_flat_at_rest():
    m = grid_mesh(8, 8, "tri")
    P = m.points.copy()
    # A sharp V along x = 0.5: every edge on that line folds by 2 * 50 degrees.
    P[:, 2] = np.tan(np.radians(50)) * np.abs(P[:, 0] - 0.5)
    sharp = new_creases(m, P)
    e = edge_faces(m)[0][sharp]
    assert sharp.sum() == 8 and np.allclose(m.points[e][:, :, 0], 0.5)
    # The same fold, already there at rest, is not new.
    assert new_creases(m.with_points(P), P).sum() == 0
    # A gentle bend is no crease.
    Q = m.points.copy()
    Q[:, 2] = np.tan(np.radians(20)) * np.abs(Q[:, 0] - 0.5)
    assert new_creases(m, Q).sum() == 0
    with pytest.raises(RigError, match="flat"):
        new_creases(m, P, fold=20.0, flat=30.0)


def test_mirror_error_of_mirrored_and_unmirrored_poses():
    m = grid_mesh(10, 10, "quad")
    P = np.array(m.points) - [0.5, 0.5, 0.0]
    part = mirror_partner(P, 1e-9)
    assert (part >= 0).all() and np.allclose(P[part] * [-1, 1, 1], P, atol=1e-12)
    rng = np.random.default_rng(1)
    dl = rng.normal(size=P.shape) * (P[:, 0:1] > 0)
    dr = dl[part] * [-1.0, 1.0, 1.0]
    assert mirror_error(P, P + dl, P + dr, part) < 1e-12
    err = mirror_error(P, P + dl, P + dr + [0.01, 0.0, 0.0], part)
    assert err == pytest.approx(0.01 / np.linalg.norm(dl, axis=1).max())
    with pytest.raises(RigError, match="does not move"):
        mirror_error(P, P, P, part)
