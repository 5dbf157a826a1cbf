"""Tests for facerig.usd: animation, weight maps and curvenet as USD."""

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

from facerig import io, usd
from facerig.errors import CurvenetError, MeshError
from facerig.mesh import PolyMesh


@pytest.fixture
def mixed() -> PolyMesh:
    pts = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0.1], [2, 1, 0],
                    [0.5, 2, 0], [3, 0, 0], [3.5, 0.5, 0], [3, 1, 0], [9, 9, 9]], dtype=float)
    return PolyMesh(pts, [4, 4, 3, 5], [0, 1, 4, 3, 1, 2, 5, 4, 3, 4, 6, 2, 7, 8, 9, 5])


@pytest.fixture
def frames(mixed):
    rng = np.random.default_rng(0)
    return [mixed.points + rng.normal(scale=0.1, size=mixed.points.shape) * t for t in range(3)]


@pytest.fixture
def curves(frames):
    # Two polylines (3 and 4 points) following points of the mesh, per frame.
    return [[f[[0, 1, 2]], f[[3, 4, 5, 9]]] for f in frames]


def listing(d):
    return sorted(p.name for p in d.iterdir())


def open_stage(path):
    stage = Usd.Stage.Open(str(path))
    assert stage is not None
    return stage


@pytest.mark.parametrize("ext", [".usda", ".usdc"])
def test_animation_round_trip(tmp_path, mixed, frames, curves, ext):
    path = tmp_path / f"anim{ext}"
    weights = {"u": np.linspace(0, 1, mixed.n_points), "jaw": np.arange(mixed.n_points) % 2}
    usd.write_animation(path, mixed, frames, primvars=weights, curves=curves, fps=30.0, start_frame=5)
    stage = open_stage(path)

    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
    assert stage.GetTimeCodesPerSecond() == 30.0
    assert stage.GetFramesPerSecond() == 30.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (5.0, 7.0)
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/face")
    assert stage.GetDefaultPrim().IsA(UsdGeom.Xform)

    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/face/Mesh"))
    assert mesh
    assert list(mesh.GetFaceVertexCountsAttr().Get()) == mixed.face_counts.tolist()
    assert list(mesh.GetFaceVertexIndicesAttr().Get()) == mixed.face_indices.tolist()
    assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
    points = mesh.GetPointsAttr()
    assert points.GetTimeSamples() == [5.0, 6.0, 7.0]
    assert points.Get(Usd.TimeCode.Default()) is None  # several frames: samples only
    extent = mesh.GetExtentAttr()
    assert extent.GetTimeSamples() == [5.0, 6.0, 7.0]
    for t, f in enumerate(frames):
        got = np.array(points.Get(5 + t))
        np.testing.assert_allclose(got, f, rtol=1e-6, atol=1e-6)
        ext_t = np.array(extent.Get(5 + t))
        np.testing.assert_allclose(ext_t, [f.min(axis=0), f.max(axis=0)], rtol=1e-6, atol=1e-6)
        # USD's own extent computation agrees.
        np.testing.assert_allclose(UsdGeom.Boundable.ComputeExtentFromPlugins(mesh, 5 + t), ext_t)

    api = UsdGeom.PrimvarsAPI(mesh)
    for name, values in weights.items():
        pv = api.GetPrimvar(f"facerig:{name}")
        assert pv and pv.GetName() == f"primvars:facerig:{name}"
        assert pv.GetInterpolation() == UsdGeom.Tokens.vertex
        assert pv.GetTypeName() == Sdf.ValueTypeNames.FloatArray
        np.testing.assert_allclose(np.array(pv.Get()), values, rtol=1e-6)

    bc = UsdGeom.BasisCurves(stage.GetPrimAtPath("/face/Curvenet"))
    assert bc
    assert bc.GetTypeAttr().Get() == UsdGeom.Tokens.linear
    assert list(bc.GetCurveVertexCountsAttr().Get()) == [3, 4]
    assert bc.GetWidthsInterpolation() == UsdGeom.Tokens.constant
    assert len(bc.GetWidthsAttr().Get()) == 1 and bc.GetWidthsAttr().Get()[0] > 0
    assert bc.GetPointsAttr().GetTimeSamples() == [5.0, 6.0, 7.0]
    for t, c in enumerate(curves):
        np.testing.assert_allclose(np.array(bc.GetPointsAttr().Get(5 + t)), np.concatenate(c),
                                   rtol=1e-6, atol=1e-6)
        # Curve extent covers the points and the width.
        ext_t = np.array(bc.GetExtentAttr().Get(5 + t))
        np.testing.assert_allclose(ext_t, UsdGeom.Boundable.ComputeExtentFromPlugins(bc, 5 + t),
                                   rtol=1e-5, atol=1e-6)

    assert usd.check_compliance(path) == []


