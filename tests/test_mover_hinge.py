"""Hinge curves: a strip folds along one without bowing (the paper's Fig. 11 test)."""

import numpy as np
import pytest

from benchmarks.profile_mover import flat_strip
from deformers.mover_hinge import cut_along
from deformers.profile_mover import ProfileMover
from facerig.curvenet import Curvenet
from facerig.errors import CurvenetError

NX, NY = 80, 16                       # flat_strip's quads: x in [0, 4], y in [-0.5, 0.5]


def turn_about_hinge(P, angle=np.pi / 2, x0=2.0):
    """Points beyond x = x0 turned about the line x = x0, z = 0 (the y axis through it)."""
    P = np.array(P, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    d = P[:, 0] - x0
    P[:, 0], P[:, 2] = x0 + c * d - s * P[:, 2], s * d + c * P[:, 2]
    return P


def hinged_strip(hinge=True):
    mesh = flat_strip(NX, NY)
    net = Curvenet(mesh)
    column = [j * (NX + 1) + NX // 2 for j in range(0, NY + 1, 4)]          # x = 2, on vertices
    net.add_curve(net.add_points(vertices=column), name="hinge", hinge=hinge)
    ys = np.linspace(-0.4, 0.4, 5)
    for name, x0 in (("near", 3.0), ("far", 1.0)):
        net.add_curve(net.add_points(positions=np.c_[x0 + 0.6 * ys ** 2 - 0.05, ys, 0 * ys]), name=name)
    C = net.rest_positions.copy()
    near = np.asarray(net.curve("near").points)
    C[near] = turn_about_hinge(C[near])
    return mesh, net, C


def fold_errors(hinge, form="mover"):
    """Largest distance from the folded strip on the far side (which must stay
    flat and still) and on the near side (which must turn rigidly)."""
    mesh, net, C = hinged_strip(hinge)
    out = ProfileMover(mesh, net, reach=None, form=form).deform(C)
    x = mesh.points[:, 0]
    far, near = x < 2.0 - 1e-9, x > 2.0 + 1e-9
    return (np.abs(out[far] - mesh.points[far]).max(),
            np.abs(out[near] - turn_about_hinge(mesh.points)[near]).max())


def test_a_strip_folds_along_a_hinge_without_bowing():
    far, near = fold_errors(hinge=True)
    assert far < 1e-6 and near < 1e-6


def test_the_single_sided_form_bows_on_the_same_strip():
    far, near = fold_errors(hinge=False)
    assert far > 0.05 and near > 0.05


def test_the_residual_form_folds_along_a_hinge_up_to_its_harmonic_part():
    """Its harmonic part is interpolated uncut, so the fold is close, not exact."""
    hinged, bowed = fold_errors(True, "residual"), fold_errors(False, "residual")
    assert max(hinged) < 0.15 * min(bowed)


def test_hinges_are_saved_and_must_sit_on_vertices():
    mesh, net, _ = hinged_strip()
    back = Curvenet.from_json(net.to_json(), mesh)
    assert back.curve("hinge").hinge and not back.curve("near").hinge
    bad = Curvenet(mesh)
    bad.add_curve(bad.add_points(positions=[[2.01, -0.4, 0], [2.01, 0.4, 0]]), name="off", hinge=True)
    with pytest.raises(CurvenetError, match="hinge curve 'off'.*not on a mesh vertex"):
        ProfileMover(mesh, bad)


def test_cut_along_separates_the_two_sides():
    mesh = flat_strip(NX, NY)
    chain = np.array([j * (NX + 1) + NX // 2 for j in range(NY + 1)])
    cut, copies, side = cut_along(mesh, [chain])
    # A cut across the whole strip, boundary to boundary: two pieces.
    assert sorted(copies.tolist()) == sorted(chain.tolist())
    assert cut.n_components == 2 and len(np.unique(side)) == 3
