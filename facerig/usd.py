"""Rig output as USD: meshes, animation, weight maps and the curvenet.

The layout (see DESIGN.md, "Formats"): a stage with ``upAxis`` Y and
``metersPerUnit`` from the mesh units (0.01, centimetres, by default); a
default prim ``/<name>`` (``Xform``) holding

- ``Mesh`` (``UsdGeomMesh``): ``faceVertexCounts``/``faceVertexIndices``,
  ``points`` and ``extent`` (time-sampled for animation), subdivision
  ``none`` (or the input's), weight maps as vertex primvars
  ``primvars:facerig:<map>``; the mesh's :class:`~facerig.surface.Surface`:
  ``primvars:st`` (texCoord2f, faceVarying, indexed), ``primvars:normals``
  (recomputed per frame), ``GeomSubset`` children of families
  ``materialBind`` (each bound to a Material), ``group`` and ``object``;
- ``Materials`` (``Scope``): one ``Material`` per material name, a
  ``UsdPreviewSurface`` with the input's diffuse colour where known;
- ``Curvenet`` (``UsdGeomBasisCurves``, linear), the dense curve samples.

Stages are built in memory and exported to a temporary file that replaces
the target only once written (:func:`facerig.io.atomic_path`);
:class:`AnimationWriter` instead grows a crate file frame by frame.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, UsdShade, Vt

from .errors import CurvenetError, MeshError
from .io import USD_EXTENSIONS, atomic_path
from .mesh import PolyMesh
from .surface import FaceLabels, Surface

__all__ = ["write_animation", "AnimationWriter", "write_mesh_usd", "read_mesh_usd", "check_compliance"]

_PRIMVAR_NAMESPACE = "facerig"


# -- validation -----------------------------------------------------------


def _check_usd_path(path: Path) -> None:
    if path.suffix.lower() not in USD_EXTENSIONS:
        raise MeshError(f"{path}: not a USD file name; use one of {', '.join(USD_EXTENSIONS)}")


def _check_name(name: str, what: str) -> None:
    if not Sdf.Path.IsValidIdentifier(name):
        raise MeshError(f"{what} {name!r} is not a valid USD identifier (letters, digits, '_', not starting with a digit)")


def _frames_array(mesh: PolyMesh, frames) -> np.ndarray:
    """(T, N, 3) float32 positions, with errors naming the offending frame.

    A (T, N, 3) array (a baked take) is checked in place and converted at most
    once; a sequence of frames is stacked.
    """
    n = mesh.n_points
    if isinstance(frames, np.ndarray):
        if frames.ndim != 3:
            raise MeshError(f"frames must be a (T, {n}, 3) array or a sequence of ({n}, 3) arrays, "
                            f"got shape {frames.shape}")
        out = frames
    else:
        out = [np.asarray(fr, dtype=np.float64) for fr in frames]
        for t, a in enumerate(out):
            if a.shape != (n, 3):
                raise MeshError(f"frame {t} has shape {a.shape}; the mesh needs ({n}, 3)")
        out = np.stack(out) if out else np.zeros((0, n, 3))
    if not len(out):
        raise MeshError("no frames to write")
    if out.shape[1:] != (n, 3):
        raise MeshError(f"frame 0 has shape {out.shape[1:]}; the mesh needs ({n}, 3)")
    bad = ~np.isfinite(out).all(axis=2)
    if bad.any():
        t, i = (int(v) for v in np.argwhere(bad)[0])
        raise MeshError(f"frame {t}, point {i} has a non-finite coordinate {out[t, i].tolist()}")
    return out.astype(np.float32, copy=False)


def _primvar_arrays(mesh: PolyMesh, primvars: Mapping | None) -> dict[str, np.ndarray]:
    out = {}
    for name, values in (primvars or {}).items():
        _check_name(name, "weight map name")
        a = np.asarray(values, dtype=np.float64)
        if a.shape != (mesh.n_points,):
            raise MeshError(f"weight map {name!r} has shape {a.shape}; the mesh needs ({mesh.n_points},)")
        if not np.isfinite(a).all():
            i = int(np.flatnonzero(~np.isfinite(a))[0])
            raise MeshError(f"weight map {name!r} is not finite at point {i}")
        out[name] = a.astype(np.float32)
    return out


def _curve_arrays(curves, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Curve vertex counts and (T, K, 3) float32 points; topology fixed over frames."""
    curves = list(curves)
    if len(curves) != n_frames:
        raise CurvenetError(f"curves are given for {len(curves)} frames but there are {n_frames} frames")
    counts = None
    pts = []
    for t, polylines in enumerate(curves):
        polylines = [np.asarray(c, dtype=np.float64) for c in polylines]
        for j, c in enumerate(polylines):
            if c.ndim != 2 or c.shape[1] != 3 or len(c) < 2:
                raise CurvenetError(f"frame {t}, curve {j}: expected a (K, 3) polyline with K >= 2, got shape {c.shape}")
        c_counts = np.array([len(c) for c in polylines], dtype=np.int64)
        if not len(c_counts):
            raise CurvenetError(f"frame {t} has no curves")
        if counts is None:
            counts = c_counts
        elif not np.array_equal(c_counts, counts):
            raise CurvenetError(
                f"frame {t}: curve point counts {c_counts.tolist()} differ from frame 0's {counts.tolist()}; "
                "the curvenet's sampling must be the same in every frame"
            )
        p = np.concatenate(polylines)
        if not np.isfinite(p).all():
            raise CurvenetError(f"frame {t}: a curve point has a non-finite coordinate")
        pts.append(p)
    return counts, np.stack(pts).astype(np.float32)


