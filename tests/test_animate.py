"""Animation in (ARKit / Live Link Face CSV, keyed JSON), `facerig animate`, multi-expression
`facerig pose`, and a face rig's surface data through rig files into posed exports."""

import json

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from facerig import cli
from facerig.animation import Keys, ProgressBar, Take, bake, read_arkit_csv, read_keys
from facerig.errors import FormatError, RigError
from facerig.io import read_mesh, write_mesh
from facerig.remap import RemapSpline
from facerig.usd import check_compliance
from rigs.face.arkit import ARKIT, canonical_name
from tests.conftest import asset

#: Live Link Face's 52 blendshape columns, in its order, then its head and eye rotations.
LIVE_LINK = (
    "EyeBlinkLeft EyeLookDownLeft EyeLookInLeft EyeLookOutLeft EyeLookUpLeft EyeSquintLeft EyeWideLeft "
    "EyeBlinkRight EyeLookDownRight EyeLookInRight EyeLookOutRight EyeLookUpRight EyeSquintRight EyeWideRight "
    "JawForward JawRight JawLeft JawOpen MouthClose MouthFunnel MouthPucker MouthRight MouthLeft "
    "MouthSmileLeft MouthSmileRight MouthFrownLeft MouthFrownRight MouthDimpleLeft MouthDimpleRight "
    "MouthStretchLeft MouthStretchRight MouthRollLower MouthRollUpper MouthShrugLower MouthShrugUpper "
    "MouthPressLeft MouthPressRight MouthLowerDownLeft MouthLowerDownRight MouthUpperUpLeft MouthUpperUpRight "
    "BrowDownLeft BrowDownRight BrowInnerUp BrowOuterUpLeft BrowOuterUpRight CheekPuff CheekSquintLeft "
    "CheekSquintRight NoseSneerLeft NoseSneerRight TongueOut HeadYaw HeadPitch HeadRoll LeftEyeYaw "
    "LeftEyePitch LeftEyeRoll RightEyeYaw RightEyePitch RightEyeRoll").split()


def face_rig_shape(header):
    name = canonical_name(header)
    return name if name in ARKIT else None


def write_take(path, seconds=10.0, rate=30, curves=None, start="09:59:58:12", names=LIVE_LINK):
    """A Live Link Face CSV: ``curves`` maps a column to a function of time (others 0)."""
    h, m, s, f = (int(x) for x in start.split(":"))
    t0 = h * 3600 + m * 60 + s
    rows = ["Timecode,BlendShapeCount," + ",".join(names)]
    for k in range(int(round(seconds * rate)) + 1):
        frame = f + k
        sec = t0 + frame // rate
        tc = f"{sec // 3600 % 24:02d}:{sec // 60 % 60:02d}:{sec % 60:02d}:{frame % rate:02d}.000"
        vals = [float(curves[n](k / rate)) if curves and n in curves else 0.0 for n in names]
        rows.append(f"{tc},{len(names)}," + ",".join(f"{v:.6f}" for v in vals))
    path.write_text("\n".join(rows) + "\n")
    return path


def pulse(centre, half=1.5):
    return lambda t: max(0.0, 1.0 - abs(t - centre) / half)


# -- the ARKit reader -----------------------------------------------------------


def test_take_timing_rate_and_columns(tmp_path):
    p = write_take(tmp_path / "t.csv", seconds=3, rate=60, curves={"JawOpen": lambda t: t / 3})
    take = read_arkit_csv(p, rename=face_rig_shape)
    assert take.rate == 60 and take.duration == pytest.approx(3.0)
    assert np.allclose(take.times, np.arange(181) / 60)
    assert np.allclose(take.weights["jawOpen"], np.arange(181) / 180, atol=1e-6)
    # Eyes, brows, head and any shape the face rig's ARKit table lacks are listed.
    assert "EyeBlinkLeft" in take.ignored and "HeadYaw" in take.ignored and "BrowInnerUp" in take.ignored
    assert set(take.ignored) == {h for h in LIVE_LINK if face_rig_shape(h) is None}
    assert "JawOpen" not in take.ignored and len(take.weights) == len(ARKIT)
    # Resampled to 24 fps: linear in time, so the ramp stays a ramp.
    frames = take.sample(24)
    assert len(frames) == 73
    assert np.allclose([f["jawOpen"] for f in frames], np.arange(73) / 72, atol=1e-6)


