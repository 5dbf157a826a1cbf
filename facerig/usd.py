"""Rig output as USD: meshes, animation, weight maps and the curvenet.

The layout (see DESIGN.md, "Formats"): a stage with ``upAxis`` Y and
``metersPerUnit`` from the mesh units (0.01, centimetres, by default); a
default prim ``/<name>`` (``Xform``) holding

- ``Mesh`` (``UsdGeomMesh``): ``faceVertexCounts``/``faceVertexIndices``,
  ``points`` and ``extent`` (time-sampled for animation), subdivision
  ``none``, weight maps as vertex primvars ``primvars:facerig:<map>``;
- ``Curvenet`` (``UsdGeomBasisCurves``, linear), the dense curve samples.

Stages are built in memory and exported to a temporary file that replaces
the target only once written (:func:`facerig.io.atomic_path`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, Vt

from .errors import CurvenetError, MeshError
from .io import USD_EXTENSIONS, atomic_path
from .mesh import PolyMesh

__all__ = ["write_animation", "write_mesh_usd", "read_mesh_usd", "check_compliance"]

_PRIMVAR_NAMESPACE = "facerig"


# -- validation -----------------------------------------------------------


def _check_usd_path(path: Path) -> None:
    if path.suffix.lower() not in USD_EXTENSIONS:
        raise MeshError(f"{path}: not a USD file name; use one of {', '.join(USD_EXTENSIONS)}")


def _check_name(name: str, what: str) -> None:
    if not Sdf.Path.IsValidIdentifier(name):
        raise MeshError(f"{what} {name!r} is not a valid USD identifier (letters, digits, '_', not starting with a digit)")


def _frames_array(mesh: PolyMesh, frames) -> np.ndarray:
    """(T, N, 3) float32 positions, with errors naming the offending frame."""
    n = mesh.n_points
    if isinstance(frames, np.ndarray) and frames.ndim != 3:
        raise MeshError(f"frames must be a (T, {n}, 3) array or a sequence of ({n}, 3) arrays, got shape {frames.shape}")
    frames = list(frames)
    if not frames:
        raise MeshError("no frames to write")
    arrays = []
    for t, fr in enumerate(frames):
        a = np.asarray(fr, dtype=np.float64)
        if a.shape != (n, 3):
            raise MeshError(f"frame {t} has shape {a.shape}; the mesh needs ({n}, 3)")
        arrays.append(a)
    out = np.stack(arrays)
    bad = ~np.isfinite(out).all(axis=2)
    if bad.any():
        t, i = (int(v) for v in np.argwhere(bad)[0])
        raise MeshError(f"frame {t}, point {i} has a non-finite coordinate {out[t, i].tolist()}")
    return out.astype(np.float32)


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
                 curve_width, fps, meters_per_unit, start_frame, name, up_axis="Y") -> None:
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
    geom.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    _set_animated(geom.CreatePointsAttr(), geom.CreateExtentAttr(), frames, times, animated)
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
    if points is not None:
        try:
            mesh = mesh.with_points(points)
        except MeshError as e:
            raise MeshError(f"{path}: {e}") from None
    _write_stage(path, mesh, [mesh.points], animated=False, primvars=primvars, curves=None, curve_width=None,
                 fps=24.0, meters_per_unit=meters_per_unit, start_frame=1, name=name, up_axis=up_axis)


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
        return PolyMesh(P, np.asarray(counts), np.asarray(indices))
    except MeshError as e:
        raise MeshError(f"{where}: {e}") from None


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
