"""The facerig command, run as a user would (a subprocess)."""

import subprocess
import sys

import numpy as np
import pytest


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "facerig", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    r = run("demo", "--out", str(out), "--points", "2500")
    assert r.returncode == 0, r.stderr
    return out, r


def test_demo_writes_usd_obj_png(demo):
    out, r = demo
    from facerig.usd import check_compliance
    from pxr import Usd, UsdGeom
    assert "[5/5]" in r.stderr
    assert check_compliance(out / "expressions.usda") == []
    stage = Usd.Stage.Open(str(out / "expressions.usda"))
    mesh = UsdGeom.Mesh(stage.GetDefaultPrim().GetChild("Mesh"))
    assert len(mesh.GetPointsAttr().GetTimeSamples()) == 13
    pv = UsdGeom.PrimvarsAPI(mesh.GetPrim())
    for m in ("u", "v", "radial", "depth"):
        assert pv.GetPrimvar(f"facerig:{m}").GetInterpolation() == "vertex"
    for f in ("expressions.png", "maps.png", "map_u.png", "map_depth.png", "smile.obj", "ah.obj"):
        assert (out / f).stat().st_size > 1000


def test_pose_and_info_from_saved_rig(demo, tmp_path):
    out, _ = demo
    rig = out / "face.rig.json"
    r = run("pose", str(rig), "--expression", "smile", "--out", str(tmp_path / "smile.obj"))
    assert r.returncode == 0, r.stderr
    from facerig.io import read_mesh
    posed = read_mesh(tmp_path / "smile.obj")
    demo_smile = read_mesh(out / "smile.obj")
    assert np.allclose(posed.points, demo_smile.points, atol=1e-6)
    r = run("info", str(rig))
    assert r.returncode == 0 and "jaw_open" in r.stdout and "expressions:" in r.stdout
    assert "output untangle.points; clean-up nodes: contact, untangle" in r.stdout


def test_errors_are_one_line_without_traceback(demo, tmp_path):
    out, _ = demo
    rig = str(out / "face.rig.json")
    r = run("pose", rig, "--set", "jaw_opn=1", "--out", str(tmp_path / "x.obj"))
    assert r.returncode == 1
    assert "Traceback" not in r.stderr and "jaw_open" in r.stderr
    assert r.stderr.strip().count("\n") == 0
    r = run("pose", rig, "--expression", "yawn", "--out", str(tmp_path / "x.obj"))
    assert r.returncode == 1 and "smile" in r.stderr
    r = run("build", str(tmp_path / "missing.obj"), "--landmarks", "x.json", "--out", "r.rig.json")
    assert r.returncode == 1 and "missing.obj" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x.obj").exists()


def test_build_without_contact_or_untangle(tmp_path):
    import json
    from facerig.io import write_mesh
    from rigs import default_face, default_landmarks
    from rigs.face import load
    mesh = default_face(2000)
    write_mesh(tmp_path / "face.obj", mesh)
    (tmp_path / "lm.json").write_text(json.dumps({"landmarks": default_landmarks(mesh)}))
    r = run("build", str(tmp_path / "face.obj"), "--landmarks", str(tmp_path / "lm.json"),
            "--out", str(tmp_path / "bare.rig.json"), "--no-contact", "--no-untangle")
    assert r.returncode == 0, r.stderr
    rig = load(tmp_path / "bare.rig.json")
    assert not {"contact", "untangle"} & set(rig.graph.nodes) and rig.output == "out.points"
    assert "clean-up nodes: none" in run("info", str(tmp_path / "bare.rig.json")).stdout
