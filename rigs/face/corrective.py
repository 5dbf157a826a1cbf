"""Curvenet correctives: per-control offsets of the net's points, in the posed net's local frames.

A corrective is what an artist adds when a control's pose is close but not
the shape wanted (Pixar's curvenet adjustments): offsets of the curvenet's
control points, keyed at a control value and blended by it. They act on the
posed net, before the Profile Mover carries it to the surface, so the
surface follows them as it follows every other pose.

Offsets are stored in **local frames of the posed net**, so a corrective
keeps its meaning when the head turns, the jaw swings or another control
moves the region. Each control point's frame is the best-fit rotation
(Kabsch) of its neighbourhood in the net (its ``K`` nearest control points at
rest, Gaussian-weighted by rest distance) from rest to the current pose,
taken before any corrective applies; the offsets it turns are kept in the
mouth frame's axes and in mouth half widths, so a rig transferred to a turned
or larger face turns and scales them with it.

A control's keys ``(value, offsets)`` blend piecewise linearly in the
control's value, with zero offsets at its default, and hold beyond the last
key on either side (inbetweens are further keys on the same control).

Example
-------
>>> import numpy as np
>>> rest = np.random.default_rng(0).normal(size=(12, 3))
>>> frames = NetFrames(rest)
>>> R = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))[0]
>>> R *= np.sign(np.linalg.det(R))
>>> bool(np.allclose(frames.rotations(rest @ R.T), R))
True
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from facerig.errors import FormatError, RigError
from facerig.graph import Node, Port, loading, register_node

from .rig import CONTROLS

#: Neighbours of a control point in its frame's fit (itself included).
NEIGHBOURS = 10


class NetFrames:
    """Per-point rotations of a posed net from rest: weighted Kabsch over rest neighbours.

    Parameters
    ----------
    rest : (P, 3) array
        The net's control points at rest.
    neighbours : int
        Sets each fit's reach: 1.5 × the distance to this many nearest
        points (itself included); at least 3, at most P.

    Raises
    ------
    RigError
        For fewer than 3 points, or non-finite ones.

    Examples
    --------
    See the module docstring.
    """

    def __init__(self, rest: np.ndarray, neighbours: int = NEIGHBOURS):
        rest = np.asarray(rest, float)
        if rest.ndim != 2 or rest.shape[1] != 3 or len(rest) < 3 or not np.isfinite(rest).all():
            raise RigError(f"net frames need at least 3 finite (P, 3) rest points, got shape {rest.shape}")
        k = int(min(max(neighbours, 3), len(rest)))
        tree = cKDTree(rest)
        dist, _ = tree.query(rest, k=k)
        # A smooth kernel that reaches 0 at 1.5 × the K-th neighbour's distance:
        # every point within reach counts, so points tied in distance (a
        # symmetric face has many) are all in or all out, whatever their order.
        reach = 1.5 * np.maximum(dist[:, -1], 1e-300)
        self.ids = [np.asarray(r, dtype=np.int64) for r in tree.query_ball_point(rest, reach)]
        self.rest = rest
        rows = np.repeat(np.arange(len(rest)), [len(r) for r in self.ids])
        cols = np.concatenate(self.ids)
        d = np.linalg.norm(rest[cols] - rest[rows], axis=1) / reach[rows]
        w = np.clip(1.0 - d * d, 0.0, None) ** 2
        self._rows, self._cols = rows, cols
        self._w = w / np.bincount(rows, weights=w, minlength=len(rest))[rows]
        self._rest_rel = self._relative(rest)

    def _relative(self, X: np.ndarray) -> np.ndarray:
        """Each neighbour's position relative to its neighbourhood's weighted centroid."""
        mean = np.zeros_like(X)
        np.add.at(mean, self._rows, self._w[:, None] * X[self._cols])
        return X[self._cols] - mean[self._rows]

    def rotations(self, posed: np.ndarray) -> np.ndarray:
        """(P, 3, 3) rotations taking each neighbourhood's rest shape to its posed one.

        Parameters
        ----------
        posed : (P, 3) array

        Returns
        -------
        (P, 3, 3) array
            Proper rotations (determinant +1); ``R @ rest_offset ≈ posed_offset``.
        """
        rel = self._relative(np.asarray(posed, float))
        H = np.zeros((len(self.rest), 3, 3))
        np.add.at(H, self._rows, self._w[:, None, None] * rel[:, :, None] * self._rest_rel[:, None, :])
        U, _, Vt = np.linalg.svd(H)
        d = np.sign(np.linalg.det(U @ Vt))
        d[d == 0] = 1.0
        U[:, :, 2] *= d[:, None]
        return U @ Vt


def key_weights(value: float, keys: np.ndarray, default: float) -> np.ndarray:
    """Blend weights of a control's keys at ``value``: piecewise linear, 0 at the default.

    Parameters
    ----------
    value : float
    keys : (K,) array
        The keyed values (distinct, none at the default).
    default : float

    Returns
    -------
    (K,) array
        Weight of each key; 1 on a key, held beyond the outermost keys.

    Examples
    --------
    >>> key_weights(0.25, np.array([0.5, 1.0]), 0.0).tolist()
    [0.5, 0.0]
    >>> key_weights(0.75, np.array([0.5, 1.0]), 0.0).tolist()
    [0.5, 0.5]
    """
    keys = np.asarray(keys, float)
    xs = np.concatenate([[default], keys])
    order = np.argsort(xs)
    out = np.empty(len(keys))
    for k in range(len(keys)):
        e = np.zeros(len(xs))
        e[k + 1] = 1.0
        out[k] = np.interp(value, xs[order], e[order])
    return out


@register_node
class NetCorrective(Node):
    """Graph node: the posed net plus its correctives, blended by control values.

    Input ``posed`` (the posed net), ``revision`` (bumped on every key edit) and one float per face-rig
    control (its value; only controls with keys are read). Output
    ``control_points``.

    Parameters
    ----------
    rest : (P, 3) array
        The net at rest (its frames' reference).
    half_width : float
        The mouth's half width: offsets are stored in this unit.
    axes : (3, 3) array
        The mouth frame's axes as rows (x̂, ŷ, ẑ): offsets are stored in them.
    keys : mapping of str to list of (float, (P, 3) array), optional
        Control → its keys (value, local offsets in half widths).
    defaults : mapping of str to float, optional
        Control → its default (where its offsets are 0).
    """

    inputs = {"posed": Port("points"), "revision": Port("int", 0),
              **{c.name: Port("float", c.default) for c in CONTROLS}}
    outputs = {"control_points": Port("points")}

    def __init__(self, rest: np.ndarray, half_width: float, axes: np.ndarray,
                 keys: Mapping[str, list[tuple[float, np.ndarray]]] | None = None,
                 defaults: Mapping[str, float] | None = None):
        super().__init__()
        self.frames = NetFrames(rest)
        self.half_width = float(half_width)
        self.axes = np.asarray(axes, float)
        if self.axes.shape != (3, 3) or not np.allclose(self.axes @ self.axes.T, np.eye(3), atol=1e-9):
            raise RigError(f"corrective: axes must be 3 orthonormal rows, got {self.axes.tolist()}")
        self.defaults = {c.name: c.default for c in CONTROLS}
        self.defaults.update(defaults or {})
        self.keys: dict[str, list[tuple[float, np.ndarray]]] = {}
        for control, ks in (keys or {}).items():
            for value, off in ks:
                self.set_key(control, value, off)

    def rebase(self, rest: np.ndarray) -> None:
        """Take the net's new rest points after a structural edit (points added at the end).

        Keys keep their offsets for the points that were there; new points get none.

        Raises
        ------
        RigError
            If the edit removed points (keys cannot tell which).
        """
        rest = np.asarray(rest, float)
        old = len(self.frames.rest)
        if len(rest) < old:
            raise RigError(f"corrective: the net lost points ({old} → {len(rest)}); its keys no longer fit")
        self.frames = NetFrames(rest)
        pad = np.zeros((len(rest) - old, 3))
        self.keys = {c: [(v, np.vstack([off, pad])) for v, off in ks] for c, ks in self.keys.items()}

    def set_key(self, control: str, value: float, offsets: np.ndarray) -> None:
        """Add or replace the key of ``control`` at ``value`` (local offsets, half widths)."""
        if control not in self.inputs or control in ("posed", "revision"):
            raise RigError(f"corrective: unknown control {control!r}")
        off = np.asarray(offsets, float)
        if off.shape != self.frames.rest.shape or not np.isfinite(off).all():
            raise RigError(f"corrective for {control!r}: offsets must be finite, shape {self.frames.rest.shape}; "
                           f"got {off.shape}")
        value = float(value)
        if value == self.defaults[control]:
            raise RigError(f"corrective for {control!r}: a key at its default ({value}) would never act")
        ks = [(v, o) for v, o in self.keys.get(control, []) if v != value]
        self.keys[control] = sorted([*ks, (value, off)], key=lambda t: t[0])

    def offsets(self, posed: np.ndarray, values: Mapping[str, float]) -> np.ndarray:
        """World offsets of the net's points for the posed net and control values."""
        local = np.zeros_like(self.frames.rest)
        active = False
        for control, ks in self.keys.items():
            w = key_weights(float(values.get(control, self.defaults[control])),
                            np.array([v for v, _ in ks]), self.defaults[control])
            for wk, (_, off) in zip(w, ks):
                if wk != 0.0:
                    local += wk * off
                    active = True
        if not active:
            return local
        R = self.frames.rotations(posed)
        return self.half_width * np.einsum("pij,pj->pi", R, local @ self.axes)

    def local_offsets(self, posed: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The local offsets (half widths) that take the posed net onto ``target``."""
        R = self.frames.rotations(posed)
        return np.einsum("pji,pj->pi", R, np.asarray(target, float) - posed) @ self.axes.T / self.half_width

    def compute(self, posed, revision, **values) -> dict:
        C = np.asarray(posed, float)
        off = self.offsets(C, values)
        return {"control_points": C + off if off.any() else C}

    def to_json(self, arrays):
        keys = {}
        for control, ks in self.keys.items():
            keys[control] = []
            for k, (value, off) in enumerate(ks):
                name = f"{control}_{k}"
                arrays[name] = off
                keys[control].append({"value": value, "offsets": {"$array": name}})
        return {"half_width": self.half_width, "axes": self.axes.tolist(), "keys": keys}

    @classmethod
    def from_json(cls, data, arrays, context=None):
        if not isinstance(context, Mapping) or "curvenet" not in context:
            raise FormatError("a NetCorrective node needs the load context of FaceRig.load")
        with loading(cls.type_name):
            keys = {c: [(float(k["value"]), arrays[k["offsets"]["$array"]]) for k in ks]
                    for c, ks in data["keys"].items()}
            return cls(context["curvenet"].rest_positions, float(data["half_width"]),
                       np.asarray(data["axes"], float), keys)


def insert_node(rig: Any) -> NetCorrective:
    """The rig's corrective node, wired between the poser and the mover on first use."""
    g = rig.graph
    if "corrective" in g.nodes:
        return g.nodes["corrective"]
    fr = rig.frame
    node = NetCorrective(rig.curvenet.rest_positions, fr.half_width, np.stack([fr.x, fr.y, fr.z]),
                         defaults={n: c.default for n, c in rig.controls.items()})
    g.add(node, "corrective")
    g.disconnect("poser.control_points", "mover.control_points")
    g.connect("poser.control_points", "corrective.posed")
    g.connect("corrective.control_points", "mover.control_points")
    return node