def test_take_rate_from_timecodes_at_30(tmp_path):
    take = read_arkit_csv(write_take(tmp_path / "t.csv", seconds=2, rate=30))
    assert take.rate == 30 and take.duration == pytest.approx(2.0)


def test_take_accepts_arkit_names(tmp_path):
    names = ["jawOpen", "mouthSmile_L", "eyeBlink_L"]
    p = write_take(tmp_path / "t.csv", seconds=1, rate=30, names=names, curves={"mouthSmile_L": lambda t: 0.5})
    take = read_arkit_csv(p, rename=face_rig_shape)
    assert set(take.weights) == {"jawOpen", "mouthSmile_L"} and take.ignored == ("eyeBlink_L",)
    assert np.allclose(take.weights["mouthSmile_L"], 0.5)


def test_take_across_midnight(tmp_path):
    take = read_arkit_csv(write_take(tmp_path / "t.csv", seconds=2, rate=30, start="23:59:59:00"))
    assert take.duration == pytest.approx(2.0) and np.all(np.diff(take.times) > 0)


def _corrupt(path, line, column, value):
    rows = path.read_text().splitlines()
    fields = rows[line - 1].split(",")
    fields[column - 1] = value
    rows[line - 1] = ",".join(fields)
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize("line, column, value, message", [
    (5, 1, "00:00:61:00", r"line 5, column 1 \(Timecode\): '00:00:61:00' is not a timecode"),
    (7, 2, "12", r"line 7, column 2 \(BlendShapeCount\)"),
    (4, 20, "abc", r"line 4, column 20 \(JawOpen\): 'abc' is not a weight in \[0, 1\]"),
    (9, 26, "1.5", r"line 9, column 26 \(MouthSmileLeft\): '1.5'"),
    (6, 1, "09:59:58:13.000", r"line 6, column 1 \(Timecode\): '09:59:58:13.000' does not come after"),
])
def test_take_errors_name_line_and_column(tmp_path, line, column, value, message):
    p = _corrupt(write_take(tmp_path / "t.csv", seconds=1), line, column, value)
    with pytest.raises(FormatError, match=message):
        read_arkit_csv(p, rename=face_rig_shape)


def test_take_errors_for_rows_and_headers(tmp_path):
    p = write_take(tmp_path / "t.csv", seconds=1)
    rows = p.read_text().splitlines()
    (tmp_path / "short.csv").write_text("\n".join(rows[:3] + [rows[3].rsplit(",", 2)[0]] + rows[4:]))
    with pytest.raises(FormatError, match=r"short\.csv, line 4: 61 fields, but the header has 63"):
        read_arkit_csv(tmp_path / "short.csv")
    (tmp_path / "h.csv").write_text("Time,JawOpen\n00:00:00:00,0\n")
    with pytest.raises(FormatError, match=r"line 1, column 1: expected the header 'Timecode'"):
        read_arkit_csv(tmp_path / "h.csv")
    (tmp_path / "twice.csv").write_text("Timecode,JawOpen,jawOpen\n00:00:00:00,0,0\n")
    with pytest.raises(FormatError, match="column 3: 'jawOpen' names the same shape as 'JawOpen'"):
        read_arkit_csv(tmp_path / "twice.csv", rename=face_rig_shape)
    (tmp_path / "empty.csv").write_text("Timecode,BlendShapeCount,JawOpen\n")
    with pytest.raises(FormatError, match="no frames"):
        read_arkit_csv(tmp_path / "empty.csv")
    ignored = _corrupt(write_take(tmp_path / "i.csv", seconds=1), 4, 2 + LIVE_LINK.index("HeadYaw") + 1, "-0.3")
    # An ignored column (head rotation) is not held to weights' range.
    assert read_arkit_csv(ignored, rename=face_rig_shape).duration == pytest.approx(1.0)


# -- the keys reader ------------------------------------------------------------


def test_take_from_a_device_or_folder_is_refused():
    for path in ("/dev/zero", "/tmp"):
        with pytest.raises(FormatError, match=f"{path}: not a regular file"):
            read_arkit_csv(path)