# -- writing --------------------------------------------------------------


def _extent(p: np.ndarray, pad: float = 0.0) -> Vt.Vec3fArray:
    # Curves' extent includes their width (pad).
    return Vt.Vec3fArray.FromNumpy(np.stack([p.min(axis=0) - pad, p.max(axis=0) + pad]).astype(np.float32))


def _write_stage(path, mesh: PolyMesh, frames, *, animated: bool, primvars, curves,
                 curve_width, fps, meters_per_unit, start_frame, name, up_axis="Y",
                 keep_normals: bool = False) -> None:
    """The one USD writer behind :func:`write_mesh_usd` and :func:`write_animation`."""
    path = Path(path)
    _check_usd_path(path)
    try:
        _check_name(name, "prim name")
        if not (np.isfinite(meters_per_unit) and meters_per_unit > 0):
            raise MeshError(f"metersPerUnit must be positive, got {meters_per_unit}")
        if not (np.isfinite(fps) and fps > 0):
            raise MeshError(f"fps must be positive, got {fps}")
        if up_axis not in ("Y", "Z"):
            raise MeshError(f"upAxis must be 'Y' or 'Z', got {up_axis!r}")
        frames = _frames_array(mesh, frames)
        maps = _primvar_arrays(mesh, primvars)
        if curves is not None:
            curve_counts, curve_pts = _curve_arrays(curves, len(frames))
    except (MeshError, CurvenetError) as e:
        # Name the file being written, as every facerig error names its file.
        raise type(e)(f"{path}: {e}") from None

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up_axis == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
    times = [Usd.TimeCode(start_frame + t) for t in range(len(frames))]
    if animated:
        stage.SetTimeCodesPerSecond(float(fps))
        stage.SetFramesPerSecond(float(fps))
        stage.SetStartTimeCode(start_frame)
        stage.SetEndTimeCode(start_frame + len(frames) - 1)
    root = UsdGeom.Xform.Define(stage, f"/{name}")
    stage.SetDefaultPrim(root.GetPrim())

    geom = UsdGeom.Mesh.Define(stage, f"/{name}/Mesh")
    geom.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(mesh.face_counts.astype(np.int32)))
    geom.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(mesh.face_indices.astype(np.int32)))
    geom.CreateSubdivisionSchemeAttr(mesh.surface.subdivision_scheme or UsdGeom.Tokens.none)
    _set_animated(geom.CreatePointsAttr(), geom.CreateExtentAttr(), frames, times, animated)
    _write_surface(stage, geom, mesh, frames, times, animated, f"/{name}/Materials", keep_normals)
    pv_api = UsdGeom.PrimvarsAPI(geom)
    for map_name, values in maps.items():
        pv = pv_api.CreatePrimvar(f"{_PRIMVAR_NAMESPACE}:{map_name}", Sdf.ValueTypeNames.FloatArray,
                                  UsdGeom.Tokens.vertex)
        pv.Set(Vt.FloatArray.FromNumpy(values))

    if curves is not None:
        bc = UsdGeom.BasisCurves.Define(stage, f"/{name}/Curvenet")
        bc.CreateTypeAttr(UsdGeom.Tokens.linear)
        bc.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(curve_counts.astype(np.int32)))
        if curve_width is None:
            # Thin enough not to hide the face, thick enough to see.
            curve_width = 0.002 * mesh.bounding_box_diagonal() or 1.0
        bc.CreateWidthsAttr(Vt.FloatArray([float(curve_width)]))
        bc.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        _set_animated(bc.CreatePointsAttr(), bc.CreateExtentAttr(), curve_pts, times, animated,
                      pad=0.5 * float(curve_width))

    with atomic_path(path) as tmp:
        try:
            ok = stage.GetRootLayer().Export(str(tmp))
        except Tf.ErrorException as e:
            raise MeshError(f"{path}: USD could not write the stage ({_usd_reason(e, tmp, path)})") from None
        if not ok:
            raise MeshError(f"{path}: USD could not write the stage")


