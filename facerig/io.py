"""Reading and writing meshes, and writing files atomically.

Reading: PLY by numpy for the common layout (every PLY facerig writes),
keeping faces as written, else through pymeshlab, checked against the
file's own point, face and corner counts; OBJ by a numpy scan (which finds bad lines and keeps the
file's corner order; the tests hold it to pymeshlab's reading of real
assets); OFF by numpy alone, since pymeshlab's OFF loader scrambles polygons
of five or more corners; USD (``.usda``, ``.usdc``, ``.usd``) through ``pxr``
(:mod:`facerig.usd`). pymeshlab is never left to drop or merge points
silently: unused and coincident points are kept, in the file's order.

Writing: OBJ, PLY and OFF are written here with numpy, so polygons are kept
as they are (pymeshlab's ``Mesh`` constructor only takes triangles); USD goes
through :mod:`facerig.usd`.

Only regular files of bounded size are read (:func:`check_regular_file`;
a device such as ``/dev/zero`` or a FIFO is refused), and ``.npz``
sidecars are read one checked array at a time (:class:`NpzArrays`).

Every file facerig writes goes through :func:`atomic_write` or
:func:`atomic_path`: the data lands in a temporary file next to the target
and is renamed over it only once complete, so a failed or interrupted write
never leaves a half-written file or clobbers the previous one.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import secrets
import warnings
import zipfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO

import numpy as np

from .errors import FormatError, MeshError
from .mesh import PolyMesh

__all__ = ["atomic_write", "atomic_path", "read_mesh", "write_mesh", "read_json", "parse_json",
           "check_regular_file", "NpzArrays", "MESH_EXTENSIONS", "USD_EXTENSIONS"]

#: Extensions read and written through pymeshlab / numpy.
MESH_EXTENSIONS = (".obj", ".ply", ".off")
#: Extensions read and written through pxr.
USD_EXTENSIONS = (".usda", ".usdc", ".usd")
_SUPPORTED = ", ".join(MESH_EXTENSIONS + USD_EXTENSIONS)


def _read_umask() -> int:
    # os.umask can only be read by setting it; do that once, at import,
    # rather than racing other threads on every write.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def _temp_name(path: Path, suffix: str) -> Path:
    # A fresh random name rather than a pre-created file: some writers
    # (USD's CreateNew) refuse to write over an existing file.
    while True:
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp{suffix}")
        if not tmp.exists():
            return tmp


def _fsync_dir(directory: Path) -> None:
    # Make the rename itself durable; not every platform can open a folder.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _final_mode(path: Path) -> int:
    # Keep an existing file's permissions; a new file gets the usual 0666 &
    # ~umask instead of the 0600 a private temporary file would carry over.
    try:
        return path.stat().st_mode & 0o7777
    except FileNotFoundError:
        return 0o666 & ~_UMASK


def _commit(tmp: Path, path: Path) -> None:
    os.chmod(tmp, _final_mode(path))
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _remove_quietly(tmp: Path) -> None:
    try:
        tmp.unlink()
    except FileNotFoundError:
        pass


@contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file that replaces ``path`` only if the block succeeds.

    The temporary file lives in the same directory as ``path`` (so the final
    ``os.replace`` is atomic), is flushed and fsynced before the rename, and
    is removed if the block raises, leaving any existing file untouched.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    mode : {"wb", "w"}
        Binary, or text (UTF-8, ``\\n`` line endings).

    Yields
    ------
    file object
        The open temporary file.

    Example
    -------
    >>> import tempfile, os
    >>> d = tempfile.mkdtemp()
    >>> with atomic_write(os.path.join(d, "a.txt"), "w") as f:
    ...     _ = f.write("hello")
    >>> open(os.path.join(d, "a.txt")).read()
    'hello'
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_write mode must be 'wb' or 'w', got {mode!r}")
    path = Path(path)
    tmp = _temp_name(path, ".tmp")
    kwargs = {"encoding": "utf-8", "newline": "\n"} if mode == "w" else {}
    try:
        with open(tmp, mode.replace("w", "x"), **kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        _commit(tmp, path)
    except OSError as e:
        _remove_quietly(tmp)
        _name_target(e, tmp, path)
        raise
    except BaseException:
        _remove_quietly(tmp)
        raise


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path that is renamed over ``path`` if the block succeeds.

    For libraries that want a file name rather than a file object. The
    temporary path is in the same directory and ends with the same extension
    as ``path`` (or ``suffix``), since pymeshlab and USD choose the format
    from it. It does not exist yet; the block must create it. On failure it
    is removed and an existing file at ``path`` is left as it was.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    suffix : str, optional
        Extension of the temporary file, default ``path``'s own.

    Yields
    ------
    pathlib.Path
        Where to write.

    Raises
    ------
    FileNotFoundError
        If the block finished without creating the temporary file.

    Example
    -------
    >>> import tempfile, os
    >>> d = tempfile.mkdtemp()
    >>> with atomic_path(os.path.join(d, "b.txt")) as tmp:
    ...     _ = tmp.write_text("hi")
    >>> open(os.path.join(d, "b.txt")).read()
    'hi'
    """
    path = Path(path)
    tmp = _temp_name(path, path.suffix if suffix is None else suffix)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"{path}: nothing was written to the temporary file {tmp}")
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        _commit(tmp, path)
    except OSError as e:
        _remove_quietly(tmp)
        _name_target(e, tmp, path)
        raise
    except BaseException:
        _remove_quietly(tmp)
        raise


def _name_target(e: OSError, tmp: Path, path: Path) -> None:
    # The temporary file is an implementation detail: errors name the target.
    if e.filename is None and e.errno is None:  # a bare OSError("message"): leave its text alone
        return
    if e.filename is None or os.fspath(e.filename) == os.fspath(tmp):
        e.filename = os.fspath(path)
    if e.filename2 is not None and os.fspath(e.filename2) == os.fspath(tmp):
        e.filename2 = None


# -- reading --------------------------------------------------------------


#: Largest JSON file (rig, graph, curvenet, landmarks) read, in bytes.
MAX_JSON_BYTES = 512 * 2**20
#: Largest mesh file read, in bytes.
MAX_MESH_BYTES = 4 * 2**30
#: Largest single array read from an ``.npz`` sidecar, in bytes (as declared
#: by its header, checked before anything is decompressed).
MAX_ARRAY_BYTES = 2 * 2**30
#: Most arrays an ``.npz`` sidecar may hold.
MAX_ARRAYS = 10_000


def check_regular_file(path: str | os.PathLike, limit: int, error=FormatError) -> int:
    """Refuse anything but a regular file of at most `limit` bytes; return its size.

    A device (``/dev/zero``), a FIFO or a folder would be read without end
    or block; a file larger than any facerig writes is refused before it is
    read.

    Parameters
    ----------
    path : str or os.PathLike
    limit : int
        Largest size accepted, in bytes.
    error : type
        The exception class to raise (a :class:`FacerigError`).

    Returns
    -------
    int
        The file's size in bytes.

    Example
    -------
    >>> try:
    ...     check_regular_file("/dev/zero", 100)
    ... except FormatError as e:
    ...     print(e)
    /dev/zero: not a regular file
    """
    import stat
    try:
        st = os.stat(path)
    except OSError as e:
        raise error(f"{os.fspath(path)}: cannot read ({e.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{os.fspath(path)}: not a regular file")
    if st.st_size > limit:
        raise error(f"{os.fspath(path)}: the file is {st.st_size} bytes, more than the {limit} "
                    "bytes facerig reads")
    return st.st_size


