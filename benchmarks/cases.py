"""The meshes the benchmarks run on: the built-in face at a size, and the ICT head."""

from __future__ import annotations

import os
from pathlib import Path

from facerig.io import read_mesh
from facerig.mesh import PolyMesh
from rigs import default_face, default_landmarks
from rigs.face import find_lip_seam, open_mouth, read_landmarks, refit_template

ROOT = Path(__file__).resolve().parents[1]
ASSETS = Path(os.environ.get("FACERIG_ASSETS", ROOT.parent / "shared" / "assets"))
ICT = ASSETS / "ict_facekit"
RESULTS = Path(__file__).resolve().parent / "results"
SIZES = (5000, 25000, 100000, 400000)


def load_case(size: str) -> tuple[str, PolyMesh, dict]:
    """A face to benchmark: ``"ict"`` or a target point count of the built-in face.

    Returns
    -------
    label : str
    mesh : PolyMesh
        The neutral, as given to ``rigs.face.build``.
    landmarks : dict
    """
    if size == "ict":
        return ("ICT head", read_mesh(ICT / "generic_neutral_mesh.obj"),
                read_landmarks(ICT / "landmarks.json"))
    mesh = default_face(int(size))
    return f"built-in face ({int(size) // 1000}k)", mesh, default_landmarks(mesh)


def template_net(mesh: PolyMesh, landmarks: dict):
    """The face template curvenet refit on ``mesh`` (the mouth opened along its seam).

    Returns
    -------
    opened : PolyMesh
    net : Curvenet
    """
    seam = find_lip_seam(mesh, landmarks)
    opened, _ = open_mouth(mesh, seam)
    net, _ = refit_template(opened, landmarks, seam)
    return opened, net
