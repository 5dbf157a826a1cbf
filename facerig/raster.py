"""Rasterizing a curvenet into dense samples and the stencil matrix S.

Each curve gets ``ceil(density × length / mean_edge)`` samples spaced evenly
by arc length on its rest shape; each sample is a fixed combination of four
control points (centripetal Catmull-Rom), the rows of S.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import ceil

import numpy as np
import scipy.sparse as sp

from .curvenet import Curvenet
from .errors import CurvenetError
from .spline import CatmullRom


#: Most samples per mean edge length, and most samples in all (bounds for
#: values read from files: a density of a million would exhaust memory).
MAX_DENSITY = 1000.0
MAX_SAMPLES = 2_000_000


@dataclass(frozen=True)
class Raster:
    """A rasterized curvenet.

    Attributes
    ----------
    S : (M, P) csr_matrix
        Stencil: sample positions are ``S @ control_points``.
    samples : (M, 3) array
        Rest sample positions.
    curve : (M,) int
        Index of the curve each sample lies on.
    param : (M,) float
        Each sample's curve parameter (segment j spans ``[j, j+1]``).
    slices : list of slice
        The rows of each curve's samples.
    """

    S: sp.csr_matrix
    samples: np.ndarray
    curve: np.ndarray
    param: np.ndarray
    slices: list

    @property
    def n_samples(self) -> int:
        """Number of samples M."""
        return len(self.samples)


def curve_splines(net: Curvenet) -> list[CatmullRom]:
    """The centripetal Catmull-Rom curve of each of the net's curves, knots from rest."""
    X = net.rest_positions
    return [CatmullRom(X[c.points], closed=c.closed, name=c.name) for c in net.curves]


def curve_key(net: Curvenet, k: int, X: np.ndarray) -> tuple:
    """What curve k's samples depend on: its chain, closedness and rest control positions."""
    c = net.curves[k]
    return (tuple(c.points), bool(c.closed), X[c.points].tobytes())


def rasterize(net: Curvenet, density: float = 5.0, cache: dict | None = None) -> Raster:
    """Sample every curve of a net densely and build the stencil S.

    Parameters
    ----------
    net : Curvenet
        A net with at least one curve.
    density : float
        Samples per mean mesh edge length along each curve.
    cache : dict, optional
        Per-curve results of an earlier call with the same density, keyed by
        :func:`curve_key`; curves an edit left as they were are not sampled
        again. Updated to hold this call's curves only.

    Returns
    -------
    Raster

    Examples
    --------
    >>> from facerig.mesh import PolyMesh
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
    >>> net = Curvenet(m); ids = [net.add_point(vertex=i) for i in (0, 1)]
    >>> _ = net.add_curve(ids)
    >>> r = rasterize(net, density=4.0)
    >>> r.n_samples, r.S.shape
    (5, (5, 2))
    """
    if not net.curves:
        raise CurvenetError("the curvenet has no curves to rasterize")
    if not (np.isfinite(density) and 0 < density <= MAX_DENSITY):
        raise CurvenetError(f"density must be a number in (0, {MAX_DENSITY}] samples per mean edge, "
                            f"got {density!r}")
    mean_edge = net.mesh.mean_edge_length()
    X = net.rest_positions
    rows, cols, vals, curve_of, params, slices = [], [], [], [], [], []
    start = 0
    fresh = {}
    planned = []
    for k, c in enumerate(net.curves):
        key = curve_key(net, k, X)
        hit = cache.get(key) if cache is not None else None
        spline = None
        if hit is None:
            spline = CatmullRom(X[c.points], closed=c.closed, name=c.name)
            count = max(ceil(density * spline.length() / mean_edge), 2 if not c.closed else 3)
            if not c.closed:
                count += 1          # both ends are samples
        else:
            count = len(hit[0])
        planned.append((key, hit, spline, count))
    total = sum(p[3] for p in planned)
    if not total <= MAX_SAMPLES:
        raise CurvenetError(f"density {density!r} gives {total:.3g} samples, more than {MAX_SAMPLES}")
    for k, (key, hit, spline, count) in enumerate(planned):
        if hit is None:
            s = spline.arclength_parameters(count)
            idx, w = spline.stencil(s)
            hit = (s, np.asarray(net.curves[k].points)[idx].ravel(), w.ravel())
        fresh[key] = hit
        s, gidx, w = hit
        count = len(s)
        rows.append(np.repeat(np.arange(start, start + count), 4))
        cols.append(gidx)
        vals.append(w)
        curve_of.append(np.full(count, k))
        params.append(s)
        slices.append(slice(start, start + count))
        start += count
    if cache is not None:
        cache.clear()
        cache.update(fresh)
    S = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(start, net.n_points))
    S.eliminate_zeros()
    return Raster(S, S @ X, np.concatenate(curve_of), np.concatenate(params), slices)
