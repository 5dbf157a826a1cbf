"""The built-in default face: a procedural, quad-dominant stylised head.

The head is one structured grid. Rings run around the head from a pole at
the crown down to an open neck; columns run from the front centre line
(column 0, ``x = 0``) round the back. The mouth is a slit along one ring:
the ring's vertices between the two mouth corners are doubled, the upper
copies closing the upper lip and the lower copies the lower lip, so the
lips are separate sheets of faces meeting only at the corners. The slit's
rim (the inner lip seam) continues inward as a tube that closes into a
pouch, the mouth bag. Inside the bag sit two rows of teeth, each a closed
box swept along an arch: parts of their own, which the face rig moves with
the skull (upper) or the jaw (lower). The only boundary is the neck.

Shape comes from a smooth base head (a swept ellipse profile, embedded by
construction, with the mouth bag swept inside it) bent by shears
``z += f(x, y) w(z)`` with ``1 + f w' > 0`` and, for the ears, a scaling
``x *= 1 + e(y, z)`` with ``e > -1``. Each is a diffeomorphism of space, so
the bent head, lips and mouth bag cannot intersect themselves or each other
if the base ones do not, at any resolution.

Units are cm, +y up, the face looks down +z and +x is the character's own
left. The mesh is mirror symmetric about ``x = 0`` exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from facerig.mesh import PolyMesh

# -- base head ----------------------------------------------------------------
# The generatrix is parametrised by a polar angle phi: an elliptic arc, its
# radius squared off a little, from the crown (phi = 0) to the widest ring
# (phi = pi/2), then a straight descent in y while the radius eases into the
# neck. Rings are spaced in phi, so they stay even over the crown.
_YC = 4.0            # height of the widest ring (the temples)
_RY = 9.0            # crown at _YC + _RY
_AX = 7.5            # half-width of the skull
_AZ_FRONT = 9.5      # front semi-axis of the skull
_AZ_BACK = 10.0      # back semi-axis (the occiput sticks out further)
_Z0 = -0.3           # the skull's centre along z
_SQUARE = 0.85       # exponent < 1 on the skull's sine squares the dome off
_Y_NECK = -10.5      # the neck radius is reached here
_Y_END = -15.0       # the neck opening
_RHO_NECK = 0.7      # neck radius as a fraction of the skull's
_PHI_END = np.pi / 2 + (_YC - _Y_END) / _RY

# -- mouth --------------------------------------------------------------------
_Y_SEAM = -3.35                          # height of the lip seam
_PHI_SEAM = np.pi / 2 + (_YC - _Y_SEAM) / _RY
_X_CORNER = 2.35                         # mouth corners at x = +-_X_CORNER
_GAP = 0.035                             # each lip's seam stands this far off the slit (cm)
_GAP_PHI = _GAP / _RY
_GAP_WINDOW = 5.0 * _GAP_PHI             # rows within this of the seam make room for the gap
_Y_LIP_TOP = _Y_SEAM + 0.6               # most forward point of the upper lip
_Y_LIP_BOTTOM = _Y_SEAM - 0.75           # most forward point of the lower lip
_BAG_BACK = 2.2                          # base-space z of the back of the mouth bag
_BAG_HEIGHT = 1.3                        # half-height of the opened mouth bag
_BAG_DROP = 0.8                          # the bag sinks toward the throat


def _ss(t):
    """Cubic smoothstep on [0, 1], clamped: C1 blends with flat ends."""
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _profile(phi):
    """Height, radius factor and neck blend of the base head at polar angle ``phi``."""
    upper = phi < np.pi / 2
    y = np.where(upper, _YC + _RY * np.cos(phi), _YC - _RY * (phi - np.pi / 2))
    dome = np.sin(np.minimum(phi, np.pi / 2)) ** _SQUARE
    rho = np.where(upper, dome, 1.0 - (1.0 - _RHO_NECK) * _ss((_YC - y) / (_YC - _Y_NECK)))
    neck = _ss((-2.0 - y) / 9.0)
    return y, rho, neck


def _base_points(phi, theta):
    """Points of the base head at polar angle ``phi`` and azimuth ``theta`` (0 = front)."""
    y, rho, neck = _profile(phi)
    # The neck is rounder than the skull and sits behind its centre.
    az_front = _AZ_FRONT - 2.3 * neck
    az_back = _AZ_BACK - 2.6 * neck
    a = 0.5 * (az_front + az_back)
    b = 0.5 * (az_front - az_back)
    c = np.cos(theta)
    x = rho * _AX * np.sin(theta)
    z = _Z0 - 1.2 * neck + rho * (a * c + b * c * c)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


_RHO_SEAM = float(_profile(np.array(_PHI_SEAM))[1])
_THETA_CORNER = float(np.arcsin(_X_CORNER / (_RHO_SEAM * _AX)))


def _gauss(x2, y, cy, sx, sy):
    """Gaussian bump in ``(x, y)`` given ``x2 = x**2`` (keeps every term even in x)."""
    return np.exp(-x2 / (sx * sx) - ((y - cy) / sy) ** 2)


def _skewed(y, cy, s_above, s_below):
    """A bump in y peaking at ``cy``, with separate widths above and below (C1 at the peak)."""
    u = y - cy
    return np.exp(-(u / np.where(u > 0, s_above, s_below)) ** 2)


def _front_base_z(y):
    """z of the base head on the front centre line at height ``y``."""
    phi = np.where(y >= _YC, np.arccos(np.clip((y - _YC) / _RY, -1.0, 1.0)), np.pi / 2 + (_YC - y) / _RY)
    return _base_points(phi, np.zeros_like(phi))[..., 2]


def _face_ramp(z):
    """How much of the face-plane shear a base point at depth ``z`` takes."""
    return _ss((z + 2.0) / 8.0)


# The face plane's centre-line profile (no nose, no lips): forehead, brow,
# the flat between the cheeks, the lips' base, the chin and under the chin.
_FRONT = PchipInterpolator(
    [-10.3, -9.8, -9.1, -8.5, -7.8, -6.7, -5.4, -4.3, -3.35, -2.6, -1.3, 0.5, 2.0, 3.5, 4.8, 6.0, 7.5, 9.0, 10.5],
    [3.9, 4.9, 7.3, 9.2, 10.15, 10.6, 10.2, 10.45, 10.6, 10.8, 10.85, 10.5, 10.2, 9.9, 10.1, 9.9, 9.6, 8.8, 7.4])
# Half-width of the face plane by height: broad forehead, narrow chin.
_FACE_WIDTH = PchipInterpolator([-10.3, -6.7, -3.35, 0.0, 3.5, 6.0, 10.5],
                                [3.0, 3.3, 4.0, 4.8, 5.2, 5.5, 5.5])


def _deform(p):
    """Bend base-space points into the face: the face plane, then features.

    Both stages are shears ``z += f(x, y) w(z)``; ``w`` ramps in from behind
    the face so the back of the head is left alone, and ``1 + f w' > 0``
    everywhere, so each stage maps space one-to-one.
    """
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    x2 = x * x
    # Stage 1: push the front of the base head out to the face-plane profile
    # on the centre line (so that profile is met exactly), falling off
    # sideways; nothing moves above the forehead or below the throat.
    yc = np.clip(y, -10.3, 10.5)
    zb = _front_base_z(yc)
    lift = np.clip((_FRONT(yc) - zb) / _face_ramp(zb), 0.0, None)
    lift = lift * (1.0 - _ss((y - 9.5) / 3.0)) * _ss((y + 11.0) / 1.2)
    side = np.exp(-(x2 / _FACE_WIDTH(yc) ** 2) ** 1.5)
    z = z + lift * side * _face_ramp(z)

    # Stage 2: features. Only the eye sockets and the mouth corners are
    # negative, and small enough for the ramp's slope (1.5 / 3.5).
    xl = np.sqrt(x2)
    lip_span = np.exp(-(xl / (0.85 * _X_CORNER)) ** 4)
    upper_lip = 0.75 * lip_span * _skewed(y, _Y_LIP_TOP, 0.9, 0.33)
    lower_lip = 0.7 * np.exp(-(xl / (0.78 * _X_CORNER)) ** 4) * _skewed(y, _Y_LIP_BOTTOM, 0.33, 0.75)
    corners = -0.25 * _gauss((xl - _X_CORNER) ** 2, y, _Y_SEAM, 0.45, 0.45)
    ridge = 1.4 * np.exp(-x2 / 0.75 ** 2) * _ss((4.3 - y) / 3.8) * (1.0 - _ss((0.2 - y) / 1.0))
    tip = 1.1 * _gauss(x2, y, 0.35, 1.0, 0.9)
    alae = 0.9 * (_gauss((x - 1.15) ** 2, y, -0.4, 0.6, 0.6) + _gauss((x + 1.15) ** 2, y, -0.4, 0.6, 0.6))
    eyes = (-0.85 * (_gauss((x - 3.2) ** 2, y, 3.7, 1.4, 1.05) + _gauss((x + 3.2) ** 2, y, 3.7, 1.4, 1.05))
            + 0.7 * (_gauss((x - 3.2) ** 2, y, 3.55, 0.85, 0.6) + _gauss((x + 3.2) ** 2, y, 3.55, 0.85, 0.6)))
    brow = 0.55 * np.exp(-x2 / 3.8 ** 2 - ((y - 5.4) / 0.9) ** 2)
    cheeks = 0.5 * (_gauss((x - 4.2) ** 2, y, 0.8, 1.5, 1.6) + _gauss((x + 4.2) ** 2, y, 0.8, 1.5, 1.6))
    f = upper_lip + lower_lip + corners + ridge + tip + alae + eyes + brow + cheeks
    z = z + f * _ss((z - 4.0) / 3.5)

    # Ears: scaling x by a positive factor that depends on (y, z) only is
    # one-to-one too; a rim with a shallow bowl (the concha) in it.
    ear = (0.2 * np.exp(-((y - 1.8) / 2.7) ** 4 - ((z + 1.2) / 1.1) ** 2)
           - 0.06 * np.exp(-((y - 1.4) / 1.1) ** 2 - ((z + 0.9) / 0.55) ** 2))
    return np.stack([x * (1.0 + ear), y, z], axis=-1)


# -- layout -------------------------------------------------------------------

def _row_density(phi):
    """Rings per radian of phi per unit resolution: denser over the face, densest at the lips."""
    y = _profile(phi)[0]
    return 10.0 * (1.0 + 1.2 * np.exp(-((y + 1.5) / 6.0) ** 2)
                   + 1.4 * np.exp(-((y - _Y_SEAM) / 1.5) ** 2))


def _column_density(theta):
    """Columns per radian of azimuth per unit resolution: denser toward the front."""
    return 8.0 * (1.0 + 1.2 * np.exp(-(theta / 0.8) ** 2) + 1.4 * np.exp(-(theta / 0.35) ** 2))


_TABLE = 4097
_PHI_TAB = np.linspace(0.0, _PHI_END, _TABLE)
_THETA_TAB = np.linspace(0.0, np.pi, _TABLE)


def _cumulative(x, g):
    """Trapezoid-rule running integral of samples ``g`` over ``x``, from 0."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(x))])