#: Subset families for each kind of face set (``materialBind`` is what renderers and DCCs bind by).
_FAMILY = {"material": UsdShade.Tokens.materialBind, "group": "group", "object": "object"}
_KIND = {v: k for k, v in _FAMILY.items()}
#: customData key holding a face set's name as the input spelled it (prim names must be identifiers).
_NAME_KEY = "facerig:name"


def _identifier(name: str, taken: set) -> str:
    ident = Tf.MakeValidIdentifier(name) if name else "unnamed"
    out, k = ident, 1
    while out in taken:
        out, k = f"{ident}_{k}", k + 1
    taken.add(out)
    return out


def _write_surface(stage, geom: UsdGeom.Mesh, mesh: PolyMesh, frames: np.ndarray, times, animated: bool,
                   materials_path: str, keep_normals: bool) -> None:
    """UVs (``primvars:st``), normals, face sets (GeomSubsets) and one Material per material name."""
    surf = mesh.surface
    pv_api = UsdGeom.PrimvarsAPI(geom)
    if surf.has_uvs:
        st = pv_api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
        st.Set(Vt.Vec2fArray.FromNumpy(surf.uvs.astype(np.float32)))
        st.SetIndices(Vt.IntArray.FromNumpy(surf.uv_indices.astype(np.int32)))
    if surf.has_normals:
        nv = pv_api.CreatePrimvar("normals", Sdf.ValueTypeNames.Normal3fArray, UsdGeom.Tokens.faceVarying)
        nv.SetIndices(Vt.IntArray.FromNumpy(surf.normal_indices.astype(np.int32)))
        if keep_normals:
            nv.Set(Vt.Vec3fArray.FromNumpy(surf.normals.astype(np.float32)))
        else:
            # The input's normals fit its own pose only: each frame gets them recomputed.
            per_frame = [surf.posed_normals(mesh, fr).astype(np.float32) for fr in frames]
            if not animated or len(frames) == 1:
                nv.Set(Vt.Vec3fArray.FromNumpy(per_frame[0]))
            if animated:
                for n, tc in zip(per_frame, times):
                    nv.Set(Vt.Vec3fArray.FromNumpy(n), tc)
    taken: set = set()
    material_names: set = set()
    materials: dict[str, UsdShade.Material] = {}
    for kind, lab in surf.face_sets.items():
        family = _FAMILY[kind]
        faces = lab.as_dict()
        for label in lab.names:
            sub = UsdGeom.Subset.Define(stage, geom.GetPath().AppendChild(_identifier(label, taken)))
            sub.CreateElementTypeAttr(UsdGeom.Tokens.face)
            sub.CreateFamilyNameAttr(family)
            sub.CreateIndicesAttr(Vt.IntArray.FromNumpy(faces[label].astype(np.int32)))
            sub.GetPrim().SetCustomDataByKey(_NAME_KEY, label)
            if kind == "material":
                if label not in materials:
                    materials[label] = _material(stage, materials_path, label, material_names,
                                                 surf.material_colors.get(label))
                UsdShade.MaterialBindingAPI.Apply(sub.GetPrim()).Bind(materials[label])
        covered = (lab.index >= 0).all()
        UsdGeom.Subset.SetFamilyType(geom, family, UsdGeom.Tokens.partition if covered
                                     else UsdGeom.Tokens.nonOverlapping)
    if materials:
        UsdShade.MaterialBindingAPI.Apply(geom.GetPrim())


def _material(stage, materials_path: str, label: str, taken: set, color=None) -> UsdShade.Material:
    """A Material with a plain UsdPreviewSurface, so every DCC shows the part in its own slot."""
    UsdGeom.Scope.Define(stage, materials_path)
    mat = UsdShade.Material.Define(stage, f"{materials_path}/{_identifier(label, taken)}")
    mat.GetPrim().SetCustomDataByKey(_NAME_KEY, label)
    shader = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("PreviewSurface"))
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.6)
    if color is not None:
        shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(tuple(float(c) for c in color))
    mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return mat