def test_frames_as_array_and_defaults(tmp_path, mixed, frames):
    path = tmp_path / "a.usdc"
    usd.write_animation(path, mixed, np.stack(frames))
    stage = open_stage(path)
    assert stage.GetTimeCodesPerSecond() == 24.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1.0, 3.0)
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
    points = UsdGeom.Mesh(stage.GetPrimAtPath("/face/Mesh")).GetPointsAttr()
    np.testing.assert_allclose(np.array(points.Get(2)), frames[1], rtol=1e-6, atol=1e-6)
    assert stage.GetPrimAtPath("/face/Curvenet").IsValid() is False


def test_single_frame_also_writes_default(tmp_path, mixed):
    path = tmp_path / "one.usda"
    usd.write_animation(path, mixed, [mixed.points], name="head", meters_per_unit=1.0)
    stage = open_stage(path)
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    points = UsdGeom.Mesh(stage.GetPrimAtPath("/head/Mesh")).GetPointsAttr()
    assert points.GetTimeSamples() == [1.0]
    np.testing.assert_allclose(np.array(points.Get(Usd.TimeCode.Default())), mixed.points, rtol=1e-6)
    assert usd.check_compliance(path) == []


@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usd"])
def test_write_mesh_usd_static(tmp_path, mixed, ext):
    path = tmp_path / f"m{ext}"
    usd.write_mesh_usd(path, mixed, primvars={"w": np.ones(mixed.n_points)})
    stage = open_stage(path)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/face/Mesh"))
    assert mesh.GetPointsAttr().GetTimeSamples() == []
    np.testing.assert_allclose(np.array(mesh.GetPointsAttr().Get()), mixed.points, rtol=1e-6)
    assert np.array(mesh.GetExtentAttr().Get()).tolist() == [[0, 0, 0], [9, 9, 9]]
    assert UsdGeom.PrimvarsAPI(mesh).GetPrimvar("facerig:w").GetInterpolation() == "vertex"
    assert usd.check_compliance(path) == []
    back = io.read_mesh(path)
    assert np.array_equal(back.face_indices, mixed.face_indices)


def test_usdc_is_binary_and_usda_text(tmp_path, mixed):
    usd.write_mesh_usd(tmp_path / "m.usdc", mixed)
    usd.write_mesh_usd(tmp_path / "m.usda", mixed)
    assert (tmp_path / "m.usdc").read_bytes().startswith(b"PXR-USDC")
    assert (tmp_path / "m.usda").read_bytes().startswith(b"#usda 1.0")


def test_io_write_mesh_goes_through_usd(tmp_path, mixed):
    io.write_mesh(tmp_path / "m.usda", mixed, points=mixed.points + 1)
    stage = open_stage(tmp_path / "m.usda")
    assert UsdGeom.GetStageUpAxis(stage) == "Y"
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
    np.testing.assert_allclose(np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/face/Mesh")).GetPointsAttr().Get()),
                               mixed.points + 1, rtol=1e-6)