def parse_json(text: str | bytes, where: str):
    """Parse JSON text, turning every failure into one :class:`FormatError` naming `where`.

    Besides syntax errors this covers nesting too deep for the parser
    (``RecursionError``) and integers too long to convert (``ValueError``).

    Example
    -------
    >>> parse_json('[1, 2]', "x.json")
    [1, 2]
    """
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise FormatError(f"{where}: invalid JSON at line {e.lineno}, column {e.colno}: {e.msg}") from None
    except UnicodeDecodeError:
        raise FormatError(f"{where}: invalid JSON (not UTF-8 text)") from None
    except RecursionError:
        raise FormatError(f"{where}: invalid JSON (nested too deeply)") from None
    except ValueError as e:  # e.g. an integer of more than 4300 digits
        raise FormatError(f"{where}: invalid JSON ({e})") from None


def read_json(path: str | os.PathLike):
    """Parse a JSON file, turning failures into one clear :class:`FormatError`.

    Only a regular file of at most :data:`MAX_JSON_BYTES` is read.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    The parsed document (never evaluated beyond JSON).

    Examples
    --------
    >>> import tempfile
    >>> p = Path(tempfile.mkdtemp()) / "x.json"; _ = p.write_text('{"a": 1}')
    >>> read_json(p)
    {'a': 1}
    """
    path = Path(path)
    check_regular_file(path, MAX_JSON_BYTES)
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_JSON_BYTES + 1)
    except OSError as e:
        raise FormatError(f"{path}: cannot read ({e.strerror})") from None
    if len(data) > MAX_JSON_BYTES:
        raise FormatError(f"{path}: more than the {MAX_JSON_BYTES} bytes facerig reads")
    return parse_json(data, str(path))


class NpzArrays(Mapping):
    """The arrays of an ``.npz`` file, each checked and read only when asked for.

    Opening reads the zip directory only. An array's ``.npy`` header (dtype,
    shape) is checked before its data is decompressed: plain numbers only
    (no object or structured dtypes), at most :data:`MAX_ARRAY_BYTES`, and a
    size agreeing with the zip entry's. So a tampered sidecar can neither
    unpickle nor exhaust memory, and arrays nobody reads are never inflated.

    Parameters
    ----------
    path : str or os.PathLike

    Raises
    ------
    FormatError
        Naming the file (and the array), when it cannot be read as such.

    Example
    -------
    >>> import tempfile
    >>> p = Path(tempfile.mkdtemp()) / "a.npz"; np.savez(p, x=np.arange(3))
    >>> NpzArrays(p)["x"].tolist()
    [0, 1, 2]
    """

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        size = check_regular_file(self.path, MAX_ARRAYS * MAX_ARRAY_BYTES)
        try:
            with zipfile.ZipFile(self.path) as z:
                infos = z.infolist()
        except (OSError, zipfile.BadZipFile, ValueError, EOFError) as e:
            raise FormatError(f"{self.path}: cannot read arrays: {e}") from None
        if len(infos) > MAX_ARRAYS:
            raise FormatError(f"{self.path}: {len(infos)} arrays, more than the {MAX_ARRAYS} facerig reads")
        self._infos = {}
        for info in infos:
            if not info.filename.endswith(".npy"):
                raise FormatError(f"{self.path}: cannot read arrays: member {info.filename!r} is not an .npy array")
            self._infos[info.filename[:-4]] = info
        self._size = size
        self._loaded: dict[str, np.ndarray] = {}

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._loaded:
            info = self._infos[key]  # KeyError for a missing array, as a dict
            self._loaded[key] = self._read(key, info)
        return self._loaded[key]

    def __iter__(self):
        return iter(self._infos)

    def __len__(self) -> int:
        return len(self._infos)

    def _read(self, key: str, info) -> np.ndarray:
        fmt = np.lib.format
        where = f"{self.path}: cannot read arrays: {key!r}"
        try:
            with zipfile.ZipFile(self.path) as z, z.open(info) as f:
                version = fmt.read_magic(f)
                if version == (1, 0):
                    shape, fortran, dtype = fmt.read_array_header_1_0(f, max_header_size=10_000)
                elif version == (2, 0):
                    shape, fortran, dtype = fmt.read_array_header_2_0(f, max_header_size=10_000)
                else:
                    raise ValueError(f"unsupported .npy version {version}")
                if dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None \
                        or dtype.kind not in "biufc":
                    raise FormatError(f"{where}: dtype {dtype} is not plain numbers")
                count = int(np.prod(shape, dtype=object))
                nbytes = count * dtype.itemsize
                if nbytes > MAX_ARRAY_BYTES:
                    raise FormatError(f"{where}: declares shape {shape} ({nbytes} bytes), more than "
                                      f"the {MAX_ARRAY_BYTES} bytes facerig reads")
                if info.file_size != f.tell() + nbytes:
                    raise FormatError(f"{where}: declares shape {shape} but holds "
                                      f"{info.file_size - f.tell()} bytes of data, not {nbytes}")
                data = f.read(nbytes)
        except FormatError:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, SyntaxError) as e:
            raise FormatError(f"{where}: {e}") from None
        if len(data) != nbytes:
            raise FormatError(f"{where}: truncated")
        a = np.frombuffer(data, dtype=dtype, count=count)
        a = a.reshape(shape[::-1]).T if fortran else a.reshape(shape)
        return a.copy()


def _check_readable(path: Path) -> str:
    ext = path.suffix.lower()
    if ext not in MESH_EXTENSIONS + USD_EXTENSIONS:
        raise MeshError(f"{path}: unknown mesh format {path.suffix!r}; supported: {_SUPPORTED}")
    if not path.exists():
        raise MeshError(f"{path}: no such file")
    if not path.is_file():
        raise MeshError(f"{path}: not a file")
    check_regular_file(path, MAX_MESH_BYTES, MeshError)
    if not os.access(path, os.R_OK):
        raise MeshError(f"{path}: not readable (permission denied)")
    if path.stat().st_size == 0:
        raise MeshError(f"{path}: the file is empty")
    return ext


