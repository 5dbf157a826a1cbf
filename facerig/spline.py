"""Centripetal Catmull-Rom curves as fixed linear stencils.

Knots come from the rest control positions (``t_{j+1} = t_j + |P_{j+1} - P_j|^½``)
and are frozen, so every point on the curve is a fixed combination of four
control points: the curve can be posed by moving its control points and
re-applying the stencil. Every control point lies on its curve.
"""

from __future__ import annotations

import numpy as np

from .errors import CurvenetError

ALPHA = 0.5


def _segment_points(n: int, closed: bool) -> np.ndarray:
    """(segments, 4) control indices, -1 and n standing for open-curve phantoms."""
    j = np.arange(n if closed else n - 1)
    idx = np.stack([j - 1, j, j + 1, j + 2], axis=1)
    return idx % n if closed else idx


class CatmullRom:
    """A centripetal Catmull-Rom curve through rest control points.

    Parameters
    ----------
    rest : (n, 3) array_like
        Rest control positions, n ≥ 2 (n ≥ 3 when closed).
    closed : bool
        Whether the curve wraps from the last point back to the first.
    name : str
        Used in error messages.

    Raises
    ------
    CurvenetError
        Too few points, or two consecutive points at the same place (a
        zero-length segment has no centripetal knot spacing).

    Examples
    --------
    >>> c = CatmullRom([[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    >>> c.evaluate(c.rest, [0.0, 0.5, 2.0]).round(12).tolist()
    [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [2.0, 0.0, 0.0]]
    """

    def __init__(self, rest, closed: bool = False, name: str = "curve"):
        P = np.asarray(rest, dtype=np.float64)
        n = len(P)
        if n < (3 if closed else 2):
            raise CurvenetError(
                f"curve '{name}' has {n} point(s); an {'closed' if closed else 'open'} "
                f"curve needs at least {3 if closed else 2}")
        self.name = name
        self.closed = closed
        self.n = n
        self.rest = P
        self._arcs: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        seg = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1)
        if not closed:
            seg = seg[:-1]
        scale = max(float(np.ptp(P, axis=0).max()), 1e-300)
        if (seg <= 1e-12 * scale).any():
            k = int(np.flatnonzero(seg <= 1e-12 * scale)[0])
            raise CurvenetError(
                f"curve '{name}' has a zero-length segment between its points "
                f"{k} and {(k + 1) % n}")
        dt = seg ** ALPHA
        # Reflected phantoms P_-1 = 2P_0 - P_1 keep the end spacing equal to the first segment's.
        dt = dt if closed else np.concatenate([[dt[0]], dt, [dt[-1]]])
        self._dt = dt
        self.n_segments = n if closed else n - 1

    def _knots(self, s: np.ndarray):
        """Segment index and the four knots around each parameter value."""
        seg = np.clip(np.floor(s).astype(np.int64), 0, self.n_segments - 1)
        u = s - seg
        if self.closed:
            m = self.n
            d0, d1, d2 = self._dt[(seg - 1) % m], self._dt[seg], self._dt[(seg + 1) % m]
        else:
            d0, d1, d2 = self._dt[seg], self._dt[seg + 1], self._dt[seg + 2]
        t0 = np.zeros_like(u)
        t1 = d0
        t2 = d0 + d1
        t3 = d0 + d1 + d2
        t = t1 + u * d1
        return seg, t, t0, t1, t2, t3

    def stencil(self, s) -> tuple[np.ndarray, np.ndarray]:
        """Control indices and weights for curve parameters ``s``.

        Parameters
        ----------
        s : (K,) array_like
            Parameters in ``[0, n_segments]``; segment j spans ``[j, j+1]``,
            uniform in the segment's knot interval.

        Returns
        -------
        indices : (K, 4) int
            Control point indices (phantoms folded back in, so all in ``0..n-1``).
        weights : (K, 4) float
            Barry–Goldman weights; rows sum to 1.
        """
        s = np.asarray(s, dtype=np.float64)
        seg, t, t0, t1, t2, t3 = self._knots(s)
        # Barry–Goldman pyramid, carried as weights on (P0, P1, P2, P3).
        a1 = np.stack([(t1 - t) / (t1 - t0), (t - t0) / (t1 - t0), 0 * t, 0 * t], -1)
        a2 = np.stack([0 * t, (t2 - t) / (t2 - t1), (t - t1) / (t2 - t1), 0 * t], -1)
        a3 = np.stack([0 * t, 0 * t, (t3 - t) / (t3 - t2), (t - t2) / (t3 - t2)], -1)
        b1 = ((t2 - t) / (t2 - t0))[:, None] * a1 + ((t - t0) / (t2 - t0))[:, None] * a2
        b2 = ((t3 - t) / (t3 - t1))[:, None] * a2 + ((t - t1) / (t3 - t1))[:, None] * a3
        w = ((t2 - t) / (t2 - t1))[:, None] * b1 + ((t - t1) / (t2 - t1))[:, None] * b2
        idx = _segment_points(self.n, self.closed)[seg]
        if not self.closed:
            # Fold phantoms: P_-1 = 2P_0 - P_1 and P_n = 2P_{n-1} - P_{n-2}.
            first = idx[:, 0] == -1
            w[first, 1] += 2 * w[first, 0]
            w[first, 2] -= w[first, 0]
            idx[first, 0] = 0
            w[first, 0] = 0.0
            last = idx[:, 3] == self.n
            w[last, 2] += 2 * w[last, 3]
            w[last, 1] -= w[last, 3]
            idx[last, 3] = self.n - 1
            w[last, 3] = 0.0
        return idx, w

    def evaluate(self, control, s) -> np.ndarray:
        """Positions at parameters ``s`` for (posed) control points ``control`` (n, 3)."""
        idx, w = self.stencil(np.atleast_1d(s))
        C = np.asarray(control, dtype=np.float64)
        return np.einsum("kj,kjd->kd", w, C[idx])

    def arclength_parameters(self, count: int, refine: int = 16) -> np.ndarray:
        """Parameters of ``count`` points spaced evenly by arc length on the rest curve.

        The curve is refined uniformly in parameter (``refine`` steps a
        segment), then the polyline's arc length is inverted.

        Parameters
        ----------
        count : int
            Number of samples; an open curve's include both ends, a closed
            curve's do not repeat the start.
        refine : int
            Refinement steps per segment.

        Returns
        -------
        (count,) array of parameters
        """
        fine, arc = self._rest_arc(refine)
        if self.closed:
            targets = np.arange(count) * (arc[-1] / count)
        else:
            targets = np.linspace(0.0, arc[-1], count)
        return np.interp(targets, arc, fine)

    def length(self, refine: int = 16) -> float:
        """Arc length of the rest curve (polyline of ``refine`` steps a segment)."""
        return float(self._rest_arc(refine)[1][-1])

    def _rest_arc(self, refine: int) -> tuple[np.ndarray, np.ndarray]:
        """Parameters of the rest curve refined ``refine`` steps a segment, and the
        polyline's arc length at each (kept: rasterizing asks for both)."""
        if refine not in self._arcs:
            fine = np.linspace(0.0, self.n_segments, self.n_segments * refine + 1)
            pts = self.evaluate(self.rest, fine)
            self._arcs[refine] = fine, np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        return self._arcs[refine]
