"""Curvenets: control points rooted on a surface, curves through them, weight maps.

A :class:`Curvenet` holds a pool of control points, each bound to a polygon of
its mesh by barycentric weights, and curves as chains of point indices (open
or closed, centripetal Catmull-Rom). Named weight maps give each point either
a hand-set value or the *auto-smooth* tag; auto-smoothed values solve the
net's graph Laplacian (edge weight 1/length) with the set values fixed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .closest import SurfaceLocator
from .errors import CurvenetError, FormatError
from .mesh import PolyMesh

FORMAT = "facerig.curvenet"
VERSION = 1


@dataclass
class Curve:
    """A curve of a curvenet: a chain of control point indices."""

    name: str
    points: list[int]
    closed: bool = False


class Curvenet:
    """Curves on a mesh, with weight maps on their control points.

    Parameters
    ----------
    mesh : PolyMesh
        The rest surface the points are rooted on.

    Examples
    --------
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
    >>> net = Curvenet(m)
    >>> a, b, c = net.add_point(vertex=0), net.add_point(position=[0.5, 0.5, 1]), net.add_point(vertex=2)
    >>> net.add_curve([a, b, c], name="diagonal")
    'diagonal'
    >>> net.set_weight("u", a, 0.0); net.set_weight("u", c, 1.0)
    >>> net.weights("u").round(3).tolist()
    [0.0, 0.5, 1.0]
    """

    def __init__(self, mesh: PolyMesh):
        self.mesh = mesh
        self._locator: SurfaceLocator | None = None
        self._part_locators: dict[int, SurfaceLocator] = {}
        self._face: list[int] = []
        self._vids: list[tuple[int, int, int]] = []
        self._bary: list[tuple[float, float, float]] = []
        self._curves: list[Curve] = []
        self._maps: dict[str, dict[int, float]] = {}
        # Bumped on every change of points or curves: a binding built for one
        # structure must not be reused for another. Weight edits do not bump it.
        self.structure_version = 0

    # -- points -------------------------------------------------------------

    @property
    def n_points(self) -> int:
        """Number of control points."""
        return len(self._face)

    @property
    def locator(self) -> SurfaceLocator:
        """The AABB tree used to root points given by position (built on first use)."""
        if self._locator is None:
            self._locator = SurfaceLocator(self.mesh)
        return self._locator

    def add_point(self, position=None, vertex: int | None = None, component: int | None = None) -> int:
        """Add a control point rooted on the surface.

        Parameters
        ----------
        position : (3,) array_like, optional
            A 3D position; the point is rooted at its closest surface point.
        vertex : int, optional
            A mesh point index; the point is rooted exactly there.
        component : int, optional
            Root a position only on this connected part of the mesh.

        Returns
        -------
        int
            The new point's index.

        Examples
        --------
        >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3], [0, 1, 2])
        >>> net = Curvenet(m)
        >>> net.add_point(position=[0.2, 0.2, 5.0])
        0
        >>> net.rest_positions.round(6).tolist()
        [[0.2, 0.2, 0.0]]
        """
        if (position is None) == (vertex is None):
            raise CurvenetError("add_point needs exactly one of position= or vertex=")
        if vertex is not None:
            return self.add_points(vertices=[vertex])[0]
        return self.add_points(positions=[position], component=component)[0]

    def add_points(self, positions=None, vertices=None, component: int | None = None) -> list[int]:
        """Add many control points at once (vectorised :meth:`add_point`).

        Parameters
        ----------
        positions : (K, 3) array_like, optional
            Positions to root at their closest surface points.
        vertices : (K,) array_like of int, optional
            Mesh point indices.
        component : int, optional
            Root positions only on this connected part of the mesh (the
            skin, say, rather than teeth that happen to be closer).

        Returns
        -------
        list of int
            The new points' indices, in order.
        """
        if (positions is None) == (vertices is None):
            raise CurvenetError("add_points needs exactly one of positions= or vertices=")
        if vertices is not None:
            v = np.asarray(vertices)
            if v.ndim != 1 or (v.size and not np.issubdtype(v.dtype, np.integer)):
                raise CurvenetError("vertices must be a list of integer point indices")
            bad = (v < 0) | (v >= self.mesh.n_points)
            if bad.any():
                raise CurvenetError(
                    f"vertex {int(v[bad][0])} does not exist; the mesh has {self.mesh.n_points} points")
            corner = np.full(self.mesh.n_points, -1)
            corner[self.mesh.face_indices[::-1]] = np.arange(len(self.mesh.face_indices))[::-1]
            if (corner[v] < 0).any():
                raise CurvenetError(
                    f"vertex {int(v[corner[v] < 0][0])} is on no face; a control point must be on the surface")
            faces = self.mesh.corner_face[corner[v]]
            vids = np.stack([v, v, v], axis=1)
            bary = np.tile([1.0, 0.0, 0.0], (len(v), 1))
        else:
            P = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
            hit = self.component_locator(component).project(P)
            faces, vids, bary = hit.face, hit.vertices, hit.weights
        start = self.n_points
        self._face.extend(int(f) for f in faces)
        self._vids.extend(tuple(int(i) for i in r) for r in vids)
        self._bary.extend(tuple(float(x) for x in r) for r in bary)
        self.structure_version += 1
        return list(range(start, self.n_points))

    def component_locator(self, component: int | None) -> SurfaceLocator:
        """A locator over one connected part of the mesh (the whole mesh for ``None``)."""
        if component is None:
            return self.locator
        if not 0 <= int(component) < self.mesh.n_components:
            raise CurvenetError(
                f"component {component} does not exist; the mesh has {self.mesh.n_components}")
        if component not in self._part_locators:
            faces = self.mesh.face_components == component
            self._part_locators[component] = SurfaceLocator(self.mesh, faces)
        return self._part_locators[component]

    def bindings(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Surface bindings of the control points.

        Returns
        -------
        face : (P,) int
            The polygon each point lies on.
        vertices : (P, 3) int
            Mesh points whose weights give the point.
        weights : (P, 3) float
            Their barycentric weights.
        """
        return (np.array(self._face, dtype=np.int64).reshape(-1),
                np.array(self._vids, dtype=np.int64).reshape(-1, 3),
                np.array(self._bary, dtype=np.float64).reshape(-1, 3))

    def points_on(self, points) -> np.ndarray:
        """Control point positions on a mesh of the same connectivity.

        Parameters
        ----------
        points : (N, 3) array_like
            Positions of the mesh's points (another pose or shape of it).

        Returns
        -------
        (P, 3) array

        Examples
        --------
        >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3], [0, 1, 2])
        >>> net = Curvenet(m); _ = net.add_point(position=[0.5, 0.0, 0.0])
        >>> net.points_on(m.points * 2).round(6).tolist()
        [[1.0, 0.0, 0.0]]
        """
        X = np.asarray(points, dtype=np.float64)
        if X.shape != (self.mesh.n_points, 3):
            raise CurvenetError(
                f"points_on needs ({self.mesh.n_points}, 3) points, got {X.shape}")
        _, vids, w = self.bindings()
        return np.einsum("pk,pkd->pd", w, X[vids])

    @property
    def rest_positions(self) -> np.ndarray:
        """(P, 3) control point positions on the rest mesh."""
        return self.points_on(self.mesh.points)

    # -- curves -------------------------------------------------------------

    @property
    def curves(self) -> list[Curve]:
        """The curves, in the order they were added (read, don't modify)."""
        return self._curves

    def curve(self, name: str) -> Curve:
        """The curve called ``name``."""
        for c in self._curves:
            if c.name == name:
                return c
        raise CurvenetError(
            f"no curve named '{name}'; curves: {', '.join(c.name for c in self._curves) or 'none'}")

    def add_curve(self, point_ids, closed: bool = False, name: str | None = None) -> str:
        """Add a curve through existing control points.

        Parameters
        ----------
        point_ids : sequence of int
            The chain of control points, in order.
        closed : bool
            Whether the curve closes back to its first point.
        name : str, optional
            Unique name; ``curveK`` by default.

        Returns
        -------
        str
            The curve's name.
        """
        ids = [int(i) for i in point_ids]
        name = name if name is not None else f"curve{len(self._curves)}"
        if any(c.name == name for c in self._curves):
            raise CurvenetError(f"a curve named '{name}' already exists")
        need = 3 if closed else 2
        if len(ids) < need:
            raise CurvenetError(
                f"curve '{name}' has {len(ids)} point(s); a {'closed' if closed else 'open'} "
                f"curve needs at least {need}")
        for i in ids:
            if not 0 <= i < self.n_points:
                raise CurvenetError(f"curve '{name}' refers to point {i}, but the net has {self.n_points} points")
        chain = ids + ids[:1] if closed else ids
        for a, b in zip(chain[:-1], chain[1:]):
            if a == b:
                raise CurvenetError(f"curve '{name}' repeats point {a} consecutively (a zero-length segment)")
        self._curves.append(Curve(name, ids, closed))
        self.structure_version += 1
        return name

    def insert_point(self, curve: str, index: int, position=None, vertex: int | None = None,
                     component: int | None = None) -> int:
        """Insert a new control point into a curve, keeping every existing weight.

        Parameters
        ----------
        curve : str
            The curve's name.
        index : int
            Position in the curve's chain the new point takes (0 = first).
        position, vertex, component
            As in :meth:`add_point`.

        Returns
        -------
        int
            The new point's index; it is auto-smooth in every map.
        """
        c = self.curve(curve)
        if not 0 <= index <= len(c.points):
            raise CurvenetError(f"index {index} is outside curve '{curve}' (0..{len(c.points)})")
        pid = self.add_point(position=position, vertex=vertex, component=component)
        c.points.insert(index, pid)
        self.structure_version += 1
        return pid

    def move_point(self, point_id: int, position=None, vertex: int | None = None,
                   component: int | None = None) -> None:
        """Re-root a control point elsewhere on the surface, keeping every weight.

        Parameters
        ----------
        point_id : int
        position, vertex, component
            As in :meth:`add_point`.

        Examples
        --------
        >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3], [0, 1, 2])
        >>> net = Curvenet(m); p = net.add_point(vertex=0)
        >>> net.move_point(p, position=[0.5, 0.5, 1.0]); net.rest_positions.round(6).tolist()
        [[0.5, 0.5, 0.0]]
        """
        i = self._check_point(point_id)
        if (position is None) == (vertex is None):
            raise CurvenetError("move_point needs exactly one of position= or vertex=")
        # Root it as a new point would be (same checks), then take its place.
        j = (self.add_points(vertices=[vertex]) if vertex is not None
             else self.add_points(positions=[position], component=component))[0]
        self._face[i], self._vids[i], self._bary[i] = self._face.pop(j), self._vids.pop(j), self._bary.pop(j)
        self.structure_version += 1

    def remove_point(self, point_id: int) -> None:
        """Remove a control point from the net and from every curve through it.

        Later points are renumbered down by one; every other point keeps its
        weights (the removed point's own hand-set values go with it).

        Raises
        ------
        CurvenetError
            If a curve would be left too short or with a zero-length segment
            (naming it): remove or edit that curve first.

        Examples
        --------
        >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
        >>> net = Curvenet(m); ids = net.add_points(vertices=[0, 1, 2])
        >>> _ = net.add_curve(ids, name="c"); net.set_weight("u", 2, 1.0)
        >>> net.remove_point(1); net.curve("c").points, net.set_values("u")
        ([0, 1], {1: 1.0})
        """
        i = self._check_point(point_id)
        for c in self._curves:
            if i not in c.points:
                continue
            left = [p for p in c.points if p != i]
            need = 3 if c.closed else 2
            chain = left + left[:1] if c.closed else left
            if len(left) < need or any(a == b for a, b in zip(chain[:-1], chain[1:])):
                raise CurvenetError(f"removing point {i} would leave curve '{c.name}' with "
                                    f"{len(left)} point(s) or a repeated point; remove that curve first")
        for c in self._curves:
            c.points = [p - (p > i) for p in c.points if p != i]
        for name, vals in self._maps.items():
            self._maps[name] = {k - (k > i): v for k, v in vals.items() if k != i}
        del self._face[i], self._vids[i], self._bary[i]
        self.structure_version += 1

    def remove_curve(self, name: str) -> None:
        """Remove a curve (its points stay in the pool, with their weights)."""
        self._curves.remove(self.curve(name))
        self.structure_version += 1

    def segments(self) -> np.ndarray:
        """(E, 2) control point pairs joined by a curve segment (one row per segment)."""
        rows = []
        for c in self._curves:
            p = np.asarray(c.points)
            q = np.roll(p, -1) if c.closed else p[1:]
            rows.append(np.stack([p[: len(q)], q], axis=1))
        return np.concatenate(rows) if rows else np.zeros((0, 2), dtype=np.int64)

    def degrees(self) -> np.ndarray:
        """(P,) number of curve segments meeting at each control point."""
        seg = self.segments()
        return np.bincount(seg.ravel(), minlength=self.n_points)

    def point_kinds(self) -> list[str]:
        """Classify each point: ``"free"`` (on no curve), ``"anchor"`` (one curve end),
        ``"regular"`` (two segments) or ``"intersection"`` (three or more)."""
        names = {0: "free", 1: "anchor", 2: "regular"}
        return [names.get(int(d), "intersection") for d in self.degrees()]

    def junctions(self) -> np.ndarray:
        """Indices of points shared by two or more curves."""
        count = np.zeros(self.n_points, dtype=np.int64)
        for c in self._curves:
            count[np.unique(c.points)] += 1
        return np.flatnonzero(count >= 2)

    # -- weight maps --------------------------------------------------------

    @property
    def map_names(self) -> list[str]:
        """Names of the weight maps, in creation order."""
        return list(self._maps)

    def add_map(self, name: str) -> None:
        """Create a weight map with every point auto-smooth (no-op if it exists)."""
        if not isinstance(name, str) or not name:
            raise CurvenetError(f"a weight map needs a non-empty string name, got {name!r}")
        self._maps.setdefault(name, {})

    def _check_point(self, point_id) -> int:
        i = int(point_id)
        if not 0 <= i < self.n_points:
            raise CurvenetError(f"point {i} does not exist; the net has {self.n_points} points")
        return i

    def set_weight(self, map_name: str, point_id: int, value: float) -> None:
        """Hand-set a point's value in a weight map (the map is created if new)."""
        i = self._check_point(point_id)
        v = float(value)
        if not np.isfinite(v):
            raise CurvenetError(f"weight map '{map_name}': point {i} given non-finite value {value!r}")
        self.add_map(map_name)
        self._maps[map_name][i] = v

    def set_auto_smooth(self, map_name: str, point_id: int) -> None:
        """Tag a point auto-smooth in a weight map (its value is then solved)."""
        i = self._check_point(point_id)
        self.add_map(map_name)
        self._maps[map_name].pop(i, None)

    def set_values(self, map_name: str) -> dict[int, float]:
        """The hand-set values of a map: point index → value (a copy)."""
        self._require_map(map_name)
        return dict(self._maps[map_name])

    def _require_map(self, name: str) -> None:
        if name not in self._maps:
            raise CurvenetError(
                f"no weight map named '{name}'; maps: {', '.join(self._maps) or 'none'}")

    def net_laplacian(self) -> sp.csr_matrix:
        """The net's graph Laplacian over control points, edge weight 1/rest length."""
        seg = self.segments()
        P = self.n_points
        X = self.rest_positions
        length = np.linalg.norm(X[seg[:, 0]] - X[seg[:, 1]], axis=1)
        if (length <= 0).any():
            k = int(np.flatnonzero(length <= 0)[0])
            a, b = seg[k]
            # segments() lists each curve's segments in order: find the curve.
            ends = np.cumsum([len(c.points) - (not c.closed) for c in self._curves])
            name = self._curves[int(np.searchsorted(ends, k, side="right"))].name
            raise CurvenetError(f"curve '{name}': points {a} and {b} are joined by a segment "
                                "but sit at the same place (a zero-length segment)")
        w = 1.0 / length
        W = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([seg[:, 0], seg[:, 1]]),
                                                   np.concatenate([seg[:, 1], seg[:, 0]]))),
                          shape=(P, P)).tocsr()
        return (sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W).tocsr()

    def weights(self, map_name: str) -> np.ndarray:
        """All control point values of a map, auto-smoothed points solved.

        Returns
        -------
        (P,) array

        Raises
        ------
        CurvenetError
            If a connected part of the net has no hand-set value in this map
            (a point on no curve is no part: unset, its value is 0).
        """
        return self.weight_matrix([map_name])[:, 0]

    def weight_matrix(self, map_names=None) -> np.ndarray:
        """(P, k) values of several maps (all maps by default), one column each."""
        names = self.map_names if map_names is None else list(map_names)
        for n in names:
            self._require_map(n)
        P = self.n_points
        out = np.zeros((P, len(names)))
        if not names:
            return out
        Lnet = self.net_laplacian()
        ncomp, label = connected_components(Lnet, directed=False)
        on_curve = self.degrees() > 0
        # Nets have tens to a few thousand points: a dense solve is the fast one.
        dense = Lnet.toarray() if P <= 4000 else None
        for k, name in enumerate(names):
            known = np.zeros(P, dtype=bool)
            vals = self._maps[name]
            known[list(vals)] = True
            out[list(vals), k] = list(vals.values())
            has = np.zeros(ncomp, dtype=bool)
            has[label[known]] = True
            # A point on no curve influences nothing: unset, it is simply 0.
            has[label[~on_curve]] = True
            if not has.all():
                comp = int(np.flatnonzero(~has)[0])
                members = np.flatnonzero(label == comp)
                curves = [c.name for c in self._curves if label[c.points[0]] == comp]
                where = f"curves {', '.join(curves)}" if curves else "not on any curve"
                raise CurvenetError(
                    f"weight map '{name}': the part of the net made of points "
                    f"{members[:8].tolist()}{'…' if len(members) > 8 else ''} ({where}) "
                    "has no hand-set value; set at least one")
            free = np.flatnonzero(~known & on_curve)
            if len(free):
                fixed = np.flatnonzero(known)
                if dense is not None:
                    b = -(dense[np.ix_(free, fixed)] @ out[fixed, k])
                    out[free, k] = np.linalg.solve(dense[np.ix_(free, free)], b)
                else:
                    A = Lnet[free][:, free].tocsc()
                    b = -(Lnet[free][:, fixed] @ out[fixed, k])
                    out[free, k] = sp.linalg.spsolve(A, b)
        return out

    # -- files --------------------------------------------------------------

    def to_json(self) -> dict:
        """The curvenet as a JSON-ready dict (format ``facerig.curvenet`` version 1)."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "mesh": {"n_points": self.mesh.n_points, "n_faces": self.mesh.n_faces},
            "points": [{"face": f, "vertices": list(v), "weights": list(w)}
                       for f, v, w in zip(self._face, self._vids, self._bary)],
            "curves": [{"name": c.name, "points": list(c.points), "closed": c.closed}
                       for c in self._curves],
            "maps": {name: [vals.get(i) for i in range(self.n_points)]
                     for name, vals in self._maps.items()},
        }

    def save(self, path) -> None:
        """Write the curvenet as JSON (atomically)."""
        from .io import atomic_write
        text = json.dumps(self.to_json(), indent=1)
        with atomic_write(path, "w") as f:
            f.write(text)

    @classmethod
    def from_json(cls, data, mesh: PolyMesh, source: str = "curvenet") -> "Curvenet":
        """Rebuild a curvenet from :meth:`to_json` output, validating every field."""
        def bad(field, why):
            return FormatError(f"{source}: field '{field}' {why}")

        if not isinstance(data, dict):
            raise FormatError(f"{source}: expected a JSON object at the top level")
        if data.get("format") != FORMAT:
            raise bad("format", f"must be '{FORMAT}', got {data.get('format')!r}")
        ver = data.get("version")
        if not isinstance(ver, int) or isinstance(ver, bool):
            raise bad("version", f"must be an integer, got {ver!r}")
        if ver > VERSION:
            raise bad("version", f"is {ver}, newer than this facerig reads ({VERSION}); upgrade facerig")
        m = data.get("mesh", {})
        if not isinstance(m, dict) or m.get("n_points") != mesh.n_points or m.get("n_faces") != mesh.n_faces:
            raise bad("mesh", f"says {m!r} but the mesh has {mesh.n_points} points and {mesh.n_faces} faces")
        net = cls(mesh)
        pts = data.get("points")
        if not isinstance(pts, list):
            raise bad("points", "must be a list")
        for i, p in enumerate(pts):
            here = f"points[{i}]"
            if not isinstance(p, dict):
                raise bad(here, "must be an object with face, vertices, weights")
            f, v, w = p.get("face"), p.get("vertices"), p.get("weights")
            if not isinstance(f, int) or not 0 <= f < mesh.n_faces:
                raise bad(f"{here}.face", f"must be a face index below {mesh.n_faces}, got {f!r}")
            corners = set(mesh.face_indices[mesh.face_offsets[f]:mesh.face_offsets[f + 1]].tolist())
            if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, int) for x in v)
                    and set(v) <= corners):
                raise bad(f"{here}.vertices", f"must be 3 corners of face {f} {sorted(corners)}, got {v!r}")
            if not (isinstance(w, list) and len(w) == 3
                    and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in w)):
                raise bad(f"{here}.weights", f"must be 3 numbers, got {w!r}")
            wa = np.asarray(w, dtype=float)
            if not np.isfinite(wa).all() or (wa < -1e-9).any() or abs(wa.sum() - 1) > 1e-6:
                raise bad(f"{here}.weights", f"must be non-negative and sum to 1, got {w!r}")
            net._face.append(f)
            net._vids.append(tuple(v))
            net._bary.append(tuple(float(x) for x in w))
        curves = data.get("curves")
        if not isinstance(curves, list):
            raise bad("curves", "must be a list")
        for i, c in enumerate(curves):
            if not isinstance(c, dict) or not isinstance(c.get("points"), list):
                raise bad(f"curves[{i}]", "must be an object with a 'points' list")
            if not all(isinstance(x, int) and not isinstance(x, bool) for x in c["points"]):
                raise bad(f"curves[{i}].points", "must be integers")
            try:
                net.add_curve(c["points"], closed=bool(c.get("closed", False)), name=c.get("name"))
            except CurvenetError as e:
                raise bad(f"curves[{i}]", str(e)) from None
        maps = data.get("maps", {})
        if not isinstance(maps, dict):
            raise bad("maps", "must be an object of name → list")
        for name, vals in maps.items():
            if not isinstance(vals, list) or len(vals) != net.n_points:
                raise bad(f"maps.{name}", f"must list one value (or null) per point ({net.n_points})")
            net.add_map(name)
            for i, x in enumerate(vals):
                if x is None:
                    continue
                if not isinstance(x, (int, float)) or isinstance(x, bool) or not np.isfinite(x):
                    raise bad(f"maps.{name}[{i}]", f"must be a finite number or null, got {x!r}")
                net._maps[name][i] = float(x)
        return net

    @classmethod
    def load(cls, path, mesh: PolyMesh) -> "Curvenet":
        """Read a curvenet JSON file written by :meth:`save`.

        Raises
        ------
        FormatError
            Naming the file and the bad field.
        """
        from .io import read_json
        return cls.from_json(read_json(path), mesh, source=str(path))