def read_mesh(path: str | os.PathLike, prim: str | None = None) -> PolyMesh:
    """Read a polygon mesh from OBJ, PLY, OFF or USD.

    Points keep the file's order, including points no face uses and points
    at the same position (neither is dropped or merged). OBJ, OFF and USD
    faces keep the file's corner order; PLY faces come from pymeshlab, which
    may start a polygon at another corner (same cycle, same orientation).
    OBJ ``vt``, ``vn``, ``usemtl``, ``g``, ``o`` and ``mtllib`` and USD
    ``primvars:st``, normals, ``GeomSubset`` families and ``subdivisionScheme``
    are kept in the mesh's :attr:`~facerig.mesh.PolyMesh.surface`.

    Parameters
    ----------
    path : str or os.PathLike
        ``.obj``, ``.ply``, ``.off``, ``.usda``, ``.usdc`` or ``.usd``.
    prim : str, optional
        USD only: path of the ``UsdGeomMesh`` prim; default the first mesh
        on the stage.

    Returns
    -------
    PolyMesh

    Raises
    ------
    MeshError
        If the file is missing, unreadable, empty, of unknown format or
        malformed; the message names the file and, for OBJ and OFF, the line.

    Example
    -------
    >>> mesh = read_mesh("face.obj")  # doctest: +SKIP
    >>> mesh.n_points, mesh.n_faces   # doctest: +SKIP
    (26719, 26384)
    """
    path = Path(path)
    ext = _check_readable(path)
    if ext in USD_EXTENSIONS:
        from .usd import read_mesh_usd
        return read_mesh_usd(path, prim=prim)
    if prim is not None:
        raise MeshError(f"{path}: prim= applies to USD files only")
    if ext == ".obj":
        return _read_obj(path)
    if ext == ".off":
        return _read_off(path)
    return _read_ply(path)


def _load_pymeshlab(path: Path):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(str(path))
    except pymeshlab.PyMeshLabException as e:
        detail = " ".join(str(e).split())
        raise MeshError(f"{path}: cannot be read as a mesh ({detail})") from None
    # The caller must hold the MeshSet: the mesh dies with it.
    return ms


def _polygons(path: Path, m) -> tuple[np.ndarray, np.ndarray]:
    try:
        polys = m.polygonal_face_list()
    except MemoryError:
        # What pymeshlab raises (std::bad_alloc) when its triangles cannot be
        # merged back into polygons: degenerate or overlapping faces.
        raise MeshError(f"{path}: pymeshlab cannot rebuild the polygons "
                        "(a degenerate face, or faces overlapping on an edge?)") from None
    if not polys:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    counts = np.fromiter(map(len, polys), dtype=np.int64, count=len(polys))
    return counts, np.concatenate(polys).astype(np.int64)


def _read_ply(path: Path) -> PolyMesh:
    """Read PLY through pymeshlab, checked against the file's own counts.

    pymeshlab silently drops points with non-finite coordinates, faces
    naming missing points and degenerate faces, and misreads polygons of
    more than 255 corners; the header's point and face counts and the corner
    total (from the file size, or the ASCII face lines) catch all of these.
    """
    mesh = _read_ply_numpy(path)
    if mesh is not None:
        return mesh
    n_points, n_faces, n_corners = _ply_expected(path)
    ms = _load_pymeshlab(path)
    m = ms.current_mesh()
    if m.vertex_number() != n_points:
        raise MeshError(
            f"{path}: the header declares {n_points} points but pymeshlab read {m.vertex_number()} "
            "(a truncated file, or a non-finite coordinate?)"
        )
    # Check pymeshlab's triangles before asking for polygons: on a
    # degenerate face polygonal_face_list() allocates without bound for a
    # minute before failing.
    if n_corners is not None and m.face_number() != n_corners - 2 * n_faces:
        raise MeshError(
            f"{path}: the faces have {n_corners} corners, so {n_corners - 2 * n_faces} triangles, "
            f"but pymeshlab made {m.face_number()} (a degenerate face or one naming a missing "
            "point, or a polygon of more than 255 corners, which pymeshlab misreads?)"
        )
    counts, indices = _polygons(path, m)
    if len(counts) != n_faces:
        raise MeshError(
            f"{path}: the header declares {n_faces} faces but pymeshlab read {len(counts)} "
            "(a face naming a missing point, or a degenerate face?)"
        )
    if n_corners is not None and int(counts.sum()) != n_corners:
        raise MeshError(
            f"{path}: the faces have {n_corners} corners but pymeshlab read {int(counts.sum())}"
        )
    return PolyMesh(m.vertex_matrix(), counts, indices)


_PLY_SIZES = {b"char": 1, b"uchar": 1, b"int8": 1, b"uint8": 1, b"short": 2, b"ushort": 2,
              b"int16": 2, b"uint16": 2, b"int": 4, b"uint": 4, b"int32": 4, b"uint32": 4,
              b"float": 4, b"float32": 4, b"double": 8, b"float64": 8}


_PLY_TYPES = {b"char": "i1", b"uchar": "u1", b"int8": "i1", b"uint8": "u1", b"short": "i2", b"ushort": "u2",
              b"int16": "i2", b"uint16": "u2", b"int": "i4", b"uint": "u4", b"int32": "i4", b"uint32": "u4",
              b"float": "f4", b"float32": "f4", b"double": "f8", b"float64": "f8"}


def _ply_layout(path: Path):
    """The PLY header as (format, [(name, count, scalar props, list props)], header length), or None
    when a line is not understood (the pymeshlab path then reports it)."""
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply":
            return None
        fmt, elements = None, []
        for _ in range(10_000):
            line = f.readline()
            if not line:
                return None
            words = line.split()
            if not words or words[0] in (b"comment", b"obj_info"):
                continue
            if words[0] == b"format" and len(words) >= 2:
                fmt = words[1]
            elif words[0] == b"element" and len(words) == 3 and words[2].isdigit():
                elements.append((words[1], int(words[2]), [], []))
            elif words[0] == b"property" and elements:
                if words[1:2] == [b"list"] and len(words) == 5 and words[2] in _PLY_TYPES \
                        and words[3] in _PLY_TYPES:
                    elements[-1][3].append((words[4], _PLY_TYPES[words[2]], _PLY_TYPES[words[3]]))
                elif len(words) == 3 and words[1] in _PLY_TYPES:
                    elements[-1][2].append((words[2], _PLY_TYPES[words[1]]))
                else:
                    return None
            elif words[0] == b"end_header":
                return fmt, elements, f.tell()
            else:
                return None
    return None


def _read_ply_numpy(path: Path) -> PolyMesh | None:
    """Read the common PLY layout in numpy, keeping every face as written.

    The layout: a vertex element of scalar properties with x, y, z; a face
    element whose one property is the list of corners; other elements of
    scalars only. pymeshlab drops faces that repeat a corner (which facerig
    writes for such input) and misreads polygons of more than 255 corners,
    so this layout, which covers every PLY facerig writes, never goes
    through it. Other layouts return None.
    """
    layout = _ply_layout(path)
    if layout is None:
        return None
    fmt, elements, header_len = layout
    names = [e[0] for e in elements]
    if b"vertex" not in names or fmt not in (b"ascii", b"binary_little_endian", b"binary_big_endian"):
        return None
    vertex = elements[names.index(b"vertex")]
    face = elements[names.index(b"face")] if b"face" in names else None
    if {b"x", b"y", b"z"} - {p[0] for p in vertex[2]} or vertex[3]:
        return None
    if face is not None and (face[2] or len(face[3]) != 1):
        return None
    if any(e[3] for e in elements if e is not face):
        return None
    data = path.read_bytes()
    if fmt == b"ascii":
        points, counts, indices = _ply_ascii(path, data[header_len:], elements, vertex, face)
    else:
        points, counts, indices = _ply_binary(path, data, header_len, elements, vertex, face,
                                              "<" if fmt == b"binary_little_endian" else ">")
    try:
        return PolyMesh(points, counts, indices)
    except MeshError as e:
        raise MeshError(f"{path}: {e}") from None