def test_read_mesh_from_animation_and_prim(tmp_path, mixed, frames):
    path = tmp_path / "a.usdc"
    usd.write_animation(path, mixed, frames)
    # No default value: the first sample is read.
    np.testing.assert_allclose(io.read_mesh(path).points, frames[0], rtol=1e-6, atol=1e-6)
    assert io.read_mesh(path, prim="/face/Mesh").n_faces == 4
    with pytest.raises(MeshError, match="no prim at /face/Nope"):
        io.read_mesh(path, prim="/face/Nope")
    with pytest.raises(MeshError, match="Xform, not a Mesh"):
        io.read_mesh(path, prim="/face")


def test_read_sees_a_replaced_file(tmp_path, mixed):
    path = tmp_path / "m.usda"
    usd.write_mesh_usd(path, mixed)
    held = Usd.Stage.Open(str(path))  # keeps the layer in USD's registry
    usd.write_mesh_usd(path, mixed, points=mixed.points * 3)
    np.testing.assert_allclose(io.read_mesh(path).points, mixed.points * 3, rtol=1e-6)
    del held


def test_read_usd_errors(tmp_path):
    garbled = tmp_path / "g.usda"
    garbled.write_text("#usda 1.0\ndef Mesh \"m\" {{{{\n")
    with pytest.raises(MeshError, match="g.usda: not a readable USD file"):
        io.read_mesh(garbled)
    empty_stage = tmp_path / "e.usda"
    stage = Usd.Stage.CreateInMemory()  # held: a temporary's layer would be gone
    stage.GetRootLayer().Export(str(empty_stage))
    with pytest.raises(MeshError, match="no UsdGeomMesh"):
        io.read_mesh(empty_stage)


# -- validation errors -------------------------------------------------------


def test_frame_shape_errors(tmp_path, mixed, frames):
    path = tmp_path / "a.usda"
    with pytest.raises(MeshError, match=r"a\.usda: frame 1 has shape \(5, 3\); the mesh needs \(11, 3\)"):
        usd.write_animation(path, mixed, [frames[0], frames[1][:5], frames[2]])
    with pytest.raises(MeshError, match=r"\(T, 11, 3\)"):
        usd.write_animation(path, mixed, frames[0])
    with pytest.raises(MeshError, match="no frames"):
        usd.write_animation(path, mixed, [])
    bad = np.stack(frames)
    bad[2, 4, 0] = np.inf
    with pytest.raises(MeshError, match="frame 2, point 4"):
        usd.write_animation(path, mixed, bad)
    assert listing(tmp_path) == []


def test_primvar_errors(tmp_path, mixed, frames):
    path = tmp_path / "a.usda"
    with pytest.raises(MeshError, match=r"weight map 'u' has shape \(3,\)"):
        usd.write_animation(path, mixed, frames, primvars={"u": [1, 2, 3]})
    with pytest.raises(MeshError, match="not a valid USD identifier"):
        usd.write_animation(path, mixed, frames, primvars={"lip corner": np.zeros(11)})
    with pytest.raises(MeshError, match="not finite at point 2"):
        usd.write_animation(path, mixed, frames, primvars={"u": np.r_[0, 0, np.nan, np.zeros(8)]})
    assert listing(tmp_path) == []


def test_curve_errors(tmp_path, mixed, frames, curves):
    path = tmp_path / "a.usda"
    with pytest.raises(CurvenetError, match="2 frames but there are 3"):
        usd.write_animation(path, mixed, frames, curves=curves[:2])
    changed = curves[:2] + [[curves[2][0], curves[2][1][:3]]]
    with pytest.raises(CurvenetError, match=r"frame 2: curve point counts \[3, 3\] differ"):
        usd.write_animation(path, mixed, frames, curves=changed)
    with pytest.raises(CurvenetError, match=r"frame 0, curve 1: expected a \(K, 3\) polyline"):
        usd.write_animation(path, mixed, frames, curves=[[c[0], c[1][:, :2]] for c in curves])
    assert listing(tmp_path) == []


