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
import tempfile
from dataclasses import dataclass
from pathlib import Path


from facerig.io import read_json, read_mesh
from facerig.mesh import PolyMesh

DATA = Path(__file__).resolve().parent / "data"
OBJ_GZ = DATA / "ict_neutral.obj.gz"
LANDMARKS = DATA / "ict_landmarks.json"
LICENSE = DATA / "ICT-FaceKit-LICENSE.txt"



@dataclass(frozen=True)
class Head:
    """A head mesh (its material groups in ``mesh.surface``) with its landmarks.

    Attributes
    ----------
    mesh : PolyMesh
    landmarks : dict of str → [x, y, z]
        Positions for :func:`rigs.face.build`.
    """

    mesh: PolyMesh
    landmarks: dict


def ict_obj_bytes() -> bytes:
    """The shipped ICT-FaceKit neutral OBJ, decompressed (the original file's bytes).

    Examples
    --------
    >>> ict_obj_bytes().count(b"\\nusemtl ")
    12
    """
    return gzip.decompress(OBJ_GZ.read_bytes())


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
    >>> groups = head.mesh.surface.face_sets["material"]; groups.names[groups.index[0]]
    'M_Face'
    """
    data = ict_obj_bytes()
    # facerig.io reads OBJ from a path; a private temporary folder holds the copy.
    with tempfile.TemporaryDirectory(prefix="facerig-ict-") as tmp:
        path = Path(tmp) / "generic_neutral_mesh.obj"
        path.write_bytes(data)
        mesh = read_mesh(path)
    landmarks = read_json(LANDMARKS)["landmarks"]
    return Head(mesh, {k: [float(x) for x in v] for k, v in landmarks.items()})