def _ply_binary(path, data, offset, elements, vertex, face, endian):
    points = counts = indices = None
    for el in elements:
        name, n, scalars, lists = el
        if el is face:
            _, cdt, idt = lists[0]
            counts, indices, offset = _ply_binary_faces(path, data, offset, n, np.dtype(endian + cdt),
                                                        np.dtype(endian + idt))
            continue
        dt = np.dtype([(p.decode(errors="replace") + f"_{k}", endian + t) for k, (p, t) in enumerate(scalars)])
        if offset + n * dt.itemsize > len(data):
            raise MeshError(f"{path}: truncated: the header declares {n} {name.decode(errors='replace')} "
                            "records, the file ends before them")
        rec = np.frombuffer(data, dt, n, offset)
        offset += n * dt.itemsize
        if el is vertex:
            cols = [f"{p.decode()}_{k}" for k, (p, _) in enumerate(scalars) if p in (b"x", b"y", b"z")]
            order = {c.split("_")[0]: c for c in cols}
            points = np.stack([rec[order[a]].astype(np.float64) for a in "xyz"], axis=1)
    if offset != len(data):
        raise MeshError(f"{path}: the file size does not match its PLY header (truncated or extra bytes?)")
    if counts is None:
        counts, indices = np.zeros(0, np.int64), np.zeros(0, np.int64)
    return points, counts, indices