def test_other_argument_errors(tmp_path, mixed, frames):
    with pytest.raises(MeshError, match="not a USD file name"):
        usd.write_animation(tmp_path / "a.obj", mixed, frames)
    with pytest.raises(MeshError, match="fps must be positive"):
        usd.write_animation(tmp_path / "a.usda", mixed, frames, fps=0)
    with pytest.raises(MeshError, match="metersPerUnit must be positive"):
        usd.write_animation(tmp_path / "a.usda", mixed, frames, meters_per_unit=-1)
    with pytest.raises(MeshError, match="prim name '1face'"):
        usd.write_animation(tmp_path / "a.usda", mixed, frames, name="1face")


# -- atomicity ---------------------------------------------------------------


@pytest.mark.parametrize("ext", [".usda", ".usdc"])
def test_failed_write_keeps_previous_file(tmp_path, mixed, frames, monkeypatch, ext):
    path = tmp_path / f"a{ext}"
    usd.write_animation(path, mixed, frames)
    before = path.read_bytes()

    def failing_export(layer, filename, *args, **kwargs):
        with open(filename, "wb") as f:
            f.write(b"half a stage")
        raise OSError("disk full")

    monkeypatch.setattr(Sdf.Layer, "Export", failing_export)
    with pytest.raises(OSError, match="disk full"):
        usd.write_animation(path, mixed, [f * 2 for f in frames])
    assert path.read_bytes() == before
    assert listing(tmp_path) == [path.name]


def test_export_returning_false_is_an_error(tmp_path, mixed, monkeypatch):
    monkeypatch.setattr(Sdf.Layer, "Export", lambda layer, filename, *a, **k: False)
    with pytest.raises(MeshError, match="could not write"):
        usd.write_mesh_usd(tmp_path / "m.usda", mixed)
    assert listing(tmp_path) == []


# -- compliance --------------------------------------------------------------


def test_compliance_reports_problems(tmp_path):
    path = tmp_path / "bare.usda"
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.Mesh.Define(stage, "/m")  # no defaultPrim, upAxis or metersPerUnit
    stage.GetRootLayer().Export(str(path))
    problems = usd.check_compliance(path)
    assert problems and all(isinstance(p, str) for p in problems)
    assert any("upAxis" in p for p in problems)


def test_compliance_missing_file(tmp_path):
    with pytest.raises(MeshError, match="no such file"):
        usd.check_compliance(tmp_path / "nope.usda")


def test_large_animation_writes(tmp_path):
    # 250k points x 4 frames as usdc: vectorised, a second or so.
    n = 500
    g = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2)
    a = (np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]).ravel()
    mesh = PolyMesh(np.c_[g, np.zeros(len(g))], np.full(len(a), 4),
                    np.stack([a, a + n, a + n + 1, a + 1], 1).ravel())
    frames = mesh.points[None] + np.arange(4)[:, None, None]
    path = tmp_path / "big.usdc"
    usd.write_animation(path, mesh, frames, primvars={"u": mesh.points[:, 0]})
    stage = open_stage(path)
    pts = UsdGeom.Mesh(stage.GetPrimAtPath("/face/Mesh")).GetPointsAttr()
    np.testing.assert_allclose(np.array(pts.Get(4)), frames[3], rtol=1e-6)


# -- surface data: st, normals, subsets, subdivisionScheme ---------------------

from pxr import UsdShade, Vt  # noqa: E402

from facerig.surface import FaceLabels, Surface  # noqa: E402


@pytest.fixture
def surfaced(mixed) -> PolyMesh:
    c = mixed.face_indices.size
    surface = Surface(uvs=np.arange(2 * c, dtype=float).reshape(-1, 2) / (2 * c),
                      uv_indices=np.arange(c)[::-1].copy(),
                      normals=np.tile([0.0, 0.0, 1.0], (2, 1)),
                      normal_indices=np.r_[np.zeros(8), np.ones(8)].astype(int),
                      face_sets={"material": FaceLabels(("skin", "my mat.001"), [0, 1, 1, 0]),
                                 "group": FaceLabels(("lips",), [-1, 0, 0, -1])},
                      subdivision_scheme="catmullClark")
    return mixed.with_surface(surface)


