"""facerig: face rigs from curvenets.

Curvenet parametrization (Talbot, Sheffler, de Goes 2026) and the Profile
Mover (de Goes, Sheffler, Fleischer 2022), as an open Python framework.
"""

from .binding import Binding
from .curvenet import Curvenet
from .errors import CurvenetError, FacerigError, FormatError, GraphError, MeshError, RigError
from .graph import Graph, Node, Port, PortType, node_type, register_node, register_port_type
from .io import read_mesh, write_mesh
from .laplacian import polygon_laplacian
from .mesh import PolyMesh
from .parametrize import Parametrization, parametrize
from .remap import RemapNode, RemapSpline  # imported for its "spline" port type and "Remap" node
from .rig import Control, Rig

__version__ = "0.1.0"


def __getattr__(name: str):
    # facerig.plot pulls in matplotlib (half a second): loaded on first use, not with the package.
    if name == "plot":
        import importlib
        return importlib.import_module(".plot", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "PolyMesh", "read_mesh", "write_mesh", "polygon_laplacian",
    "Curvenet", "Binding", "parametrize", "Parametrization", "plot",
    "Graph", "Node", "Port", "PortType", "node_type", "register_node", "register_port_type",
    "RemapSpline", "RemapNode", "Control", "Rig",
    "FacerigError", "MeshError", "CurvenetError", "FormatError", "GraphError", "RigError",
]