def _ply_binary_faces(path, data, offset, n_faces, cdt, idt):
    """Count-prefixed corner lists, decoded a run of equal counts at a time."""
    if n_faces * (cdt.itemsize + 3 * idt.itemsize) > len(data) - offset:
        # Checked before allocating: a header may declare any count.
        raise MeshError(f"{path}: truncated: the header declares {n_faces} faces, more than the file holds")
    counts = np.empty(n_faces, np.int64)
    parts = []
    f = 0
    while f < n_faces:
        if offset + cdt.itemsize > len(data):
            raise MeshError(f"{path}: truncated: the file ends at face {f} of {n_faces}")
        c = int(np.frombuffer(data, cdt, 1, offset)[0])
        if c < 3:
            raise MeshError(f"{path}: face {f} has {c} corners (at least 3 needed)")
        rec = cdt.itemsize + c * idt.itemsize
        most = min(n_faces - f, (len(data) - offset) // rec)
        if most < 1:
            raise MeshError(f"{path}: truncated: the file ends at face {f} of {n_faces}")
        run, probe = 0, 64
        while run < most:
            k = min(probe, most - run)
            block = np.frombuffer(data, np.uint8, k * rec, offset + run * rec).reshape(k, rec)
            other = np.flatnonzero(block[:, :cdt.itemsize].copy().view(cdt).ravel() != c)
            if len(other):
                run += int(other[0])
                break
            run, probe = run + k, probe * 2
        block = np.frombuffer(data, np.uint8, run * rec, offset).reshape(run, rec)
        parts.append(block[:, cdt.itemsize:].copy().view(idt).reshape(run, c).astype(np.int64).ravel())
        counts[f:f + run] = c
        f += run
        offset += run * rec
    indices = np.concatenate(parts) if parts else np.zeros(0, np.int64)
    return counts, indices, offset


def _ply_ascii(path, body, elements, vertex, face):
    lines = body.split(b"\n")
    start = 0
    points = counts = indices = None
    for el in elements:
        name, n, scalars, lists = el
        rows = lines[start:start + n]
        if len(rows) < n or (n and not rows[-1].strip()):
            raise MeshError(f"{path}: truncated: fewer {name.decode(errors='replace')} lines than the "
                            f"header's {n}")
        line0 = start
        start += n
        if el is vertex:
            vals = _numbers(b"\n".join(rows), np.float64)
            if vals is None or vals.size != n * len(scalars):
                raise MeshError(f"{path}: unreadable vertex lines (expected {len(scalars)} numbers on each "
                                f"of {n} lines)")
            vals = vals.reshape(n, len(scalars))
            names = [p for p, _ in scalars]
            points = vals[:, [names.index(a) for a in (b"x", b"y", b"z")]]
        elif el is face:
            blob = b"\n".join(rows)
            width = np.bincount(_token_lines(blob)[1], minlength=n)[:n] if n else np.zeros(0, np.int64)
            vals = _numbers(blob, np.float64)
            if vals is None or vals.size != width.sum():
                raise MeshError(f"{path}: unreadable face lines")
            first = np.cumsum(width) - width
            counts = vals[first]
            bad = (counts != width - 1) | (counts < 3)
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise MeshError(f"{path}, face {k} (line {line0 + k + 1} after the header): a face needs "
                                "a corner count of at least 3, then that many point indices")
            keep = np.ones(vals.size, bool)
            keep[first] = False
            raw = vals[keep]
            indices = raw.astype(np.int64)
            if (raw != indices).any():
                raise MeshError(f"{path}: a face index is not an integer")
            counts = counts.astype(np.int64)
    if counts is None:
        counts, indices = np.zeros(0, np.int64), np.zeros(0, np.int64)
    return points, counts, indices


def _ply_expected(path: Path) -> tuple[int, int, int | None]:
    """Points, faces and (where the layout allows) corners, from the PLY header."""
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply":
            raise MeshError(f"{path}, line 1: not a PLY file (no 'ply' magic)")
        fmt = None
        elements: list[list] = []  # [name, count, scalar bytes, list props [(count, index) sizes]]
        for lineno in range(2, 10_000):
            line = f.readline()
            if not line:
                break
            words = line.split()
            if words[:1] == [b"format"] and len(words) >= 2:
                fmt = words[1]
            elif words[:1] == [b"element"]:
                if len(words) != 3 or not words[2].isdigit():
                    raise MeshError(f"{path}, line {lineno}: malformed element line {line!r}")
                elements.append([words[1], int(words[2]), 0, []])
            elif words[:1] == [b"property"] and elements:
                is_list = words[1:2] == [b"list"]
                sizes = [_PLY_SIZES.get(w) for w in words[1 + is_list:-1]]
                if None in sizes or len(sizes) != 1 + is_list:
                    raise MeshError(f"{path}, line {lineno}: malformed property line {line!r}")
                if is_list:
                    elements[-1][3].append((sizes[0], sizes[1]))
                else:
                    elements[-1][2] += sizes[0]
            elif words[:1] == [b"end_header"]:
                break
        else:
            raise MeshError(f"{path}: the PLY header has no end_header")
        header_len = f.tell()
    if not line:
        raise MeshError(f"{path}: the PLY header has no end_header")
    by_name = {e[0]: e for e in elements}
    if b"vertex" not in by_name:
        raise MeshError(f"{path}: the PLY header has no vertex element")
    n_points = by_name[b"vertex"][1]
    face = by_name.get(b"face")
    n_faces = face[1] if face else 0
    corners = None
    # The corner total is cheap to know only when the face element is the one
    # element with a list, and that list is its only one.
    lists_elsewhere = any(e[3] for e in elements if e is not face)
    if face and len(face[3]) == 1 and not lists_elsewhere:
        if fmt in (b"binary_little_endian", b"binary_big_endian"):
            fixed = sum(e[1] * e[2] for e in elements) + n_faces * face[3][0][0]
            rest = path.stat().st_size - header_len - fixed
            isize = face[3][0][1]
            if rest < 0 or rest % isize:
                raise MeshError(f"{path}: the file size does not match its PLY header (truncated?)")
            corners = rest // isize
        elif fmt == b"ascii" and face[2] == 0:
            before = sum(e[1] for e in elements[:elements.index(face)])
            with open(path, "rb") as f:
                f.seek(header_len)
                rows = f.read().splitlines()[before:before + n_faces]
            if len(rows) < n_faces:
                raise MeshError(f"{path}: truncated: fewer face lines than the header's {n_faces}")
            try:
                corners = sum(int(r.split(None, 1)[0]) for r in rows)
            except (ValueError, IndexError):
                raise MeshError(f"{path}: unreadable face lines") from None
    return n_points, n_faces, corners


def _token_lines(text: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Start offset and 0-based line number of every whitespace-separated token."""
    b = np.frombuffer(text, dtype=np.uint8)
    space = (b == 32) | (b == 9) | (b == 13) | (b == 10) | (b == 12) | (b == 11)
    start = ~space
    start[1:] &= space[:-1]
    at = np.flatnonzero(start)
    return at, np.cumsum(b == 10)[at]


def _read_off(path: Path) -> PolyMesh:
    """Parse OFF in numpy: pymeshlab's OFF loader scrambles polygons of five or
    more corners (it triangulates them with face-local indices)."""
    text = path.read_bytes()
    if b"#" in text:
        # Comments keep their newline, so line numbers stay right.
        text = re.sub(rb"#[^\n]*", b"", text)
    at, tok_line = _token_lines(text)
    if not len(at):
        raise MeshError(f"{path}: no data; not an OFF file")
    magic_end = at[0] + len(text[at[0]:].split(None, 1)[0])
    if not text[at[0]:magic_end].endswith(b"OFF"):
        raise MeshError(f"{path}, line {tok_line[0] + 1}: not an OFF file (no 'OFF' magic)")
    vals = _numbers(text[magic_end:], np.float64)
    tok_line = tok_line[1:]
    if vals is None or vals.size != tok_line.size:
        _off_bad_token(path, text[magic_end:], tok_line)
    # Group the numbers by line: each line's first token and its width.
    lines, first, width = np.unique(tok_line, return_index=True, return_counts=True)
    if len(lines) < 1 or width[0] < 2 or not (vals[:2] == np.round(vals[:2])).all():
        raise MeshError(f"{path}: malformed OFF counts")
    n_points, n_faces = int(vals[0]), int(vals[1])
    vl, vf, vw = lines[1:1 + n_points], first[1:1 + n_points], width[1:1 + n_points]
    fl, ff, fw = (x[1 + n_points:1 + n_points + n_faces] for x in (lines, first, width))
    if len(vl) < n_points or len(fl) < n_faces:
        raise MeshError(f"{path}: truncated: the header declares {n_points} points and {n_faces} "
                        f"faces but there are {len(lines) - 1} data lines")
    if (vw < 3).any():
        k = int(np.flatnonzero(vw < 3)[0])
        raise MeshError(f"{path}, line {vl[k] + 1}: a point needs 3 coordinates")
    # Extra columns (colours) after a point's coordinates are ignored.
    points = vals[vf[:, None] + np.arange(3)]
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise MeshError(f"{path}, line {vl[int(np.flatnonzero(bad)[0])] + 1}: non-finite coordinate")
    counts = vals[ff]
    short = (counts != np.round(counts)) | (counts < 3) | (fw - 1 < counts)
    if short.any():
        k = int(np.flatnonzero(short)[0])
        raise MeshError(f"{path}, line {fl[k] + 1}: a face needs a corner count of at least 3, "
                        "then that many point indices")
    counts = counts.astype(np.int64)
    corner_face = np.repeat(np.arange(n_faces), counts)
    offsets = np.cumsum(counts) - counts
    # Tokens after a face's corners (a colour) are ignored.
    raw = vals[ff[corner_face] + 1 + np.arange(corner_face.size) - offsets[corner_face]]
    indices = raw.astype(np.int64)
    bad = (raw != indices) | (indices < 0) | (indices >= n_points)
    if bad.any():
        k = int(corner_face[np.flatnonzero(bad)[0]])
        raise MeshError(f"{path}, line {fl[k] + 1}: face refers to a point that does not exist "
                        f"(there are {n_points} points)")
    return PolyMesh(points, counts, indices)


def _off_bad_token(path: Path, text: bytes, tok_line: np.ndarray) -> None:
    # Error path only: find the first token numpy could not read.
    for k, tok in enumerate(text.split()):
        try:
            float(tok)
        except ValueError:
            raise MeshError(f"{path}, line {tok_line[k] + 1}: unreadable number {tok.decode(errors='replace')!r}") from None
    raise MeshError(f"{path}: unreadable numbers")


_SLASH_TAIL = re.compile(rb"/\S*")
# Lines may be indented (pymeshlab and other readers accept that).
_V_LINE = re.compile(rb"^[ \t]*v[ \t]+([^\n]*)", re.M)
_F_LINE = re.compile(rb"^[ \t]*f[ \t]+([^\n]*)", re.M)


def _line_of(data: bytes, pattern: re.Pattern, k: int) -> tuple[int, str]:
    """Line number and text of the k-th match; only needed for an error."""
    m = next(itertools.islice(pattern.finditer(data), k, None))
    return data.count(b"\n", 0, m.start()) + 1, m.group(0).decode(errors="replace").strip()


def _numbers(blob: bytes, dtype) -> np.ndarray | None:
    """All whitespace-separated numbers of ``blob`` in one C call, or None if one is unreadable."""
    with warnings.catch_warnings():
        # NumPy warns (and will raise) when it meets a token it cannot parse.
        warnings.simplefilter("error", DeprecationWarning)
        try:
            return np.fromstring(blob, dtype=dtype, sep=" ")
        except (ValueError, DeprecationWarning):
            return None


def _read_obj(path: Path) -> PolyMesh:
    """Scan an OBJ in numpy.

    pymeshlab silently drops points with non-finite coordinates and faces
    naming missing points; the scan finds them and names the line, and
    reads the file once.
    """
    data = path.read_bytes()
    if data.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte order mark: spaces keep the offsets
        data = b"   " + data[3:]
    vrows = _V_LINE.findall(data)
    if not vrows:
        raise MeshError(f"{path}: no vertex ('v') lines; not an OBJ mesh, or a garbled file")
    points = _obj_points(path, data, vrows)
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        line, text = _line_of(data, _V_LINE, int(np.flatnonzero(bad)[0]))
        raise MeshError(f"{path}, line {line}: non-finite coordinate in {text!r}")
    frows = _F_LINE.findall(data)
    counts, indices = _obj_faces(path, data, frows, len(points))
    surface = _obj_surface(path, data, frows, counts)
    return PolyMesh(points, counts, indices, surface=surface)


def _obj_points(path: Path, data: bytes, vrows: list[bytes]) -> np.ndarray:
    values = _numbers(b"\n".join(vrows), np.float64)
    if values is not None and values.size == 3 * len(vrows):
        return values.reshape(-1, 3)
    # Slow path: extra columns (w, vertex colours), or a bad line to find.
    rows = [r.split() for r in vrows]
    width = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    if (width < 3).any():
        line, text = _line_of(data, _V_LINE, int(np.flatnonzero(width < 3)[0]))
        raise MeshError(f"{path}, line {line}: a vertex needs 3 coordinates, got {text!r}")
    try:
        return np.array([r[:3] for r in rows]).astype(np.float64)
    except ValueError:
        for k, r in enumerate(rows):
            try:
                [float(x) for x in r[:3]]
            except ValueError:
                line, text = _line_of(data, _V_LINE, k)
                raise MeshError(f"{path}, line {line}: unreadable coordinates in {text!r}") from None
        raise


def _obj_faces(path: Path, data: bytes, frows: list[bytes], n_points: int) -> tuple[np.ndarray, np.ndarray]:
    if not frows:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    # Keep only the point index of each v/vt/vn corner.
    blob = _SLASH_TAIL.sub(b"", b"\n".join(frows))
    # Corners per face = tokens per line.
    counts = np.bincount(_token_lines(blob)[1], minlength=len(frows))
    if (counts < 3).any():
        line, text = _line_of(data, _F_LINE, int(np.flatnonzero(counts < 3)[0]))
        raise MeshError(f"{path}, line {line}: a face needs at least 3 corners, got {text!r}")
    idx = _numbers(blob, np.int64)
    if idx is None or idx.size != counts.sum():
        for k, r in enumerate(_SLASH_TAIL.sub(b"", r).split() for r in frows):
            try:
                [int(t) for t in r]
            except ValueError:
                line, text = _line_of(data, _F_LINE, k)
                raise MeshError(f"{path}, line {line}: unreadable face indices in {text!r}") from None
        raise MeshError(f"{path}: unreadable face indices")
    corner_face = np.repeat(np.arange(len(frows)), counts)
    return counts, _obj_indices(path, data, idx, corner_face, _V_LINE, n_points, "point")


# -- OBJ surface data: vt, vn, usemtl, g, o, mtllib -------------------------

# Indented lines count, as for v and f.
_VT_LINE = re.compile(rb"^[ \t]*vt[ \t]+([^\n]*)", re.M)
_VN_LINE = re.compile(rb"^[ \t]*vn[ \t]+([^\n]*)", re.M)
_STATEMENT = re.compile(rb"^[ \t]*(usemtl|g|o)(?:[ \t]+([^\n]*?))?[ \t\r]*$", re.M)
_MTLLIB = re.compile(rb"^[ \t]*mtllib[ \t]+([^\n]*?)[ \t\r]*$", re.M)
_OBJ_KIND = {b"usemtl": "material", b"g": "group", b"o": "object"}


def _obj_table(path: Path, data: bytes, pattern: re.Pattern, width: int, what: str,
               rows: list[bytes]) -> np.ndarray:
    """The ``vt`` (width 2) or ``vn`` (width 3) rows; a short ``vt`` gets v = 0."""
    if not rows:
        return np.zeros((0, width))
    values = _numbers(b"\n".join(rows), np.float64)
    if values is not None and values.size == width * len(rows):
        out = values.reshape(-1, width)
    else:
        out = np.zeros((len(rows), width))
        for k, r in enumerate(rows):
            try:
                vals = [float(x) for x in r.split()[:width]]
            except ValueError:
                vals = []
            if not vals or (width == 3 and len(vals) < 3):
                line, text = _line_of(data, pattern, k)
                raise MeshError(f"{path}, line {line}: unreadable {what} in {text!r}")
            out[k, :len(vals)] = vals
    bad = ~np.isfinite(out).all(axis=1)
    if bad.any():
        line, text = _line_of(data, pattern, int(np.flatnonzero(bad)[0]))
        raise MeshError(f"{path}, line {line}: non-finite {what} in {text!r}")
    return out


def _obj_corner_fields(frows: list[bytes], n_corners: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Per corner the raw ``vt`` and ``vn`` indices (0 where a corner has none), or None if no corner has any."""
    blob = b"\n".join(frows)
    slashes, doubles = blob.count(b"/"), blob.count(b"//")
    if slashes == 0:
        return None, None
    # The common files use one corner form throughout: parse those in one call.
    if doubles == 0 and slashes == n_corners:                       # v/vt
        a = _numbers(blob.replace(b"/", b" "), np.int64)
        if a is not None and a.size == 2 * n_corners:
            return a.reshape(-1, 2)[:, 1], None
    if doubles == 0 and slashes == 2 * n_corners:                   # v/vt/vn
        a = _numbers(blob.replace(b"/", b" "), np.int64)
        if a is not None and a.size == 3 * n_corners:
            a = a.reshape(-1, 3)
            return a[:, 1], a[:, 2]
    if doubles == n_corners and slashes == 2 * n_corners:           # v//vn
        a = _numbers(blob.replace(b"//", b" "), np.int64)
        if a is not None and a.size == 2 * n_corners:
            return None, a.reshape(-1, 2)[:, 1]
    # Mixed forms: corner by corner (0 marks a missing field).
    vt = np.zeros(n_corners, np.int64)
    vn = np.zeros(n_corners, np.int64)
    for k, tok in enumerate(blob.split()):
        parts = tok.split(b"/")
        try:
            if len(parts) > 1 and parts[1]:
                vt[k] = int(parts[1])
            if len(parts) > 2 and parts[2]:
                vn[k] = int(parts[2])
        except ValueError:
            vt[k] = vn[k] = 0
    return (vt if vt.any() else None), (vn if vn.any() else None)


_FRACTION = re.compile(rb"\.(\d+)")
_NOT_PLAIN = re.compile(rb"[^-+0-9. \t\r\n]")


def _decimals(rows: list[bytes]) -> int | None:
    """The one count of decimals every number in ``rows`` has (``0.177270``: 6), or None."""
    blob = b"\n".join(rows)
    if _NOT_PLAIN.search(blob):          # exponents, nan, inf: no fixed spelling
        return None
    fractions = _FRACTION.findall(blob)
    if len(fractions) != len(blob.split()):
        return None                      # some number has no decimal point
    counts = set(map(len, fractions))
    return counts.pop() if len(counts) == 1 and max(counts) <= 17 else None


def _obj_resolve(path: Path, data: bytes, raw: np.ndarray, table_pattern: re.Pattern, n_table: int,
                 counts: np.ndarray, what: str) -> np.ndarray | None:
    """0-based table indices from OBJ's 1-based (or negative, relative) ones; None if some corner lacks one."""
    corner_face = np.repeat(np.arange(len(counts)), counts)
    if (raw == 0).any():
        k = int(corner_face[np.flatnonzero(raw == 0)[0]])
        line, _ = _line_of(data, _F_LINE, k)
        warnings.warn(f"{path}, line {line}: some face corners have no {what} index; "
                      f"the mesh's {what}s are dropped", stacklevel=4)
        return None
    return _obj_indices(path, data, raw, corner_face, table_pattern, n_table, what)


def _obj_indices(path: Path, data: bytes, raw: np.ndarray, corner_face: np.ndarray,
                 table_pattern: re.Pattern, n_table: int, what: str) -> np.ndarray:
    """0-based indices into an OBJ table (``v``, ``vt``, ``vn``) from the face corners' 1-based ones.

    Negative indices count back from the last entry defined before the face, so
    they need the lines' order. 0 and out-of-range indices are errors naming the line.
    """
    if (raw < 0).any():
        tpos = np.array([m.start() for m in table_pattern.finditer(data)])
        fpos = np.array([m.start() for m in _F_LINE.finditer(data)])
        seen = np.searchsorted(tpos, fpos)[corner_face]
        idx = np.where(raw > 0, raw - 1, seen + raw)
    else:
        idx = raw - 1
    bad = (raw == 0) | (idx < 0) | (idx >= n_table)
    if bad.any():
        k = int(corner_face[np.flatnonzero(bad)[0]])
        line, text = _line_of(data, _F_LINE, k)
        raise MeshError(f"{path}, line {line}: face refers to a {what} that does not exist "
                        f"(the file has {n_table} {what}s): {text!r}")
    return idx


def _obj_face_sets(data: bytes, n_faces: int) -> dict:
    """``usemtl``, ``g`` and ``o`` as per-face labels (a bare statement: none)."""
    from .surface import FaceLabels
    found = {kind: [] for kind in _OBJ_KIND.values()}
    for m in _STATEMENT.finditer(data):
        # Runs of whitespace count as one, as the writer puts them back.
        name = " ".join((m.group(2) or b"").decode("utf-8", errors="replace").split())
        found[_OBJ_KIND[m.group(1)]].append((m.start(), name))
    if not any(found.values()):
        return {}
    fpos = np.array([m.start() for m in _F_LINE.finditer(data)], dtype=np.int64)
    sets = {}
    for kind, stmts in found.items():
        if not stmts:
            continue
        names: list[str] = []
        code = []
        for _, name in stmts:
            if not name:
                code.append(-1)
                continue
            if name not in names:
                names.append(name)
            code.append(names.index(name))
        pos = np.array([p for p, _ in stmts], dtype=np.int64)
        j = np.searchsorted(pos, fpos) - 1
        index = np.where(j >= 0, np.asarray(code, dtype=np.int64)[np.maximum(j, 0)], -1)
        if (index >= 0).any():
            used = np.unique(index[index >= 0])
            # Names no face uses (a usemtl right before another) are left out.
            remap = np.full(len(names), -1, dtype=np.int64)
            remap[used] = np.arange(len(used))
            sets[kind] = FaceLabels(tuple(names[k] for k in used), np.where(index >= 0, remap[index], -1))
    return sets


def _obj_surface(path: Path, data: bytes, frows: list[bytes], counts: np.ndarray):
    """UVs, normals, face sets and material libraries of an OBJ (see :mod:`facerig.surface`)."""
    from .surface import Surface
    n_corners = int(counts.sum())
    kw: dict = {}
    raw_vt, raw_vn = _obj_corner_fields(frows, n_corners) if frows else (None, None)
    for raw, pattern, width, what, table, idx in (
            (raw_vt, _VT_LINE, 2, "texture coordinate", "uvs", "uv_indices"),
            (raw_vn, _VN_LINE, 3, "normal", "normals", "normal_indices")):
        if raw is None:
            continue
        rows = pattern.findall(data)
        values = _obj_table(path, data, pattern, width, what, rows)
        resolved = _obj_resolve(path, data, raw, pattern, len(values), counts, what)
        if resolved is not None:
            kw[table], kw[idx] = values, resolved
            kw["uv_decimals" if table == "uvs" else "normal_decimals"] = _decimals(rows)
    libs = tuple(m.group(1).decode("utf-8", errors="replace") for m in _MTLLIB.finditer(data))
    return Surface(**kw, face_sets=_obj_face_sets(data, len(counts)), material_libraries=libs,
                   material_colors=_mtl_colors(path, libs))


_NEWMTL = re.compile(r"^[ \t]*newmtl[ \t]+(.*?)[ \t\r]*$", re.M)
_KD = re.compile(r"^[ \t]*Kd[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)", re.M)


def _mtl_colors(path: Path, libs: tuple[str, ...]) -> dict[str, tuple[float, float, float]]:
    """Each material's ``Kd`` from the OBJ's ``.mtl`` files, where they can be read.

    A material file that is not there (OBJs often travel without theirs)
    costs only its colours, quietly; one that is there but unreadable, with a
    warning. Never the mesh.
    """
    colors: dict[str, tuple[float, float, float]] = {}
    for lib in libs:
        mtl = path.parent / lib
        if not mtl.exists():
            continue
        try:
            text = mtl.read_text(encoding="utf-8", errors="replace")
        except OSError as e:
            warnings.warn(f"{path}: material library {lib!r} cannot be read ({e.strerror}); "
                          "materials keep their names, not their colours", stacklevel=4)
            continue
        starts = [(m.start(), " ".join(m.group(1).split())) for m in _NEWMTL.finditer(text)]
        for k, (pos, name) in enumerate(starts):
            end = starts[k + 1][0] if k + 1 < len(starts) else len(text)
            kd = _KD.search(text, pos, end)
            if kd is None:
                continue
            try:
                rgb = tuple(float(x) for x in kd.groups())
            except ValueError:
                continue
            if all(np.isfinite(rgb)):
                colors[name] = rgb
    return colors


def _obj_name(name: str) -> str:
    # One statement per line: a name cannot carry a line break.
    return " ".join(name.split())


def _shortest_rows(prefix: str, values: np.ndarray, decimals: int | None = None) -> bytes:
    """Rows in the input's own spelling where that is exact, else the shortest exact text.

    With ``decimals`` (every number of the input had that many), ``%.{d}f``
    gives back the input's text when it reads back to the same floats; else
    each number is its shortest round-trip text (0.480491, not %.17g's
    0.48049100000000001).
    """
    if decimals is not None:
        text = _format_rows(prefix, values, f"%.{decimals}f")
        back = _numbers(text.replace(prefix.encode("ascii"), b" "), np.float64)
        if back is not None and back.size == values.size and np.array_equal(back.reshape(values.shape), values):
            return text
    return "".join(prefix + " ".join(map(repr, row)) + "\n" for row in values.tolist()).encode("ascii")


def _write_obj(f, mesh: PolyMesh, normals: np.ndarray | None) -> None:
    """OBJ: points, faces and what the mesh's surface has (``mtllib``, ``vt``, ``vn``, ``o``/``g``/``usemtl`` runs)."""
    surf = mesh.surface
    f.write(b"# written by facerig\n")
    for lib in surf.material_libraries:
        f.write(f"mtllib {_obj_name(lib)}\n".encode("utf-8"))
    f.write(_format_rows("v ", mesh.points, _FLOAT))
    fields = [mesh.face_indices + 1]
    if surf.has_uvs:
        f.write(_shortest_rows("vt ", surf.uvs, surf.uv_decimals))
        fields.append(surf.uv_indices + 1)
    if normals is not None:
        f.write(_shortest_rows("vn ", normals, surf.normal_decimals if normals is surf.normals else None))
        fields.append(surf.normal_indices + 1)
    corner = {1: "%d", 2: "%d/%d" if surf.has_uvs else "%d//%d", 3: "%d/%d/%d"}[len(fields)]
    uniq, inv = np.unique(mesh.face_counts, return_inverse=True)
    lines = np.array(["f " + " ".join([corner] * c) + "\n" for c in uniq.tolist()], dtype=object)[inv]
    # Statements go before the first face of each run of equal labels, in
    # the order o, g, usemtl.
    before = np.full(mesh.n_faces, "", dtype=object)
    for kind, prefix in (("object", "o"), ("group", "g"), ("material", "usemtl")):
        lab = surf.face_sets.get(kind)
        if lab is None or not mesh.n_faces:
            continue
        idx = lab.index
        starts = np.flatnonzero(np.r_[idx[0] >= 0, idx[1:] != idx[:-1]])
        for s, i in zip(starts.tolist(), idx[starts].tolist()):
            text = prefix + " " + _obj_name(lab.names[i]) if i >= 0 else prefix
            before[s] += text.replace("%", "%%") + "\n"
    lines = before + lines
    values = np.stack(fields, axis=1).ravel()
    f.write(("".join(lines.tolist()) % tuple(values.tolist())).encode("utf-8"))


# -- writing --------------------------------------------------------------


def _format_rows(prefix: str, values: np.ndarray, fmt: str, suffix: str = "") -> bytes:
    # One C-level %-format over the whole array is an order of magnitude
    # faster than np.savetxt's per-row loop.
    n, k = values.shape
    line = prefix + " ".join([fmt] * k) + suffix + "\n"
    return ((line * n) % tuple(values.ravel().tolist())).encode("ascii")


def _format_faces(prefix: str, counts: np.ndarray, indices: np.ndarray, with_count: bool) -> bytes:
    uniq, inv = np.unique(counts, return_inverse=True)
    lines = np.array([prefix + ("%d " % c if with_count else "") + " ".join(["%d"] * c) + "\n"
                      for c in uniq.tolist()], dtype=object)
    return ("".join(lines[inv].tolist()) % tuple(indices.tolist())).encode("ascii")


# %.17g round-trips every float64 exactly.
_FLOAT = "%.17g"


def _write_off(f, mesh: PolyMesh, normals=None) -> None:
    points, counts, indices = mesh.points, mesh.face_counts, mesh.face_indices
    f.write(b"OFF\n%d %d 0\n" % (len(points), len(counts)))
    f.write(_format_rows("", points, _FLOAT))
    f.write(_format_faces("", counts, indices, with_count=True))


def _write_ply(f, mesh: PolyMesh, normals=None) -> None:
    points, counts, indices = mesh.points, mesh.face_counts, mesh.face_indices
    count_type, count_dtype = ("uchar", "<u1") if counts.max(initial=0) < 256 else ("int", "<i4")
    f.write(
        ("ply\nformat binary_little_endian 1.0\ncomment written by facerig\n"
         f"element vertex {len(points)}\n"
         "property double x\nproperty double y\nproperty double z\n"
         f"element face {len(counts)}\n"
         f"property list {count_type} int vertex_indices\nend_header\n").encode("ascii")
    )
    f.write(np.ascontiguousarray(points, dtype="<f8").tobytes())
    # Each face record is its count then its indices; scatter both into one
    # byte buffer instead of packing face by face.
    csize = np.dtype(count_dtype).itemsize
    record = csize + 4 * counts
    buf = np.empty(int(record.sum()), dtype=np.uint8)
    is_count = np.zeros(buf.size, dtype=bool)
    starts = np.concatenate([[0], np.cumsum(record)[:-1]])
    for b in range(csize):
        is_count[starts + b] = True
    buf[is_count] = counts.astype(count_dtype).view(np.uint8)
    buf[~is_count] = indices.astype("<i4").view(np.uint8)
    f.write(buf.tobytes())


_MESH_WRITERS = {".obj": _write_obj, ".ply": _write_ply, ".off": _write_off}


def write_mesh(path: str | os.PathLike, mesh: PolyMesh, points=None) -> None:
    """Write a polygon mesh to OBJ, PLY, OFF or USD, atomically.

    Polygons are kept, and so is the mesh's :class:`~facerig.surface.Surface`
    in OBJ (``mtllib``, ``vt``, ``vn``, ``o``/``g``/``usemtl``) and USD; PLY and
    OFF hold points and faces only (a warning names what they drop). Normals
    are written as read when ``points`` is None, otherwise recomputed for
    ``points`` (:meth:`~facerig.surface.Surface.posed_normals`). OBJ and OFF are text with float64 coordinates written
    exactly (``%.17g``); PLY is binary little-endian with double coordinates;
    USD is a single ``UsdGeomMesh`` (see :func:`facerig.usd.write_mesh_usd`,
    float32 points, ``upAxis`` Y, ``metersPerUnit`` 0.01).

    Parameters
    ----------
    path : str or os.PathLike
        Target file; the extension picks the format.
    mesh : PolyMesh
        Connectivity (and positions, unless ``points`` is given).
    points : (N, 3) array_like, optional
        Positions to write instead of ``mesh.points``.

    Raises
    ------
    MeshError
        If the extension is unknown or ``points`` has the wrong shape or a
        non-finite value. Nothing is written then.

    Example
    -------
    >>> write_mesh("posed.obj", mesh, points=posed)  # doctest: +SKIP
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext in USD_EXTENSIONS:
        from .usd import write_mesh_usd
        write_mesh_usd(path, mesh, points=points)
        return
    writer = _MESH_WRITERS.get(ext)
    if writer is None:
        raise MeshError(f"{path}: unknown mesh format {path.suffix!r}; supported: {_SUPPORTED}")
    if points is not None:
        try:
            mesh = mesh.with_points(points)
        except MeshError as e:
            raise MeshError(f"{path}: {e}") from None
    surf = mesh.surface
    normals = None
    if ext == ".obj" and surf.has_normals:
        # The input's normals fit its own pose only: another pose gets them recomputed.
        normals = surf.normals if points is None else surf.posed_normals(mesh, mesh.points)
    lost = _surface_beyond(surf) if ext != ".obj" else ""
    if lost:
        warnings.warn(f"{path}: {ext[1:].upper()} output keeps only points and faces; "
                      f"{lost} are dropped (write OBJ or USD to keep them)", stacklevel=2)
    with atomic_write(path, "wb") as f:
        writer(f, mesh, normals)


def _surface_beyond(surf) -> str:
    """What of a surface a points-and-faces format cannot hold, as words ('' for nothing)."""
    lost = [w for w, has in (("UVs", surf.has_uvs), ("normals", surf.has_normals),
                             ("face sets", bool(surf.face_sets))) if has]
    return ", ".join(lost)
