"""The predefined face curvenet, refit onto a face from its landmarks and lip seam.

Curves (right to left, in the mouth frame: x̂ toward the character's left,
ŷ up, ẑ out of the face):

- ``seam_upper`` / ``seam_lower``: the inner lip seam, from the mesh's own edges;
- ``border_upper`` / ``border_lower``: the outer lip borders, through
  ``upper_lip_top`` / ``lower_lip_bottom``, meeting the seam at the corners;
- ``extent``: a loop at the mouth's extent;
- ``anchor``: an outer loop in skin that mouth and jaw poses leave at rest;
- ``spoke_*``: radial curves joining seam, border, extent and anchor;
- ``jaw_line``: along the lower face through the chin;
- ``bag_upper`` / ``bag_lower``: into the mouth bag, where the mesh has one.

Maps: ``u`` (0 right corner → 1 left), ``v`` (1 upper lip → 0 lower),
``radial`` (0 on the seam, 1 at the extent, 2 at the anchor), ``depth``
(0 on the face surface, 1 at the back of the mouth bag). A few points carry
hand-set values; the rest are auto-smooth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from facerig.curvenet import Curvenet
from facerig.errors import FormatError, RigError
from facerig.graph import is_real_number
from facerig.mesh import PolyMesh

from .seam import LipSeam, landmark_vertices

MAPS = ("u", "v", "radial", "depth")
#: Seam fractions (−1 right corner … 1 left corner) where spokes start.
SPOKE_FRACTIONS = (-0.6, -0.2, 0.2, 0.6)
#: The exponent p of the seam's ``v`` profile ½ ± ½ (1 − f²)^p (see ``_author_maps``).
V_PROFILE = 2.0
#: ``depth`` where the bag's curves start, just inside the mouth: the lip
#: controls fade with depth, so the bag's front follows them only in part.
BAG_FRONT_DEPTH = 0.3


@dataclass(frozen=True)
class MouthFrame:
    """The mouth's frame: centre, axes, half width and landmark heights (all in mesh units)."""

    centre: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    half_width: float
    lip_top: float
    lip_bottom: float
    nose: float
    chin: float

    def to_local(self, p: np.ndarray) -> np.ndarray:
        """World → mouth-frame coordinates."""
        return (np.asarray(p) - self.centre) @ np.stack([self.x, self.y, self.z], 1)

    def to_world(self, q: np.ndarray) -> np.ndarray:
        """Mouth-frame → world coordinates."""
        return self.centre + np.asarray(q) @ np.stack([self.x, self.y, self.z])

    def to_json(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}

    @classmethod
    def from_json(cls, d: dict) -> "MouthFrame":
        """Rebuild from :meth:`to_json`, checking every field (it may come from an edited file).

        Raises
        ------
        FormatError
            For a missing or extra field, a vector that is not three finite
            numbers, a length that is not a positive finite number, or axes
            that are not orthonormal.
        """
        if not isinstance(d, dict):
            raise FormatError(f"mouth frame must be an object, got {type(d).__name__}")
        fields = list(cls.__dataclass_fields__)
        missing, extra = [k for k in fields if k not in d], [k for k in d if k not in fields]
        if missing or extra:
            raise FormatError(f"mouth frame: fields {', '.join(map(repr, missing))} missing" if missing
                              else f"mouth frame: unknown fields {', '.join(map(repr, extra))}")
        values = {}
        for k in fields:
            v = d[k]
            if k in ("centre", "x", "y", "z"):
                ok = (isinstance(v, list) and len(v) == 3
                      and all(is_real_number(c) and abs(c) < 1e300 for c in v))
                if not ok:
                    raise FormatError(f"mouth frame: field {k!r} must be three finite numbers, got {v!r}")
                values[k] = np.array(v, float)
            else:
                if not (is_real_number(v) and 0 < v < 1e300):
                    raise FormatError(f"mouth frame: field {k!r} must be a positive finite number, got {v!r}")
                values[k] = float(v)
        axes = np.stack([values["x"], values["y"], values["z"]])
        if not np.allclose(axes @ axes.T, np.eye(3), atol=1e-6):
            raise FormatError("mouth frame: axes 'x', 'y', 'z' are not orthonormal")
        return cls(**values)


