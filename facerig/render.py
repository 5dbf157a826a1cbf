"""A small z-buffer rasterizer for pictures of meshes (numba, no display, no OpenGL).

Why not a library: VTK's pip wheels (through pyvista) render offscreen only
through the system's OpenGL (they load ``libEGL`` / ``libGL`` / OSMesa from
the machine, none ships in the wheel; 565 MB installed), so a fresh virtual
environment on a machine without Mesa cannot draw with them, and the
pictures would differ with the machine's driver. This module needs only
numpy and numba, which the project already uses, and gives the same pixels
everywhere.

What it does: a perspective camera; triangles rasterized into a depth
buffer (nearest surface wins, per pixel, with perspective-correct
barycentrics); per-pixel shading from interpolated vertex normals (two-sided)
with a key and a fill light (Lambert + Blinn-Phong) and ambient light
scaled by per-point ambient occlusion, itself computed from depth maps seen
from many directions (so cavities such as the inside of a mouth are dark on
any mesh); supersampling for antialiasing; lighting in linear light,
stored as sRGB.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

VIEWS = {"front": (0.0, 0.0), "three_quarter": (35.0, 8.0), "side": (90.0, 0.0),
         "below": (0.0, -30.0)}


def view_rotation(view="front") -> np.ndarray:
    """3×3 rotation taking world coordinates (+y up, face toward +z) to the camera's.

    Parameters
    ----------
    view : str or (azimuth, elevation)
        A name from :data:`VIEWS` or angles in degrees; the camera looks down
        −z of its own frame, and a positive azimuth shows the character's left.

    Returns
    -------
    (3, 3) array

    Examples
    --------
    >>> np.allclose(view_rotation("front"), np.eye(3))
    True
    """
    az, el = VIEWS[view] if isinstance(view, str) else view
    a, e = math.radians(az), math.radians(el)
    Ry = np.array([[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(e), -math.sin(e)], [0, math.sin(e), math.cos(e)]])
    return Rx.T @ Ry


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: world → camera rotation, eye position, focal length and image size.

    Pixel ``(0, 0)`` is the top-left corner of the image; ``x`` runs right,
    ``y`` down; pixel centres are at half-integers.
    """

    rotation: np.ndarray
    eye: np.ndarray
    focal: float
    center: tuple
    width: int
    height: int

    def to_camera(self, points) -> np.ndarray:
        """(N, 3) camera coordinates (the camera looks down −z)."""
        return (np.asarray(points, float) - self.eye) @ self.rotation.T

    def project(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Pixel positions ``(N, 2)`` and depths ``(N,)`` (distance along the view axis).

        Examples
        --------
        >>> cam = Camera.fit([[-1, -1, 0], [1, 1, 0]], "front", 100, 100, margin=0.0)
        >>> xy, d = cam.project([[0, 0, 0], [1, 1, 0]])
        >>> np.round(xy, 6).tolist()
        [[50.0, 50.0], [100.0, 0.0]]
        """
        c = self.to_camera(points)
        d = -c[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = np.stack([self.center[0] + self.focal * c[:, 0] / d,
                           self.center[1] - self.focal * c[:, 1] / d], axis=1)
        return xy, d

    def scaled(self, factor: int) -> "Camera":
        """The same view at ``factor`` times the resolution (for supersampling)."""
        return Camera(self.rotation, self.eye, self.focal * factor,
                      (self.center[0] * factor, self.center[1] * factor),
                      self.width * factor, self.height * factor)

    @classmethod
    def fit(cls, points, view="front", width=400, height=400, fov=18.0, margin=0.04,
            scene=None) -> "Camera":
        """A camera from ``view`` that frames ``points`` tightly.

        Parameters
        ----------
        points : (N, 3) array
            What must fill the frame.
        view : str or (azimuth, elevation)
        width, height : int
            Image size in pixels.
        fov : float
            Field of view in degrees across the framed points' bounding sphere.
        margin : float
            Free border, as a fraction of the image size.
        scene : (M, 3) array, optional
            Everything drawn; the eye is kept in front of all of it.
        """
        R = view_rotation(view)
        Y = np.asarray(points, float) @ R.T
        lo, hi = Y.min(axis=0), Y.max(axis=0)
        c = (lo + hi) / 2
        r = max(float(np.linalg.norm(hi - lo)) / 2, 1e-12)
        dist = r / math.sin(math.radians(fov) / 2)
        if scene is not None:
            front = float((np.asarray(scene, float) @ R.T)[:, 2].max())
            dist = max(dist, front - c[2] + 0.5 * r)
        eye_cam = c + np.array([0.0, 0.0, dist])
        eye = eye_cam @ R          # back to world coordinates (R is orthonormal)
        cam = cls(R, eye, 1.0, (0.0, 0.0), int(width), int(height))
        uv, _ = cam.project(points)
        ulo, uhi = uv.min(axis=0), uv.max(axis=0)
        span = np.maximum(uhi - ulo, 1e-12)
        f = min(width * (1 - 2 * margin) / span[0], height * (1 - 2 * margin) / span[1])
        mid = (ulo + uhi) / 2
        return cls(R, eye, float(f), (width / 2 - f * mid[0], height / 2 - f * mid[1]),
                   int(width), int(height))


@numba.njit(cache=True, nogil=True)
def _rasterize(xy, inv_depth, tri, zbuf, tid, bary):  # pragma: no cover - compiled
    # inv_depth (1/depth) interpolates linearly in screen space under perspective,
    # so it is both the depth test and the weight of perspective-correct barycentrics.
    height, width = zbuf.shape
    for t in range(tri.shape[0]):
        i0, i1, i2 = tri[t, 0], tri[t, 1], tri[t, 2]
        z0, z1, z2 = inv_depth[i0], inv_depth[i1], inv_depth[i2]
        if not (z0 > 0 and z1 > 0 and z2 > 0):
            continue  # behind the eye, or not finite
        x0, y0 = xy[i0, 0], xy[i0, 1]
        x1, y1 = xy[i1, 0], xy[i1, 1]
        x2, y2 = xy[i2, 0], xy[i2, 1]
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if abs(area) < 1e-12:
            continue
        xmin = max(int(math.floor(min(x0, x1, x2) - 0.5)), 0)
        xmax = min(int(math.ceil(max(x0, x1, x2) - 0.5)), width - 1)
        ymin = max(int(math.floor(min(y0, y1, y2) - 0.5)), 0)
        ymax = min(int(math.ceil(max(y0, y1, y2) - 0.5)), height - 1)
        inv = 1.0 / area
        for py in range(ymin, ymax + 1):
            cy = py + 0.5
            for px in range(xmin, xmax + 1):
                cx = px + 0.5
                w0 = ((x1 - cx) * (y2 - cy) - (x2 - cx) * (y1 - cy)) * inv
                w1 = ((x2 - cx) * (y0 - cy) - (x0 - cx) * (y2 - cy)) * inv
                w2 = 1.0 - w0 - w1
                if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                    continue
                z = w0 * z0 + w1 * z1 + w2 * z2
                if z > zbuf[py, px]:
                    zbuf[py, px] = z
                    tid[py, px] = t
                    bary[py, px, 0] = w1 * z1 / z
                    bary[py, px, 1] = w2 * z2 / z


@numba.njit(cache=True, nogil=True)
def _shade(tid, bary, tri, normals, corner_albedo, occ, spec_k, dirs, power, ambient, shininess,
           focal, cx, cy, img):  # pragma: no cover - compiled
    # Per pixel: interpolated normal, ambient scaled by occlusion, Lambert and
    # Blinn-Phong per light, direct light scaled by occlusion too (a stand-in for shadows).
    height, width = tid.shape
    for py in range(height):
        for px in range(width):
            t = tid[py, px]
            if t < 0:
                continue
            w1, w2 = bary[py, px, 0], bary[py, px, 1]
            w0 = 1.0 - w1 - w2
            i0, i1, i2 = tri[t, 0], tri[t, 1], tri[t, 2]
            nx = w0 * normals[i0, 0] + w1 * normals[i1, 0] + w2 * normals[i2, 0]
            ny = w0 * normals[i0, 1] + w1 * normals[i1, 1] + w2 * normals[i2, 1]
            nz = w0 * normals[i0, 2] + w1 * normals[i1, 2] + w2 * normals[i2, 2]
            nn = math.sqrt(nx * nx + ny * ny + nz * nz)
            if nn < 1e-12:
                nn = 1e-12
            nx, ny, nz = nx / nn, ny / nn, nz / nn
            # Toward the eye: minus the camera ray through this pixel.
            vx, vy, vz = -(px + 0.5 - cx) / focal, (py + 0.5 - cy) / focal, 1.0
            vn = math.sqrt(vx * vx + vy * vy + vz * vz)
            vx, vy, vz = vx / vn, vy / vn, vz / vn
            if nx * vx + ny * vy + nz * vz < 0.0:
                nx, ny, nz = -nx, -ny, -nz
            a = w0 * occ[i0] + w1 * occ[i1] + w2 * occ[i2]
            direct = a
            diffuse = ambient * a
            shine = 0.0
            for k in range(dirs.shape[0]):
                lx, ly, lz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
                lam = nx * lx + ny * ly + nz * lz
                if lam <= 0.0:
                    continue
                diffuse += power[k, 0] * lam * direct
                hx, hy, hz = vx + lx, vy + ly, vz + lz
                hn = math.sqrt(hx * hx + hy * hy + hz * hz)
                if hn > 1e-12:
                    nh = (nx * hx + ny * hy + nz * hz) / hn
                    if nh > 0.0:
                        shine += power[k, 1] * nh ** shininess * direct
            for c in range(3):
                base = (w0 * corner_albedo[t, 0, c] + w1 * corner_albedo[t, 1, c]
                        + w2 * corner_albedo[t, 2, c])
                img[py, px, c] = base * diffuse + spec_k[t] * shine


def rasterize(points, triangles, camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth-buffer rasterization: the nearest triangle at each pixel centre.

    Parameters
    ----------
    points : (N, 3) array
    triangles : (T, 3) int array
    camera : Camera

    Returns
    -------
    triangle : (H, W) int array
        Index of the visible triangle, −1 where nothing is.
    bary : (H, W, 2) array
        Perspective-correct barycentrics of the triangle's corners 1 and 2.
    depth : (H, W) array
        Distance along the view axis (``inf`` where nothing is).

    Examples
    --------
    >>> P = np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0.0]])
    >>> cam = Camera.fit(P, "front", 8, 8, margin=0.0)
    >>> tid, bary, depth = rasterize(P, [[0, 1, 2]], cam)
    >>> int((tid == 0).sum()) > 20, bool(np.isinf(depth[0, 0]))
    (True, True)
    """
    xy, d = camera.project(points)
    with np.errstate(divide="ignore"):
        inv = np.where(d > 0, 1.0 / d, -1.0)
    zbuf = np.zeros((camera.height, camera.width))
    tid = np.full((camera.height, camera.width), -1, np.int64)
    bary = np.zeros((camera.height, camera.width, 2))
    _rasterize(np.ascontiguousarray(xy), inv, np.ascontiguousarray(triangles, dtype=np.int64),
               zbuf, tid, bary)
    with np.errstate(divide="ignore"):
        depth = np.where(tid >= 0, 1.0 / zbuf, np.inf)
    return tid, bary, depth


def vertex_normals(points, triangles) -> np.ndarray:
    """(N, 3) unit area-weighted point normals of a triangulation (zero where no triangle is).

    Examples
    --------
    >>> vertex_normals([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])[0].tolist()
    [0.0, 0.0, 1.0]
    """
    P = np.asarray(points, float)
    T = np.asarray(triangles, np.int64)
    n = np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]])
    acc = np.zeros_like(P)
    for k in range(3):
        acc[:, k] = np.bincount(T.ravel(), weights=np.repeat(n[:, k], 3), minlength=len(P))
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.divide(acc, norm, out=np.zeros_like(acc), where=norm > 0)