def test_keys_interpolate_with_remap_bases(tmp_path):
    doc = {"fps": 24, "controls": {"jaw_open": [[1, 0], [13, 1, "smooth"], [25, 0.5]],
                                   "smile_l": [[5, 0.2]]}}
    (tmp_path / "k.json").write_text(json.dumps(doc))
    keys = read_keys(tmp_path / "k.json")
    assert keys.first == 1 and keys.last == 25
    frames = keys.sample()
    assert len(frames) == 25
    jaw = np.array([f["jaw_open"] for f in frames])
    # Linear from frame 1 to 13, smoothstep from 13 to 25, as RemapSpline evaluates them.
    assert np.allclose(jaw[:13], np.arange(13) / 12)
    t = np.arange(13) / 12
    assert np.allclose(jaw[12:], 1 - 0.5 * (3 * t ** 2 - 2 * t ** 3))
    assert all(f["smile_l"] == 0.2 for f in frames)
    # At 48 fps, twice the frames over the same seconds.
    assert len(keys.sample(48)) == 49 and keys.sample(48)[1]["jaw_open"] == pytest.approx(1 / 24)


def test_keys_default_basis_and_clipping():
    keys = Keys(24.0, {"jaw_open": RemapSpline([(0, 0, "catmull_rom"), (1, 1, "catmull_rom"), (2, 0, "linear")])})
    assert max(f["jaw_open"] for f in keys.sample(240, ranges={"jaw_open": (0.0, 0.9)})) == 0.9


@pytest.mark.parametrize("doc, message", [
    ({"controls": {"jaw_open": [[0, 1]]}}, "field fps must be a positive number"),
    ({"fps": 24, "controls": {}}, "'controls' must be a non-empty object"),
    ({"fps": 24, "controls": {"jaw_open": [[0, 1, "bumpy"]]}}, r"controls\.jaw_open\[0\]: unknown basis 'bumpy'"),
    ({"fps": 24, "controls": {"jaw_open": [[0, 1], [3]]}}, r"controls\.jaw_open\[1\]: a key is \[frame, value\]"),
    ({"fps": 24, "controls": {"jaw_open": [[0, "x"]]}}, r"controls\.jaw_open\[0\]: value must be a finite number"),
    ({"fps": 24, "basis": "curly", "controls": {"jaw_open": [[0, 1]]}}, "field basis: unknown basis 'curly'"),
])
def test_keys_errors_name_the_field(tmp_path, doc, message):
    (tmp_path / "k.json").write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=message):
        read_keys(tmp_path / "k.json")


def test_keys_check_against_rig_controls():
    from rigs.face import CONTROLS
    controls = {c.name: c for c in CONTROLS}
    Keys(24.0, {"jaw_open": RemapSpline([(0, 0.5, "linear")])}).check(controls)
    with pytest.raises(RigError, match="unknown control 'jaw_opn'"):
        Keys(24.0, {"jaw_opn": RemapSpline([(0, 0.5, "linear")])}).check(controls)
    with pytest.raises(RigError, match=r"jaw_open key at frame 3: value 2 outside \[0, 1\]"):
        Keys(24.0, {"jaw_open": RemapSpline([(3, 2.0, "linear")])}).check(controls)


def test_progress_bar_lines():
    import io
    out = io.StringIO()
    bar = ProgressBar(100, "frames", stream=out)
    for k in range(1, 101):
        bar.update(k)
    bar.close()
    lines = out.getvalue().splitlines()
    assert 10 <= len(lines) <= 12 and lines[-1].startswith("[" + "#" * 30 + "] 100/100 frames")


def test_take_sample_is_linear_between_frames():
    take = Take(np.array([0.0, 0.5, 1.0]), 2.0, {"jawOpen": np.array([0.0, 1.0, 0.0])}, ())
    assert [round(f["jawOpen"], 6) for f in take.sample(4)] == [0.0, 0.5, 1.0, 0.5, 0.0]


# -- the commands on the built-in face (fast) ------------------------------------


@pytest.fixture(scope="module")
def small_rig(tmp_path_factory):
    from rigs import default_face, default_landmarks
    from rigs.face import build
    mesh = default_face(2000)
    rig = build(mesh, default_landmarks(mesh))
    path = tmp_path_factory.mktemp("rig") / "face.rig.json"
    rig.save(path)
    return rig, path


def _stage(path):
    stage = Usd.Stage.Open(str(path))
    return stage, UsdGeom.Mesh(stage.GetPrimAtPath("/face/Mesh")), UsdGeom.BasisCurves(
        stage.GetPrimAtPath("/face/Curvenet"))