@pytest.mark.parametrize("ext", [".usda", ".usdc"])
def test_surface_written_as_usd_schemas(tmp_path, surfaced, frames, ext):
    path = tmp_path / f"a{ext}"
    usd.write_animation(path, surfaced, frames)
    stage = open_stage(path)
    geom = UsdGeom.Mesh(stage.GetPrimAtPath("/face/Mesh"))
    st = UsdGeom.PrimvarsAPI(geom).GetPrimvar("st")
    assert st.GetTypeName() == Sdf.ValueTypeNames.TexCoord2fArray
    assert st.GetInterpolation() == UsdGeom.Tokens.faceVarying and st.IsIndexed()
    s = surfaced.surface
    assert np.allclose(np.asarray(st.ComputeFlattened()), s.uvs[s.uv_indices], atol=1e-7)
    assert geom.GetSubdivisionSchemeAttr().Get() == "catmullClark"
    subsets = UsdGeom.Subset.GetGeomSubsets(geom, UsdGeom.Tokens.face, "materialBind")
    bound = {}
    for sub in subsets:
        mat, _ = UsdShade.MaterialBindingAPI(sub.GetPrim()).ComputeBoundMaterial()
        bound[mat.GetPrim().GetCustomDataByKey("facerig:name")] = sorted(sub.GetIndicesAttr().Get())
    assert bound == {"skin": [0, 3], "my mat.001": [1, 2]}
    assert UsdGeom.Subset.GetFamilyType(geom, "materialBind") == UsdGeom.Tokens.partition
    # Normals follow each frame.
    nv = UsdGeom.PrimvarsAPI(geom).GetPrimvar("normals")
    assert len(nv.GetAttr().GetTimeSamples()) == len(frames)
    assert usd.check_compliance(path) == []


def test_surface_round_trips_through_usd(tmp_path, surfaced):
    io.write_mesh(tmp_path / "m.usda", surfaced)
    back = io.read_mesh(tmp_path / "m.usda").surface
    s = surfaced.surface
    assert np.allclose(back.uvs[back.uv_indices], s.uvs[s.uv_indices], atol=1e-7)
    assert np.array_equal(back.normals[back.normal_indices], s.normals[s.normal_indices])
    for kind in ("material", "group"):
        assert back.face_sets[kind].names == s.face_sets[kind].names
        assert np.array_equal(back.face_sets[kind].index, s.face_sets[kind].index)
    assert back.subdivision_scheme == "catmullClark"
    # And back out to OBJ: usemtl and g as the input named them.
    io.write_mesh(tmp_path / "m.obj", io.read_mesh(tmp_path / "m.usda"))
    text = (tmp_path / "m.obj").read_text()
    assert "usemtl my mat.001\n" in text and "g lips\n" in text