def sphere_directions(n: int) -> np.ndarray:
    """``n`` unit vectors spread evenly over the sphere (a Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = k * math.pi * (3 - math.sqrt(5))
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def ambient_occlusion(points, triangles, normals=None, directions=48, resolution=256,
                      smooth=2) -> np.ndarray:
    """Per-point ambient light reaching the surface, in [0, 1], from depth maps.

    For each of ``directions`` directions over the sphere the mesh is
    rasterized orthographically into a ``resolution``² height map; a point
    sees the sky that way when nothing in its pixel (or its 3×3
    neighbourhood, which forgives the map's sampling) is higher than it. The
    result is the cosine-weighted fraction of its hemisphere it sees: 1 on
    an open convex surface, near 0 deep in a cavity.

    Parameters
    ----------
    points : (N, 3) array
    triangles : (T, 3) int array
    normals : (N, 3) array, optional
        Unit normals (from :func:`vertex_normals` by default).
    directions : int
    resolution : int
    smooth : int
        Passes of averaging with mesh neighbours afterwards.

    Returns
    -------
    (N,) array

    Examples
    --------
    >>> P = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    >>> ao = ambient_occlusion(P, [[0, 1, 2], [0, 2, 3]], directions=16, resolution=16)
    >>> bool(np.all(ao > 0.99))
    True
    """
    P = np.asarray(points, float)
    T = np.ascontiguousarray(triangles, dtype=np.int64)
    N = vertex_normals(P, T) if normals is None else np.asarray(normals, float)
    used = np.zeros(len(P), bool)
    used[T.ravel()] = True
    seen = np.zeros(len(P))
    total = np.zeros(len(P))
    if not used.any():
        return np.ones(len(P))
    lo, hi = P[used].min(axis=0), P[used].max(axis=0)
    # The map covers the mesh's bounding sphere from any direction.
    pix = float(np.linalg.norm(hi - lo)) * 1.02 / resolution
    bias = 1.5 * pix
    for d in sphere_directions(directions):
        _, lookup = height_map(P, T, d, resolution, (lo + hi) / 2, pix)
        h, top = lookup(P)
        cos = np.clip(N @ d, 0.0, None)
        total += cos
        seen += cos * (h >= top - bias)
    ao = np.divide(seen, total, out=np.ones(len(P)), where=total > 0)
    # Each direction's test is all or nothing, so neighbouring points can differ by a
    # direction's weight; a few passes of neighbour averaging take out that speckle.
    if smooth:
        import scipy.sparse as sp
        e = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
        A = sp.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                          shape=(len(P), len(P))).tocsr()
        A.data[:] = 1.0
        deg = np.asarray(A.sum(axis=1)).ravel()
        for _ in range(smooth):
            ao = np.where(deg > 0, 0.5 * ao + 0.5 * (A @ ao) / np.maximum(deg, 1), ao)
    return ao


@dataclass(frozen=True)
class Light:
    """A directional light in camera coordinates (x right, y up, z toward the viewer)."""

    direction: tuple
    intensity: float
    specular: float = 1.0


#: A key light high on the viewer's left and a weaker fill on the right.
KEY_FILL = (Light((-0.45, 0.55, 0.70), 0.95, 1.0), Light((0.65, 0.05, 0.75), 0.35, 0.3))


def _frame_of(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``d`` to an orthonormal frame."""
    a = np.cross(d, [0.0, 1.0, 0.0] if abs(d[1]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    return a, np.cross(d, a)


def height_map(points, triangles, direction, resolution, center, pixel) -> tuple[np.ndarray, callable]:
    """An orthographic height map seen from ``direction`` and a function sampling it.

    Parameters
    ----------
    points : (N, 3) array
    triangles : (T, 3) int array
    direction : (3,) unit vector
        Toward the viewer (a light, a sky direction).
    resolution : int
    center : (3,) array
        What the map's middle sees.
    pixel : float
        Map pixel size in mesh units.

    Returns
    -------
    hbuf : (resolution, resolution) array
        The highest surface along ``direction`` per pixel, ``-inf`` where none is,
        made the minimum over each 3 × 3 neighbourhood, so that a point sampling
        its own surface there is not found below it.
    lookup : callable
        ``lookup(Q) -> (heights of Q along direction, the map's height over Q)``.
    """
    from scipy.ndimage import minimum_filter
    d = np.asarray(direction, float)
    a, b = _frame_of(d)

    def coords(Q):
        R = np.asarray(Q, float) - center
        return np.stack([R @ a, R @ b], axis=1) / pixel + resolution / 2, R @ d

    uv, h = coords(points)
    # Heights interpolate linearly in the map, as 1/depth does in a picture: the picture's
    # rasterizer keeps the highest, given heights made positive (it skips non-positive ones).
    shift = float(h.min()) - 1.0 if len(h) else 0.0
    zbuf = np.zeros((resolution, resolution))
    tid = np.full((resolution, resolution), -1, np.int64)
    _rasterize(np.ascontiguousarray(uv), h - shift, np.ascontiguousarray(triangles, dtype=np.int64),
               zbuf, tid, np.zeros((resolution, resolution, 2)))
    hbuf = np.where(tid >= 0, zbuf + shift, -np.inf)
    hbuf = minimum_filter(hbuf, size=3, mode="nearest")

    def lookup(Q):
        quv, qh = coords(Q)
        ij = np.floor(quv).astype(np.int64)
        inside = np.all((ij >= 0) & (ij < resolution), axis=1)
        ij = np.clip(ij, 0, resolution - 1)
        top = np.where(inside, hbuf[ij[:, 1], ij[:, 0]], -np.inf)
        return qh, top

    return hbuf, lookup


def srgb_to_linear(c):
    """sRGB in [0, 1] to linear light."""
    c = np.asarray(c, float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c):
    """Linear light to sRGB in [0, 1]."""
    c = np.clip(np.asarray(c, float), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


@dataclass
class Image:
    """A render: ``rgb`` (H, W, 3) sRGB in [0, 1], ``coverage`` (H, W) in [0, 1] and the
    supersampled ``depth`` (for hiding overlays behind the surface), with its camera."""

    rgb: np.ndarray
    coverage: np.ndarray
    depth: np.ndarray
    camera: Camera
    supersample: int

    def depth_at(self, xy) -> np.ndarray:
        """The depth buffer's nearest surface under pixel positions ``(K, 2)``."""
        s = self.supersample
        ij = np.floor(np.asarray(xy, float) * s).astype(np.int64)
        h, w = self.depth.shape
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        out = np.full(len(ij), np.inf)
        out[ok] = self.depth[ij[ok, 1], ij[ok, 0]]
        return out


def render(points, triangles, camera: Camera, albedo=None, vertex_albedo=None, corner_albedo=None,
           ao=None, specular=None, lights=KEY_FILL, ambient=0.30, shininess=40.0, supersample=3,
           background=(1.0, 1.0, 1.0)) -> Image:
    """Shade a triangle mesh: depth buffer, smooth normals, key + fill light, ambient occlusion.

    Parameters
    ----------
    points : (N, 3) array
    triangles : (T, 3) int array
    camera : Camera
    albedo : (T, 3) array, optional
        sRGB colour per triangle (light grey by default).
    vertex_albedo : (N, 3) array, optional
        sRGB colour per point, interpolated over the triangles (overrides ``albedo``).
    corner_albedo : (T, 3, 3) array, optional
        sRGB colour per triangle corner, interpolated (overrides both).
    ao : (N,) array, optional
        Ambient occlusion per point (:func:`ambient_occlusion`); 1 by default.
        It scales the ambient and the direct light (a stand-in for shadows).
    specular : (T,) array, optional
        Specular strength per triangle (0.12 by default).
    lights : sequence of Light
    ambient : float
    shininess : float
        Blinn-Phong exponent.
    supersample : int
        Pixels per output pixel along each axis (antialiasing).
    background : RGB

    Returns
    -------
    Image

    Examples
    --------
    >>> P = np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0.0]])
    >>> img = render(P, [[0, 1, 2]], Camera.fit(P, "front", 16, 16), supersample=2)
    >>> img.rgb.shape, bool(img.coverage.max() == 1.0)
    ((16, 16, 3), True)
    """
    P = np.asarray(points, float)
    T = np.ascontiguousarray(triangles, dtype=np.int64)
    s = int(supersample)
    cam = camera.scaled(s)
    tid, bary, depth = rasterize(P, T, cam)
    # Colours per triangle corner, in linear light, so one kernel serves both kinds.
    if corner_albedo is not None:
        corner = srgb_to_linear(np.clip(np.asarray(corner_albedo, float), 0, 1))
    elif vertex_albedo is not None:
        corner = srgb_to_linear(np.clip(np.asarray(vertex_albedo, float), 0, 1))[T]
    elif albedo is not None:
        corner = np.repeat(srgb_to_linear(np.asarray(albedo, float))[:, None, :], 3, axis=1)
    else:
        corner = np.full((len(T), 3, 3), float(srgb_to_linear(0.8)))
    occ = np.ones(len(P)) if ao is None else np.clip(np.asarray(ao, float), 0.0, 1.0)
    spec_k = np.full(len(T), 0.12) if specular is None else np.asarray(specular, float)
    dirs = np.array([np.asarray(li.direction, float) / np.linalg.norm(li.direction) for li in lights])
    power = np.array([[li.intensity, li.intensity * li.specular] for li in lights], float)
    img = np.empty((cam.height, cam.width, 3))
    img[:] = srgb_to_linear(np.asarray(background, float))
    # Normals in camera coordinates; the kernel turns them toward the viewer (two-sided surfaces).
    _shade(tid, bary, T, np.ascontiguousarray(vertex_normals(P, T) @ cam.rotation.T),
           np.ascontiguousarray(corner), occ, spec_k, dirs.reshape(-1, 3), power.reshape(-1, 2),
           float(ambient), float(shininess), float(cam.focal), float(cam.center[0]),
           float(cam.center[1]), img)
    hit = tid >= 0
    # Box filter in linear light: the supersampled pixels average to the output's.
    h, w = camera.height, camera.width
    small = img.reshape(h, s, w, s, 3).mean(axis=(1, 3))
    cover = hit.reshape(h, s, w, s).mean(axis=(1, 3))
    return Image(linear_to_srgb(small), cover, depth, camera, s)
