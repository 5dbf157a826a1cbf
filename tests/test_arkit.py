"""ARKit names: both spellings, the blend, and that every name drives real controls."""

import pytest

from facerig.errors import RigError
from rigs.face import CONTROLS
from rigs.face.arkit import ARKIT, ARKIT_SHAPES, arkit_controls, canonical_name


def test_live_link_and_arkit_spellings_agree():
    for shape in ARKIT_SHAPES:
        live = shape[0].upper() + shape[1:]
        live = live.replace("_L", "Left").replace("_R", "Right")
        assert canonical_name(live) == shape
        assert canonical_name(shape) == shape
        assert canonical_name(shape.upper()) == shape
    assert canonical_name("JawLeft") == "jawLeft" and canonical_name("MouthRight") == "mouthRight"
    assert canonical_name("EyeBlinkLeft") is None and canonical_name("HeadYaw") is None


def test_table_names_real_controls_in_range():
    by_name = {c.name: c for c in CONTROLS}
    for shape, values in ARKIT.items():
        assert shape in ARKIT_SHAPES
        for control, v in values.items():
            assert control in by_name, (shape, control)
            assert by_name[control].min <= v <= by_name[control].max


def test_blend_is_linear_and_clipped():
    got = arkit_controls({"jawLeft": 0.25, "jawRight": 0.75, "MouthSmileLeft": 0.5})
    assert got == pytest.approx({"jaw_side": -0.5, "smile_l": 0.5})
    got = arkit_controls({"jawOpen": 3.0}, ranges={"jaw_open": (0.0, 1.0)})
    assert got == {"jaw_open": 1.0}


def test_bad_weight_names_the_shape():
    with pytest.raises(RigError, match="JawOpen"):
        arkit_controls({"JawOpen": "wide"})
    with pytest.raises(RigError, match="not finite"):
        arkit_controls({"JawOpen": float("nan")})
