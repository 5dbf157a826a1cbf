"""USD stage metadata survives a rig: metersPerUnit, upAxis and parent transforms of the
input; several meshes need --prim (and the error lists them)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, Vt

from facerig.cli import main as cli_main
from facerig.errors import MeshError
from facerig.io import read_mesh
from facerig.usd import stage_info
from rigs import default_face, default_landmarks
from rigs.face import build, load

# Y-up centimetres -> Z-up: x stays, y (up) becomes z, z (forward) becomes -y.
R = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


def write_stage(path, meshes, meters_per_unit=1.0, up="Z", parent_scale=0.01):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up == "Z" else UsdGeom.Tokens.y)
    root = UsdGeom.Xform.Define(stage, "/head")
    # The parent turns the Y-up centimetre face into Z-up metres.
    M = np.eye(4)
    M[:3, :3] = (parent_scale * R).T  # USD matrices act on row vectors
    root.AddTransformOp().Set(Gf.Matrix4d(M.tolist()))
    for name, mesh in meshes.items():
        g = UsdGeom.Mesh.Define(stage, f"/head/{name}")
        g.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(mesh.points.astype(np.float32)))
        g.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(mesh.face_counts.astype(np.int32)))
        g.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(mesh.face_indices.astype(np.int32)))
    stage.GetRootLayer().Save()


@pytest.fixture(scope="module")
def face():
    m = default_face(1500)
    # float32 as USD stores it, so the reference and the stage hold the same face.
    m = m.with_points(m.points.astype(np.float32).astype(np.float64))
    return m, default_landmarks(m)


def test_parent_transform_is_applied_and_stage_info_read(tmp_path, face):
    m, _ = face
    write_stage(tmp_path / "h.usda", {"Mesh": m})
    got = read_mesh(tmp_path / "h.usda")
    assert np.allclose(got.points, 0.01 * m.points @ R.T, atol=1e-9)
    assert stage_info(tmp_path / "h.usda") == {"meters_per_unit": 1.0, "up_axis": "Z"}


def test_build_and_pose_keep_units_up_axis_and_place(tmp_path, face, capsys):
    m, lm = face
    write_stage(tmp_path / "h.usda", {"Mesh": m})
    world = {k: (0.01 * np.asarray(v) @ R.T).tolist() for k, v in lm.items()}
    (tmp_path / "lm.json").write_text(json.dumps({"landmarks": world}))
    assert cli_main(["build", str(tmp_path / "h.usda"), "--landmarks", str(tmp_path / "lm.json"),
                     "--out", str(tmp_path / "h.rig.json")]) == 0
    rig = load(tmp_path / "h.rig.json")
    assert rig.metadata["meters_per_unit"] == 1.0 and rig.metadata["up_axis"] == "Z"
    assert cli_main(["pose", str(tmp_path / "h.rig.json"), "--expression", "smile",
                     "--out", str(tmp_path / "smile.usda")]) == 0
    out = Usd.Stage.Open(str(tmp_path / "smile.usda"))
    assert UsdGeom.GetStageMetersPerUnit(out) == 1.0 and UsdGeom.GetStageUpAxis(out) == "Z"
    posed = read_mesh(tmp_path / "smile.usda").points
    # The same rig as on the centimetre, Y-up face, scaled and turned.
    ref = build(m, lm)
    want = 0.01 * ref.pose_expression("smile") @ R.T
    d = 0.01 * np.abs(ref.pose_expression("smile") - ref.mesh.points).max()
    assert np.abs(posed - want).max() < 0.02 * d


def test_several_meshes_need_a_prim(tmp_path, face, capsys):
    m, lm = face
    write_stage(tmp_path / "two.usda", {"Face": m, "Teeth": m.with_points(m.points + 100.0)})
    with pytest.raises(MeshError, match=r"the stage has 2 meshes \(/head/Face, /head/Teeth\); choose one"):
        read_mesh(tmp_path / "two.usda")
    assert read_mesh(tmp_path / "two.usda", prim="/head/Teeth").points[:, 0].min() > 0.9
    world = {k: (0.01 * np.asarray(v) @ R.T).tolist() for k, v in lm.items()}
    (tmp_path / "lm.json").write_text(json.dumps({"landmarks": world}))
    args = ["build", str(tmp_path / "two.usda"), "--landmarks", str(tmp_path / "lm.json"),
            "--out", str(tmp_path / "t.rig.json"), "--no-contact", "--no-untangle"]
    assert cli_main(args) == 1
    err = capsys.readouterr().err
    assert "/head/Face, /head/Teeth" in err and "--prim" in err and err.count("\n") == 1
    assert cli_main(args + ["--prim", "/head/Face"]) == 0
