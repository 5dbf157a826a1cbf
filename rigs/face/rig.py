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

from typing import Mapping

import numpy as np

from deformers.contact import LipContact, LipContactNode, lip_flags
from deformers.profile_mover import ProfileMover, ProfileMoverNode
from deformers.skin import JawDriver, JawNode, Skeleton, SkinWeights, skin
from deformers.untangle import Untangle, UntangleNode
from facerig.binding import Binding
from facerig.curvenet import Curvenet
from facerig.errors import CurvenetError, FormatError, MeshError, RigError
from facerig.graph import Graph, Node, Port, is_real_number, loading, register_node
from facerig.mesh import PolyMesh
from facerig.parametrize import Parametrization
from facerig.remap import RemapNode, RemapSpline
from facerig.rig import Control, Rig

from .template import MAPS, MouthFrame

LIP_CONTROLS = (
    "mouth_side", "smile_l", "smile_r", "frown_l", "frown_r", "pucker", "funnel",
    "upper_lip_raise_l", "upper_lip_raise_r", "lower_lip_depress_l", "lower_lip_depress_r",
    "lip_press", "lip_stretch_l", "lip_stretch_r", "lips_part",
)

CONTROLS = [
    Control("jaw_open", 0.0, 0.0, 1.0, doc="open the jaw (about 20° at 1)"),
    Control("jaw_side", 0.0, -1.0, 1.0, doc="jaw to the character's left (+) or right (−)"),
    Control("jaw_forward", 0.0, -1.0, 1.0, doc="jaw forward (+) or back (−)"),
    Control("mouth_side", 0.0, -1.0, 1.0, doc="the whole mouth to the left (+) or right (−)"),
    *[Control(n, 0.0, 0.0, 1.0) for n in LIP_CONTROLS[1:]],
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
    "jaw_weight": ("v", [(0.2, 1.0, "smooth"), (0.8, 0.0, "smooth")]),
    "jaw_reach": ("radial", [(1.4, 1.0, "smooth"), (2.0, 0.0, "smooth")]),
    "lip_reach": ("radial", [(0.0, 1.0, "smooth"), (1.0, 0.0, "smooth")]),
    "corner_reach": ("radial", [(0.0, 1.0, "smooth"), (2.0, 0.0, "smooth")]),
    "side_l": ("u", [(0.5, 0.0, "smooth"), (0.9, 1.0, "smooth")]),
    "side_r": ("u", [(0.1, 1.0, "smooth"), (0.5, 0.0, "smooth")]),
    "upper": ("v", [(0.3, 0.0, "smooth"), (0.7, 1.0, "smooth")]),
    "surface": ("depth", [(0.0, 1.0, "smooth"), (0.6, 0.0, "smooth")]),
}
GATE_KEYS = [(1.5, 1.0, "smooth"), (1.95, 0.0, "smooth")]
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
    """Per-control offsets (mouth frame) of each control point at control value 1."""
    ex, ey, ez = np.eye(3)
    # Lip controls move the lips, not the back of the mouth: they fade with depth.
    reach = w["lip_reach"] * w["surface"]
    # The corner controls fade out by the anchor, not the extent: radial is
    # compressed at the corners (the borders meet the seam there), and a corner
    # pulled as far as the extent lies from it would fold the skin between.
    corner = w["corner_reach"] * w["surface"]
    L, R = w["side_l"] * corner, w["side_r"] * corner
    U, D = w["upper"] * reach, (1 - w["upper"]) * reach
    Uc, Dc = w["upper"] * corner, (1 - w["upper"]) * corner
    press = 4.0 * w["lip_reach"] * (1.0 - w["lip_reach"])
    vec = lambda s, v: np.outer(s, v) * a  # noqa: E731
    return {
        "mouth_side": vec(reach, 0.35 * ex),
        "smile_l": vec(L, [0.30, 0.28, -0.12]),
        "smile_r": vec(R, [-0.30, 0.28, -0.12]),
        "frown_l": vec(L, [0.05, -0.28, 0.0]),
        "frown_r": vec(R, [-0.05, -0.28, 0.0]),
        "lip_stretch_l": vec(L, [0.35, 0.0, -0.05]),
        "lip_stretch_r": vec(R, [-0.35, 0.0, -0.05]),
        "pucker": vec(reach, 0.45 * ez) - 0.45 * reach[:, None] * q[:, 0:1] * ex
        - 0.2 * reach[:, None] * q[:, 1:2] * ey,
        "funnel": vec(reach, 0.3 * ez) - 0.25 * reach[:, None] * q[:, 0:1] * ex + vec(U - D, 0.25 * ey),
        # Raising or depressing one side lifts the corner region too: wide reach.
        "upper_lip_raise_l": vec(Uc * w["side_l"], [0.0, 0.35, 0.05]),
        "upper_lip_raise_r": vec(Uc * w["side_r"], [0.0, 0.35, 0.05]),
        "lower_lip_depress_l": vec(Dc * w["side_l"], [0.0, -0.35, 0.03]),
        "lower_lip_depress_r": vec(Dc * w["side_r"], [0.0, -0.35, 0.03]),
        # Pressed lips thin toward their contact line, which stays put (the lips
        # touch at rest: moving the seam would drive one through the other),
        # and go back a little; the bump is 0 on the seam and at the extent.
        "lip_press": vec((D - U) * press, 0.12 * ey) - vec(reach, 0.08 * ez),
        "lips_part": vec(U - D, 0.12 * ey),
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

    def __init__(self, rest_controls: np.ndarray, frame: MouthFrame, rest_world: np.ndarray):
        super().__init__()
        self.rest = np.asarray(rest_controls, float)
        self.frame = frame
        self.rest_world = np.asarray(rest_world, float)
        self.local = frame.to_local(self.rest)
        self.axes = np.stack([frame.x, frame.y, frame.z])
        self._weights = None

    def compute(self, transforms, **inputs) -> dict:
        w = {k: np.asarray(inputs[k]) for k in NET_REMAPS}
        # The weights change only when a map or remap is edited; a pose changes
        # only control values, so the per-control offsets are kept between poses.
        if self._weights is None or any(not np.array_equal(w[k], self._weights[k]) for k in NET_REMAPS):
            basis = _offset_basis(self.local, self.frame.half_width, w)
            self._basis = np.stack([basis[c] @ self.axes for c in LIP_CONTROLS])
            jw = np.clip(w["jaw_weight"] * w["jaw_reach"], 0.0, 1.0)
            self._skin = SkinWeights.from_dense(np.stack([1 - jw, jw], axis=1))
            self._weights = w
        values = np.array([float(inputs[c]) for c in LIP_CONTROLS])
        lipped = self.rest + np.tensordot(values, self._basis, axes=1)
        return {"control_points": skin(lipped, self._skin, self.rest_world, transforms)}

    def to_json(self, arrays):
        arrays["rest"] = self.rest
        arrays["rest_world"] = self.rest_world
        return {"rest": {"$array": "rest"}, "rest_world": {"$array": "rest_world"},
                "frame": self.frame.to_json()}

    @classmethod
    def from_json(cls, data, arrays, context=None):
        net = _context(context)["curvenet"]
        with loading(cls.type_name):
            rest, rest_world = arrays["rest"], arrays["rest_world"]
            if rest.shape != (net.n_points, 3) or rest_world.shape != (2, 4, 4):
                raise FormatError(f"node type {cls.type_name}: rest {rest.shape} and rest_world "
                                  f"{rest_world.shape} must have shapes ({net.n_points}, 3) and (2, 4, 4)")
            return cls(rest, MouthFrame.from_json(data["frame"]), rest_world)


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
    ``set_remap``, ``transfer``.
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

    def set_net_weight(self, map_name: str, point_id: int, value: float | None) -> None:
        """Edit a curvenet weight (``None`` = auto-smooth); re-solves without refactorizing."""
        if value is None:
            self.curvenet.set_auto_smooth(map_name, point_id)
        else:
            self.curvenet.set_weight(map_name, point_id, value)
        self._revision += 1
        self.graph.set("net_maps.revision", self._revision)

    def face_region(self) -> np.ndarray:
        """(F,) bool: the faces in front, around the mouth, nose to below the chin, and the
        front of the mouth bag (for pictures)."""
        m, fr = self.mesh, self.frame
        loc = fr.to_local(m.points)
        cen = np.add.reduceat(loc[m.face_indices], m.face_offsets[:-1]) / m.face_counts[:, None]
        a = fr.half_width
        return ((np.abs(cen[:, 0]) < 3.5 * a) & (cen[:, 1] < 1.6 * fr.nose)
                & (cen[:, 1] > -1.9 * fr.chin) & (cen[:, 2] > -3.0 * a))

    def curve_polylines(self) -> list[np.ndarray]:
        """The curvenet in its current pose, as dense polylines (its samples, per curve)."""
        samples = self.binding.S @ np.asarray(self.graph.get("poser.control_points"))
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
        return rig

    # -- files --------------------------------------------------------------

    def to_json(self, arrays):
        data = super().to_json(arrays)
        # The mesh's points are the base rig's rest_points: stored once.
        arrays["mesh_face_counts"] = np.asarray(self.mesh.face_counts)
        arrays["mesh_face_indices"] = np.asarray(self.mesh.face_indices)
        data["face_rig"] = {"curvenet": self.curvenet.to_json(), "frame": self.frame.to_json(),
                            "kappa": self.binding.kappa, "density": self.binding.density}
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
            mesh = PolyMesh(arrays["rest_points"], arrays["mesh_face_counts"], arrays["mesh_face_indices"])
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
    mover = ProfileMover(mesh, net, binding=binding)
    driver = _jaw_driver(frame)
    rest_world = driver.transforms(0.0, 0.0, 0.0)
    g = Graph()
    g.add(NetMaps(net), "net_maps")
    g.add(Parametrize(binding), "parametrize")
    for m in MAPS:
        g.connect(f"net_maps.{m}", f"parametrize.net_{m}")
    g.add(JawNode(driver), "jaw")
    g.add(MouthPoser(net.rest_positions, frame, rest_world), "poser")
    g.connect("jaw.transforms", "poser.transforms")
    for name, (src, keys) in NET_REMAPS.items():
        _add_remap(g, name, src, keys)
    g.add(ProfileMoverNode(mover), "mover")
    g.connect("poser.control_points", "mover.control_points")
    g.add(RemapNode(), "gate")
    g.connect("parametrize.radial", "gate.x")
    g.set("gate.spline", RemapSpline(GATE_KEYS))
    # Unreached parts below the seam (lower teeth, gums) follow the jaw.
    held = binding.held
    below = frame.to_local(mesh.points)[:, 1] < 0
    comp = mesh.components
    frac = np.bincount(comp, weights=below.astype(float), minlength=mesh.n_components) / np.maximum(
        np.bincount(comp, minlength=mesh.n_components), 1)
    held_jaw = np.where(held, (frac[comp] > 0.5).astype(float), 0.0)
    g.add(FaceOutput(mesh.points, held, held_jaw), "out")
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
