"""Exceptions raised by facerig.

Every error facerig raises for bad input derives from :class:`FacerigError`
and says what is wrong and where (file, line, point index, curve, component),
so the command line can print one clear line instead of a traceback.
"""


class FacerigError(ValueError):
    """Base class for facerig's input errors."""


class MeshError(FacerigError):
    """A mesh is malformed or cannot be read or written."""


class CurvenetError(FacerigError):
    """A curvenet, its curves or its weight maps are malformed."""


class FormatError(FacerigError):
    """A facerig file (curvenet, rig, landmarks) is invalid."""


class GraphError(FacerigError):
    """A node graph is wired or driven wrongly."""


class RigError(FacerigError):
    """A rig is built or posed with bad input."""