def test_reads_other_tools_usd(tmp_path, mixed):
    # A mesh as another tool writes it: vertex-interpolated st, authored
    # catmullClark, a subset bound to a material and no facerig names.
    path = str(tmp_path / "other.usda")
    stage = Usd.Stage.CreateNew(path)
    geom = UsdGeom.Mesh.Define(stage, "/m")
    geom.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(mixed.points.astype(np.float32)))
    geom.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(mixed.face_counts.astype(np.int32)))
    geom.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(mixed.face_indices.astype(np.int32)))
    geom.CreateSubdivisionSchemeAttr("catmullClark")
    uv = (mixed.points[:, :2] / 10).astype(np.float32)
    pv = UsdGeom.PrimvarsAPI(geom).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
    pv.Set(Vt.Vec2fArray.FromNumpy(uv))
    mat = UsdShade.Material.Define(stage, "/Looks/Metal")
    sub = UsdGeom.Subset.CreateGeomSubset(geom, "part", UsdGeom.Tokens.face, Vt.IntArray([2, 3]), "materialBind")
    UsdShade.MaterialBindingAPI.Apply(sub.GetPrim()).Bind(mat)
    stage.Save()
    s = io.read_mesh(path).surface
    assert np.allclose(s.uvs[s.uv_indices], uv[mixed.face_indices])
    assert s.subdivision_scheme == "catmullClark"
    assert s.face_sets["material"].names == ("Metal",)
    assert s.face_sets["material"].index.tolist() == [-1, -1, 0, 0]
    # Not every face has a material: the family is non-overlapping, not a partition.
    usd.write_mesh_usd(tmp_path / "again.usda", io.read_mesh(path))
    stage2 = open_stage(tmp_path / "again.usda")
    g2 = UsdGeom.Mesh(stage2.GetPrimAtPath("/face/Mesh"))
    assert UsdGeom.Subset.GetFamilyType(g2, "materialBind") == UsdGeom.Tokens.nonOverlapping


def test_bad_subset_indices_name_the_subset(tmp_path, mixed):
    path = str(tmp_path / "bad.usda")
    usd.write_mesh_usd(path, mixed)
    stage = Usd.Stage.Open(path)
    geom = UsdGeom.Mesh(stage.GetPrimAtPath("/face/Mesh"))
    UsdGeom.Subset.CreateGeomSubset(geom, "broken", UsdGeom.Tokens.face, Vt.IntArray([1, 7]), "materialBind")
    stage.Save()
    with pytest.raises(MeshError, match="subset broken names face 7; the mesh has 4"):
        io.read_mesh(path)


def test_ict_obj_to_usd_keeps_uvs_and_materials(tmp_path):
    from tests.conftest import asset
    from tests.test_io import _obj_reference
    src = asset("ict_facekit", "generic_neutral_mesh.obj")
    vt, corners, mtl = _obj_reference(src)
    m = io.read_mesh(src)
    usd.write_animation(tmp_path / "ict.usdc", m, [m.points, m.points * 1.01])
    stage = open_stage(tmp_path / "ict.usdc")
    geom = UsdGeom.Mesh(stage.GetPrimAtPath("/face/Mesh"))
    st = UsdGeom.PrimvarsAPI(geom).GetPrimvar("st")
    assert np.allclose(np.asarray(st.ComputeFlattened()), vt[corners], atol=1e-6)
    groups = {}
    for f, name in enumerate(mtl):
        groups.setdefault(name, []).append(f)
    got = {sub.GetPrim().GetCustomDataByKey("facerig:name"): list(sub.GetIndicesAttr().Get())
           for sub in UsdGeom.Subset.GetGeomSubsets(geom, UsdGeom.Tokens.face, "materialBind")}
    assert got == groups and len(got) == 12


def test_material_colours_reach_the_preview_surface(tmp_path, mixed):
    s = Surface(face_sets={"material": FaceLabels(("red", "blue"), [0, 0, 1, 1])},
                material_colors={"red": (0.9, 0.1, 0.1), "blue": (0.1, 0.1, 0.9)})
    usd.write_mesh_usd(tmp_path / "c.usda", mixed.with_surface(s))
    stage = open_stage(tmp_path / "c.usda")
    mat = UsdShade.Material(stage.GetPrimAtPath("/face/Materials/red"))
    shader = mat.ComputeSurfaceSource()[0]
    assert shader.GetIdAttr().Get() == "UsdPreviewSurface"
    assert np.allclose(shader.GetInput("diffuseColor").Get(), (0.9, 0.1, 0.1))
    back = io.read_mesh(tmp_path / "c.usda").surface.material_colors
    assert set(back) == {"red", "blue"} and np.allclose(back["blue"], (0.1, 0.1, 0.9))
    assert usd.check_compliance(tmp_path / "c.usda") == []