def _set_animated(points_attr, extent_attr, frames: np.ndarray, times, animated: bool, pad: float = 0.0) -> None:
    # A single frame also gets a default value, so readers that ignore time
    # (and static meshes) see the geometry.
    if not animated or len(frames) == 1:
        points_attr.Set(Vt.Vec3fArray.FromNumpy(frames[0]))
        extent_attr.Set(_extent(frames[0], pad))
    if animated:
        for fr, tc in zip(frames, times):
            points_attr.Set(Vt.Vec3fArray.FromNumpy(fr), tc)
            extent_attr.Set(_extent(fr, pad), tc)


def write_mesh_usd(path: str | os.PathLike, mesh: PolyMesh, points=None,
                   primvars: Mapping[str, np.ndarray] | None = None, *,
                   meters_per_unit: float = 0.01, name: str = "face", up_axis: str = "Y") -> None:
    """Write one static mesh as USD, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        ``.usda`` (text), ``.usdc`` (binary) or ``.usd`` (binary).
    mesh : PolyMesh
        The mesh; its points are written as float32.
    points : (N, 3) array_like, optional
        Positions to write instead of ``mesh.points``.
    primvars : mapping of str to (N,) array_like, optional
        Weight maps, written as ``primvars:facerig:<name>`` (float[], vertex).
    meters_per_unit : float
        Stage units; 0.01 means centimetres.
    name : str
        The default prim, ``/<name>``; the mesh is ``/<name>/Mesh``.
    up_axis : {"Y", "Z"}
        The stage's ``upAxis`` (keep the input's, see :func:`stage_info`).

    Raises
    ------
    MeshError
        If a shape is wrong, a value is not finite, or USD cannot write.

    Example
    -------
    >>> write_mesh_usd("neutral.usdc", mesh, primvars={"u": u})  # doctest: +SKIP
    """
    keep_normals = points is None
    if points is not None:
        try:
            mesh = mesh.with_points(points)
        except MeshError as e:
            raise MeshError(f"{path}: {e}") from None
    _write_stage(path, mesh, [mesh.points], animated=False, primvars=primvars, curves=None, curve_width=None,
                 fps=24.0, meters_per_unit=meters_per_unit, start_frame=1, name=name, up_axis=up_axis,
                 keep_normals=keep_normals)


def write_animation(path: str | os.PathLike, mesh: PolyMesh, frames, *,
                    primvars: Mapping[str, np.ndarray] | None = None,
                    curves: Sequence[Sequence[np.ndarray]] | None = None,
                    fps: float = 24.0, meters_per_unit: float = 0.01, start_frame: int = 1,
                    name: str = "face", curve_width: float | None = None, up_axis: str = "Y") -> None:
    """Write an animated mesh (and optionally the animated curvenet) as USD, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        ``.usda``, ``.usdc`` or ``.usd``.
    mesh : PolyMesh
        Connectivity; ``frames`` give the positions.
    frames : (T, N, 3) array_like or sequence of (N, 3) array_like
        Positions per frame; frame ``t`` is time code ``start_frame + t``.
        With a single frame the default value is written too.
    primvars : mapping of str to (N,) array_like, optional
        Weight maps, ``primvars:facerig:<name>`` (float[], vertex), static.
    curves : sequence of sequences of (K, 3) array_like, optional
        Per frame, the curvenet's polylines; the number of curves and of
        points per curve must be the same in every frame. Written as one
        linear ``UsdGeomBasisCurves`` ``/<name>/Curvenet``.
    fps : float
        ``timeCodesPerSecond`` and ``framesPerSecond``.
    meters_per_unit : float
        Stage units; 0.01 means centimetres.
    start_frame : int
        Time code of the first frame.
    name : str
        The default prim ``/<name>`` (Xform); the mesh is ``/<name>/Mesh``.
    curve_width : float, optional
        Constant curve width, default 0.2 % of the mesh's bounding-box diagonal.
    up_axis : {"Y", "Z"}
        The stage's ``upAxis`` (keep the input's, see :func:`stage_info`).

    Raises
    ------
    MeshError
        If a frame or weight map has the wrong shape or a non-finite value.
    CurvenetError
        If the curves are malformed or change topology between frames.

    Example
    -------
    >>> write_animation("smile.usdc", mesh, [mesh.points, posed], fps=24)  # doctest: +SKIP
    """
    _write_stage(path, mesh, frames, animated=True, primvars=primvars, curves=curves,
                 curve_width=curve_width, fps=fps, meters_per_unit=meters_per_unit,
                 start_frame=int(start_frame), name=name, up_axis=up_axis)


