"""The mouth / lip / jaw face rig as a node graph.

::

    NetMaps ──► Remap (jaw, reaches, sides, upper, surface) ──► MouthPoser ──► ProfileMover ──► FaceOutput ──► LipContact ──► Untangle
       │                                 JawNode ─────────────────┘   (skinned curvenet)           ▲
       └──► Parametrize (maps on the mesh) ──► Remap (gate) ──────────────────────────────────────┘

Controls are graph inputs: the jaw channels drive a :class:`deformers.skin.JawNode`
whose transform skins the curvenet's control points; lip and corner controls
add offsets weighted by remapped curvenet maps; the Profile Mover carries the
posed net to the surface; a remapped ``radial`` map gates the result so
nothing beyond the anchor loop moves, and mesh parts no curve reaches
(teeth, gums) follow the jaw rigidly or stay still. Last, a
:class:`deformers.contact.LipContact` pushes lip skin the pose drove through
the other lip (or a lip's inner wall through its outer skin) back out, and
:class:`deformers.untangle.Untangle` relaxes skin folded through itself.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Mapping

import numpy as np

from deformers.contact import LipContact, LipContactNode, lip_flags
from deformers.profile_mover import ProfileMover, ProfileMoverNode
from deformers.skin import JawDriver, JawNode, Skeleton, SkinWeights, held_jaw_weights, skin
from deformers.untangle import Untangle, UntangleNode
from facerig.binding import Binding
from facerig.curvenet import Curvenet
from facerig.errors import CurvenetError, FormatError, MeshError, RigError
from facerig.graph import Graph, Node, Port, is_real_number, loading, register_node
from facerig.mesh import PolyMesh
from facerig.parametrize import Parametrization
from facerig.remap import RemapNode, RemapSpline
from facerig.rig import Control, Rig
from facerig.surface import Surface

from .template import MAPS, MouthFrame

LIP_CONTROLS = (
    "mouth_side", "smile_l", "smile_r", "frown_l", "frown_r", "pucker", "funnel",
    "upper_lip_raise_l", "upper_lip_raise_r", "lower_lip_depress_l", "lower_lip_depress_r",
    "lip_press", "lip_stretch_l", "lip_stretch_r", "lips_part",
    "mouth_close", "roll_upper", "roll_lower", "shrug_upper", "shrug_lower",
    "press_l", "press_r", "dimple_l", "dimple_r",
)

CONTROLS = [
    Control("jaw_open", 0.0, 0.0, 1.0, doc="open the jaw (about 20° at 1)"),
    Control("jaw_side", 0.0, -1.0, 1.0, doc="jaw to the character's left (+) or right (−)"),
    Control("jaw_forward", 0.0, -1.0, 1.0, doc="jaw forward (+) or back (−)"),
    Control("mouth_side", 0.0, -1.0, 1.0, doc="the whole mouth to the left (+) or right (−)"),
    *[Control(n, 0.0, 0.0, 1.0) for n in LIP_CONTROLS[1:15]],
    Control("mouth_close", 0.0, 0.0, 1.0, doc="seal the lips over an open jaw (at 1 they undo a full jaw_open)"),
    Control("roll_upper", 0.0, -1.0, 1.0, doc="roll the upper lip in over the teeth (+) or out (−)"),
    Control("roll_lower", 0.0, -1.0, 1.0, doc="roll the lower lip in over the teeth (+) or out (−)"),
    Control("shrug_upper", 0.0, 0.0, 1.0, doc="push the upper lip up and out"),
    Control("shrug_lower", 0.0, 0.0, 1.0, doc="push the lower lip and chin pad up and out"),
    Control("press_l", 0.0, 0.0, 1.0, doc="press the lips together on the left (press_l + press_r = lip_press)"),
    Control("press_r", 0.0, 0.0, 1.0, doc="press the lips together on the right"),
    Control("dimple_l", 0.0, 0.0, 1.0, doc="pull the left corner back into the cheek"),
    Control("dimple_r", 0.0, 0.0, 1.0, doc="pull the right corner back into the cheek"),
]

EXPRESSIONS = {
    "neutral": {},
    "smile": {"smile_l": 1.0, "smile_r": 1.0},
    "frown": {"frown_l": 1.0, "frown_r": 1.0},
    "ah": {"jaw_open": 1.0, "lips_part": 0.3},
    "oo": {"pucker": 1.0, "jaw_open": 0.15},
    "ee": {"lip_stretch_l": 1.0, "lip_stretch_r": 1.0, "smile_l": 0.3, "smile_r": 0.3, "jaw_open": 0.1},
    "funnel": {"funnel": 1.0, "jaw_open": 0.25},
    "sneer": {"upper_lip_raise_l": 1.0, "lips_part": 0.2},
    "snarl": {"upper_lip_raise_l": 1.0, "upper_lip_raise_r": 1.0, "lower_lip_depress_l": 0.6,
              "lower_lip_depress_r": 0.6, "jaw_open": 0.15},
    "surprise": {"jaw_open": 0.6, "funnel": 0.4},
    "jaw_left": {"jaw_side": 1.0, "jaw_open": 0.1},
    "jaw_right": {"jaw_side": -1.0, "jaw_open": 0.1},
    "lip_press": {"lip_press": 1.0},
}

#: The default remap splines: (node name, the net map it reads, keys).
NET_REMAPS = {
    # Over all of v: a step over 0.2–0.8 concentrated the lips' shear at the corners.
    "jaw_weight": ("v", [(0.0, 1.0, "smooth"), (1.0, 0.0, "smooth")]),
    "jaw_reach": ("radial", [(1.4, 1.0, "smooth"), (2.0, 0.0, "smooth")]),
    "lip_reach": ("radial", [(0.0, 1.0, "smooth"), (1.0, 0.0, "smooth")]),
    "corner_reach": ("radial", [(0.0, 1.0, "smooth"), (2.0, 0.0, "smooth")]),
    "cheek_reach": ("radial", [(0.3, 1.0, "smooth"), (2.0, 0.0, "smooth")]),
    "side_l": ("u", [(0.5, 0.0, "smooth"), (0.9, 1.0, "smooth")]),
    "side_r": ("u", [(0.1, 1.0, "smooth"), (0.5, 0.0, "smooth")]),
    "upper": ("v", [(0.3, 0.0, "smooth"), (0.7, 1.0, "smooth")]),
    "surface": ("depth", [(0.0, 1.0, "smooth"), (0.6, 0.0, "smooth")]),
}
#: The gate cuts the mover's far field at the anchor loop only: beyond it
#: ``radial`` is 2, and a gate falling from 1.5 cut skin under the chin that
#: the jaw still moves, creasing it.
GATE_KEYS = [(1.97, 1.0, "smooth"), (2.0, 0.0, "smooth")]
#: The Profile Mover's far-field reach on the face rig's net, in net radii. The mover's
#: default (0.3, 0.7) starts the far field inside the face rig's own loops: on ICT it folded
#: two faces at each mouth corner in the library's surprise (jaw half open, funnel) that
#: neither contact nor untangle cleared; from half a radius out nothing in the library folds.
MOVER_REACH = (0.5, 1.0)
#: Half the height (mouth half widths) over which a held part spanning the
#: bite plane blends from the jaw to the skull.
HELD_BAND = 0.1
#: How far behind its front (half widths) a spanning part's points seed the split.
HELD_FRONT = 1.0
#: Lip contact settings, in mouth half widths: how far from the seam lip faces
#: are tested against the other lip, and a lip's inner wall against its outer
#: skin (the wall reaches far behind the seam); the deepest penetration
#: resolved; the gap left; how near the other side a point must be at rest to
#: be tested.
CONTACT = {"reach": 0.5, "wall_reach": 2.0, "depth": 0.25, "margin": 0.01, "proximity": 0.5}


def _context(context) -> Mapping:
    if not isinstance(context, Mapping) or "curvenet" not in context:
        raise FormatError("a face rig node needs the load context of FaceRig.load")
    return context


@register_node
class NetMaps(Node):
    """The curvenet's four maps on its control points (auto-smooth solved).

    Input ``revision`` (int) is bumped on every weight edit so the graph
    knows the net's weights changed.
    """

    inputs = {"revision": Port("int", 0)}
    outputs = {m: Port("array") for m in MAPS}

    def __init__(self, curvenet: Curvenet):
        super().__init__()
        self.curvenet = curvenet

    def compute(self, revision: int) -> dict:
        W = self.curvenet.weight_matrix(MAPS)
        return {m: W[:, k] for k, m in enumerate(MAPS)}

    def to_json(self, arrays):
        return {}

    @classmethod
    def from_json(cls, data, arrays, context=None):
        return cls(_context(context)["curvenet"])


@register_node
class Parametrize(Node):
    """The parametrization solve: curvenet maps → maps on every mesh point (one factor)."""

    inputs = {f"net_{m}": Port("array") for m in MAPS}
    outputs = {m: Port("array") for m in MAPS}

    def __init__(self, binding: Binding):
        super().__init__()
        self.binding = binding

    def compute(self, **maps) -> dict:
        W = np.stack([maps[f"net_{m}"] for m in MAPS], axis=1)
        X = self.binding.solve(self.binding.S @ W, fill=0.0)
        return {m: X[:, k] for k, m in enumerate(MAPS)}

    def to_json(self, arrays):
        return {}

    @classmethod
    def from_json(cls, data, arrays, context=None):
        return cls(_context(context)["binding"])


def _offset_basis(q: np.ndarray, a: float, w: dict) -> dict[str, np.ndarray]:
    """Per-control offsets (mouth frame) of each control point at control value 1.

    Every offset is a vector in mouth half widths times a weight read off the
    net's remapped maps, so the same controls fit any face the template
    refits onto. ``mouth_close`` is not here: it undoes the jaw, after skinning.
    """
    ex, ey, ez = np.eye(3)
    # Lip controls move the lips, not the back of the mouth: they fade with depth.
    reach = w["lip_reach"] * w["surface"]
    # The corner controls fade out by the anchor, not the extent: radial is
    # compressed at the corners (the borders meet the seam there), and a corner
    # pulled as far as the extent lies from it would fold the skin between.
    corner = w["corner_reach"] * w["surface"]
    # A smile or a dimple carries the cheek with the corner, out past the
    # extent, fading by the anchor (radial 2), where the gate cuts; faded by
    # radial 1.4 it pinched the cheek into creases over a short band.
    cheek = w["cheek_reach"] * w["surface"]
    L, R = w["side_l"] * corner, w["side_r"] * corner
    CL, CR = w["side_l"] * cheek, w["side_r"] * cheek
    up = w["upper"]
    U, D = up * reach, (1 - up) * reach
    Uc, Dc = up * corner, (1 - up) * corner
    # 4 r (1 − r) of the lip reach: 0 on the seam and at the extent, 1 about
    # the lip borders — where a lip turning out or rolling in moves most.
    bump = 4.0 * w["lip_reach"] * (1.0 - w["lip_reach"])
    press = bump
    # How far toward the character's left a point is (0 right corner … 1 left),
    # smooth, and the two sides summing to 1 everywhere.
    left = 0.5 * (1.0 - w["side_r"]) + 0.5 * w["side_l"]
    right = 1.0 - left
    qx = q[:, 0:1] / a
    vec = lambda s, v: np.outer(s, v) * a  # noqa: E731
    pressed = vec((D - U) * press, 0.12 * ey) - vec(reach, 0.08 * ez)
    surf = w["surface"]
    return {
        "mouth_side": vec(reach, 0.35 * ex),
        # The corner goes up, out and well back into the cheek, taking the
        # cheek and the nasolabial region with it; the lip centres lift and
        # follow toward the smiling side.
        "smile_l": vec(CL, [0.30, 0.32, -0.36]) + vec(reach * left, [0.04, 0.10, -0.08]),
        "smile_r": vec(CR, [-0.30, 0.32, -0.36]) + vec(reach * right, [-0.04, 0.10, -0.08]),
        "frown_l": vec(L, [0.05, -0.28, 0.0]),
        "frown_r": vec(R, [-0.05, -0.28, 0.0]),
        "lip_stretch_l": vec(L, [0.35, 0.0, -0.05]),
        "lip_stretch_r": vec(R, [-0.35, 0.0, -0.05]),
        "pucker": vec(reach, 0.45 * ez) - 0.45 * reach[:, None] * q[:, 0:1] * ex
        - 0.2 * reach[:, None] * q[:, 1:2] * ey,
        # The funnel narrows the mouth and turns the lips out: the borders go
        # out from the mouth and forward more than the seam, so the lips
        # thicken instead of stretching thin over the teeth.
        "funnel": -0.2 * a * corner[:, None] * qx * ex
        + vec((U - D) * 0.15 + (up - (1 - up)) * bump * surf * 0.2, ey)
        + vec(0.22 * corner + 0.12 * bump * surf - 0.12 * reach * (1 - bump) * (1 - qx[:, 0] ** 2).clip(0), ez),
        # Raising or depressing one side lifts the corner region too: wide reach.
        "upper_lip_raise_l": vec(Uc * w["side_l"], [0.0, 0.35, 0.05]),
        "upper_lip_raise_r": vec(Uc * w["side_r"], [0.0, 0.35, 0.05]),
        "lower_lip_depress_l": vec(Dc * w["side_l"], [0.0, -0.35, 0.03]),
        "lower_lip_depress_r": vec(Dc * w["side_r"], [0.0, -0.35, 0.03]),
        # Pressed lips thin toward their contact line, which stays put (the lips
        # touch at rest: moving the seam would drive one through the other),
        # and go back a little; the bump is 0 on the seam and at the extent.
        "lip_press": pressed,
        "press_l": pressed * left[:, None],
        "press_r": pressed * right[:, None],
        "lips_part": vec(U - D, 0.12 * ey),
        # A lip rolling in turns about its root: the seam goes back into the
        # mouth, the border comes down (up, for the lower lip) over it.
        "roll_upper": vec(U * (1 - bump), [0.0, 0.06, -0.27]) + vec(up * bump * surf, [0.0, -0.18, -0.12]),
        "roll_lower": vec(D * (1 - bump), [0.0, -0.06, -0.27]) + vec((1 - up) * bump * surf, [0.0, 0.18, -0.12]),
        "shrug_upper": vec(Uc, [0.0, 0.12, 0.10]),
        # The lower shrug is the chin pad pushing the lower lip up and out; it
        # carries the upper lip with it at the seam, so the lips do not drive into
        # each other at the seam.
        "shrug_lower": vec((1 - up) * cheek + U, [0.0, 0.12, 0.08]),
        "dimple_l": vec(CL, [0.10, 0.02, -0.22]),
        "dimple_r": vec(CR, [-0.10, 0.02, -0.22]),
    }


@register_node
class MouthPoser(Node):
    """Poses the curvenet: lip offsets weighted by remapped maps, then jaw skinning.

    Inputs: the jaw ``transforms`` (root, jaw), the remapped per-point weights
    (``jaw_weight``, ``jaw_reach``, ``lip_reach``, ``corner_reach``,
    ``side_l``, ``side_r``, ``upper``, ``surface``) and one float per lip
    control. Output ``control_points``.
    """

    inputs = {"transforms": Port("transforms"),
              **{k: Port("array") for k in NET_REMAPS},
              **{c: Port("float", 0.0) for c in LIP_CONTROLS}}
    outputs = {"control_points": Port("points")}

    def __init__(self, rest_controls: np.ndarray, frame: MouthFrame, rest_world: np.ndarray,
                 open_world: np.ndarray | None = None):
        super().__init__()
        self.rest = np.asarray(rest_controls, float)
        self.frame = frame
        self.rest_world = np.asarray(rest_world, float)
        # The jaw's transforms at jaw_open = 1: mouth_close undoes them on the lips.
        self.open_world = np.asarray(open_world if open_world is not None
                                     else _jaw_driver(frame).transforms(1.0, 0.0, 0.0), float)
        self.local = frame.to_local(self.rest)
        self.axes = np.stack([frame.x, frame.y, frame.z])
        self._weights = None

    def rebase(self, rest_controls: np.ndarray) -> None:
        """Take a new set of rest control points (after a structural edit of the net)."""
        self.rest = np.asarray(rest_controls, float)
        self.local = self.frame.to_local(self.rest)
        self._weights = None

    def compute(self, transforms, **inputs) -> dict:
        w = {k: np.asarray(inputs[k]) for k in NET_REMAPS}
        # The weights change only when a map or remap is edited; a pose changes
        # only control values, so the per-control offsets are kept between poses.
        if self._weights is None or any(not np.array_equal(w[k], self._weights[k]) for k in NET_REMAPS):
            basis = _offset_basis(self.local, self.frame.half_width, w)
            zero = np.zeros_like(self.rest)
            self._basis = np.stack([basis[c] @ self.axes if c in basis else zero for c in LIP_CONTROLS])
            jw = np.clip(w["jaw_weight"] * w["jaw_reach"], 0.0, 1.0)
            self._skin = SkinWeights.from_dense(np.stack([1 - jw, jw], axis=1))
            # Sealing the lips: the rest net minus where a full jaw_open takes it,
            # on the lips and corners (fading by the extent), added after the
            # jaw, so at jaw_open = mouth_close = 1 the lips are back together.
            opened = skin(self.rest, self._skin, self.rest_world, self.open_world)
            seal = np.clip(w["corner_reach"] * w["surface"], 0.0, 1.0)
            self._close = (self.rest - opened) * seal[:, None]
            self._weights = w
        values = np.array([float(inputs[c]) for c in LIP_CONTROLS])
        lipped = self.rest + np.tensordot(values, self._basis, axes=1)
        out = skin(lipped, self._skin, self.rest_world, transforms)
        close = float(inputs["mouth_close"])
        if close != 0.0:
            out = out + close * self._close
        return {"control_points": out}

    def to_json(self, arrays):
        arrays["rest"] = self.rest
        arrays["rest_world"] = self.rest_world
        arrays["open_world"] = self.open_world
        return {"rest": {"$array": "rest"}, "rest_world": {"$array": "rest_world"},
                "open_world": {"$array": "open_world"}, "frame": self.frame.to_json()}

    @classmethod
    def from_json(cls, data, arrays, context=None):
        net = _context(context)["curvenet"]
        with loading(cls.type_name):
            rest, rest_world = arrays["rest"], arrays["rest_world"]
            if rest.shape != (net.n_points, 3) or rest_world.shape != (2, 4, 4):
                raise FormatError(f"node type {cls.type_name}: rest {rest.shape} and rest_world "
                                  f"{rest_world.shape} must have shapes ({net.n_points}, 3) and (2, 4, 4)")
            # Rigs saved before mouth_close existed rebuild the open jaw from the frame.
            open_world = arrays["open_world"] if "open_world" in arrays else None
            if open_world is not None and open_world.shape != (2, 4, 4):
                raise FormatError(f"node type {cls.type_name}: open_world {open_world.shape} must have "
                                  "shape (2, 4, 4)")
            return cls(rest, MouthFrame.from_json(data["frame"]), rest_world, open_world)


@register_node
class FaceOutput(Node):
    """Final points: the mover's result gated by a remapped map; unreached parts follow the jaw.

    ``held_jaw`` gives, per mesh point, how much a point of an unreached
    component (teeth, gums) follows the jaw (1 lower, 0 upper); other points
    use the gate.
    """

    inputs = {"deformed": Port("points"), "gate": Port("array"), "transforms": Port("transforms")}
    outputs = {"points": Port("points")}

    def __init__(self, rest: np.ndarray, held: np.ndarray, held_jaw: np.ndarray):
        super().__init__()
        self.rest = np.asarray(rest, float)
        self.held = np.asarray(held, bool)
        self.held_jaw = np.asarray(held_jaw, float)
        if self.held.shape != (len(self.rest),) or self.held_jaw.shape != (len(self.rest),):
            raise RigError(f"FaceOutput: held and held_jaw must have shape ({len(self.rest)},), got "
                           f"{self.held.shape} and {self.held_jaw.shape}")
        # The mover keeps held points at rest, so only those following the jaw change.
        self._jaw = np.flatnonzero(self.held & (self.held_jaw > 0))
        self._jaw_rest = self.rest[self._jaw]
        self._jaw_w = self.held_jaw[self._jaw, None]

    def compute(self, deformed, gate, transforms) -> dict:
        out = np.asarray(deformed) - self.rest
        out *= np.asarray(gate)[:, None]
        out += self.rest
        if len(self._jaw):
            M = transforms[1] @ np.linalg.inv(transforms[0])
            moved = self._jaw_rest @ M[:3, :3].T + M[:3, 3]
            out[self._jaw] = self._jaw_rest + self._jaw_w * (moved - self._jaw_rest)
        return {"points": out}

    def to_json(self, arrays):
        arrays["held_jaw"] = self.held_jaw
        return {"held_jaw": {"$array": "held_jaw"}}

    @classmethod
    def from_json(cls, data, arrays, context=None):
        ctx = _context(context)
        with loading(cls.type_name):
            return cls(ctx["mesh"].points, ctx["binding"].held, arrays["held_jaw"])


def _jaw_driver(frame: MouthFrame) -> JawDriver:
    a = frame.half_width
    sk = Skeleton(["head", "jaw"], [-1, 0], np.tile(np.eye(4), (2, 1, 1)))
    pivot = frame.to_world([0.0, 0.55 * frame.nose, -3.6 * a])
    return JawDriver(sk, "jaw", pivot, frame.x, frame.y, frame.z, open_gain=0.35,
                     side_gain=0.12, side_slide=0.1 * a, forward_gain=0.25 * a)


class FaceRig(Rig):
    """A mouth / lip / jaw rig on one face: a :class:`facerig.Rig` with its curvenet.

    Build one with :func:`rigs.face.build`. Beyond :class:`facerig.Rig`:
    ``curvenet``, ``mesh``, ``parametrization``, ``set_net_weight``,
    ``set_remap``, ``edit`` (structural net edits), ``transfer``.
    """

    def __init__(self, graph, controls, control_inputs, output, rest_points=None,
                 expressions=None, metadata=None, *, mesh: PolyMesh, curvenet: Curvenet,
                 binding: Binding, frame: MouthFrame):
        super().__init__(graph, controls, control_inputs, output, rest_points, expressions, metadata)
        self.mesh = mesh
        self.curvenet = curvenet
        self.binding = binding
        self.frame = frame
        self._revision = 0

    @property
    def parametrization(self) -> Parametrization:
        """The four maps on the mesh, from the graph's parametrization node."""
        maps = {m: self.graph.get(f"parametrize.{m}") for m in MAPS}
        # The net's weights as the graph already solved them (no second auto-smooth solve).
        Sw = self.binding.S @ np.stack([self.graph.get(f"net_maps.{m}") for m in MAPS], 1)
        X = np.stack([maps[m] for m in MAPS], 1)
        res = np.abs(self.binding.B @ X - Sw)
        return Parametrization(maps, list(self.binding.unreached),
                               {m: res[:, k] for k, m in enumerate(MAPS)}, self.binding)

    @property
    def arkit_expressions(self) -> dict[str, dict[str, float]]:
        """ARKit shape → control values: each ARKit mouth and jaw shape is a named expression.

        A shape ARKit defines on top of another poses that one too
        (``mouthClose``: the lips sealed over ``jawOpen``).

        They pose through :meth:`pose_expression` (ARKit's or Live Link Face's
        spelling) but are not in :attr:`expressions`, the rig's own library,
        which pictures and exports iterate.
        """
        from .arkit import ARKIT, arkit_expression
        out = {k: arkit_expression(k) for k in ARKIT}
        return {k: v for k, v in out.items() if all(c in self.controls for c in v)}

    def pose_expression(self, name: str) -> np.ndarray:
        """The posed points of a library expression or an ARKit shape at weight 1.

        Parameters
        ----------
        name : str
            A name in :attr:`expressions`, or an ARKit mouth / jaw shape
            (``mouthSmile_L`` or ``MouthSmileLeft``).

        Returns
        -------
        (N, 3) array

        Examples
        --------
        >>> from rigs import default_face, default_landmarks
        >>> from rigs.face import build
        >>> rig = build(default_face(2000), default_landmarks(default_face(2000)))
        >>> bool((rig.pose_expression("MouthSmileLeft") == rig.pose(smile_l=1.0)).all())
        True
        """
        return self.pose(**self.expression_values(name))

    def expression_values(self, name: str) -> dict[str, float]:
        """The control values of a library expression or an ARKit shape (either spelling).

        Raises
        ------
        RigError
            An unknown name, listing the library and the ARKit shapes.

        Examples
        --------
        >>> from rigs import default_face, default_landmarks
        >>> from rigs.face import build
        >>> rig = build(default_face(2000), default_landmarks(default_face(2000)))
        >>> rig.expression_values("JawOpen"), rig.expression_values("smile")
        ({'jaw_open': 1.0}, {'smile_l': 1.0, 'smile_r': 1.0})
        """
        if name in self._expressions:
            return super().expression_values(name)
        from .arkit import canonical_name
        shape = canonical_name(name) if isinstance(name, str) else None
        arkit = self.arkit_expressions
        if shape not in arkit:
            raise RigError(f"unknown expression {name!r}; expressions: {', '.join(self._expressions)}; "
                           f"or an ARKit shape: {', '.join(arkit)}")
        return dict(arkit[shape])

    def pose_arkit(self, weights: Mapping[str, float]) -> np.ndarray:
        """The posed points for a frame of ARKit blendshape weights (others ignored).

        Each shape's controls are blended linearly by its weight and clipped
        to the control ranges (:func:`rigs.face.arkit.arkit_controls`).

        Parameters
        ----------
        weights : mapping of str to float
            ARKit shape (either spelling) → weight.

        Returns
        -------
        (N, 3) array
        """
        from .arkit import ARKIT, arkit_controls
        ranges = {n: (c.min, c.max) for n, c in self.controls.items()}
        return self.pose(**arkit_controls(weights, ARKIT, ranges))

    def net_points(self) -> np.ndarray:
        """The curvenet's control points in the current pose, correctives included."""
        port = "corrective.control_points" if "corrective" in self.graph.nodes else "poser.control_points"
        return np.asarray(self.graph.get(port))

    @property
    def correctives(self) -> dict[str, list[float]]:
        """Control → the values it has curvenet correctives keyed at."""
        node = self.graph.nodes.get("corrective")
        return {c: [v for v, _ in ks] for c, ks in node.keys.items()} if node is not None else {}

    def add_corrective(self, control: str, sculpt_points, value: float = 1.0) -> None:
        """Key a curvenet corrective: at ``control = value`` the net lies on the sculpt.

        The curvenet's points on the sculpt (:meth:`Curvenet.points_on`) minus
        the posed net at ``control = value`` (other controls at defaults,
        before correctives) are stored in the posed net's local frames (see
        :mod:`rigs.face.corrective`) and blended by the control's value: 0 at
        its default, piecewise linear between keys, held beyond the last. A
        key at the same control and value is replaced. Saved with the rig and
        kept by :meth:`transfer`.

        Parameters
        ----------
        control : str
        sculpt_points : (N, 3) array
            A sculpt of the rig's mesh (same connectivity).
        value : float
            The control value the sculpt is the pose of (not its default).

        Raises
        ------
        RigError
            For an unknown control, a value out of range or at the default,
            or a sculpt of the wrong shape.

        Examples
        --------
        >>> from rigs import default_face, default_landmarks
        >>> from rigs.face import build
        >>> rig = build(default_face(2000), default_landmarks(default_face(2000)), contact=False, untangle=False)
        >>> sculpt = rig.mesh.points + [0.0, 0.1, 0.0]
        >>> rig.add_corrective("smile_l", sculpt, 1.0); rig.correctives
        {'smile_l': [1.0]}
        >>> _ = rig.pose(smile_l=1.0)
        >>> bool(abs(rig.net_points() - rig.curvenet.points_on(sculpt)).max() < 1e-12)
        True
        """
        from .corrective import insert_node
        c = self._control(control)
        value = c.check(value)
        if value == c.default:
            raise RigError(f"add_corrective: {control!r} at its default ({value}) poses nothing to correct")
        X = np.asarray(sculpt_points, dtype=float)
        if X.shape != (self.mesh.n_points, 3) or not np.isfinite(X).all():
            raise RigError(f"add_corrective: the sculpt must be ({self.mesh.n_points}, 3) finite points, "
                           f"got shape {X.shape}")
        node = insert_node(self)
        self.pose(**{control: value})
        posed = np.asarray(self.graph.get("poser.control_points"))
        node.set_key(control, value, node.local_offsets(posed, self.curvenet.points_on(X)))
        self._drive_corrective(control)

    def _drive_corrective(self, control: str) -> None:
        """Route ``control`` to the corrective node too, and tell the graph its keys changed."""
        port = f"corrective.{control}"
        if port not in self._inputs.get(control, ()):
            self._inputs[control] = (*self._inputs.get(control, ()), port)
            self.graph.set(port, self.get(control))
        self.graph.set("corrective.revision", self.graph.get("corrective.revision") + 1)

    def _fit_output(self) -> str:
        # The gated mover: smooth in the controls and a sixth of a full pose's
        # cost; the contact and untangle clean-ups only undo collisions.
        return "out.points" if "out" in self.graph.nodes else self.output

    def set_net_weight(self, map_name: str, point_id: int, value: float | None) -> None:
        """Edit a curvenet weight (``None`` = auto-smooth); re-solves without refactorizing."""
        if value is None:
            self.curvenet.set_auto_smooth(map_name, point_id)
        else:
            self.curvenet.set_weight(map_name, point_id, value)
        self._revision += 1
        self.graph.set("net_maps.revision", self._revision)

    @contextmanager
    def edit(self):
        """Edit the curvenet's points and curves on the built rig; on leaving, the rig follows.

        The binding follows the net (numeric refactorization only: the
        Laplacian, the trees and the symbolic analysis are kept), the Profile
        Mover is re-framed on it and the poser takes the new rest points; every
        weight, remap and control is kept, and the next pose uses the edited net.

        Yields
        ------
        Curvenet
            The rig's net, to edit (``add_points``, ``add_curve``, ``insert_point``, …).

        Examples
        --------
        >>> from rigs import default_face, default_landmarks
        >>> from rigs.face import build
        >>> rig = build(default_face(2000), default_landmarks(default_face(2000)))
        >>> spoke = rig.curvenet.curve("spoke0").points
        >>> with rig.edit() as net:
        ...     _ = net.insert_point("spoke0", 1, position=net.rest_positions[spoke[:2]].mean(0))
        >>> rig.pose(smile_l=1.0).shape == rig.mesh.points.shape
        True
        """
        version = self.curvenet.structure_version
        try:
            yield self.curvenet
        finally:
            if self.curvenet.structure_version != version:
                self._follow_net()

    def _follow_net(self) -> None:
        binding = self.binding.update()
        nodes = self.graph.nodes
        nodes["poser"].rebase(self.curvenet.rest_positions)
        if "corrective" in nodes:
            nodes["corrective"].rebase(self.curvenet.rest_positions)
            self.graph.set("corrective.revision", self.graph.get("corrective.revision") + 1)
        old = nodes["mover"].mover
        nodes["mover"].mover = ProfileMover(self.mesh, self.curvenet, binding=binding, cross=old.cross,
                                            frame_density=old.frame_density, reach=old.reach,
                                            rotations=old.rotations, form=old.form)
        if not np.array_equal(nodes["out"].held, binding.held):
            nodes["out"].__init__(self.mesh.points, binding.held, _held_jaw(self.mesh, self.frame, binding.held))
        self._revision += 1
        self.graph.set("net_maps.revision", self._revision)

    def face_region(self) -> np.ndarray:
        """(F,) bool: the faces in front, around the mouth, nose to below the chin, and the
        front of the mouth bag (for pictures)."""
        fr = self.frame
        cen = fr.to_local(self.mesh.face_centroids())
        a = fr.half_width
        return ((np.abs(cen[:, 0]) < 3.5 * a) & (cen[:, 1] < 1.6 * fr.nose)
                & (cen[:, 1] > -1.9 * fr.chin) & (cen[:, 2] > -3.0 * a))

    def mouth_region(self) -> np.ndarray:
        """(F,) bool: the faces about the mouth at rest (what close-ups frame)."""
        fr = self.frame
        loc = fr.to_local(self.mesh.face_centroids())
        a = fr.half_width
        return ((np.abs(loc[:, 0]) < 1.7 * a) & (loc[:, 1] < 1.0 * a) & (loc[:, 1] > -1.3 * a)
                & (loc[:, 2] > -0.8 * a))

    def curve_polylines(self) -> list[np.ndarray]:
        """The curvenet in its current pose, as dense polylines (its samples, per curve)."""
        samples = self.binding.S @ self.net_points()
        return [samples[s] for s in self.binding.raster.slices]

    def remap(self, name: str) -> RemapSpline:
        """The remap spline of node ``name`` (``jaw_weight``, ``lip_reach``, …, ``gate``)."""
        return self.graph.get(f"{name}.spline")

    def set_remap(self, name: str, spline: RemapSpline) -> None:
        """Replace a remap spline; only what is downstream of it recomputes."""
        self.graph.set(f"{name}.spline", spline)

    def transfer(self, points) -> "FaceRig":
        """Re-target the rig to a mesh of the same connectivity, keeping the authored weights.

        Parameters
        ----------
        points : (N, 3) array
            The other mesh's positions.

        Returns
        -------
        FaceRig

        Examples
        --------
        >>> from rigs import default_face, default_landmarks
        >>> from rigs.face import build
        >>> rig = build(default_face(2000), default_landmarks(default_face(2000)))
        >>> moved = rig.transfer(rig.mesh.points + [0.0, 1.0, 0.0])
        >>> float(abs(moved.pose() - rig.mesh.points - [0, 1, 0]).max()) < 1e-9
        True
        """
        mesh = self.mesh.with_points(points)
        net = Curvenet.from_json(self.curvenet.to_json(), mesh)
        lm = {k: mesh.points[v].tolist() for k, v in self.metadata["landmark_vertices"].items()}
        from .template import mouth_frame
        rig = assemble(mesh, net, mouth_frame(lm), dict(self.metadata),
                       kappa=self.binding.kappa, density=self.binding.density,
                       contact="contact" in self.graph.nodes, untangle="untangle" in self.graph.nodes)
        for name in (*NET_REMAPS, "gate"):
            rig.set_remap(name, self.remap(name))
        if "corrective" in self.graph.nodes:
            from .corrective import insert_node
            node = insert_node(rig)
            for control, ks in self.graph.nodes["corrective"].keys.items():
                for value, off in ks:
                    node.set_key(control, value, off)
                rig._drive_corrective(control)
        return rig

    # -- files --------------------------------------------------------------

    def to_json(self, arrays):
        data = super().to_json(arrays)
        # The mesh's points are the base rig's rest_points: stored once.
        arrays["mesh_face_counts"] = np.asarray(self.mesh.face_counts)
        arrays["mesh_face_indices"] = np.asarray(self.mesh.face_indices)
        data["face_rig"] = {"curvenet": self.curvenet.to_json(), "frame": self.frame.to_json(),
                            "kappa": self.binding.kappa, "density": self.binding.density}
        if not self.mesh.surface.is_empty:
            # UVs, materials and groups, so exports of poses carry them.
            data["face_rig"]["surface"] = self.mesh.surface.to_json(arrays, prefix="mesh_surface_")
        return data

    @classmethod
    def from_json(cls, data, arrays, context=None):
        fr = data.get("face_rig") if isinstance(data, Mapping) else None
        if not isinstance(fr, dict):
            raise FormatError(f"field 'face_rig' must be an object, got {type(fr).__name__}")
        meta = data.get("metadata")
        if not isinstance(meta, dict) or not isinstance(meta.get("landmark_vertices"), dict):
            raise FormatError("field 'metadata' must be an object with the 'landmark_vertices' of the rig")
        for k in ("curvenet", "frame", "kappa", "density"):
            if fr.get(k) is None:
                raise FormatError(f"face rig file lacks 'face_rig.{k}'")
        for k in ("kappa", "density"):
            if not is_real_number(fr[k]) or not abs(fr[k]) < 1e300:
                raise FormatError(f"field 'face_rig.{k}' must be a finite number, got {fr[k]!r}")
        try:
            mesh = PolyMesh(arrays["rest_points"], arrays["mesh_face_counts"], arrays["mesh_face_indices"],
                            surface=Surface.from_json(fr.get("surface"), arrays))
        except KeyError as e:
            raise FormatError(f"face rig file lacks the array {e}") from None
        except MeshError as e:
            raise FormatError(f"the rig's mesh (rest_points, mesh_face_counts, mesh_face_indices): {e}") from None
        _check_point_lists(meta, mesh.n_points)
        net = Curvenet.from_json(fr["curvenet"], mesh, source="rig curvenet")
        frame = MouthFrame.from_json(fr["frame"])
        kappa, density = float(fr["kappa"]), float(fr["density"])
        try:
            binding = Binding(mesh, net, kappa=kappa, density=density)
        except CurvenetError as e:
            raise FormatError(f"field 'face_rig': {e}") from None
        ctx = {"mesh": mesh, "curvenet": net, "binding": binding}
        base = Rig.from_json(data, arrays, ctx)
        for name, (src, keys) in NET_REMAPS.items():
            # A rig saved before this remap existed gets its default, and poses.
            if name not in base.graph.nodes and "poser" in base.graph.nodes:
                _add_remap(base.graph, name, src, keys)
        return cls(base.graph, list(base.controls.values()), base.control_inputs, base.output,
                   base.rest_points, base.expressions, base.metadata,
                   mesh=mesh, curvenet=net, binding=binding, frame=frame)


