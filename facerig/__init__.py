"""facerig: face rigs from curvenets.

Curvenet parametrization (Talbot, Sheffler, de Goes 2026) and the Profile
Mover (de Goes, Sheffler, Fleischer 2022), as an open Python framework.
"""

from .errors import CurvenetError, FacerigError, FormatError, GraphError, MeshError, RigError
from .mesh import PolyMesh

__version__ = "0.1.0"

__all__ = [
    "PolyMesh",
    "FacerigError", "MeshError", "CurvenetError", "FormatError", "GraphError", "RigError",
]