class AnimationWriter:
    """Write an animation one frame at a time, as :func:`write_animation` would write it whole.

    For ``.usdc`` / ``.usd`` the stage lives in a crate file next to the
    target and is saved every :attr:`SAVE_EVERY` frames, so memory stays flat
    however long the take; ``.usda`` (text) keeps the samples in memory until
    the end. The file replaces ``path`` only when the block ends without an
    error; an error mid-way leaves nothing behind.

    Parameters
    ----------
    path : str or os.PathLike
        ``.usda``, ``.usdc`` or ``.usd``.
    mesh : PolyMesh
        Connectivity and surface data (UVs, subsets, normals recomputed per frame).
    primvars, fps, meters_per_unit, start_frame, name, curve_width, up_axis
        As for :func:`write_animation`.

    Examples
    --------
    >>> with AnimationWriter("take.usdc", mesh, fps=60) as w:   # doctest: +SKIP
    ...     for points, polylines in frames:
    ...         w.add(points, polylines)
    """

    #: Frames between saves of a crate file (each save moves the samples out of memory).
    SAVE_EVERY = 64

    def __init__(self, path: str | os.PathLike, mesh: PolyMesh, *,
                 primvars: Mapping[str, np.ndarray] | None = None, fps: float = 24.0,
                 meters_per_unit: float = 0.01, start_frame: int = 1, name: str = "face",
                 curve_width: float | None = None, up_axis: str = "Y"):
        self.path = Path(path)
        _check_usd_path(self.path)
        self.mesh = mesh
        self._options = dict(primvars=primvars, fps=fps, meters_per_unit=meters_per_unit,
                             start_frame=int(start_frame), name=name, curve_width=curve_width, up_axis=up_axis)
        self.start = int(start_frame)
        self.count = 0
        self._commit = None
        self._stage = None

    def __enter__(self) -> "AnimationWriter":
        self._commit = atomic_path(self.path)
        self._tmp = self._commit.__enter__()
        return self

    def add(self, points, curves: Sequence[np.ndarray] | None = None) -> None:
        """Append one frame: ``(N, 3)`` points and, if the first frame had them, the curvenet's polylines.

        Raises
        ------
        MeshError, CurvenetError
            For a frame of the wrong shape, non-finite values, or curves that
            change how many there are or how many points each has; naming the
            file and the frame.
        """
        if self._commit is None:
            raise MeshError(f"{self.path}: AnimationWriter.add outside its with block")
        k = self.count
        if k == 0:
            self._first(points, curves)
        else:
            self._next(k, points, curves)
        self.count += 1
        if self._crate and self.count % self.SAVE_EVERY == 0:
            self._stage.Save()

    def _first(self, points, curves) -> None:
        o = self._options
        _write_stage(self._tmp, self.mesh, [points], animated=True, primvars=o["primvars"],
                     curves=None if curves is None else [curves], curve_width=o["curve_width"], fps=o["fps"],
                     meters_per_unit=o["meters_per_unit"], start_frame=o["start_frame"], name=o["name"],
                     up_axis=o["up_axis"])
        self._stage = _open_stage(self._tmp)
        self._crate = self.path.suffix.lower() != ".usda"
        geom = UsdGeom.Mesh(self._stage.GetPrimAtPath(f"/{o['name']}/Mesh"))
        self._points, self._extent = geom.GetPointsAttr(), geom.GetExtentAttr()
        nv = UsdGeom.PrimvarsAPI(geom).GetPrimvar("normals")
        self._normals = nv.GetAttr() if nv and self.mesh.surface.has_normals else None
        self._curves = None
        if curves is not None:
            bc = UsdGeom.BasisCurves(self._stage.GetPrimAtPath(f"/{o['name']}/Curvenet"))
            self._curves = (bc.GetPointsAttr(), bc.GetExtentAttr(), np.asarray(bc.GetCurveVertexCountsAttr().Get()),
                            0.5 * float(bc.GetWidthsAttr().Get()[0]))

    def _next(self, k: int, points, curves) -> None:
        try:
            frame = _frames_array(self.mesh, [points])[0]
            if (curves is None) != (self._curves is None):
                raise CurvenetError(f"frame {k}: curves are given for some frames only")
            if curves is not None:
                counts, pts = _curve_arrays([curves], 1)
                if not np.array_equal(counts, self._curves[2]):
                    raise CurvenetError(f"frame {k}: curve point counts {counts.tolist()} differ from frame 0's "
                                        f"{self._curves[2].tolist()}; the curvenet's sampling must be the same "
                                        "in every frame")
        except (MeshError, CurvenetError) as e:
            raise type(e)(f"{self.path}: {str(e).replace('frame 0', f'frame {k}', 1)}") from None
        tc = Usd.TimeCode(self.start + k)
        self._points.Set(Vt.Vec3fArray.FromNumpy(frame), tc)
        self._extent.Set(_extent(frame), tc)
        if self._normals is not None:
            n = self.mesh.surface.posed_normals(self.mesh, frame).astype(np.float32)
            self._normals.Set(Vt.Vec3fArray.FromNumpy(n), tc)
        if curves is not None:
            self._curves[0].Set(Vt.Vec3fArray.FromNumpy(pts[0]), tc)
            self._curves[1].Set(_extent(pts[0], self._curves[3]), tc)

    def __exit__(self, kind, error, trace) -> bool:
        commit, self._commit = self._commit, None
        try:
            if kind is None:
                if self.count == 0:
                    raise MeshError(f"{self.path}: no frames to write")
                if self.count > 1:
                    # As write_animation writes several frames: time samples only.
                    for attr in (self._points, self._extent, self._normals,
                                 *(self._curves[:2] if self._curves else ())):
                        if attr is not None:
                            attr.ClearDefault()
                self._stage.SetEndTimeCode(self.start + self.count - 1)
                self._stage.Save()
        except BaseException:
            self._release()
            commit.__exit__(*sys.exc_info())
            raise
        self._release()
        return bool(commit.__exit__(kind, error, trace))

    def _release(self) -> None:
        # The layer must be closed before its file is renamed or removed.
        self._stage = self._points = self._extent = self._normals = self._curves = None


