"""Units: the same face in mm, cm or m gives the same rig, scaled (κ is taken in
centimetres whatever the mesh's units); units come from the landmarks file, USD's
metersPerUnit or ``units=`` / ``--units``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from facerig.closest import SurfaceLocator
from facerig.errors import FormatError, RigError
from facerig.mesh import PolyMesh
from rigs import default_face, default_landmarks
from rigs.face import build, meters_per_unit, read_landmarks


def scaled(mesh, lm, s):
    return mesh.with_points(mesh.points * s), {k: (np.asarray(v) * s).tolist() for k, v in lm.items()}


def rel_diff(ref, rig, s, expression):
    d0 = ref.pose_expression(expression) - ref.mesh.points
    d1 = (rig.pose_expression(expression) - rig.mesh.points) / s
    return float(np.abs(d1 - d0).max() / np.abs(d0).max())


@pytest.fixture(scope="module")
def face():
    mesh = default_face(2000)
    return mesh, default_landmarks(mesh)


@pytest.fixture(scope="module")
def ref(face):
    return build(*face, units="cm")


@pytest.mark.parametrize("s, units", [(0.01, "m"), (10.0, "mm"), (0.25, 0.04)])
def test_same_face_in_other_units_gives_the_same_rig_scaled(face, ref, s, units):
    rig = build(*scaled(*face, s), units=units)
    assert rig.binding.kappa == pytest.approx(ref.binding.kappa, rel=1e-9)
    for e in ("smile", "oo", "ah", "jaw_left"):
        assert rel_diff(ref, rig, s, e) < 0.01, e
    for k in ("u", "v", "radial", "depth"):
        assert np.abs(rig.parametrization[k] - ref.parametrization[k]).max() < 0.01, k
    assert rig.metadata["meters_per_unit"] == pytest.approx(meters_per_unit(units))


def test_units_from_the_landmarks_file(face, ref, tmp_path):
    mesh, lm = scaled(*face, 0.01)
    (tmp_path / "lm.json").write_text(json.dumps({"units": "m", "landmarks": lm}))
    rig = build(mesh, tmp_path / "lm.json")
    assert rig.metadata["meters_per_unit"] == 1.0
    assert rig.binding.kappa == pytest.approx(ref.binding.kappa, rel=1e-9)
    # Without units a face is taken to be in centimetres (the paper's settings).
    assert build(*face).metadata["meters_per_unit"] == 0.01


def test_units_errors(face, tmp_path):
    mesh, lm = face
    (tmp_path / "lm.json").write_text(json.dumps({"units": "furlong", "landmarks": lm}))
    with pytest.raises(FormatError, match="lm.json: field 'units': unknown units 'furlong'"):
        read_landmarks(tmp_path / "lm.json")
    (tmp_path / "lm.json").write_text(json.dumps({"units": "cm", "landmarks": lm}))
    with pytest.raises(RigError, match="units .* contradict the landmarks file"):
        build(mesh, tmp_path / "lm.json", units="m")
    for bad in (-1.0, 0.0, "", None, True, float("nan")):
        with pytest.raises(RigError):
            meters_per_unit(bad)


def test_ict_in_metres_and_millimetres(ict_mesh, ict_landmarks):
    # Since the template binds its mid-plane samples to one side of the mid-plane, round-off
    # of the scaled coordinates no longer picks between mirror faces: measured 0.55 % at most
    # (smile in metres), the radial map the same to 1e-4.
    ref = build(ict_mesh, ict_landmarks, units="cm", contact=False, untangle=False)
    for s, units in ((0.01, "m"), (10.0, "mm")):
        rig = build(*scaled(ict_mesh, ict_landmarks, s), units=units, contact=False, untangle=False)
        for e in ("smile", "oo", "ah"):
            assert rel_diff(ref, rig, s, e) < 0.01, (units, e)
        assert np.abs(rig.parametrization["radial"] - ref.parametrization["radial"]).max() < 0.01


def test_ray_casts_do_not_depend_on_the_units(ict_mesh):
    rng = np.random.default_rng(0)
    lo, hi = ict_mesh.points.min(0), ict_mesh.points.max(0)
    O = rng.uniform(lo, hi, (4000, 3))
    O[:, 2] = hi[2] + 5
    D = np.tile([0, 0, -1.0], (len(O), 1))
    h0, p0 = SurfaceLocator(ict_mesh).cast(O, D)
    for s in (0.01, 0.1, 100.0):
        h1, p1 = SurfaceLocator(ict_mesh.with_points(ict_mesh.points * s)).cast(O * s, D)
        assert (h0 == h1).all()
        assert np.abs(p1[h0] / s - p0[h0]).max() < 1e-4


def test_a_ray_along_a_shared_edge_hits():
    # Two triangles sharing the edge x = 0: a ray in the plane x = 0 meets that edge.
    m = PolyMesh([[0, -1, 0], [0, 1, 0], [-1, 0, -0.5], [1, 0, -0.5]], [3, 3], [0, 1, 2, 1, 0, 3])
    loc = SurfaceLocator(m)
    ys = np.linspace(-0.9, 0.9, 37)
    hit, pos = loc.cast(np.stack([np.zeros_like(ys), ys, np.full_like(ys, 2.0)], 1), np.tile([0, 0, -1.0], (37, 1)))
    assert hit.all() and np.abs(pos[:, 2]).max() < 1e-9