_PSI_PHI = _cumulative(_PHI_TAB, _row_density(_PHI_TAB))
_PSI_THETA = _cumulative(_THETA_TAB, _column_density(_THETA_TAB))
_PSI_SEAM = float(np.interp(_PHI_SEAM, _PHI_TAB, _PSI_PHI))
_PSI_CORNER = float(np.interp(_THETA_CORNER, _THETA_TAB, _PSI_THETA))


@dataclass(frozen=True)
class _Layout:
    """Integer sizes of the grid for one resolution."""

    rings: int       # rings below the crown pole, the last one the neck opening
    seam_ring: int   # 1-based ring of the mouth slit
    half: int        # columns from the front to the back centre line (n = 2 * half)
    k: int           # the mouth corners are columns +-k
    bag: int         # rings of the mouth bag behind the seam

    @property
    def n_points(self) -> int:
        n = 2 * self.half
        return 1 + n * self.rings + (2 * self.k - 1) + self.bag * 4 * self.k + 2 * 4 * self.teeth

    @property
    def teeth(self) -> int:
        """Sections along each row of teeth (one per slit column)."""
        return 2 * self.k + 1


def _layout_for(c: float) -> _Layout:
    """Grid sizes at resolution ``c`` (samples per unit of the cumulative densities)."""
    rings = max(12, int(round(c * _PSI_PHI[-1])))
    seam = min(max(4, int(round(c * _PSI_SEAM))), rings - 6)
    half = max(10, int(round(c * _PSI_THETA[-1])))
    k = min(max(2, int(round(c * _PSI_CORNER))), half - 4)
    bag = max(3, int(round(1.5 * k)))
    return _Layout(rings, seam, half, k, bag)