def test_animate_keys_into_usd(small_rig, tmp_path, capsys):
    rig, path = small_rig
    (tmp_path / "k.json").write_text(json.dumps({"fps": 12, "controls": {
        "jaw_open": [[3, 0], [7, 1], [11, 0]], "smile_r": [[3, 0, "smooth"], [11, 1]]}}))
    out = tmp_path / "keys.usda"
    assert cli.main(["animate", str(path), "--keys", str(tmp_path / "k.json"), "--out", str(out)]) == 0
    stage, mesh, curves = _stage(out)
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode(), stage.GetTimeCodesPerSecond()) == (3, 11, 12)
    assert mesh.GetPointsAttr().GetTimeSamples() == list(range(3, 12))
    assert len(mesh.GetExtentAttr().GetTimeSamples()) == 9
    assert curves.GetPointsAttr().GetTimeSamples() == list(range(3, 12))
    smooth = lambda t: 3 * t ** 2 - 2 * t ** 3  # noqa: E731
    expected = rig.pose(jaw_open=0.5, smile_r=smooth(2 / 8))
    assert np.allclose(np.asarray(mesh.GetPointsAttr().Get(5)), expected, atol=1e-5)
    assert check_compliance(out) == []
    # --fps and --start: twice the frames, starting where asked.
    out2 = tmp_path / "keys24.usdc"
    assert cli.main(["animate", str(path), "--keys", str(tmp_path / "k.json"), "--out", str(out2),
                     "--fps", "24", "--start", "101"]) == 0
    stage, mesh, _ = _stage(out2)
    assert mesh.GetPointsAttr().GetTimeSamples() == list(range(101, 118))
    assert np.allclose(np.asarray(mesh.GetPointsAttr().Get(105)), expected, atol=1e-5)


def test_animate_errors_before_posing(small_rig, tmp_path, capsys):
    _, path = small_rig
    (tmp_path / "k.json").write_text(json.dumps({"fps": 12, "controls": {"jaw_open": [[0, 3]]}}))
    assert cli.main(["animate", str(path), "--keys", str(tmp_path / "k.json"), "--out", str(tmp_path / "x.usda")]) == 1
    assert "jaw_open key at frame 0: value 3 outside [0, 1]" in capsys.readouterr().err
    assert cli.main(["animate", str(path), "--keys", str(tmp_path / "k.json"), "--out", str(tmp_path / "x.obj")]) == 1
    assert "animate writes USD" in capsys.readouterr().err
    bad = _corrupt(write_take(tmp_path / "t.csv", seconds=1), 6, 20, "nan")
    assert cli.main(["animate", str(path), "--arkit", str(bad), "--out", str(tmp_path / "x.usda")]) == 1
    assert "t.csv, line 6, column 20 (JawOpen)" in capsys.readouterr().err
    assert not list(tmp_path.glob("x.*"))


def test_pose_several_expressions_one_usd(small_rig, tmp_path, capsys):
    rig, path = small_rig
    out = tmp_path / "poses.usda"
    assert cli.main(["pose", str(path), "--expression", "smile", "--expression", "ah",
                     "--expression", "oo", "--out", str(out)]) == 0
    stage, mesh, curves = _stage(out)
    assert mesh.GetPointsAttr().GetTimeSamples() == [1, 2, 3]
    assert curves.GetPointsAttr().GetTimeSamples() == [1, 2, 3]
    for t, name in enumerate(("smile", "ah", "oo"), start=1):
        assert np.allclose(np.asarray(mesh.GetPointsAttr().Get(t)), rig.pose_expression(name), atol=1e-5)
    assert check_compliance(out) == []
    assert cli.main(["pose", str(path), "--expression", "smile", "--expression", "ah",
                     "--out", str(tmp_path / "p.obj")]) == 1
    assert "several --expression flags write one USD" in capsys.readouterr().err