def mouth_frame(landmarks: dict) -> MouthFrame:
    """The mouth frame from the landmarks (corners, lip top/bottom, nose tip, chin).

    Parameters
    ----------
    landmarks : dict of name → (3,) position

    Returns
    -------
    MouthFrame

    Examples
    --------
    >>> from rigs import default_landmarks
    >>> f = mouth_frame(default_landmarks())
    >>> f.x.round(6).tolist(), round(float(f.half_width), 2)
    ([1.0, 0.0, 0.0], 2.35)
    """
    need = ("mouth_corner_l", "mouth_corner_r", "upper_lip_top", "lower_lip_bottom", "nose_tip", "chin")
    for k in need:
        if k not in landmarks:
            raise RigError(f"landmark '{k}' is missing; needed: {', '.join(need)}")
    L = {k: np.asarray(landmarks[k], float) for k in need}
    c = 0.5 * (L["mouth_corner_l"] + L["mouth_corner_r"])
    x = L["mouth_corner_l"] - L["mouth_corner_r"]
    a = 0.5 * np.linalg.norm(x)
    if a <= 0:
        raise RigError("the mouth corners coincide")
    x = x / (2 * a)
    y = L["upper_lip_top"] - L["lower_lip_bottom"]
    y = y - (y @ x) * x
    if np.linalg.norm(y) < 1e-9 * a:
        raise RigError("upper_lip_top and lower_lip_bottom do not span the mouth's height")
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    h = lambda k: float((L[k] - c) @ y)  # noqa: E731
    frame = MouthFrame(c, x, y, z, a, h("upper_lip_top"), -h("lower_lip_bottom"), h("nose_tip"), -h("chin"))
    if not (frame.nose > frame.lip_top > 0 and frame.chin > frame.lip_bottom > 0):
        raise RigError("landmarks out of order: expected nose tip above the upper lip top, "
                       "and the chin below the lower lip bottom")
    return frame


class _FrontSurface:
    """Finds the front-most mesh point under a mouth-frame (x, y) position."""

    def __init__(self, mesh: PolyMesh, frame: MouthFrame, component: int):
        ids = np.flatnonzero(mesh.components == component)
        self.ids = ids
        self.local = frame.to_local(mesh.points[ids])
        self.tree = cKDTree(self.local[:, :2])
        self.radius = 1.5 * mesh.mean_edge_length()

    def vertex(self, xy) -> int:
        xy = np.asarray(xy, float)
        near = self.tree.query_ball_point(xy, self.radius)
        if not near:
            _, k = self.tree.query(xy)
            near = [int(k)]
        near = np.asarray(near)
        return int(self.ids[near[np.argmax(self.local[near, 2])]])


def _resample_path(mesh: PolyMesh, path: np.ndarray, count: int) -> np.ndarray:
    """``count`` vertices of an edge path, evenly spaced by arc length (ends kept)."""
    P = mesh.points[path]
    arc = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    # Nearest path point to each target arc length (symmetric paths give symmetric picks).
    picks = np.abs(arc[None, :] - np.linspace(0, arc[-1], count)[:, None]).argmin(axis=1)
    picks[0], picks[-1] = 0, len(path) - 1
    picks = np.unique(picks)
    if len(picks) < 3:
        raise RigError("the lip seam is too short to refit the template (under 3 points)")
    return path[picks]