# -- reading --------------------------------------------------------------


_OS_REASONS = ("No space left on device", "Disk quota exceeded", "Permission denied",
               "Read-only file system", "File too large", "Input/output error")


def _usd_reason(e: Exception, tmp: Path, path: Path) -> str:
    """One line out of USD's many-line error report, naming the target, not the temporary file."""
    text = str(e)
    for reason in _OS_REASONS:
        if reason in text:
            return reason
    first = next((ln.strip() for ln in text.splitlines() if ln.strip()), "unknown error")
    first = first.replace(str(tmp), str(path))
    return first if len(first) <= 200 else first[:197] + "..."


def _open_stage(path: Path) -> Usd.Stage:
    # A layer still open from an earlier read would be served from the
    # registry as it was; reload it so a file replaced since is seen.
    layer = Sdf.Layer.Find(str(path))
    if layer is not None and not layer.dirty:
        layer.Reload()
    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as e:
        detail = " ".join(str(e).split())
        raise MeshError(f"{path}: not a readable USD file ({detail})") from None
    if stage is None:
        raise MeshError(f"{path}: not a readable USD file")
    return stage


def read_mesh_usd(path: str | os.PathLike, prim: str | None = None) -> PolyMesh:
    """Read a ``UsdGeomMesh`` from a USD file.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.usda``, ``.usdc`` or ``.usd`` file.
    prim : str, optional
        Path of the mesh prim; needed when the stage holds more than one
        mesh (the error lists them).

    Returns
    -------
    PolyMesh
        Points at the default time, or at the first time sample when the
        points have no default value (an animation), in the stage's world
        space: the transforms of the mesh and its parents are applied. The
        stage's units and up axis are given by :func:`stage_info`.

    Raises
    ------
    MeshError
        If the file cannot be opened, has no such mesh or several, or the
        mesh is malformed.

    Example
    -------
    >>> read_mesh_usd("neutral.usdc", prim="/face/Mesh")  # doctest: +SKIP
    """
    path = Path(path)
    stage = _open_stage(path)
    if prim is None:
        meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
        if not meshes:
            raise MeshError(f"{path}: the stage has no UsdGeomMesh")
        if len(meshes) > 1:
            listed = ", ".join(str(p.GetPath()) for p in meshes[:10]) + (", ..." if len(meshes) > 10 else "")
            raise MeshError(f"{path}: the stage has {len(meshes)} meshes ({listed}); choose one "
                            "(prim=, or --prim on the command line)")
        found = meshes[0]
    else:
        if not Sdf.Path.IsValidPathString(prim):
            raise MeshError(f"{path}: {prim!r} is not a valid prim path")
        found = stage.GetPrimAtPath(prim)
        if not found:
            raise MeshError(f"{path}: no prim at {prim}")
        if not found.IsA(UsdGeom.Mesh):
            raise MeshError(f"{path}: {prim} is a {found.GetTypeName() or 'typeless prim'}, not a Mesh")
    geom = UsdGeom.Mesh(found)
    where = f"{path}, {found.GetPath()}"
    pts = geom.GetPointsAttr().Get(Usd.TimeCode.Default())
    if pts is None:
        pts = geom.GetPointsAttr().Get(Usd.TimeCode.EarliestTime())
    counts = geom.GetFaceVertexCountsAttr().Get()
    indices = geom.GetFaceVertexIndicesAttr().Get()
    if pts is None or counts is None or indices is None:
        raise MeshError(f"{where}: the mesh lacks points, faceVertexCounts or faceVertexIndices")
    P = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    # What a DCC shows: the mesh's own and its parents' transforms applied.
    M = np.array(UsdGeom.Xformable(found).ComputeLocalToWorldTransform(Usd.TimeCode.Default()), dtype=np.float64)
    if not np.array_equal(M, np.eye(4)):
        if not np.isfinite(M).all() or abs(np.linalg.det(M[:3, :3])) < 1e-300:
            raise MeshError(f"{where}: the mesh's transform is singular or not finite")
        P = P @ M[:3, :3] + M[3, :3]  # USD matrices act on row vectors
    try:
        mesh = PolyMesh(P, np.asarray(counts), np.asarray(indices))
        surface = _read_surface(geom, mesh, where)
        if surface.has_normals and not np.array_equal(M, np.eye(4)):
            # Normals follow the points into world space by the inverse transpose.
            n = surface.normals @ np.linalg.inv(M[:3, :3]).T
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
            surface = replace(surface, normals=n)
        return mesh.with_surface(surface)
    except MeshError as e:
        raise MeshError(f"{where}: {e}") from None


