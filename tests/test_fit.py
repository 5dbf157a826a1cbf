"""Rig.fit: bounded least squares over the control ranges, and the ``facerig fit`` command."""

import json
import subprocess
import sys

import numpy as np
import pytest

from facerig.errors import RigError
from facerig.rig import moved_error
from rigs import default_face, default_landmarks
from rigs.face import build


@pytest.fixture(scope="module")
def face():
    mesh = default_face(2000)
    return build(mesh, default_landmarks(mesh), contact=False, untangle=False)


def test_fit_recovers_the_values_of_a_pose(face):
    truth = {"jaw_open": 0.45, "smile_l": 0.6, "frown_r": 0.3}
    target = face.pose(**truth).copy()
    r = face.fit(target, controls=["jaw_open", "smile_l", "smile_r", "frown_l", "frown_r", "pucker"])
    for k, v in truth.items():
        assert r.values[k] == pytest.approx(v, abs=0.01), k
    assert r.values["smile_r"] < 0.01 and r.values["pucker"] < 0.01
    assert r.error < 0.01 and r.residual < 1e-3 * r.start_residual
    # The rig is left posed at the fit.
    assert np.allclose(face.evaluate(), face.pose(**r.values))


def test_fit_stays_within_the_ranges(face):
    # Twice the reach of jaw_open at its maximum: the best in range is the maximum.
    rest = face.mesh.points
    target = rest + 2.0 * (face.pose(jaw_open=1.0) - rest)
    r = face.fit(target, controls=["jaw_open", "jaw_side"])
    assert r.values["jaw_open"] == 1.0
    assert -1.0 <= r.values["jaw_side"] <= 1.0 and abs(r.values["jaw_side"]) < 0.05
    assert 0.0 < r.error < 1.0


def test_fit_all_controls_beats_rest_and_counts_only_the_mask(face):
    target = face.pose(funnel=0.7, jaw_open=0.2).copy()
    r = face.fit(target)
    assert set(r.values) == set(face.controls)
    assert r.error < 0.05
    # A mask that leaves out every point the pose moves: nothing to gain, rest is best.
    still = np.linalg.norm(target - face.mesh.points, axis=1) < 1e-12
    r = face.fit(target, controls=["funnel"], mask=still)
    assert r.values["funnel"] == pytest.approx(0.0, abs=1e-6) and r.residual < 1e-9
    r = face.fit(target, controls=["funnel"], mask=np.flatnonzero(~still))
    assert r.values["funnel"] > 0.5


def test_fit_bad_input_names_the_problem(face):
    P = face.mesh.points
    with pytest.raises(RigError, match="shape"):
        face.fit(P[:-1])
    bad = P.copy()
    bad[7, 1] = np.nan
    with pytest.raises(RigError, match="point 7"):
        face.fit(bad)
    with pytest.raises(RigError, match="jaw_opn"):
        face.fit(P, controls=["jaw_opn"])
    with pytest.raises(RigError, match="mask"):
        face.fit(P, mask=np.ones(3, bool))
    with pytest.raises(RigError, match="mask index"):
        face.fit(P, mask=[0, len(P)])
    with pytest.raises(RigError, match="no point"):
        face.fit(P, mask=np.zeros(len(P), bool))


def test_moved_error_is_relative_to_the_displacement():
    rest = np.zeros((4, 3))
    target = np.array([[2.0, 0, 0], [0, 2.0, 0], [0, 0, 0], [0.01, 0, 0]])
    assert moved_error(rest, target, rest) == pytest.approx(1.0)
    assert moved_error(0.5 * target, target, rest) == pytest.approx(0.5)
    assert np.isnan(moved_error(rest, rest, rest))


def test_fit_command_writes_values(face, tmp_path):
    from facerig.io import write_mesh
    rig_path = tmp_path / "face.rig.json"
    face.save(rig_path)
    write_mesh(tmp_path / "target.obj", face.mesh, points=face.pose(jaw_open=0.5, smile_r=0.8))
    out = tmp_path / "values.json"
    r = subprocess.run([sys.executable, "-m", "facerig", "fit", str(rig_path), "--target",
                        str(tmp_path / "target.obj"), "--controls", "jaw_open,smile_l,smile_r",
                        "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    assert doc["format"] == "facerig.fit" and set(doc["values"]) == {"jaw_open", "smile_l", "smile_r"}
    assert doc["values"]["jaw_open"] == pytest.approx(0.5, abs=0.01)
    assert doc["values"]["smile_r"] == pytest.approx(0.8, abs=0.01)
    assert doc["residual"] < 0.01 * doc["start_residual"]
    # A target of another mesh is refused in one line, and nothing is written.
    write_mesh(tmp_path / "other.obj", default_face(600))
    r = subprocess.run([sys.executable, "-m", "facerig", "fit", str(rig_path), "--target",
                        str(tmp_path / "other.obj"), "--out", str(tmp_path / "no.json")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 1 and "connectivity" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "no.json").exists()