def _mouth_bag(mesh: PolyMesh, frame: MouthFrame, seam: LipSeam, component: int):
    """The mouth bag's points, as a boolean mask over the mesh (or None).

    The bag is either skin that folds inward at the seam (reached from the
    seam through the mouth's interior, as on the built-in face), or a
    separate part that fills the mouth region (ICT's mouth socket): the
    largest such part that straddles the mid-plane and reaches back.
    """
    local = frame.to_local(mesh.points)
    a = frame.half_width
    region = ((local[:, 2] < 0.0) & (local[:, 2] > -4.5 * a) & (np.abs(local[:, 0]) < 1.6 * a)
              & (local[:, 1] < 0.5 * (frame.lip_top + frame.nose))
              & (local[:, 1] > -0.5 * (frame.lip_bottom + frame.chin)))
    comps = mesh.components
    # Folded skin: walk from the seam through the mouth interior only.
    allowed = region & (comps == component)
    allowed[seam.upper] = True
    allowed[seam.lower] = True
    mask = sp.diags(allowed.astype(float))
    G = (mask @ mesh.edge_graph @ mask).tocsr()
    G.eliminate_zeros()
    dist = dijkstra(G, indices=[seam.upper[len(seam.upper) // 2]], limit=np.inf)[0]
    bag = np.isfinite(dist) & region & (comps == component)
    # A separate part lying wholly in the mouth region, straddling the mid-plane.
    counts = np.bincount(comps, minlength=mesh.n_components)
    inside = np.bincount(comps, weights=region.astype(float), minlength=mesh.n_components)
    lo = np.full(mesh.n_components, np.inf)
    hi = np.full(mesh.n_components, -np.inf)
    np.minimum.at(lo, comps, local[:, 0])
    np.maximum.at(hi, comps, local[:, 0])
    zmin = np.full(mesh.n_components, np.inf)
    np.minimum.at(zmin, comps, local[:, 2])
    part = (inside >= 0.9 * counts) & (lo < -0.3 * a) & (hi > 0.3 * a) & (zmin < -1.5 * a)
    part[component] = False
    if part.any():
        best = int(np.argmax(np.where(part, counts, 0)))
        if counts[best] > bag.sum():
            bag = comps == best
    if bag.sum() < 8 or local[bag, 2].min() > -1.0 * a:
        return None
    return bag


def _bag_profile(mesh: PolyMesh, frame: MouthFrame, bag: np.ndarray, count: int = 3):
    """Mid-plane points of the bag: its back, and roof / floor points at even depths.

    Returns
    -------
    back : (3,) local position
    roof, floor : (count, 3) local positions

    ``None`` where the bag has no section by its mid-plane.
    """
    local = frame.to_local(mesh.points)
    tol = 1.5 * mesh.mean_edge_length()
    # The bag's section by its mid-plane: its points on the plane and where its
    # edges cross it. Points picked there lie on the surface and on the plane,
    # so a mirror-symmetric face gets the same net on both sides (a position
    # rooted at its closest point, on a fan of triangles that is not
    # symmetric, would land off the plane).
    x = local[:, 0]
    on = np.abs(x) <= 1e-9 * frame.half_width
    x = np.where(on, 0.0, x)
    e = mesh.edges[bag[mesh.edges].all(axis=1)]
    cross = e[x[e[:, 0]] * x[e[:, 1]] < 0]
    t = x[cross[:, 0]] / (x[cross[:, 0]] - x[cross[:, 1]])
    mid = np.concatenate([local[bag & on],
                          local[cross[:, 0]] + t[:, None] * (local[cross[:, 1]] - local[cross[:, 0]])])
    mid[:, 0] = 0.0
    if len(mid) < 4:
        # No surface along the mid-plane (a bag of two side walls): a curve
        # down the middle would bind to whichever wall is nearer.
        return None
    back = mid[np.argmin(mid[:, 2])] * [0.0, 1.0, 1.0]
    front = mid[:, 2].max()
    roof, floor = [], []
    for t in np.linspace(0, 1, count + 2)[1:-1]:
        z = front + t * (back[2] - front)
        near = mid[np.abs(mid[:, 2] - z) < tol]
        if len(near) == 0:
            near = mid[np.argsort(np.abs(mid[:, 2] - z))[:4]]
        # The section's own points, so that each lies on the surface.
        roof.append(near[np.argmax(near[:, 1])])
        floor.append(near[np.argmin(near[:, 1])])
    return back, np.array(roof), np.array(floor)


def refit_template(mesh: PolyMesh, landmarks: dict, seam: LipSeam,
                   seam_points: int = 9) -> tuple[Curvenet, MouthFrame]:
    """Refit the predefined face curvenet onto a face.

    Parameters
    ----------
    mesh : PolyMesh
        The face (mouth opened, see :func:`rigs.face.seam.open_mouth`).
    landmarks : dict
    seam : LipSeam
        The mesh's inner lip seam.
    seam_points : int
        Control points on each seam arc (corners included).

    Returns
    -------
    curvenet : Curvenet
        With the curves and the four maps of the module docstring.
    frame : MouthFrame

    Examples
    --------
    >>> from rigs import default_face, default_landmarks
    >>> from rigs.face.seam import find_lip_seam
    >>> m = default_face(2000); lm = default_landmarks(m)
    >>> net, frame = refit_template(m, lm, find_lip_seam(m, lm))
    >>> net.map_names, "anchor" in [c.name for c in net.curves]
    (['u', 'v', 'radial', 'depth'], True)
    """
    frame = mouth_frame(landmarks)
    chin = landmark_vertices(mesh, landmarks, names=("chin",))["chin"]
    comp = int(mesh.components[seam.upper[0]])
    front = _FrontSurface(mesh, frame, comp)
    a = frame.half_width
    net = Curvenet(mesh)
    # Mesh points are kept apart unless they are the same point: the lips' seam
    # points nearly touch at the corners but belong to different lips.
    add_v = lambda v: dedupe(net.add_point(vertex=int(v)), tol=0.0)  # noqa: E731

    merge = 0.25 * mesh.mean_edge_length()

    skin = net.component_locator(comp)
    z_front = float(frame.to_local(mesh.points[mesh.components == comp])[:, 2].max()) + frame.half_width

    def at(x, y, optional=False):
        # Root at the first skin hit of a ray from in front of the face, straight
        # back (symmetric targets give symmetric points); where the ray misses, at
        # the front-most skin point under (x, y), or nowhere (None) for an
        # optional point. A target that lands on an existing point (a coarse
        # mesh, or a face cut off below the chin) reuses it.
        hit, pos = skin.cast(frame.to_world([[x, y, z_front]]), -frame.z[None])
        if not hit[0]:
            # A ray down an edge may slip between its two faces: the mean hit
            # of two rays either side (a pair that mirrors onto itself).
            d = 1e-4 * mesh.mean_edge_length()
            for off in ([[d, 0.0], [-d, 0.0]], [[0.0, d], [0.0, -d]]):
                o = np.column_stack([x + np.array(off)[:, 0], y + np.array(off)[:, 1], [z_front] * 2])
                two, at2 = skin.cast(frame.to_world(o), -np.repeat(frame.z[None], 2, axis=0))
                if two.all():
                    hit, pos = two[:1], at2.mean(axis=0, keepdims=True)
                    break
        if not hit[0]:
            if optional:
                return None
            pos = frame.to_world([[x, y, frame.to_local(mesh.points[front.vertex((x, y))])[2]]])
        return dedupe(net.add_point(position=pos[0], component=comp))

    def dedupe(pid, tol=merge):
        X = net.rest_positions
        d = np.linalg.norm(X[:pid] - X[pid], axis=1)
        return int(np.argmin(d)) if pid and d.min() <= tol else pid

    def add_curve(ids, closed=False, name=None):
        # Drop consecutive repeats left by merged points.
        ids = [i for k, i in enumerate(ids) if k == 0 or i != ids[k - 1]]
        if closed and len(ids) > 1 and ids[0] == ids[-1]:
            ids = ids[:-1]
        if len(ids) >= (3 if closed else 2):
            net.add_curve(ids, closed=closed, name=name)

    up = _resample_path(mesh, seam.upper, seam_points)
    lo = _resample_path(mesh, seam.lower, seam_points)
    r_corner, l_corner = add_v(up[0]), add_v(up[-1])
    seam_u = [r_corner] + [add_v(v) for v in up[1:-1]] + [l_corner]
    seam_l = [r_corner] + [add_v(v) for v in lo[1:-1]] + [l_corner]
    add_curve(seam_u, name="seam_upper")
    add_curve(seam_l, name="seam_lower")

    # Lip borders: the seam pushed outward to the lip top/bottom, tapering to the corners.
    def border(seam_ids, sign, height):
        ids = [seam_ids[0]]
        for pid in seam_ids[1:-1]:
            q = frame.to_local(net.rest_positions[pid])
            f = np.clip(q[0] / a, -1, 1)
            ids.append(at(q[0], q[1] + sign * height * (1 - f * f) ** 0.6))
        return ids + [seam_ids[-1]]

    seam_h_up = frame.to_local(net.rest_positions[seam_u[len(seam_u) // 2]])[1]
    seam_h_lo = frame.to_local(net.rest_positions[seam_l[len(seam_l) // 2]])[1]
    bord_u = border(seam_u, +1, frame.lip_top - seam_h_up)
    bord_l = border(seam_l, -1, frame.lip_bottom + seam_h_lo)
    add_curve(bord_u, name="border_upper")
    add_curve(bord_l, name="border_lower")

    # Extent and anchor loops, as ellipses around the mouth; spokes at fixed angles.
    top_e = frame.lip_top + 0.3 * (frame.nose - frame.lip_top)
    bot_e = frame.lip_bottom + 0.55 * (frame.chin - frame.lip_bottom)
    top_a = frame.lip_top + 0.55 * (frame.nose - frame.lip_top)
    bot_a = frame.chin + 2.4 * (frame.chin - frame.lip_bottom)
    fr = np.asarray(SPOKE_FRACTIONS)
    upper_angles = np.arccos(np.clip(fr, -1, 1))           # (0, π): left → right over the top
    # Counter-clockwise from the right corner (angle π): over the top to the left corner (0), back under.
    spoke_angles = np.concatenate([[np.pi], np.sort(upper_angles)[::-1], [0.0], -np.sort(upper_angles)])

    def ellipse(t, rx, top, bot):
        return rx * np.cos(t), (top if np.sin(t) >= 0 else bot) * np.sin(t)

    def loop(rx, top, bot, extra, optional=False):
        # Loop points at the spoke angles, plus `extra` between each pair.
        ts = []
        ring = list(spoke_angles) + [spoke_angles[0] - 2 * np.pi]
        for t0, t1 in zip(ring[:-1], ring[1:]):
            ts += list(np.linspace(t0, t1, extra + 2)[:-1])
        # Made from the top down, each right point just before its mirror
        # image: a point merged into an earlier neighbour then merges the
        # same way on both sides.
        ts = np.array(ts)
        off = np.abs((ts - 0.5 * np.pi + np.pi) % (2 * np.pi) - np.pi)
        ids = [0] * len(ts)
        order = np.lexsort((np.cos(ts) >= 0, np.round(off, 9)))
        for k in order:
            ids[k] = at(*ellipse(ts[k], rx, top, bot), optional=optional)
        missing = np.array([i is None for i in ids])
        # Only a single run of missing points is left out (the loop stays one
        # curve); any others are rooted where they would have been.
        starts = np.flatnonzero(missing & ~np.roll(missing, 1))
        if len(starts) > 1 or missing.all():
            for k in order:
                if ids[k] is None:
                    ids[k] = at(*ellipse(ts[k], rx, top, bot))
        keyed = ids[:: extra + 1]
        return ids, keyed, ts

    ext_ids, ext_key, ext_t = loop(1.55 * a, top_e, bot_e, 1)
    # An odd number of points between spokes: one lies on the mid-plane, top and bottom.
    # Where the face ends above the anchor's targets (a mask cut off at the
    # chin), the anchor is an open arc over what skin there is: pinned to the
    # chin's edge, it would hold the chin still while the jaw drops the lip.
    anc_ids, anc_key, anc_t = loop(2.5 * a, top_a, bot_a, 1, optional=True)
    # A closed curve's samples are spaced evenly from its first point: starting
    # it on the mid-plane (the top of the loop) makes them mirror symmetric.
    def from_top(ids, ts):
        k = int(np.argmin(np.abs(ts - 0.5 * np.pi)))
        return ids[k:] + ids[:k]

    add_curve(from_top(ext_ids, ext_t), closed=True, name="extent")
    if None in anc_ids:
        gap = np.array([i is None for i in anc_ids])
        first = int(np.flatnonzero(gap & ~np.roll(gap, 1))[0])
        run = [anc_ids[(first + j) % len(anc_ids)] for j in range(len(anc_ids))]
        add_curve([i for i in run if i is not None], name="anchor")
        anc_t = anc_t[~gap]
        anc_ids = [i for i in anc_ids if i is not None]
    else:
        add_curve(from_top(anc_ids, anc_t), closed=True, name="anchor")

    # Spoke k starts at: right corner, upper seam points (right→left), left corner, lower (left→right).
    def seam_at(ids, f):
        X = net.rest_positions[ids]
        q = frame.to_local(X)[:, 0] / a
        k = 1 + int(np.argmin(np.abs(q[1:-1] - f)))
        return k

    starts, borders = [r_corner], [None]
    for f in np.sort(fr):            # right (−) → left (+) over the top: angle decreasing
        k = seam_at(seam_u, f)
        starts.append(seam_u[k])
        borders.append(bord_u[k])
    starts.append(l_corner)
    borders.append(None)
    for f in np.sort(fr)[::-1]:      # left → right under the bottom
        k = seam_at(seam_l, f)
        starts.append(seam_l[k])
        borders.append(bord_l[k])
    chin_pt = add_v(chin)
    # The jaw line runs through the spokes of the lower face (the corner spokes and
    # those under the mouth), between extent and anchor, and through the chin. It
    # shares a point with each spoke it meets: curves that cross without a
    # shared point ask for two values in one place.
    jaw_pts = []
    for k, (s, b, e, an) in enumerate(zip(starts, borders, ext_key, anc_key)):
        t = spoke_angles[k]
        chain = [s] + ([b] if b is not None else []) + [e]
        if np.sin(t) < -1e-9 or np.cos(t) ** 2 > 1 - 1e-12:
            jp = chin_pt if abs(np.cos(t)) < 1e-9 else at(*ellipse(t, 2.05 * a, top_a, 0.5 * (bot_e + bot_a)))
            chain.append(jp)
            jaw_pts.append((t % (2 * np.pi) if t < np.pi - 1e-9 else t, jp))
        if an is not None:
            chain.append(an)
        add_curve(chain, name=f"spoke{k}")
    # Right corner (angle π) under the mouth to the left corner (angle 2π ≡ 0).
    if chin_pt not in [p for _, p in jaw_pts]:
        jaw_pts.append((1.5 * np.pi, chin_pt))
    jaw_pts.sort(key=lambda q: q[0] if q[0] > 1e-9 else 2 * np.pi)
    add_curve([p for _, p in jaw_pts], name="jaw_line")

    bag = _mouth_bag(mesh, frame, seam, comp)
    back, bag_fronts = None, []
    profile = None
    if bag is not None:
        depth = frame.to_local(mesh.points[bag])[:, 2]
        count = int(np.clip(np.ptp(depth) / (1.5 * mesh.mean_edge_length()), 3, 16))
        profile = _bag_profile(mesh, frame, bag, count)
    if profile is not None:
        # Bag points lie on the mid-plane, so a symmetric face gets a symmetric net.
        part = int(np.bincount(mesh.components[bag]).argmax())
        # Dense enough that the curve hugs the roof (the count above): samples
        # cutting through the cavity would bind to whichever side wall is nearer.
        back_q, roof, floor = profile
        root = lambda q: net.add_point(position=frame.to_world(q), component=part)  # noqa: E731
        back = root(back_q)
        # The bag's curves start just inside the mouth, apart from the skin's net:
        # leaving a seam point they would run along the lip's inner face, the
        # same way as the spoke there, and give the point no frame.
        # Two depths may pick the same point of a coarse section: once is enough.
        def distinct(Q):
            out = []
            for q in Q:
                if all(np.linalg.norm(q - p) > 1e-9 * a for p in out[-1:] + [back_q]):
                    out.append(q)
            return out

        bag_curves = [[root(q) for q in distinct(roof)] + [back]]
        # A floor curve only where the bag has a floor apart from its roof; two
        # curves through the same points with different v would fight.
        if (roof[:, 1] - floor[:, 1]).min() > 0.3 * frame.half_width:
            bag_curves.append([root(q) for q in distinct(floor)] + [back])
        for name, ids in zip(("bag_upper", "bag_lower"), bag_curves):
            add_curve(ids, name=name)
        bag_fronts = [ids[0] for ids in bag_curves]

    _author_maps(net, frame, seam_u, seam_l, ext_ids, ext_t, anc_ids, anc_t, back, bag_fronts)
    return net, frame


def _author_maps(net, frame, seam_u, seam_l, ext_ids, ext_t, anc_ids, anc_t, back, bag_fronts):
    """Hand-set the few values of the four maps; everything else stays auto-smooth."""
    r, l = seam_u[0], seam_u[-1]
    uc, lc = seam_u[len(seam_u) // 2], seam_l[len(seam_l) // 2]
    for name in MAPS:
        net.add_map(name)
    # u: corners and lip centres, and the loops by angle.
    net.set_weight("u", r, 0.0)
    net.set_weight("u", l, 1.0)
    net.set_weight("u", uc, 0.5)
    net.set_weight("u", lc, 0.5)
    for ids, ts in ((ext_ids, ext_t), (anc_ids, anc_t)):
        for pid, t in zip(ids, ts):
            net.set_weight("u", pid, 0.5 + 0.5 * np.cos(t))
    # v: 1 on the upper lip, 0 on the lower, ½ at the corners, along the seam
    # as ½ ± ½ (1 − f²)^p (f: −1 right corner … 1 left). The jaw takes each
    # seam point by its v, so the opening's outline follows that profile: held
    # at 1 over the middle and ramped to ½ at the corners, it opened as a
    # hexagon; the profile opens it round. Its slope at the corners is 0 for
    # p > 1, so the two lips part gradually there: a steep v across the corner
    # (the lips' shear) creased it when the jaw opened.
    net.set_weight("v", r, 0.5)
    net.set_weight("v", l, 0.5)
    for seam, side in ((seam_u, 1.0), (seam_l, -1.0)):
        n = len(seam) - 1
        for k in range(1, n):
            f = 2 * k / n - 1
            net.set_weight("v", seam[k], 0.5 + 0.5 * side * (1.0 - f * f) ** V_PROFILE)
    for ids, ts in ((ext_ids, ext_t), (anc_ids, anc_t)):
        for pid, t in zip(ids, ts):
            if abs(np.sin(t)) > 0.5:
                net.set_weight("v", pid, 1.0 if np.sin(t) > 0 else 0.0)
    # radial: 0 on the seam, 1 at the extent, 2 at the anchor (beyond the mouth's reach).
    for pid in set(seam_u) | set(seam_l):
        net.set_weight("radial", pid, 0.0)
    for pid in ext_ids:
        net.set_weight("radial", pid, 1.0)
    for pid in anc_ids:
        net.set_weight("radial", pid, 2.0)
    # depth: 0 on the face surface, 1 at the back of the mouth bag.
    for pid in set(seam_u) | set(seam_l) | set(anc_ids):
        net.set_weight("depth", pid, 0.0)
    if back is not None:
        # The bag is its own part of the net: every map gets a value at each end.
        # Its first curve runs along the roof, its second (where the bag has a
        # floor apart from the roof) along the floor: the roof goes with the
        # upper lip (v = 1) and the floor with the lower, so the jaw does not
        # shear the inner wall behind the upper lip (with v = ½ at the roof's
        # front, it creased there when the jaw opened). They meet at the back.
        for k, front in enumerate(bag_fronts):
            for name, value in (("u", 0.5), ("v", 1.0 - k), ("radial", 0.0), ("depth", BAG_FRONT_DEPTH)):
                net.set_weight(name, front, value)
        for name, value in (("u", 0.5), ("v", 0.5),
                            ("radial", 0.0), ("depth", 1.0)):
            net.set_weight(name, back, value)
