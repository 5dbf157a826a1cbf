"""ICT-FaceKit's neutral head, shipped with the package.

``rigs/data/ict_neutral.obj.gz`` is ICT-FaceKit's ``generic_neutral_mesh.obj``
(commit da5f95a) byte for byte, gzip-compressed: points, UVs and material
groups are exactly the file's. ``ict_landmarks.json`` holds its landmarks in
the format :func:`rigs.face.build` reads. ICT-FaceKit is MIT-licensed (USC
Institute for Creative Technologies); its notice is
``rigs/data/ICT-FaceKit-LICENSE.txt``. Only the neutral head is shipped, none of
the expression sculpts.
"""

from __future__ import annotations

import gzip
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from facerig.errors import MeshError
from facerig.io import read_json, read_mesh
from facerig.mesh import PolyMesh

DATA = Path(__file__).resolve().parent / "data"
OBJ_GZ = DATA / "ict_neutral.obj.gz"
LANDMARKS = DATA / "ict_landmarks.json"
LICENSE = DATA / "ICT-FaceKit-LICENSE.txt"

# The same line rules as facerig.io's OBJ scan, so faces are counted in its order.
_FACE_OR_MATERIAL = re.compile(rb"^(?:(f)[ \t]|usemtl[ \t]+([^\r\n]*))", re.M)


@dataclass(frozen=True)
class Head:
    """A head mesh with its landmarks and per-face material groups.

    Attributes
    ----------
    mesh : PolyMesh
    landmarks : dict of str → [x, y, z]
        Positions for :func:`rigs.face.build`.
    face_materials : (F,) int array
        Index into ``material_names`` of each face's ``usemtl`` group
        (``""`` for faces before the first ``usemtl``).
    material_names : tuple of str
    """

    mesh: PolyMesh
    landmarks: dict
    face_materials: np.ndarray
    material_names: tuple


def ict_obj_bytes() -> bytes:
    """The shipped ICT-FaceKit neutral OBJ, decompressed (the original file's bytes).

    Examples
    --------
    >>> ict_obj_bytes().count(b"\\nusemtl ")
    12
    """
    return gzip.decompress(OBJ_GZ.read_bytes())


def obj_face_materials(data: bytes) -> tuple[np.ndarray, tuple]:
    """Per-face material groups of an OBJ's text: which ``usemtl`` each ``f`` line follows.

    Parameters
    ----------
    data : bytes
        The OBJ file's contents.

    Returns
    -------
    face_materials : (F,) int array
        Index into ``names`` per face, in the file's face order.
    names : tuple of str
        ``""`` first (faces before any ``usemtl``), then the groups in order of appearance.

    Examples
    --------
    >>> obj = b"v 0 0 0\\nv 1 0 0\\nv 0 1 0\\nf 1 2 3\\nusemtl skin\\nf 1 2 3\\nf 3 2 1\\n"
    >>> idx, names = obj_face_materials(obj)
    >>> idx.tolist(), names
    ([0, 1, 1], ('', 'skin'))
    """
    names = [""]
    lookup = {"": 0}
    current = 0
    out = []
    # One match per face or usemtl line; the loop is over those matches, a
    # C-level regex scan, with only the few usemtl lines doing Python work.
    for m in _FACE_OR_MATERIAL.finditer(data):
        if m.group(1) is None:
            name = m.group(2).strip().decode("utf-8", "replace")
            current = lookup.setdefault(name, len(names))
            if current == len(names):
                names.append(name)
        else:
            out.append(current)
    return np.asarray(out, dtype=np.int64), tuple(names)


def ict_head() -> Head:
    """ICT-FaceKit's neutral head: mesh, landmarks and material groups.

    26,719 points and 26,384 faces in 56 parts (face and back of the head,
    gums and tongue, teeth, eyes, lashes), cm, +y up, looking down +z.

    Returns
    -------
    Head

    Examples
    --------
    >>> head = ict_head()
    >>> head.mesh.n_points, head.mesh.n_faces, len(head.landmarks)
    (26719, 26384, 8)
    >>> head.material_names[head.face_materials[0]]
    'M_Face'
    """
    data = ict_obj_bytes()
    # facerig.io reads OBJ from a path; a private temporary folder holds the copy.
    with tempfile.TemporaryDirectory(prefix="facerig-ict-") as tmp:
        path = Path(tmp) / "generic_neutral_mesh.obj"
        path.write_bytes(data)
        mesh = read_mesh(path)
    face_materials, names = obj_face_materials(data)
    if len(face_materials) != mesh.n_faces:
        raise MeshError(f"{OBJ_GZ}: {len(face_materials)} faces under usemtl groups, "
                         f"but the mesh has {mesh.n_faces}")
    landmarks = read_json(LANDMARKS)["landmarks"]
    return Head(mesh, {k: [float(x) for x in v] for k, v in landmarks.items()},
                face_materials, names)