# -- AnimationWriter: frame by frame, the same file ------------------------------


@pytest.mark.parametrize("ext", [".usda", ".usdc"])
def test_animation_writer_matches_write_animation(tmp_path, surfaced, frames, curves, ext, monkeypatch):
    monkeypatch.setattr(usd.AnimationWriter, "SAVE_EVERY", 2)   # save mid-way, as long takes do
    whole, streamed = tmp_path / f"whole{ext}", tmp_path / f"streamed{ext}"
    usd.write_animation(whole, surfaced, frames, curves=curves, fps=30, start_frame=7)
    with usd.AnimationWriter(streamed, surfaced, fps=30, start_frame=7) as w:
        for f, c in zip(frames, curves):
            w.add(f, c)
    a, b = open_stage(whole), open_stage(streamed)
    assert (b.GetStartTimeCode(), b.GetEndTimeCode(), b.GetTimeCodesPerSecond()) == (7, 9, 30)
    for prim, attr in (("/face/Mesh", "points"), ("/face/Mesh", "extent"), ("/face/Mesh", "primvars:normals"),
                       ("/face/Curvenet", "points"), ("/face/Curvenet", "extent")):
        x, y = a.GetPrimAtPath(prim).GetAttribute(attr), b.GetPrimAtPath(prim).GetAttribute(attr)
        assert x.GetTimeSamples() == y.GetTimeSamples() == [7, 8, 9]
        assert y.Get() is None          # time samples only, as write_animation writes them
        for t in (7, 8, 9):
            assert np.array_equal(np.asarray(x.Get(t)), np.asarray(y.Get(t))), (prim, attr, t)
    st = UsdGeom.PrimvarsAPI(b.GetPrimAtPath("/face/Mesh")).GetPrimvar("st")
    assert st.IsIndexed()
    assert usd.check_compliance(streamed) == []


def test_animation_writer_leaves_nothing_on_error(tmp_path, mixed, frames, curves):
    out = tmp_path / "a.usdc"
    usd.write_mesh_usd(out, mixed)
    before = out.read_bytes()
    with pytest.raises(MeshError, match=r"a\.usdc: frame 2 has shape \(3, 3\)"):
        with usd.AnimationWriter(out, mixed) as w:
            w.add(frames[0], curves[0])
            w.add(frames[1], curves[1])
            w.add(frames[2][:3], curves[2])
    assert out.read_bytes() == before and listing(tmp_path) == ["a.usdc"]
    with pytest.raises(CurvenetError, match="frame 1: curve point counts"):
        with usd.AnimationWriter(tmp_path / "b.usdc", mixed) as w:
            w.add(frames[0], curves[0])
            w.add(frames[1], curves[1][:1])
    with pytest.raises(MeshError, match="no frames to write"):
        with usd.AnimationWriter(tmp_path / "c.usdc", mixed):
            pass
    assert listing(tmp_path) == ["a.usdc"]


def test_normals_follow_the_mesh_transform(tmp_path, mixed):
    # A parent turned a quarter about x: points and normals come back in world space.
    path = str(tmp_path / "turned.usda")
    stage = Usd.Stage.CreateNew(path)
    xf = UsdGeom.Xform.Define(stage, "/root")
    xf.AddRotateXOp().Set(90.0)
    geom = UsdGeom.Mesh.Define(stage, "/root/m")
    geom.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(mixed.points.astype(np.float32)))
    geom.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(mixed.face_counts.astype(np.int32)))
    geom.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(mixed.face_indices.astype(np.int32)))
    geom.CreateNormalsAttr(Vt.Vec3fArray([(0, 0, 1)] * mixed.n_points))
    geom.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    stage.Save()
    m = io.read_mesh(path)
    assert np.allclose(m.points[:, 1], -mixed.points[:, 2], atol=1e-6)
    n = m.surface.normals[m.surface.normal_indices]
    assert np.allclose(n, [0, -1, 0], atol=1e-6)
