"""Remap splines: Houdini ramps / Maya remapValue curves.

A :class:`RemapSpline` maps a coordinate (a weight-map value) to a deformer
weight through keys ``(position, value, basis)``. As in Houdini, a key's
basis governs the segment that starts at that key; the last key's basis is
unused. Outside the first and last keys the end values are held.

Bases, on the segment from key *i* to key *i+1* (``t`` in [0, 1]):

- ``"constant"``: the key's value, held up to the next key;
- ``"linear"``: straight line;
- ``"smooth"``: smoothstep ``3t² − 2t³`` between the two values (flat at both);
- ``"catmull_rom"``: cubic Hermite with Catmull-Rom tangents, the finite
  difference of the neighbouring keys ``(v[i+1] − v[i−1]) / (p[i+1] − p[i−1])``,
  one-sided at the ends; passes through every key;
- ``"monotone_cubic"``: cubic Hermite with Fritsch–Carlson (PCHIP) tangents,
  the curve of :class:`scipy.interpolate.PchipInterpolator`; never overshoots
  the values of the segment's keys.

Tangents are computed from all keys whatever their bases. Keys given out of
order are sorted by position (stably). Two keys may share a position: that is
a jump, the value *at* the position is the later key's (right-continuous),
and the cubic tangents treat the jump as an end of the curve on each side.

Splines are immutable (edit with :meth:`RemapSpline.with_key`), which makes
them safe to cache and to compare by identity in the node graph.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from .errors import FormatError, RigError
from .graph import Node, Port, PortType, is_real_number, register_node, register_port_type

BASES = ("constant", "linear", "catmull_rom", "monotone_cubic", "smooth")
_CODE = {b: i for i, b in enumerate(BASES)}


class RemapSpline:
    """A piecewise remap curve over keys ``(position, value, basis)``.

    Parameters
    ----------
    keys : iterable of (float, float, str)
        At least one key. Positions and values must be finite; bases are
        among :data:`BASES`.

    Raises
    ------
    RigError
        For no keys, a malformed key, a non-finite position or value, or an
        unknown basis (the message lists the valid ones).

    Example
    -------
    >>> s = RemapSpline([(0.0, 0.0, "smooth"), (1.0, 1.0, "linear")])
    >>> float(s(0.25))
    0.15625
    """

    def __init__(self, keys: Iterable[tuple[float, float, str]]):
        parsed = []
        for i, key in enumerate(keys):
            if not (isinstance(key, (tuple, list)) and len(key) == 3):
                raise RigError(f"remap key {i} must be (position, value, basis), got {key!r}")
            position, value, basis = key
            for field, x in (("position", position), ("value", value)):
                if not is_real_number(x) or not np.isfinite(x):
                    raise RigError(f"remap key {i}: {field} must be a finite number, got {x!r}")
            if not isinstance(basis, str) or basis not in _CODE:
                raise RigError(f"remap key {i}: unknown basis {basis!r}; valid: {', '.join(BASES)}")
            parsed.append((float(position), float(value), basis))
        if not parsed:
            raise RigError("a remap spline needs at least one key")
        parsed.sort(key=lambda k: k[0])  # stable: equal positions keep their order
        self._keys = tuple(parsed)
        p = np.array([k[0] for k in parsed])
        v = np.array([k[1] for k in parsed])
        code = np.array([_CODE[k[2]] for k in parsed])
        # Per segment i (key i -> i+1): the tangents at both ends, by segment basis.
        tangents = {"catmull_rom": _catmull_rom_tangents(p, v), "monotone_cubic": _pchip_tangents(p, v)}
        m0, m1 = np.zeros(len(p) - 1), np.zeros(len(p) - 1)
        for basis, m in tangents.items():
            seg = code[:-1] == _CODE[basis]
            m0[seg], m1[seg] = m[:-1][seg], m[1:][seg]
        self._p, self._v, self._code, self._m0, self._m1 = p, v, code[:-1], m0, m1
        for a in (p, v, self._code, m0, m1):
            a.flags.writeable = False

    @property
    def keys(self) -> tuple[tuple[float, float, str], ...]:
        """The keys, sorted by position."""
        return self._keys

    def __call__(self, x: Any) -> np.ndarray:
        """Evaluate at `x` (any shape); returns a float64 array of that shape.

        NaN in `x` gives NaN.
        """
        x = np.asarray(x, dtype=np.float64)
        p, v = self._p, self._v
        if len(p) == 1:
            return np.where(np.isnan(x), np.nan, np.full(x.shape, v[0]))
        i = np.clip(np.searchsorted(p, x, side="right") - 1, 0, len(p) - 2)
        h = p[i + 1] - p[i]
        # Zero-width segments (jumps) only ever see x outside them; avoid 0/0.
        t = np.clip((x - p[i]) / np.where(h > 0, h, 1.0), 0.0, 1.0)
        v0, dv, code = v[i], v[i + 1] - v[i], self._code[i]
        s = t * t * (3.0 - 2.0 * t)
        hermite = v0 + s * dv + h * ((t ** 3 - 2 * t ** 2 + t) * self._m0[i] + (t ** 3 - t ** 2) * self._m1[i])
        # One choice per basis, in BASES order.
        y = np.choose(code, [v0, v0 + t * dv, hermite, hermite, v0 + s * dv])
        y = np.where(x < p[0], v[0], np.where(x >= p[-1], v[-1], y))
        return np.where(np.isnan(x), np.nan, y)

    def with_key(self, i: int, position: float | None = None, value: float | None = None,
                 basis: str | None = None) -> RemapSpline:
        """A new spline with key `i` (of :attr:`keys`) changed; ``None`` keeps a field.

        Example
        -------
        >>> RemapSpline([(0, 0, "linear"), (1, 1, "linear")]).with_key(1, value=2.0).keys[1]
        (1.0, 2.0, 'linear')
        """
        keys = list(self._keys)
        try:
            old = keys[i]
        except (IndexError, TypeError):
            raise RigError(f"remap key index {i!r} out of range (spline has {len(keys)} keys)") from None
        keys[i] = (old[0] if position is None else position,
                   old[1] if value is None else value,
                   old[2] if basis is None else basis)
        return RemapSpline(keys)

    def to_json(self) -> dict:
        """``{"keys": [[position, value, basis], ...]}``."""
        return {"keys": [list(k) for k in self._keys]}

    @classmethod
    def from_json(cls, data: Mapping) -> RemapSpline:
        """Rebuild from :meth:`to_json`; raises :class:`FormatError` if invalid."""
        if not isinstance(data, Mapping) or not isinstance(data.get("keys"), list):
            raise FormatError(f"remap spline data needs a 'keys' list, got {data!r}")
        try:
            return cls(data["keys"])
        except RigError as e:
            raise FormatError(f"remap spline: {e}") from e

    def __eq__(self, other: object) -> bool:
        return isinstance(other, RemapSpline) and self._keys == other._keys

    def __hash__(self) -> int:
        return hash(self._keys)

    def __repr__(self) -> str:
        return f"RemapSpline({list(self._keys)!r})"


def _pieces(p: np.ndarray) -> list[slice]:
    """Runs of keys between jumps (equal positions)."""
    cuts = [0, *(np.flatnonzero(np.diff(p) == 0) + 1), len(p)]
    return [slice(a, b) for a, b in zip(cuts[:-1], cuts[1:])]


def _catmull_rom_tangents(p: np.ndarray, v: np.ndarray) -> np.ndarray:
    m = np.zeros_like(p)
    for sl in _pieces(p):
        pp, vv = p[sl], v[sl]
        if len(pp) > 1:
            # The chord between the neighbours (not np.gradient's weighted average).
            d = np.empty_like(pp)
            d[1:-1] = (vv[2:] - vv[:-2]) / (pp[2:] - pp[:-2])
            d[0] = (vv[1] - vv[0]) / (pp[1] - pp[0])
            d[-1] = (vv[-1] - vv[-2]) / (pp[-1] - pp[-2])
            m[sl] = d
    return m


def _pchip_tangents(p: np.ndarray, v: np.ndarray) -> np.ndarray:
    # Fritsch-Carlson as scipy's PchipInterpolator computes it (tests compare
    # the two); scipy's constructor itself refuses very close keys.
    m = np.zeros_like(p)
    for sl in _pieces(p):
        h = np.diff(p[sl])
        if len(h) == 0:
            continue
        d = np.diff(v[sl]) / h
        if len(h) == 1:
            m[sl] = d[0]
            continue
        w1, w2 = 2 * h[1:] + h[:-1], h[1:] + 2 * h[:-1]
        flat = (np.sign(d[1:]) != np.sign(d[:-1])) | (d[1:] == 0) | (d[:-1] == 0)
        # A near-zero slope overflows w / d to inf, and the harmonic mean to 0,
        # which is its limit: no warning for that.
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            inner = (w1 + w2) / (w1 / d[:-1] + w2 / d[1:])   # weighted harmonic mean
        m[sl.start + 1:sl.stop - 1] = np.where(flat, 0.0, inner)
        m[sl.start] = _pchip_end(h[0], h[1], d[0], d[1])
        m[sl.stop - 1] = _pchip_end(h[-1], h[-2], d[-1], d[-2])
    return m


def _pchip_end(h0: float, h1: float, d0: float, d1: float) -> float:
    """The shape-preserving three-point end tangent."""
    m = ((2 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
    if np.sign(m) != np.sign(d0):
        return 0.0
    if np.sign(d0) != np.sign(d1) and abs(m) > abs(3 * d0):
        return 3 * d0
    return m


register_port_type(PortType("spline", lambda s: isinstance(s, RemapSpline), "a RemapSpline",
                            to_json=RemapSpline.to_json, from_json=RemapSpline.from_json))


@register_node
class RemapNode(Node):
    """Graph node: ``y = spline(x)``, elementwise over an array of any shape.

    Inputs ``x`` (array, required) and ``spline`` (spline, default the
    identity on [0, 1]); output ``y`` (array, the shape of ``x``).

    Example
    -------
    >>> RemapNode().compute(x=np.array([0.5]), spline=RemapSpline([(0, 0, "linear"), (1, 2, "linear")]))
    {'y': array([1.])}
    """

    type_name = "Remap"
    inputs = {
        "x": Port("array"),
        "spline": Port("spline", RemapSpline([(0.0, 0.0, "linear"), (1.0, 1.0, "linear")])),
    }
    outputs = {"y": Port("array")}

    def compute(self, x: np.ndarray, spline: RemapSpline) -> dict[str, np.ndarray]:
        return {"y": spline(x)}