def test_pose_takes_arkit_names(small_rig, tmp_path, capsys):
    rig, path = small_rig
    a, b = tmp_path / "arkit.usda", tmp_path / "set.usda"
    assert cli.main(["pose", str(path), "--expression", "MouthSmileLeft", "--out", str(a)]) == 0
    assert cli.main(["pose", str(path), "--set", "smile_l=1", "--out", str(b)]) == 0
    sa, sb = _stage(a), _stage(b)  # held: a dropped stage's prims are invalid
    assert np.array_equal(np.asarray(sa[1].GetPointsAttr().Get(1)), np.asarray(sb[1].GetPointsAttr().Get(1)))
    assert cli.main(["pose", str(path), "--expression", "mouthSmyle_L", "--out", str(a)]) == 1
    err = capsys.readouterr().err
    assert "unknown expression 'mouthSmyle_L'" in err and "mouthSmile_L" in err


def test_bake_gives_points_and_curvenet(small_rig):
    rig, _ = small_rig
    pts, nets = bake(rig, [{}, {"jaw_open": 1.0}])
    assert pts.dtype == np.float32 and pts.shape == (2, rig.mesh.n_points, 3)
    assert np.allclose(pts[1], rig.pose(jaw_open=1.0), atol=1e-5)
    assert len(nets) == 2 and len(nets[0]) == len(rig.curve_polylines())


# -- ICT: surface data through the rig, and a 10 s take -----------------------------


@pytest.fixture(scope="module")
def ict(tmp_path_factory):
    from rigs.face import build
    src = asset("ict_facekit", "generic_neutral_mesh.obj")
    rig = build(read_mesh(src), asset("ict_facekit", "landmarks.json"))
    path = tmp_path_factory.mktemp("ict") / "ict.rig.json"
    rig.save(path)
    return src, rig, path


def test_ict_rig_file_keeps_surface_and_posed_exports_carry_it(ict, tmp_path, capsys):
    from tests.test_io import _obj_reference
    src, rig, path = ict
    vt, corners, mtl = _obj_reference(src)
    removed = set(rig.metadata["removed_faces"])
    kept = [f for f in range(len(mtl)) if f not in removed]
    # Posed USD from the saved rig: st per corner and one materialBind subset per usemtl group.
    out = tmp_path / "smile.usdc"
    assert cli.main(["pose", str(path), "--expression", "smile", "--out", str(out)]) == 0
    stage, mesh, _ = _stage(out)
    st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
    keep_c = np.repeat(np.isin(np.arange(len(mtl)), kept), np.diff(np.r_[0, np.cumsum(
        [len(line.split()) - 1 for line in open(src) if line.startswith("f ")])]))
    assert np.allclose(np.asarray(st.ComputeFlattened()), vt[corners[keep_c]], atol=1e-6)
    groups = {}
    for new, f in enumerate(kept):
        groups.setdefault(mtl[f], []).append(new)
    got = {s.GetPrim().GetCustomDataByKey("facerig:name"): list(s.GetIndicesAttr().Get())
           for s in UsdGeom.Subset.GetGeomSubsets(mesh, UsdGeom.Tokens.face, "materialBind")}
    assert got == groups
    assert mesh.GetSubdivisionSchemeAttr().Get() == "none"
    # Posed OBJ: the input's vt and usemtl.
    assert cli.main(["pose", str(path), "--set", "jaw_open=0.7", "--out", str(tmp_path / "jaw.obj")]) == 0
    vt2, corners2, mtl2 = _obj_reference(tmp_path / "jaw.obj")
    assert np.array_equal(vt2, vt) and np.array_equal(corners2, corners[keep_c])
    assert mtl2 == [mtl[f] for f in kept]
    # As text too: the input's vt lines, usemtl and mtllib, as it spelled them.
    lines = lambda p: [x for x in open(p) if x.startswith(("vt ", "usemtl", "mtllib"))]  # noqa: E731
    assert lines(tmp_path / "jaw.obj") == lines(src)
    # And write_mesh straight from the loaded rig's mesh agrees.
    from rigs.face import load
    write_mesh(tmp_path / "direct.obj", load(path).mesh)
    assert _obj_reference(tmp_path / "direct.obj")[2] == mtl2


