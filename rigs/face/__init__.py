"""The face rig: mouth, lips and jaw on any face from a few landmarks."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from facerig.errors import FormatError, RigError
from facerig.graph import is_real_number
from facerig.io import read_json
from facerig.mesh import PolyMesh

from .rig import CONTROLS, EXPRESSIONS, FaceRig, assemble, load
from . import corrective  # noqa: F401  (registers the corrective node type for loading)
from .seam import (SEAM_LANDMARKS, LipSeam, check_mouth_open, find_lip_seam, landmark_vertices, mouth_interior,
                   open_mouth)
from .template import MAPS, MouthFrame, mouth_frame, refit_template

LANDMARKS = ("mouth_corner_l", "mouth_corner_r", "upper_lip_center", "lower_lip_center",
             "upper_lip_top", "lower_lip_bottom", "chin", "nose_tip")


#: Length units by name, in metres.
UNITS = {"mm": 0.001, "cm": 0.01, "dm": 0.1, "m": 1.0, "in": 0.0254, "ft": 0.3048}
#: The units the rig's settings are tuned in (the paper's): κ = 100 × the
#: mean edge *in centimetres*, so a face in any units gets the same rig, scaled.
REFERENCE_METERS_PER_UNIT = 0.01


def meters_per_unit(units) -> float:
    """Metres per mesh unit, from a unit name (``"mm"``, ``"cm"``, ``"dm"``, ``"m"``, ``"in"``, ``"ft"``)
    or a positive number of metres.

    Raises
    ------
    RigError
        For an unknown name or a number that is not positive and finite.

    Example
    -------
    >>> meters_per_unit("mm"), meters_per_unit(0.01)
    (0.001, 0.01)
    """
    if isinstance(units, str):
        if units.strip().lower() not in UNITS:
            raise RigError(f"unknown units {units!r}; known: {', '.join(UNITS)} (or metres per unit as a number)")
        return UNITS[units.strip().lower()]
    if is_real_number(units) and 0 < units < 1e300:
        return float(units)
    raise RigError(f"units must be a unit name ({', '.join(UNITS)}) or a positive number of metres, got {units!r}")


def _read_landmarks(path) -> tuple[dict, float | None]:
    data = read_json(path)
    lm = data.get("landmarks") if isinstance(data, dict) else None
    if not isinstance(lm, dict):
        raise FormatError(f"{path}: field 'landmarks' must be an object of name → [x, y, z]")
    units = data.get("units")
    if units is None:
        return lm, None
    try:
        return lm, meters_per_unit(units)
    except RigError as e:
        raise FormatError(f"{path}: field 'units': {e}") from None


def read_landmarks(path) -> dict:
    """Read a landmarks JSON file (``{"units": ..., "landmarks": {name: [x, y, z]}}``).

    The ``units`` (see :func:`meters_per_unit`) are checked here and used by
    :func:`build` when given a file.

    Raises
    ------
    FormatError
        Naming the file and what is wrong.
    """
    return _read_landmarks(path)[0]


def _check_sides(lm: dict) -> None:
    """Refuse left/right corners given the wrong way round, by what it does to the frame.

    With the corners right, x (right → left corner) × y (lip bottom → top)
    points out of the face, so the nose, lips and chin lie in front of the
    corners; swapped, every one of them lies behind. This needs only the
    landmarks, not the mesh's orientation or units.
    """
    left, right = (np.asarray(lm[k], float) for k in ("mouth_corner_l", "mouth_corner_r"))
    x = left - right
    y = np.asarray(lm["upper_lip_top"], float) - np.asarray(lm["lower_lip_bottom"], float)
    z = np.cross(x, y)
    if not np.linalg.norm(z) > 0:
        return  # coincident corners or a flat mouth: mouth_frame names it
    front = ("nose_tip", "upper_lip_top", "upper_lip_center", "lower_lip_center", "chin")
    depth = np.array([(np.asarray(lm[k], float) - 0.5 * (left + right)) @ z for k in front])
    if (depth < 0).sum() > len(front) // 2:
        raise RigError("the mouth corners look swapped: with mouth_corner_l at the character's left "
                       "(+x of the face) the nose, lips and chin lie in front of the corners, but with "
                       f"these landmarks {', '.join(k for k, d in zip(front, depth) if d < 0)} lie behind "
                       "them; exchange mouth_corner_l and mouth_corner_r")


def reverse_faces(mesh: PolyMesh) -> PolyMesh:
    """The mesh with every face wound the other way (each keeps its first corner).

    Example
    -------
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
    >>> reverse_faces(m).face_indices.tolist()
    [0, 3, 2, 1]
    """
    counts = mesh.face_counts
    start = mesh.face_offsets[:-1][mesh.corner_face]
    n = counts[mesh.corner_face]
    order = start + (n - (np.arange(len(mesh.face_indices)) - start)) % n
    # UVs and normals are per corner: they turn with the corners.
    return PolyMesh(mesh.points, counts, mesh.face_indices[order], surface=mesh.surface.reorder_corners(order))


def _orient(mesh: PolyMesh, lm: dict, comp: int) -> PolyMesh:
    """The mesh wound so that the skin around the mouth faces out of the face (with a warning
    when it had to be reversed): the Profile Mover's frames follow the normals, so an
    inside-out face would otherwise rig differently."""
    frame = mouth_frame(lm)
    A = mesh.face_vector_areas()
    q = frame.to_local(mesh.face_centroids())
    a = frame.half_width
    near = ((mesh.face_components == comp) & (np.abs(q[:, 0]) < 2.5 * a) & (q[:, 1] < frame.nose)
            & (q[:, 1] > -frame.chin) & (q[:, 2] > -0.5 * a))
    outward = float((A[near] @ frame.z).sum())
    if outward >= 0:
        return mesh
    warnings.warn("the mesh's faces are wound inward (the skin's normals point into the head); "
                  "rigging it with every face reversed, so the rig and its exports are wound outward",
                  stacklevel=3)
    return reverse_faces(mesh)


def build(mesh: PolyMesh, landmarks, kappa: float | None = None, density: float = 5.0,
          contact: bool = True, untangle: bool = True, units=None, up_axis: str | None = None) -> FaceRig:
    """Build the mouth / lip / jaw rig on a face.

    Parameters
    ----------
    mesh : PolyMesh
        The neutral face (any polygons, any number of parts).
    landmarks : dict or path
        The landmarks (see DESIGN.md), or a landmarks JSON file.
    kappa, density
        Parametrization settings. ``kappa`` defaults to 100 × the mean edge
        length in centimetres (whatever the mesh's units), so that the same
        face in mm, cm or m gives the same rig, scaled.
    contact : bool
        End the graph with the lip-contact node (:mod:`deformers.contact`),
        which pushes lips a pose drives into each other back out. It costs
        about as much as the Profile Mover on the ICT head: leave it out for
        the fastest interactive posing.
    untangle : bool
        End the graph with the untangle node (:mod:`deformers.untangle`),
        which relaxes skin a pose folds through itself. It tests the moved
        skin for crossings every pose (8–10 ms on the ICT head; 20–50 ms
        where it relaxes a fold).

    units : str or float, optional
        The mesh's units (a name of :data:`UNITS` or metres per unit). By
        default the landmarks file's ``units``, else centimetres. Kept in the
        rig (``metadata["meters_per_unit"]``) for its exports.
    up_axis : {"Y", "Z"}, optional
        The up axis of the stage the mesh came from, kept
        (``metadata["up_axis"]``, default ``"Y"``) so USD exports keep it. The
        rig itself takes its axes from the landmarks.

    Returns
    -------
    FaceRig

    Raises
    ------
    RigError
        A landmark is missing or off the mesh, no lip seam joins them, or the
        units are unknown or contradict the landmarks file's.

    Examples
    --------
    >>> from rigs import default_face, default_landmarks
    >>> rig = build(default_face(2000), default_landmarks(default_face(2000)))
    >>> rig.pose().shape == (rig.mesh.n_points, 3)
    True
    """
    file_mpu = None
    if isinstance(landmarks, (str, Path)):
        lm, file_mpu = _read_landmarks(landmarks)
    else:
        lm = dict(landmarks)
    mpu = None if units is None else meters_per_unit(units)
    if mpu is not None and file_mpu is not None and not np.isclose(mpu, file_mpu, rtol=1e-9):
        raise RigError(f"the mesh's units ({mpu:g} m) contradict the landmarks file's ({file_mpu:g} m)")
    mpu = mpu or file_mpu or REFERENCE_METERS_PER_UNIT
    if up_axis not in (None, "Y", "Z"):
        raise RigError(f"up_axis must be 'Y' or 'Z', got {up_axis!r}")
    missing = [k for k in LANDMARKS if k not in lm]
    if missing:
        raise RigError(f"landmarks missing: {', '.join(missing)}")
    for k in LANDMARKS:
        # Checked here, before anything is derived from them: a NaN would
        # surface later as a misleading "landmarks out of order".
        try:
            p = np.asarray(lm[k], dtype=float)
        except (TypeError, ValueError):
            p = None
        if p is None or p.shape != (3,) or not np.isfinite(p).all():
            raise RigError(f"landmark '{k}' must be three finite numbers [x, y, z], got {lm[k]!r}")
    _check_sides(lm)
    seam = find_lip_seam(mesh, lm)
    # After the seam search, which checks the landmarks lie on the mesh; the
    # seam is points, so it holds for the reversed mesh too.
    mesh = _orient(mesh, lm, int(mesh.components[seam.upper[0]]))
    opened, removed = open_mouth(mesh, seam)
    frame = mouth_frame(lm)
    check_mouth_open(opened, seam, frame.z, frame.half_width)
    net, frame = refit_template(opened, lm, seam)
    lv = landmark_vertices(opened, lm, names=LANDMARKS)
    meta = {"landmark_vertices": lv, "removed_faces": removed.tolist(),
            "seam_upper": seam.upper.tolist(), "seam_lower": seam.lower.tolist(), "meters_per_unit": mpu,
            "up_axis": up_axis or "Y"}
    if kappa is None:
        # κ weighs the curves against the Laplacian, which has no length
        # scale: taken in the reference units, it is the same in any units.
        kappa = 100.0 * opened.mean_edge_length() * mpu / REFERENCE_METERS_PER_UNIT
    return assemble(opened, net, frame, meta, kappa=kappa, density=density, contact=contact, untangle=untangle)


__all__ = ["build", "load", "read_landmarks", "meters_per_unit", "UNITS", "FaceRig", "CONTROLS", "EXPRESSIONS", "MAPS",
           "find_lip_seam", "open_mouth", "refit_template", "mouth_frame", "LipSeam", "MouthFrame",
           "landmark_vertices", "SEAM_LANDMARKS", "assemble", "mouth_interior"]