def _per_corner(mesh: PolyMesh, values, indices, interpolation: str, what: str, where: str):
    """A primvar's values and per-corner indices, whatever its interpolation; None if constant."""
    values = np.asarray(values, dtype=np.float64)
    n_rows = {UsdGeom.Tokens.faceVarying: mesh.face_indices.size, UsdGeom.Tokens.vertex: mesh.n_points,
              UsdGeom.Tokens.varying: mesh.n_points, UsdGeom.Tokens.uniform: mesh.n_faces}.get(interpolation)
    if n_rows is None:
        return None
    idx = np.arange(len(values)) if indices is None or len(indices) == 0 else np.asarray(indices, np.int64)
    if len(idx) != n_rows:
        raise MeshError(f"{where}: {what} has {len(idx)} {interpolation} entries; the mesh needs {n_rows}")
    if idx.size and (idx.min() < 0 or idx.max() >= len(values)):
        raise MeshError(f"{where}: {what} indices name values it does not have ({len(values)})")
    if interpolation in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        idx = idx[mesh.face_indices]
    elif interpolation == UsdGeom.Tokens.uniform:
        idx = idx[mesh.corner_face]
    return values, idx


def _read_surface(geom: UsdGeom.Mesh, mesh: PolyMesh, where: str) -> Surface:
    """st (or another texCoord2f primvar), normals, face subsets and subdivisionScheme of a mesh prim."""
    kw: dict = {}
    pv_api = UsdGeom.PrimvarsAPI(geom)
    st = pv_api.GetPrimvar("st")
    if not (st and st.HasAuthoredValue()):
        st = next((p for p in pv_api.GetPrimvarsWithAuthoredValues()
                   if p.GetTypeName() in (Sdf.ValueTypeNames.TexCoord2fArray, Sdf.ValueTypeNames.Float2Array,
                                          Sdf.ValueTypeNames.TexCoord2dArray)), None)
    if st:
        got = _per_corner(mesh, st.Get(), st.GetIndices(), st.GetInterpolation(), f"primvar {st.GetName()}", where)
        if got is not None:
            kw["uvs"], kw["uv_indices"] = got[0][:, :2], got[1]
    nv = pv_api.GetPrimvar("normals")
    if nv and nv.HasAuthoredValue():
        got = _per_corner(mesh, _first_value(nv.GetAttr()), nv.GetIndices(), nv.GetInterpolation(),
                          "primvars:normals", where)
    elif geom.GetNormalsAttr().HasAuthoredValue():
        got = _per_corner(mesh, _first_value(geom.GetNormalsAttr()), None, geom.GetNormalsInterpolation(),
                          "normals", where)
    else:
        got = None
    if got is not None:
        kw["normals"], kw["normal_indices"] = got
    sets = {}
    colors = {}
    for sub in UsdGeom.Subset.GetAllGeomSubsets(geom):
        kind = _KIND.get(sub.GetFamilyNameAttr().Get())
        if kind is None or sub.GetElementTypeAttr().Get() != UsdGeom.Tokens.face:
            continue
        faces = np.asarray(sub.GetIndicesAttr().Get() or [], dtype=np.int64)
        if faces.size and (faces.min() < 0 or faces.max() >= mesh.n_faces):
            raise MeshError(f"{where}: subset {sub.GetPath().name} names face "
                            f"{int(faces[(faces < 0) | (faces >= mesh.n_faces)][0])}; the mesh has {mesh.n_faces}")
        label = sub.GetPrim().GetCustomDataByKey(_NAME_KEY)
        if not isinstance(label, str):
            bound = UsdShade.MaterialBindingAPI(sub.GetPrim()).GetDirectBinding().GetMaterialPath()
            label = bound.name if kind == "material" and not bound.isEmpty else sub.GetPath().name
        if kind == "material":
            color = _diffuse_color(sub)
            if color is not None:
                colors[label] = color
        names, index = sets.setdefault(kind, ([], np.full(mesh.n_faces, -1, dtype=np.int64)))
        if label not in names:
            names.append(label)
        index[faces] = names.index(label)
    kw["face_sets"] = {k: FaceLabels(tuple(n), i) for k, (n, i) in sets.items()}
    return Surface(**kw, subdivision_scheme=str(geom.GetSubdivisionSchemeAttr().Get()), material_colors=colors)


