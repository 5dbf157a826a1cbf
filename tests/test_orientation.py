"""A face wound the other way (normals into the head) is reversed with a warning and rigs
exactly as the face wound outward."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from rigs import default_face, default_landmarks
from rigs.face import build, reverse_faces


def rigs_alike(a, b, names=("smile", "oo", "ah", "jaw_left")):
    for e in names:
        d = a.pose_expression(e) - a.mesh.points
        assert np.abs(b.pose_expression(e) - a.pose_expression(e)).max() <= 1e-9 * np.abs(d).max(), e


def test_reverse_faces_keeps_the_first_corner_and_is_an_involution():
    m = default_face(1000)
    r = reverse_faces(m)
    assert (r.face_indices[m.face_offsets[:-1]] == m.face_indices[m.face_offsets[:-1]]).all()
    assert (reverse_faces(r).face_indices == m.face_indices).all()
    # The normals flip.
    assert np.allclose(r.face_vector_areas(), -m.face_vector_areas())


def test_outward_face_gets_no_warning():
    m = default_face(1500)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        build(m, default_landmarks(m), contact=False, untangle=False)


def test_inverted_built_in_face_rigs_the_same_with_a_warning():
    m = default_face(1500)
    lm = default_landmarks(m)
    ref = build(m, lm)
    with pytest.warns(UserWarning, match="wound inward.*reversed"):
        rig = build(reverse_faces(m), lm)
    assert (rig.mesh.face_indices == ref.mesh.face_indices).all()
    rigs_alike(ref, rig)


def test_inverted_ict_keeps_its_uvs_on_their_corners(ict_mesh):
    r = reverse_faces(ict_mesh)
    pairs = lambda m: set(zip(m.face_indices.tolist(), m.surface.uv_indices.tolist()))  # noqa: E731
    assert ict_mesh.surface.has_uvs and pairs(r) == pairs(ict_mesh)
    assert not (r.surface.uv_indices == ict_mesh.surface.uv_indices).all()
    assert (reverse_faces(r).surface.uv_indices == ict_mesh.surface.uv_indices).all()
    assert r.surface.face_sets.keys() == ict_mesh.surface.face_sets.keys()


def test_inverted_ict_rigs_the_same(ict_mesh, ict_landmarks):
    ref = build(ict_mesh, ict_landmarks, contact=False, untangle=False)
    with pytest.warns(UserWarning, match="wound inward"):
        rig = build(reverse_faces(ict_mesh), ict_landmarks, contact=False, untangle=False)
    rigs_alike(ref, rig, ("smile", "oo"))