def _layout(target_points: int) -> _Layout:
    """The grid sizes whose point count is closest to ``target_points``."""
    # The point count grows with the resolution c; bisect on it (a few dozen
    # scalar steps, independent of the mesh size).
    lo, hi = 1e-3, 1e3
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        if _layout_for(mid).n_points < target_points:
            lo = mid
        else:
            hi = mid
    a, b = _layout_for(lo), _layout_for(hi)
    return a if abs(a.n_points - target_points) <= abs(b.n_points - target_points) else b


def _graded(psi_tab, x_tab, psi_pin, x_pin, n_before, n_total, x_end):
    """Inverse-cumulative sampling with sample ``n_before`` pinned at ``x_pin``.

    Returns ``n_total + 1`` values from 0 to ``x_end``; spacing follows the
    density whose cumulative is ``psi_tab``.
    """
    i = np.arange(n_total + 1, dtype=np.float64)
    psi = np.where(i <= n_before, psi_pin * i / n_before,
                   psi_pin + (psi_tab[-1] - psi_pin) * (i - n_before) / (n_total - n_before))
    x = np.interp(psi, psi_tab, x_tab)
    x[n_before] = x_pin
    x[-1] = x_end
    return x


# -- construction -------------------------------------------------------------

def _build(lay: _Layout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points, face counts and face indices of the default face for one layout."""
    M, rs, h, k, D = lay.rings, lay.seam_ring, lay.half, lay.k, lay.bag
    n = 2 * h
    phi = _graded(_PSI_PHI, _PHI_TAB, _PSI_SEAM, _PHI_SEAM, rs, M, _PHI_END)[1:]
    th_half = _graded(_PSI_THETA, _THETA_TAB, _PSI_CORNER, _THETA_CORNER, k, h, np.pi)
    theta = np.concatenate([th_half, -th_half[h - 1:0:-1]])

    # Open the slit: the rows near the seam move apart by the gap, which
    # tapers to nothing at the corners; the remap is monotone per column
    # because the window is wider than 1.5 gaps.
    lam = theta / _THETA_CORNER
    gap = _GAP_PHI * np.clip(1.0 - lam * lam, 0.0, None)
    d = phi[:, None] - _PHI_SEAM
    shift = gap[None, :] * (1.0 - _ss(np.abs(d) / _GAP_WINDOW))
    phi_grid = phi[:, None] + np.where(d <= 0, -shift, shift)
    slit = np.arange(-(k - 1), k)                   # signed columns inside the slit
    lower_phi = _PHI_SEAM + gap[slit % n]

    pole = np.array([[0.0, _YC + _RY, _Z0]])
    grid = _base_points(phi_grid, theta[None, :]).reshape(-1, 3)
    lower = _base_points(lower_phi, theta[slit % n])

    # Ids: pole, grid rings, lower copies of the slit, bag rings.
    G = 1 + np.arange(M * n).reshape(M, n)
    low_ids = 1 + M * n + np.arange(2 * k - 1)
    r = rs - 1
    upper_seam = np.concatenate([[G[r, k]], G[r, slit[::-1] % n], [G[r, -k % n]]])
    lower_seam = np.concatenate([[G[r, k]], low_ids[::-1], [G[r, -k % n]]])
    # The rim loop runs along the upper seam from the left corner, back along the lower.
    ring0 = np.concatenate([upper_seam[:-1], lower_seam[:0:-1]])
    L = 4 * k
    loop_lam = np.concatenate([[1.0], lam[slit[::-1] % n], [-1.0], lam[slit % n]])
    loop_side = np.concatenate([[0.0], np.ones(2 * k - 1), [0.0], -np.ones(2 * k - 1)])

    # Mouth bag in base space: the rim loop swept back into the head, opening
    # to an oval and closing again into a short slit that a strip of quads caps.
    rim = np.concatenate([grid, lower])[ring0 - 1]
    s = (np.arange(1, D + 1) / D)[:, None]
    ell = np.sqrt(np.clip(1.0 - loop_lam * loop_lam, 0.0, None))[None, :]
    # The closed end is about one rim spacing tall, so the cap's quads come out square-ish.
    h_end = 0.35 * _X_CORNER / k
    height = _BAG_HEIGHT * np.sin(np.pi * s) + h_end * s
    width = 1.0 + 0.15 * np.sin(np.pi * s) - 0.3 * s
    bag = np.stack(np.broadcast_arrays(
        rim[None, :, 0] * width,
        rim[None, :, 1] + loop_side[None, :] * height * ell - _BAG_DROP * s * s,
        (1.0 - s) * rim[None, :, 2] + s * _BAG_BACK), axis=-1).reshape(-1, 3)
    bag_ids = 1 + M * n + (2 * k - 1) + np.arange(D * L).reshape(D, L)

    # Teeth: an upper and a lower row, each a closed box swept along an arch
    # inside the bag, between its roof and floor at one depth of the sweep,
    # so the same shears that bend the bag keep them inside it.
    T = lay.teeth
    base = 1 + M * n + (2 * k - 1) + D * L
    teeth_pts, teeth_quads, teeth_mirror = _teeth(T, base)
    points = _deform(np.concatenate([pole, grid, lower, bag, teeth_pts]))

    # Faces. Skin quads run (i, j) -> (i+1, j) -> (i+1, j+1) -> (i, j+1),
    # which faces outward; the band under the slit starts from the lower copies.
    nxt = np.roll(np.arange(n), -1)
    fan = np.stack([np.zeros(n, dtype=np.int64), G[0], G[0, nxt]], axis=1)
    top = G[:-1].copy()
    top[r, slit % n] = low_ids
    bot = G[1:]
    skin = np.stack([top, bot, bot[:, nxt], top[:, nxt]], axis=-1).reshape(-1, 4)
    R = np.vstack([ring0[None, :], bag_ids])
    a1 = np.roll(np.arange(L), -1)
    tube = np.stack([R[:-1], R[:-1, a1], R[1:, a1], R[1:]], axis=-1).reshape(-1, 4)
    end = R[-1]
    p = np.arange(1, 2 * k - 1)
    cap = np.stack([end[p], end[p + 1], end[L - p - 1], end[L - p]], axis=1)
    cap_tris = np.array([[end[0], end[1], end[L - 1]],
                         [end[2 * k - 1], end[2 * k], end[2 * k + 1]]])
    quads = np.concatenate([skin, tube, cap, teeth_quads])
    tris = np.concatenate([fan, cap_tris])
    counts = np.concatenate([np.full(len(tris), 3), np.full(len(quads), 4)]).astype(np.int64)
    indices = np.concatenate([tris.ravel(), quads.ravel()]).astype(np.int64)

    # Mirror map from the structure: column j <-> -j, slit copy t <-> 2k-2-t,
    # rim position a <-> (2k - a) mod 4k.
    mirror = np.empty(len(points), dtype=np.int64)
    mirror[0] = 0
    mirror[G] = G[:, (n - np.arange(n)) % n]
    mirror[low_ids] = low_ids[::-1]
    mirror[bag_ids] = bag_ids[:, (2 * k - np.arange(L)) % L]
    mirror[base:] = teeth_mirror
    # Make the symmetry exact: each pair takes the lower-indexed point's
    # position, mirrored; points on the plane get x = 0.
    take = mirror < np.arange(len(points))
    points[take] = points[mirror[take]] * np.array([-1.0, 1.0, 1.0])
    points[mirror == np.arange(len(points)), 0] = 0.0
    return points, counts, indices


def _bag_at(lam, s):
    """Base-space bag: the rim point at ``lam`` (−1 right corner … 1 left) swept to depth ``s``.

    Returns the point's x and z, and the heights of the bag's roof and floor
    there, as the sweep in :func:`_build` makes them (upper and lower rim
    copies sit on the seam, the slit's gap aside).
    """
    rim = _base_points(np.full_like(lam, _PHI_SEAM), lam * _THETA_CORNER)
    height = _BAG_HEIGHT * np.sin(np.pi * s) * np.sqrt(np.clip(1.0 - lam * lam, 0.0, None))
    width = 1.0 + 0.15 * np.sin(np.pi * s) - 0.3 * s
    x = rim[..., 0] * width
    z = (1.0 - s) * rim[..., 2] + s * _BAG_BACK
    return x, z, _Y_SEAM + height, _Y_SEAM - height - _BAG_DROP * s * s


def _teeth(sections: int, first: int):
    """Base-space teeth: two closed boxes swept along arches inside the bag.

    Returns points, quads (ids from ``first``) and the mirror map of the ids.
    Each row is a tube of 4 quads around the arch, capped at both ends; it
    spans 0.7 of the mouth's width, at sweep depths 0.26–0.34, a tenth of a
    centimetre off the seam plane and 0.55 of the bag's half height there (the
    roof and floor stay clear of it all along).
    """
    lam = np.linspace(-0.7, 0.7, sections)
    pts, quads = [], []
    for row, sign in enumerate((1.0, -1.0)):
        ring = []
        for s in (0.26, 0.34):
            x, z, roof, floor = _bag_at(lam, np.full_like(lam, s))
            wall = roof if sign > 0 else floor
            near = np.full_like(x, _Y_SEAM + sign * 0.1)
            far = near + 0.55 * (wall - near)
            ring.append((x, z, near, far))
        (x0, z0, n0, f0), (x1, z1, n1, f1) = ring
        # Corners of each section, front-near, back-near, back-far, front-far.
        c = np.stack([np.stack([x0, n0, z0], -1), np.stack([x1, n1, z1], -1),
                      np.stack([x1, f1, z1], -1), np.stack([x0, f0, z0], -1)], axis=1)
        ids = first + row * 4 * sections + np.arange(4 * sections).reshape(sections, 4)
        pts.append(c.reshape(-1, 3))
        j = np.arange(4)
        side = np.stack([ids[:-1, j], ids[1:, j], ids[1:, (j + 1) % 4], ids[:-1, (j + 1) % 4]], axis=-1)
        side = side.reshape(-1, 4)
        caps = np.stack([ids[0], ids[-1, ::-1]])
        q = np.concatenate([side, caps])
        # Outward: the lower row's sections (near above far) turn the other way.
        quads.append(q[:, ::-1] if sign > 0 else q)
    P = np.concatenate(pts)
    Q = np.concatenate(quads)
    loc = np.arange(len(P))
    row, rest = np.divmod(loc, 4 * sections)
    sec, corner = np.divmod(rest, 4)
    mirror = first + row * 4 * sections + (sections - 1 - sec) * 4 + corner
    return P, Q, mirror


# -- public API -----------------------------------------------------------------

def default_face(target_points: int = 5000) -> PolyMesh:
    """Build the built-in stylised head with lips and a mouth bag.

    Parameters
    ----------
    target_points : int, default 5000
        About how many points to produce (the result is within a few per
        cent); from about 1,000 to 400,000.

    Returns
    -------
    PolyMesh
        A quad-dominant head in cm (+y up, looking down +z, +x its left),
        mirror symmetric about ``x = 0``. The head is one component whose
        only boundary is the neck opening; the lips are separate sheets
        meeting at the mouth corners; their inner edges (the lip seam) lead
        into a closed mouth bag, which holds two rows of teeth (two more
        components, closed). The same call always returns the same arrays.

    Raises
    ------
    ValueError
        If ``target_points`` is below 500.

    Examples
    --------
    >>> m = default_face(2000)
    >>> m.n_components, len(m.boundary_loops)
    (3, 1)
    """
    if target_points < 500:
        raise ValueError(f"target_points must be at least 500, got {target_points}")
    return PolyMesh(*_build(_layout(int(target_points))))


def _landmark_params():
    """Base-space (phi, theta) of the landmarks fixed by the construction."""
    t_top = (_YC - _Y_LIP_TOP) / _RY
    t_bot = (_YC - _Y_LIP_BOTTOM) / _RY
    return {
        "mouth_corner_l": (_PHI_SEAM, _THETA_CORNER),
        "mouth_corner_r": (_PHI_SEAM, -_THETA_CORNER),
        "upper_lip_center": (_PHI_SEAM - _GAP_PHI, 0.0),
        "lower_lip_center": (_PHI_SEAM + _GAP_PHI, 0.0),
        "upper_lip_top": (np.pi / 2 + t_top, 0.0),
        "lower_lip_bottom": (np.pi / 2 + t_bot, 0.0),
    }


def default_landmarks(mesh: PolyMesh | None = None) -> dict[str, list[float]]:
    """Landmarks of the default face, as positions of its vertices.

    Parameters
    ----------
    mesh : PolyMesh, optional
        A mesh made by :func:`default_face`, at any resolution.
        Default: ``default_face()``.

    Returns
    -------
    dict of str to list of float
        ``mouth_corner_l``, ``mouth_corner_r``, ``upper_lip_center``,
        ``lower_lip_center`` (vertices on the inner lip seam),
        ``upper_lip_top``, ``lower_lip_bottom`` (the lips' most forward
        points on the centre line), ``chin`` and ``nose_tip`` (the most
        forward centre-line points of the chin and of the whole face), in
        the landmarks-JSON layout.

    Examples
    --------
    >>> lm = default_landmarks()
    >>> lm["mouth_corner_l"][0] > 0 > lm["mouth_corner_r"][0]
    True
    """
    if mesh is None:
        mesh = default_face()
    pts = mesh.points
    params = _landmark_params()
    names = list(params)
    phi = np.array([params[k][0] for k in names])
    theta = np.array([params[k][1] for k in names])
    exact = _deform(_base_points(phi, theta))
    centre = np.flatnonzero(np.abs(pts[:, 0]) <= 1e-9 * max(1.0, mesh.bounding_box_diagonal()))
    out: dict[str, list[float]] = {}
    for name, q in zip(names, exact):
        # Seam landmarks are vertices by construction; the lip extremes are
        # the centre-line vertices nearest the analytic points.
        pool = np.arange(len(pts)) if name.startswith("mouth") else centre
        i = pool[np.argmin(np.linalg.norm(pts[pool] - q, axis=1))]
        out[name] = pts[i].tolist()
    front = centre[pts[centre, 1] > _Y_SEAM]
    out["nose_tip"] = pts[front[np.argmax(pts[front, 2])]].tolist()
    # The mouth bag lies behind the skin, so it never wins a most-forward test.
    chin = centre[(pts[centre, 1] < _Y_SEAM - 2.3) & (pts[centre, 1] > _Y_SEAM - 5.0)]
    out["chin"] = pts[chin[np.argmax(pts[chin, 2])]].tolist()
    return out