def _check_point_lists(meta: dict, n_points: int) -> None:
    """The metadata's landmark and seam point indices, checked against the mesh."""
    def is_point(i):
        return isinstance(i, int) and not isinstance(i, bool) and 0 <= i < n_points
    for name, v in meta["landmark_vertices"].items():
        if not is_point(v):
            raise FormatError(f"field 'metadata.landmark_vertices.{name}' must be a point index below "
                              f"{n_points}, got {v!r}")
    for key in ("seam_upper", "seam_lower"):
        v = meta.get(key)
        if not (isinstance(v, list) and len(v) >= 2 and all(map(is_point, v))):
            raise FormatError(f"field 'metadata.{key}' must be a list of point indices below {n_points}")


def _add_remap(g: Graph, name: str, src: str, keys) -> None:
    """A remap node ``name`` of net map ``src`` into the poser."""
    g.add(RemapNode(), name)
    g.connect(f"net_maps.{src}", f"{name}.x")
    g.set(f"{name}.spline", RemapSpline(keys))
    g.connect(f"{name}.y", f"poser.{name}")


def _held_jaw(mesh: PolyMesh, frame: MouthFrame, held: np.ndarray) -> np.ndarray:
    """How much each unreached point (teeth, gums, tongue) follows the jaw (0 skull … 1 jaw).

    Unreached parts follow the bone on their side of the bite plane (the
    seam's): lower teeth, gum and tongue the jaw, upper ones the skull, point
    by point where one part spans both (ICT's gums and tongue), see
    :func:`deformers.skin.held_jaw_weights`.
    """
    local = frame.to_local(mesh.points)
    return held_jaw_weights(local[:, 1], local[:, 2], mesh.components, held, mesh.edge_graph,
                            HELD_BAND * frame.half_width, HELD_FRONT * frame.half_width)


