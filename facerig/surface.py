"""What a mesh carries beyond its shape: UVs, normals, face sets, subdivision.

A :class:`Surface` rides along with a :class:`facerig.mesh.PolyMesh` so that
every export writes back what the input had: texture coordinates (OBJ
``vt``, USD ``primvars:st``), normals (OBJ ``vn``, USD ``primvars:normals``),
material, group and object names per face (OBJ ``usemtl``, ``g``, ``o``; USD
``UsdGeomSubset`` families), the USD ``subdivisionScheme`` and the OBJ
``mtllib`` lines. Facerig's deformers never read it.

UVs and normals are *indexed per corner*, as OBJ and indexed faceVarying USD
primvars store them: a value table and one index per face corner (the order
of ``PolyMesh.face_indices``). Face sets are *labels per face*: a tuple of
names and one index into it per face, -1 for a face in none.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import FormatError, MeshError

__all__ = ["Surface", "FaceLabels", "FACE_SET_KINDS"]

#: The kinds of face set a surface keeps: OBJ ``usemtl``, ``g`` and ``o``.
FACE_SET_KINDS = ("material", "group", "object")


@dataclass(frozen=True, eq=False)
class FaceLabels:
    """Names and, per face, which name applies (-1: none).

    Parameters
    ----------
    names : tuple of str
        The distinct names, in order of first use.
    index : (F,) array_like of int
        Per face, an index into ``names`` or -1.

    Examples
    --------
    >>> lab = FaceLabels(("skin", "teeth"), [0, 0, 1, -1])
    >>> lab.faces("teeth").tolist()
    [2]
    """

    names: tuple[str, ...]
    index: np.ndarray

    def __post_init__(self):
        names = tuple(str(n) for n in self.names)
        index = np.array(self.index, dtype=np.int64).reshape(-1)
        index.flags.writeable = False
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "index", index)

    def faces(self, name: str) -> np.ndarray:
        """Indices of the faces labelled ``name``."""
        return np.flatnonzero(self.index == self.names.index(name))

    def as_dict(self) -> dict[str, np.ndarray]:
        """Name → indices of its faces, for every name (in order)."""
        order = np.argsort(self.index, kind="stable")
        bounds = np.searchsorted(self.index[order], np.arange(len(self.names) + 1))
        return {n: order[bounds[k]:bounds[k + 1]] for k, n in enumerate(self.names)}


@dataclass(frozen=True, eq=False)
class Surface:
    """UVs, normals, face sets and subdivision of a mesh (all optional).

    Parameters
    ----------
    uvs : (U, 2) array_like of float, optional
        Texture coordinate table.
    uv_indices : (C,) array_like of int, optional
        Per face corner, a row of ``uvs``. Given together with ``uvs``.
    normals : (K, 3) array_like of float, optional
        Normal table.
    normal_indices : (C,) array_like of int, optional
        Per face corner, a row of ``normals``.
    face_sets : mapping of str to FaceLabels, optional
        Keyed by kind, among :data:`FACE_SET_KINDS`.
    subdivision_scheme : str, optional
        The USD scheme the input named (``catmullClark``, ``none``, …);
        None when the input had none (OBJ), which writes ``none``.
    material_libraries : tuple of str
        OBJ ``mtllib`` file names, written back as they were.
    material_colors : mapping of str to (float, float, float), optional
        Diffuse colour per material name (the ``.mtl``'s ``Kd``; a USD
        material's ``diffuseColor``), for the USD materials' shaders.
    uv_decimals, normal_decimals : int, optional
        How many decimals every ``vt`` / ``vn`` number of the input OBJ had
        (None: not one count for all), so an OBJ writes them back as the
        input spelled them.

    Examples
    --------
    >>> s = Surface(uvs=[[0, 0], [1, 0], [0, 1]], uv_indices=[0, 1, 2])
    >>> s.has_uvs, s.has_normals
    (True, False)
    """

    uvs: np.ndarray | None = None
    uv_indices: np.ndarray | None = None
    normals: np.ndarray | None = None
    normal_indices: np.ndarray | None = None
    face_sets: Mapping[str, FaceLabels] = field(default_factory=dict)
    subdivision_scheme: str | None = None
    material_libraries: tuple[str, ...] = ()
    material_colors: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)
    uv_decimals: int | None = None
    normal_decimals: int | None = None

    def __post_init__(self):
        for table, idx, width in (("uvs", "uv_indices", 2), ("normals", "normal_indices", 3)):
            t, i = getattr(self, table), getattr(self, idx)
            if (t is None) != (i is None):
                raise MeshError(f"surface: {table} and {idx} must be given together")
            if t is None:
                continue
            t = np.array(t, dtype=np.float64)
            i = np.array(i, dtype=np.int64).reshape(-1)
            if t.ndim != 2 or t.shape[1] != width:
                raise MeshError(f"surface: {table} must have shape (K, {width}), got {t.shape}")
            if not np.isfinite(t).all():
                raise MeshError(f"surface: {table} row {int(np.flatnonzero(~np.isfinite(t).all(1))[0])} "
                                "is not finite")
            if i.size and (i.min() < 0 or i.max() >= len(t)):
                k = int(np.flatnonzero((i < 0) | (i >= len(t)))[0])
                raise MeshError(f"surface: corner {k} names {table} row {int(i[k])}, but there are {len(t)}")
            t.flags.writeable = False
            i.flags.writeable = False
            object.__setattr__(self, table, t)
            object.__setattr__(self, idx, i)
        sets = dict(self.face_sets or {})
        for kind, lab in sets.items():
            if kind not in FACE_SET_KINDS:
                raise MeshError(f"surface: unknown face set kind {kind!r}; kinds: {', '.join(FACE_SET_KINDS)}")
            if not isinstance(lab, FaceLabels):
                raise MeshError(f"surface: face set {kind!r} must be FaceLabels")
            if lab.index.size and (lab.index.min() < -1 or lab.index.max() >= len(lab.names)):
                raise MeshError(f"surface: face set {kind!r} names a label it does not have")
        object.__setattr__(self, "face_sets", sets)
        object.__setattr__(self, "material_libraries", tuple(str(x) for x in self.material_libraries))
        colors = {}
        for name, rgb in dict(self.material_colors or {}).items():
            c = np.asarray(rgb, dtype=np.float64)
            if c.shape != (3,) or not np.isfinite(c).all():
                raise MeshError(f"surface: material {name!r} colour must be three finite numbers, got {rgb!r}")
            colors[str(name)] = tuple(float(x) for x in c)
        object.__setattr__(self, "material_colors", colors)
        for name in ("uv_decimals", "normal_decimals"):
            d = getattr(self, name)
            if d is not None and not (isinstance(d, (int, np.integer)) and 0 <= d <= 17):
                raise MeshError(f"surface: {name} must be an integer in [0, 17] or None, got {d!r}")

    # -- queries ---------------------------------------------------------

    @property
    def has_uvs(self) -> bool:
        """Whether the surface has texture coordinates."""
        return self.uvs is not None

    @property
    def has_normals(self) -> bool:
        """Whether the surface has normals."""
        return self.normals is not None

    @property
    def is_empty(self) -> bool:
        """True when there is nothing to write beyond the shape."""
        return (self.uvs is None and self.normals is None and not self.face_sets
                and self.subdivision_scheme is None and not self.material_libraries and not self.material_colors)

    def check(self, n_faces: int, n_corners: int, where: str = "mesh") -> None:
        """Refuse a surface whose per-corner or per-face arrays do not fit a mesh.

        Raises
        ------
        MeshError
            Naming the array and both sizes.
        """
        for name in ("uv_indices", "normal_indices"):
            a = getattr(self, name)
            if a is not None and a.size != n_corners:
                raise MeshError(f"{where}: {name} has {a.size} entries but the mesh has {n_corners} face corners")
        for kind, lab in self.face_sets.items():
            if lab.index.size != n_faces:
                raise MeshError(f"{where}: face set {kind!r} labels {lab.index.size} faces "
                                f"but the mesh has {n_faces}")

    # -- derived surfaces ------------------------------------------------

    def keep_faces(self, keep: np.ndarray, keep_corners: np.ndarray) -> Surface:
        """The surface of a mesh reduced to some of its faces (tables kept whole).

        Parameters
        ----------
        keep : (F,) bool
            Faces kept.
        keep_corners : (C,) bool
            Their corners.

        Returns
        -------
        Surface
        """
        sets = {k: FaceLabels(v.names, v.index[keep]) for k, v in self.face_sets.items()}
        return replace(self, face_sets=sets,
                       uv_indices=None if self.uv_indices is None else self.uv_indices[keep_corners],
                       normal_indices=None if self.normal_indices is None else self.normal_indices[keep_corners])

    def reorder_corners(self, order: np.ndarray) -> Surface:
        """The surface with its per-corner indices taken in ``order`` (a corner permutation).

        Parameters
        ----------
        order : (C,) int array
            New corner ``k`` is old corner ``order[k]``.

        Returns
        -------
        Surface
        """
        return replace(self, uv_indices=None if self.uv_indices is None else self.uv_indices[order],
                       normal_indices=None if self.normal_indices is None else self.normal_indices[order])

    def posed_normals(self, mesh, points: np.ndarray) -> np.ndarray:
        """Normals for another pose: the input's sharing of normals, recomputed.

        Each normal of the table becomes the unit sum of the vector areas of
        the faces whose corners use it, in ``points``: smooth where the
        input shared a normal across faces, creased where it split them.

        Parameters
        ----------
        mesh : PolyMesh
            Connectivity (and this surface's corners).
        points : (N, 3) array

        Returns
        -------
        (K, 3) float64
            Unit normals indexed by :attr:`normal_indices` (zero where
            every face using one is degenerate).

        Examples
        --------
        >>> from facerig.mesh import PolyMesh
        >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3], [0, 1, 2])
        >>> Surface(normals=[[1, 0, 0]], normal_indices=[0, 0, 0]).posed_normals(m, m.points).tolist()
        [[0.0, 0.0, 1.0]]
        """
        if self.normals is None:
            raise MeshError("the surface has no normals to recompute")
        a = mesh.with_points(points).face_vector_areas()[mesh.corner_face]
        k = len(self.normals)
        acc = np.stack([np.bincount(self.normal_indices, weights=a[:, j], minlength=k) for j in range(3)], 1)
        norm = np.linalg.norm(acc, axis=1, keepdims=True)
        return np.divide(acc, norm, out=np.zeros_like(acc), where=norm > 0)

    # -- files -----------------------------------------------------------

    def to_json(self, arrays: dict, prefix: str = "surface_") -> dict:
        """JSON-plain description; arrays go into ``arrays`` under ``prefix``.

        Examples
        --------
        >>> arrays = {}
        >>> d = Surface(subdivision_scheme="catmullClark").to_json(arrays)
        >>> Surface.from_json(d, arrays).subdivision_scheme
        'catmullClark'
        """
        data: dict = {"subdivision_scheme": self.subdivision_scheme,
                      "material_libraries": list(self.material_libraries), "face_sets": {},
                      "material_colors": {k: list(v) for k, v in self.material_colors.items()},
                      "uv_decimals": self.uv_decimals, "normal_decimals": self.normal_decimals}
        for name in ("uvs", "uv_indices", "normals", "normal_indices"):
            a = getattr(self, name)
            if a is not None:
                arrays[prefix + name] = a
                data[name] = {"$array": prefix + name}
        for kind, lab in self.face_sets.items():
            arrays[f"{prefix}{kind}"] = lab.index
            data["face_sets"][kind] = {"names": list(lab.names), "index": {"$array": f"{prefix}{kind}"}}
        return data

    @classmethod
    def from_json(cls, data: Mapping | None, arrays: Mapping[str, np.ndarray]) -> Surface:
        """Rebuild from :meth:`to_json`; None gives the empty surface.

        Raises
        ------
        FormatError
            For a missing array or malformed field.
        """
        if data is None:
            return cls()

        def array(ref):
            if not (isinstance(ref, Mapping) and ref.get("$array") in arrays):
                raise FormatError(f"surface: array reference {ref!r} is not in the .npz sidecar")
            return arrays[ref["$array"]]

        try:
            kw = {n: array(data[n]) for n in ("uvs", "uv_indices", "normals", "normal_indices") if n in data}
            sets = {k: FaceLabels(tuple(v["names"]), array(v["index"]))
                    for k, v in dict(data.get("face_sets") or {}).items()}
            return cls(**kw, face_sets=sets, subdivision_scheme=data.get("subdivision_scheme"),
                       material_libraries=tuple(data.get("material_libraries") or ()),
                       material_colors=dict(data.get("material_colors") or {}),
                       uv_decimals=data.get("uv_decimals"), normal_decimals=data.get("normal_decimals"))
        except (KeyError, TypeError, AttributeError, ValueError) as e:
            raise FormatError(f"surface: malformed ({e})") from None