def _diffuse_color(subset: UsdGeom.Subset):
    """The authored ``diffuseColor`` of the UsdPreviewSurface a subset's material uses, if any."""
    mat = UsdShade.MaterialBindingAPI(subset.GetPrim()).GetDirectBinding().GetMaterial()
    if not mat:
        return None
    shader = mat.ComputeSurfaceSource()[0]
    if not shader:
        return None
    inp = shader.GetInput("diffuseColor")
    value = inp.Get() if inp and inp.GetAttr().HasAuthoredValue() else None
    return None if value is None else tuple(float(c) for c in value)


def _first_value(attr):
    value = attr.Get(Usd.TimeCode.Default())
    return attr.Get(Usd.TimeCode.EarliestTime()) if value is None else value


def stage_info(path: str | os.PathLike) -> dict:
    """The stage metadata a rig keeps for its exports: units and up axis.

    Parameters
    ----------
    path : str or os.PathLike
        A USD file.

    Returns
    -------
    dict
        ``meters_per_unit`` (float, or None when the stage does not author
        it: USD's fallback of centimetres is then only a guess) and
        ``up_axis`` (``"Y"`` or ``"Z"``).

    Example
    -------
    >>> stage_info("head.usda")  # doctest: +SKIP
    {'meters_per_unit': 1.0, 'up_axis': 'Z'}
    """
    path = Path(path)
    stage = _open_stage(path)
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage)) if stage.HasAuthoredMetadata("metersPerUnit") else None
    if mpu is not None and not (np.isfinite(mpu) and mpu > 0):
        raise MeshError(f"{path}: metersPerUnit must be positive, got {mpu}")
    return {"meters_per_unit": mpu, "up_axis": str(UsdGeom.GetStageUpAxis(stage))}


# -- compliance -----------------------------------------------------------


def check_compliance(path: str | os.PathLike) -> list[str]:
    """Check a USD file with USD's own compliance rules.

    Uses ``UsdUtils.ComplianceChecker`` where this USD has it; USD 25.11
    removed it in favour of the validation framework, so otherwise every
    registered ``UsdValidation`` validator is run (as ``usdchecker`` does).

    Parameters
    ----------
    path : str or os.PathLike
        The USD file.

    Returns
    -------
    list of str
        The errors and warnings found; empty when the file is compliant.

    Raises
    ------
    MeshError
        If the file does not exist.

    Example
    -------
    >>> check_compliance("smile.usdc")  # doctest: +SKIP
    []
    """
    path = Path(path)
    if not path.is_file():
        raise MeshError(f"{path}: no such file")
    from pxr import UsdUtils

    checker_cls = getattr(UsdUtils, "ComplianceChecker", None)
    if checker_cls is not None:
        checker = checker_cls(arkit=False, skipARKitRootLayerCheck=False, rootPackageOnly=False,
                              skipVariants=False, verbose=False)
        checker.CheckCompliance(str(path))
        return [str(e) for e in checker.GetErrors()] + [str(e) for e in checker.GetFailedChecks()]

    from pxr import UsdValidation

    stage = _open_stage(path)
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    wanted = (UsdValidation.ValidationErrorType.Error, UsdValidation.ValidationErrorType.Warn)
    return sorted(e.GetErrorAsString() for e in errors if e.GetType() in wanted)