def test_ict_ten_second_take(ict, tmp_path, capsys):
    _, rig, path = ict
    take = write_take(tmp_path / "take.csv", seconds=10, rate=30,
                      curves={"JawOpen": pulse(3.0), "MouthSmileLeft": pulse(7.0), "EyeBlinkLeft": pulse(5.0)})
    out = tmp_path / "take.usdc"
    # Resampled to 4 fps so the test stays quick; the take itself is 10 s at 30 fps.
    assert cli.main(["animate", str(path), "--arkit", str(take), "--out", str(out), "--fps", "4"]) == 0
    err = capsys.readouterr().err
    assert err.count("EyeBlinkLeft") == 1 and "ignoring" in err
    stage, mesh, curves = _stage(out)
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode(), stage.GetTimeCodesPerSecond()) == (1, 41, 4)
    assert len(mesh.GetPointsAttr().GetTimeSamples()) == 41
    assert len(curves.GetPointsAttr().GetTimeSamples()) == 41
    assert UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st").IsIndexed()
    assert len(UsdGeom.Subset.GetGeomSubsets(mesh, UsdGeom.Tokens.face, "materialBind")) == 12
    assert check_compliance(out) == []
    P = lambda t: np.asarray(mesh.GetPointsAttr().Get(1 + 4 * t), dtype=float)  # noqa: E731
    rest, fr = rig.mesh.points, rig.frame
    lv = rig.metadata["landmark_vertices"]
    a = fr.half_width
    # JawOpen 1 (t = 3 s): the rig's jaw_open 1, and the mouth opens.
    assert np.allclose(P(3), rig.pose(jaw_open=1.0), atol=1e-4)
    gap = lambda p: (fr.to_local(p[lv["upper_lip_center"]]) - fr.to_local(p[lv["lower_lip_center"]]))[1]  # noqa: E731
    assert gap(P(3)) - gap(rest) > 0.3 * a
    assert fr.to_local(P(3)[lv["chin"]])[1] < fr.to_local(rest[lv["chin"]])[1] - 0.3 * a
    # MouthSmileLeft 1 (t = 7 s): the rig's own ARKit pose; the +x corner rises, the other barely moves.
    if hasattr(rig, "pose_arkit"):
        assert np.allclose(P(7), rig.pose_arkit({"MouthSmileLeft": 1.0}), atol=1e-4)
    up = lambda p, k: (fr.to_local(p[lv[k]]) - fr.to_local(rest[lv[k]]))[1]  # noqa: E731
    assert fr.to_local(rest[lv["mouth_corner_l"]])[0] > 0
    assert up(P(7), "mouth_corner_l") > 0.1 * a
    assert abs(up(P(7), "mouth_corner_r")) < 0.25 * up(P(7), "mouth_corner_l")
    # Neutral at the ends.
    assert np.allclose(P(0), rest, atol=1e-4) and np.allclose(P(10), rest, atol=1e-4)


def test_faces_the_rig_removes_take_their_surface_along(tmp_path):
    # MediaPipe's mouth is triangulated shut: the build removes the slit faces,
    # and the exports keep every other face's UVs and material.
    from rigs.face import build, load
    from tests.test_io import _obj_reference
    src = asset("mediapipe_canonical", "canonical_face_model.obj")
    rig = build(read_mesh(src), asset("mediapipe_canonical", "landmarks.json"))
    removed = np.asarray(rig.metadata["removed_faces"])
    assert len(removed) > 0
    rig.save(tmp_path / "mp.rig.json")
    vt, corners, mtl = _obj_reference(src)
    keep = np.ones(len(mtl), bool)
    keep[removed] = False
    assert cli.main(["pose", str(tmp_path / "mp.rig.json"), "--expression", "ah",
                     "--out", str(tmp_path / "ah.obj")]) == 0
    vt2, corners2, mtl2 = _obj_reference(tmp_path / "ah.obj")
    assert np.array_equal(vt2, vt)
    assert np.array_equal(corners2, corners[np.repeat(keep, 3)])
    assert mtl2 == [m for m, k in zip(mtl, keep) if k]
    assert np.array_equal(load(tmp_path / "mp.rig.json").mesh.surface.uv_indices, rig.mesh.surface.uv_indices)


def test_take_with_trailing_commas(tmp_path):
    p = write_take(tmp_path / "t.csv", seconds=1, names=["JawOpen", "EyeBlinkLeft"], curves={"JawOpen": lambda t: t})
    p.write_text("\n".join(line + "," for line in p.read_text().splitlines()) + "\n")
    take = read_arkit_csv(p, rename=face_rig_shape)
    assert take.ignored == ("EyeBlinkLeft",) and take.weights["jawOpen"][-1] == pytest.approx(1.0)
