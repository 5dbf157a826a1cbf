"""ARKit's mouth and jaw blendshape names, as control values of the face rig.

Face capture (ARKit, Live Link Face) reports 52 blendshape weights per frame.
The face rig answers the mouth and jaw ones: each name is a set of control
values reached at weight 1, and a frame's weights blend them linearly, as
blendshapes would. ``_L`` is the character's left (+x), as ICT-FaceKit names
its sculpts.

Live Link Face's CSV spells the same shapes differently (``MouthSmileLeft``
for ``mouthSmile_L``); :func:`canonical_name` maps either spelling to ARKit's.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from facerig.errors import RigError

#: Every ARKit mouth and jaw shape, in ARKit's own spelling.
ARKIT_SHAPES = (
    "jawOpen", "jawForward", "jawLeft", "jawRight",
    "mouthClose", "mouthFunnel", "mouthPucker", "mouthLeft", "mouthRight",
    "mouthSmile_L", "mouthSmile_R", "mouthFrown_L", "mouthFrown_R",
    "mouthDimple_L", "mouthDimple_R", "mouthStretch_L", "mouthStretch_R",
    "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper",
    "mouthPress_L", "mouthPress_R", "mouthLowerDown_L", "mouthLowerDown_R",
    "mouthUpperUp_L", "mouthUpperUp_R",
)

#: ARKit shape → the face rig's control values at weight 1. Every shape has one:
#: each is also a named expression of a face rig (``rig.pose_expression("mouthClose")``).
ARKIT = {
    "jawOpen": {"jaw_open": 1.0},
    "jawForward": {"jaw_forward": 1.0},
    "jawLeft": {"jaw_side": 1.0},
    "jawRight": {"jaw_side": -1.0},
    "mouthClose": {"mouth_close": 1.0},
    "mouthFunnel": {"funnel": 1.0},
    "mouthPucker": {"pucker": 1.0},
    "mouthLeft": {"mouth_side": 1.0},
    "mouthRight": {"mouth_side": -1.0},
    "mouthSmile_L": {"smile_l": 1.0},
    "mouthSmile_R": {"smile_r": 1.0},
    "mouthFrown_L": {"frown_l": 1.0},
    "mouthFrown_R": {"frown_r": 1.0},
    "mouthDimple_L": {"dimple_l": 1.0},
    "mouthDimple_R": {"dimple_r": 1.0},
    "mouthStretch_L": {"lip_stretch_l": 1.0},
    "mouthStretch_R": {"lip_stretch_r": 1.0},
    "mouthRollLower": {"roll_lower": 1.0},
    "mouthRollUpper": {"roll_upper": 1.0},
    "mouthShrugLower": {"shrug_lower": 1.0},
    "mouthShrugUpper": {"shrug_upper": 1.0},
    "mouthPress_L": {"press_l": 1.0},
    "mouthPress_R": {"press_r": 1.0},
    "mouthLowerDown_L": {"lower_lip_depress_l": 1.0},
    "mouthLowerDown_R": {"lower_lip_depress_r": 1.0},
    "mouthUpperUp_L": {"upper_lip_raise_l": 1.0},
    "mouthUpperUp_R": {"upper_lip_raise_r": 1.0},
}

#: Shapes ARKit defines on top of another: ``mouthClose`` is the lips sealed
#: over ``jawOpen`` (alone it drives the lower lip up through the upper). A
#: named expression poses the base too; a capture frame's weights carry both.
ARKIT_BASE = {"mouthClose": {"jaw_open": 1.0}}


def arkit_expression(shape: str) -> dict[str, float]:
    """The control values of an ARKit shape as a pose of its own: its base, then its table values.

    Parameters
    ----------
    shape : str
        An ARKit shape (either spelling).

    Returns
    -------
    dict of str to float

    Raises
    ------
    RigError
        If it is not an ARKit mouth or jaw shape.

    Examples
    --------
    >>> arkit_expression("mouthClose")
    {'jaw_open': 1.0, 'mouth_close': 1.0}
    >>> arkit_expression("MouthSmileLeft")
    {'smile_l': 1.0}
    """
    name = canonical_name(shape)
    if name not in ARKIT:
        raise RigError(f"{shape!r} is not an ARKit mouth or jaw shape; shapes: {', '.join(ARKIT_SHAPES)}")
    return {**ARKIT_BASE.get(name, {}), **ARKIT[name]}


_BY_LOWER = {name.lower(): name for name in ARKIT_SHAPES}


def canonical_name(name: str) -> str | None:
    """ARKit's spelling of a blendshape name, or None if it is not a mouth or jaw shape.

    Accepts ARKit's names (``mouthSmile_L``) and Live Link Face's CSV headers
    (``MouthSmileLeft``), in any letter case.

    Parameters
    ----------
    name : str
        A blendshape name.

    Returns
    -------
    str or None

    Examples
    --------
    >>> canonical_name("MouthSmileLeft"), canonical_name("JawLeft"), canonical_name("EyeBlinkLeft")
    ('mouthSmile_L', 'jawLeft', None)
    """
    key = name.strip().lower()
    if key in _BY_LOWER:
        return _BY_LOWER[key]
    for side, suffix in (("left", "_l"), ("right", "_r")):
        if key.endswith(side):
            return _BY_LOWER.get(key[:-len(side)] + suffix)
    return None


def arkit_controls(weights: Mapping[str, float], table: Mapping[str, Mapping[str, float]] = ARKIT,
                   ranges: Mapping[str, tuple[float, float]] | None = None) -> dict[str, float]:
    """Blend ARKit weights into control values: Σ weight × the shape's values, clipped to range.

    Parameters
    ----------
    weights : mapping of str to float
        ARKit shape (either spelling, see :func:`canonical_name`) → weight.
        Names that are not mouth or jaw shapes are ignored.
    table : mapping, optional
        Shape → control values at weight 1 (default :data:`ARKIT`).
    ranges : mapping of str to (float, float), optional
        Control → (minimum, maximum); values are clipped to it.

    Returns
    -------
    dict of str to float
        Control → value, for the controls any given shape drives.

    Raises
    ------
    RigError
        A weight that is not a finite number, naming the shape.

    Examples
    --------
    >>> arkit_controls({"JawOpen": 0.5, "MouthSmileLeft": 1.0, "EyeBlinkLeft": 1.0})
    {'jaw_open': 0.5, 'smile_l': 1.0}
    >>> arkit_controls({"mouthPress_L": 1.0, "mouthRollUpper": 0.5})
    {'press_l': 1.0, 'roll_upper': 0.5}
    """
    out: dict[str, float] = {}
    for name, w in weights.items():
        shape = canonical_name(name)
        if shape is None or shape not in table:
            continue
        try:
            w = float(w)
        except (TypeError, ValueError, OverflowError):
            raise RigError(f"ARKit weight {name!r} is not a number: {w!r}") from None
        if not np.isfinite(w):
            raise RigError(f"ARKit weight {name!r} is not finite: {w!r}")
        for control, value in table[shape].items():
            out[control] = out.get(control, 0.0) + w * value
    if ranges:
        out = {k: float(np.clip(v, *ranges[k])) if k in ranges else v for k, v in out.items()}
    return out