def assemble(mesh: PolyMesh, net: Curvenet, frame: MouthFrame, metadata: dict,
             kappa: float | None = None, density: float = 5.0, contact: bool = True,
             untangle: bool = True) -> FaceRig:
    """Wire the face rig's graph for a refit curvenet on a mesh.

    Parameters
    ----------
    mesh : PolyMesh
    net : Curvenet
        The refit template, with the four maps.
    frame : MouthFrame
    metadata : dict
        Kept with the rig (landmark vertices, removed faces, …); needs the lip
        seam, ``seam_upper`` and ``seam_lower`` (point indices).
    kappa, density
        As for :class:`facerig.Binding`.
    contact : bool
        Add the lip-contact node (``contact``) after the gated mover (``out``).
    untangle : bool
        End with the untangle node (``untangle``), which relaxes skin the
        pose folds through itself. The output is the last node's ``points``.

    Returns
    -------
    FaceRig
    """
    missing = [k for k in ("seam_upper", "seam_lower") if k not in metadata]
    if missing:
        raise RigError(f"assemble: metadata lacks the lip seam ({', '.join(missing)})")
    binding = Binding(mesh, net, kappa=kappa, density=density)
    mover = ProfileMover(mesh, net, binding=binding, reach=MOVER_REACH)
    driver = _jaw_driver(frame)
    rest_world = driver.transforms(0.0, 0.0, 0.0)
    g = Graph()
    g.add(NetMaps(net), "net_maps")
    g.add(Parametrize(binding), "parametrize")
    for m in MAPS:
        g.connect(f"net_maps.{m}", f"parametrize.net_{m}")
    g.add(JawNode(driver), "jaw")
    g.add(MouthPoser(net.rest_positions, frame, rest_world, driver.transforms(1.0, 0.0, 0.0)), "poser")
    g.connect("jaw.transforms", "poser.transforms")
    for name, (src, keys) in NET_REMAPS.items():
        _add_remap(g, name, src, keys)
    g.add(ProfileMoverNode(mover), "mover")
    g.connect("poser.control_points", "mover.control_points")
    g.add(RemapNode(), "gate")
    g.connect("parametrize.radial", "gate.x")
    g.set("gate.spline", RemapSpline(GATE_KEYS))
    held = binding.held
    g.add(FaceOutput(mesh.points, held, _held_jaw(mesh, frame, held)), "out")
    g.connect("mover.points", "out.deformed")
    g.connect("gate.y", "out.gate")
    g.connect("jaw.transforms", "out.transforms")
    output = "out.points"
    if contact:
        # The lips touch at rest, so poses that move them against each other
        # would push one through the other: the contact node pushes them back
        # out. Which faces are upper or lower lip comes from the v map.
        a = frame.half_width
        flags = lip_flags(mesh, metadata["seam_upper"], metadata["seam_lower"], g.get("parametrize.v"),
                          CONTACT["reach"] * a, CONTACT["wall_reach"] * a)
        g.add(LipContactNode(LipContact(mesh, flags, CONTACT["depth"] * a, CONTACT["margin"] * a,
                                        CONTACT["proximity"] * a)), "contact")
        g.connect("out.points", "contact.posed")
        output = "contact.points"
    if untangle:
        # Corner pulls and jaw shears can still fold the skin through itself
        # (most of all at corners whose lips already cross at rest).
        skin_faces = mesh.face_components == mesh.components[metadata["seam_upper"][0]]
        g.add(UntangleNode(Untangle(mesh, skin_faces)), "untangle")
        g.connect(output, "untangle.posed")
        output = "untangle.points"
    control_inputs = {"jaw_open": ["jaw.open"], "jaw_side": ["jaw.side"], "jaw_forward": ["jaw.forward"],
                      **{c: [f"poser.{c}"] for c in LIP_CONTROLS}}
    return FaceRig(g, CONTROLS, control_inputs, output, np.asarray(mesh.points), EXPRESSIONS,
                   metadata, mesh=mesh, curvenet=net, binding=binding, frame=frame)


def load(path) -> FaceRig:
    """Read a face rig written by ``FaceRig.save``.

    Parameters
    ----------
    path : str or Path
        The rig's JSON file (its ``.npz`` sidecar beside it).

    Returns
    -------
    FaceRig

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from rigs import default_face, default_landmarks
    >>> from rigs.face import build
    >>> rig = build(default_face(2000), default_landmarks(default_face(2000)))
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "f.rig.json"; rig.save(p)
    >>> bool((load(p).pose(jaw_open=0.5) == rig.pose(jaw_open=0.5)).all())
    True
    """
    return FaceRig.load(path)
