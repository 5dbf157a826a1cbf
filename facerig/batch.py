"""Batch export on Dask: many characters × many shots, on one machine or a cluster.

A jobs file names characters (a saved rig, or a mesh and its landmarks to
rig) and shots (a list of expressions, one frame each; an ARKit take; keyed
control curves). :func:`run_batch` writes ``OUT/<character>/<shot>.usdc`` for
every pair, time-sampled, with the maps and the posed curvenet, as
``facerig pose`` / ``facerig animate`` write them.

How the work is laid out on ``dask.distributed``:

- one task per character builds its rig (when the jobs file gives a mesh)
  and saves it under ``OUT/<character>/``; workers load rigs from that file
  (never a pickled rig), once per worker process;
- a shot's frames are split into chunks, one task each, posed on any worker;
- one task per output gathers its chunks in order and writes the USD
  atomically, then its record of inputs ``<shot>.usdc.inputs.json``.

Outputs land in a folder every worker can reach (one machine, or a shared
file system on a cluster). A rerun skips every output whose record matches
its inputs (SHA-256 of each input file, the shot's own spec and facerig's
version) and redoes the rest. A failing character or shot fails alone; a
worker that dies has its tasks rerun elsewhere by Dask.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import FacerigError, FormatError

_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}$")
_SHOT_KINDS = ("expressions", "arkit", "keys")


@dataclass(frozen=True)
class Character:
    """A character of a jobs file: a saved rig, or a mesh and landmarks to rig."""

    name: str
    rig: Path | None = None
    mesh: Path | None = None
    landmarks: Path | None = None

    def inputs(self) -> list[Path]:
        """The files its rig depends on."""
        if self.rig is not None:
            npz = self.rig.with_name(self.rig.name + ".npz")
            return [self.rig, npz] if npz.exists() else [self.rig]
        return [self.mesh, self.landmarks]


@dataclass(frozen=True)
class Shot:
    """A shot of a jobs file: ``kind`` is ``expressions``, ``arkit`` or ``keys``."""

    name: str
    kind: str
    expressions: tuple[str, ...] = ()
    path: Path | None = None
    fps: float | None = None

    def spec(self) -> dict:
        """What the output depends on besides files (recorded beside it)."""
        return {"kind": self.kind, "expressions": list(self.expressions), "fps": self.fps}


@dataclass
class Jobs:
    """A parsed jobs file."""

    characters: list[Character]
    shots: list[Shot]
    path: Path = field(default=Path("."))


def _field(obj, key: str, where: str, kind=str):
    if not isinstance(obj, dict):
        raise FormatError(f"{where}: must be an object")
    if key not in obj:
        raise FormatError(f"{where}: field '{key}' is missing")
    v = obj[key]
    if not isinstance(v, kind) or isinstance(v, bool):
        raise FormatError(f"{where}.{key}: must be a {kind.__name__}, not {type(v).__name__}")
    return v


def _name(obj, where: str) -> str:
    n = _field(obj, "name", where)
    if not _NAME.match(n):
        raise FormatError(f"{where}.name: {n!r} must be letters, digits, '_', '-' or '.' "
                          "(it names files), at most 128 characters")
    return n


def _file(base: Path, value, where: str) -> Path:
    if not isinstance(value, str) or not value:
        raise FormatError(f"{where}: must be a file path")
    p = (base / value).resolve()
    if not p.is_file():
        raise FormatError(f"{where}: {p} is not a file")
    return p


def read_jobs(path: str | os.PathLike) -> Jobs:
    """Read and check a jobs file (paths in it are relative to it).

    Parameters
    ----------
    path : str or os.PathLike
        ``{"characters": [{"name", "rig"} | {"name", "mesh", "landmarks"}, ...],
        "shots": [{"name", "expressions": [...]} | {"name", "arkit": CSV}
        | {"name", "keys": JSON}, ...]}``.

    Returns
    -------
    Jobs

    Raises
    ------
    FormatError
        Naming the file and the field (``characters[1].mesh``).

    Examples
    --------
    >>> import json, tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp()); (d / "a.rig.json").write_text("{}")
    2
    >>> _ = (d / "jobs.json").write_text(json.dumps({"characters": [{"name": "a", "rig": "a.rig.json"}],
    ...     "shots": [{"name": "lib", "expressions": ["smile", "ah"]}]}))
    >>> jobs = read_jobs(d / "jobs.json"); [c.name for c in jobs.characters], jobs.shots[0].expressions
    (['a'], ('smile', 'ah'))
    """
    from .io import read_json
    path = Path(path)
    data = read_json(path)
    base = path.resolve().parent
    where = str(path)
    chars_raw = _field(data, "characters", where, list)
    shots_raw = _field(data, "shots", where, list)
    if not chars_raw or not shots_raw:
        raise FormatError(f"{where}: needs at least one character and one shot")
    characters, shots = [], []
    for i, c in enumerate(chars_raw):
        w = f"{where}: characters[{i}]"
        name = _name(c, w)
        if "rig" in c:
            if "mesh" in c or "landmarks" in c:
                raise FormatError(f"{w}: give either 'rig' or 'mesh' and 'landmarks', not both")
            characters.append(Character(name, rig=_file(base, c["rig"], f"{w}.rig")))
        elif "mesh" in c:
            characters.append(Character(name, mesh=_file(base, c["mesh"], f"{w}.mesh"),
                                        landmarks=_file(base, c.get("landmarks"), f"{w}.landmarks")))
        else:
            raise FormatError(f"{w}: needs 'rig', or 'mesh' and 'landmarks'")
    for i, s in enumerate(shots_raw):
        w = f"{where}: shots[{i}]"
        name = _name(s, w)
        kinds = [k for k in _SHOT_KINDS if k in s]
        if len(kinds) != 1:
            raise FormatError(f"{w}: needs exactly one of {', '.join(_SHOT_KINDS)}")
        kind = kinds[0]
        if kind == "expressions":
            ex = s["expressions"]
            if not isinstance(ex, list) or not ex or not all(isinstance(e, str) for e in ex):
                raise FormatError(f"{w}.expressions: must be a non-empty list of names")
            shots.append(Shot(name, kind, expressions=tuple(ex)))
        else:
            fps = s.get("fps")
            if fps is not None and (not isinstance(fps, (int, float)) or isinstance(fps, bool)
                                    or not 0 < fps <= 1000):
                raise FormatError(f"{w}.fps: must be a number in (0, 1000]")
            shots.append(Shot(name, kind, path=_file(base, s[kind], f"{w}.{kind}"),
                              fps=None if fps is None else float(fps)))
    for what, items in (("characters", characters), ("shots", shots)):
        names = [x.name for x in items]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise FormatError(f"{where}: {what} named more than once: {', '.join(dup)}")
    return Jobs(characters, shots, path)


def file_hash(path: Path) -> str:
    """SHA-256 of a file's bytes, read in blocks.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "x"; _ = p.write_bytes(b"abc")
    >>> file_hash(p)[:16]
    'ba7816bf8f01cfea'
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _record(character: Character, shot: Shot | None, hashes: dict | None = None) -> dict:
    """What an output depends on; ``hashes`` (path → SHA-256) saves hashing a file twice."""
    from . import __version__
    hashes = {} if hashes is None else hashes
    files = list(character.inputs()) + ([shot.path] if shot is not None and shot.path else [])
    for p in files:
        if str(p) not in hashes:
            hashes[str(p)] = file_hash(p)
    rec = {"facerig": __version__, "files": {str(p): hashes[str(p)] for p in files}}
    if shot is not None:
        rec["shot"] = shot.spec()
    return rec


def _up_to_date(output: Path, record: dict) -> bool:
    rec = output.with_name(output.name + ".inputs.json")
    if not output.is_file() or not rec.is_file():
        return False
    try:
        return json.loads(rec.read_text()) == record
    except (OSError, ValueError):
        return False


def _write_record(output: Path, record: dict) -> None:
    from .io import atomic_write
    with atomic_write(output.with_name(output.name + ".inputs.json"), "w") as f:
        json.dump(record, f, indent=1, sort_keys=True)


# -- tasks (module-level functions: Dask ships them by reference) -------------

_RIGS: dict[tuple[str, str], object] = {}
_RIGS_LOCK = threading.Lock()


def _load_rig(path: str, digest: str):
    """The rig saved at ``path``, loaded once per worker process (keyed by its hash)."""
    from rigs.face import load
    key = (path, digest)
    with _RIGS_LOCK:
        if key not in _RIGS:
            _RIGS.clear()  # one rig at a time per worker bounds memory on long batches
            _RIGS[key] = load(path)
        return _RIGS[key]


def build_task(character: Character, out_dir: str) -> tuple[str, str]:
    """Build (or reuse) a character's rig file; returns its path and hash."""
    if character.rig is not None:
        return str(character.rig), file_hash(character.rig)
    from rigs.face import build

    from .io import read_mesh
    target = Path(out_dir) / character.name / f"{character.name}.rig.json"
    record = _record(character, None)
    if not _up_to_date(target, record):
        target.parent.mkdir(parents=True, exist_ok=True)
        rig = build(read_mesh(character.mesh), str(character.landmarks))
        rig.save(target)
        _write_record(target, record)
    return str(target), file_hash(target)


def shot_frames(rig, shot: Shot) -> tuple[list[dict[str, float]], float, int]:
    """A shot's frames as control values, its frame rate and first time code.

    An expressions shot is one frame per expression from time code 1, as
    ``facerig pose --expression …`` writes it; a take or keys shot is what
    ``facerig animate`` poses (:func:`facerig.animation.frames_from`).

    Parameters
    ----------
    rig : facerig.rig.Rig
        The rig (it names the expressions and controls).
    shot : Shot

    Returns
    -------
    frames : list of dict of str to float
    fps : float
    start : int

    Raises
    ------
    FacerigError
        An unknown expression, naming the shot.
    """
    if shot.kind == "expressions":
        frames = []
        for e in shot.expressions:
            try:
                frames.append(rig.expression_values(e))
            except FacerigError as err:
                raise FacerigError(f"shot {shot.name!r}: {err}") from None
        return frames, shot.fps or 24.0, 1
    from rigs.face.arkit import ARKIT, arkit_controls, canonical_name

    from . import animation
    if shot.kind == "arkit":
        take = animation.read_arkit_csv(
            shot.path, rename=lambda h: n if (n := canonical_name(h)) in ARKIT else None)
    else:
        take = animation.read_keys(shot.path)
    frames, fps, start, _ = animation.frames_from(rig, take, shot.fps, to_controls=arkit_controls)
    return frames, fps, start


def pose_chunk(rig_path: str, digest: str, frames: list[dict[str, float]]) -> tuple:
    """Pose some frames of a shot: (points (T, N, 3), curvenet polylines per frame)."""
    rig = _load_rig(rig_path, digest)
    points, curves = [], []
    for values in frames:
        points.append(np.array(rig.pose(**values)))
        curves.append(rig.curve_polylines())
    return np.stack(points), curves


def write_shot(rig_path: str, digest: str, fps: float, start: int, output: str, record: dict,
               *chunks) -> str:
    """Gather a shot's chunks in order and write its USD and record, atomically."""
    from .cli import usd_units
    from .usd import write_animation
    rig = _load_rig(rig_path, digest)
    points = np.concatenate([c[0] for c in chunks])
    curves = [c for chunk in chunks for c in chunk[1]]
    out = Path(output)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_animation(out, rig.mesh, points, primvars=dict(rig.parametrization), curves=curves, fps=fps,
                    start_frame=start, **usd_units(rig))
    _write_record(out, record)
    return output


def frames_task(rig_path: str, digest: str, shot: Shot) -> tuple[list[dict[str, float]], float, int]:
    """A shot's frames, frame rate and first time code, read once (on a worker, which loads the rig)."""
    return shot_frames(_load_rig(rig_path, digest), shot)


# -- the driver ----------------------------------------------------------------


@dataclass
class BatchReport:
    """What a batch run did: outputs written, skipped as up to date, and failures."""

    written: list[Path] = field(default_factory=list)
    skipped: list[Path] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    frames: int = 0
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failed


def _error(fut) -> str:
    e = fut.exception()
    return f"{type(e).__name__}: {e}" if not isinstance(e, FacerigError) else str(e)


def require_distributed() -> None:
    """Refuse, with the install line, when Dask's distributed scheduler is not installed."""
    import importlib.util
    if importlib.util.find_spec("distributed") is None:
        raise FacerigError('facerig batch needs Dask: pip install "facerig[batch]" '
                           '(or pip install "dask[distributed]")')


def run_batch(jobs: Jobs, out_dir: str | os.PathLike, client, chunk: int | None = None,
              progress: Callable[[str], None] | None = None) -> BatchReport:
    """Run every character × shot of ``jobs`` on a Dask client.

    Parameters
    ----------
    jobs : Jobs
        From :func:`read_jobs`.
    out_dir : str or os.PathLike
        Where ``<character>/<shot>.usdc`` go.
    client : distributed.Client
        A client of a local or remote cluster.
    chunk : int, optional
        Frames per task (default: a shot's frames over twice the workers' threads,
        at most 48).
    progress : callable, optional
        Called with a line of progress text.

    Returns
    -------
    BatchReport
    """
    from distributed import as_completed
    t0 = time.perf_counter()
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda _msg: None)
    report = BatchReport()
    threads = max(1, sum(client.nthreads().values()))
    builds = {c.name: client.submit(build_task, c, str(out), pure=False) for c in jobs.characters}
    pending = {}
    hashes: dict[str, str] = {}
    for c in jobs.characters:
        for s in jobs.shots:
            target = out / c.name / f"{s.name}.usdc"
            try:
                record = _record(c, s, hashes)
            except OSError as e:
                report.failed[f"{c.name}/{s.name}"] = f"{e.strerror}: {e.filename}"
                continue
            if _up_to_date(target, record):
                report.skipped.append(target)
                continue
            pending[(c.name, s.name)] = (c, s, target, record)
    built: dict[str, tuple[str, str]] = {}
    for c in jobs.characters:
        fut = builds[c.name]
        try:
            built[c.name] = fut.result()
        except Exception:  # the character fails alone; its shots are reported below
            msg = _error(fut)
            for (cn, sn) in list(pending):
                if cn == c.name:
                    report.failed[f"{cn}/{sn}"] = f"character {cn!r}: {msg}"
                    del pending[(cn, sn)]
            say(f"character {c.name} failed: {msg}")
    reads = {}
    for key, (c, s, target, record) in pending.items():
        rig_path, digest = built[c.name]
        reads[key] = client.submit(frames_task, rig_path, digest, s, pure=False)
    writes = {}
    for key, (c, s, target, record) in pending.items():
        rig_path, digest = built[c.name]
        try:
            frames, fps, start = reads[key].result()
        except Exception:
            report.failed[f"{key[0]}/{key[1]}"] = _error(reads[key])
            continue
        n = len(frames)
        size = chunk or max(1, min(48, math.ceil(n / (2 * threads))))
        chunks = [client.submit(pose_chunk, rig_path, digest, frames[a:a + size], pure=False)
                  for a in range(0, n, size)]
        writes[key] = client.submit(write_shot, rig_path, digest, fps, start, str(target), record, *chunks,
                                    pure=False)
        report.frames += n
    done = 0
    total = len(writes)
    by_key = {f.key: k for k, f in writes.items()}
    for fut in as_completed(list(writes.values())):
        key = by_key[fut.key]
        done += 1
        if fut.status == "finished":
            report.written.append(Path(fut.result()))
            say(f"[{done}/{total}] {key[0]}/{key[1]}")
        else:
            report.failed[f"{key[0]}/{key[1]}"] = _error(fut)
            say(f"[{done}/{total}] {key[0]}/{key[1]} failed: {report.failed[f'{key[0]}/{key[1]}']}")
    report.seconds = time.perf_counter() - t0
    return report


def local_client(workers: int | None = None, threads_per_worker: int = 1):
    """A client of a local cluster of worker processes (default: one per core).

    Returns
    -------
    (distributed.Client, distributed.LocalCluster)
    """
    from distributed import Client, LocalCluster
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                           threads_per_worker=threads_per_worker, processes=True,
                           dashboard_address=":0", silence_logs=40)
    return Client(cluster), cluster


def dashboard(client) -> str | None:
    """The cluster's dashboard address, when it serves one."""
    services = client.scheduler_info().get("services", {})
    return client.dashboard_link if "dashboard" in services else None


def print_report(report: BatchReport, stream=None) -> None:
    """One line per failure, then a summary (to stderr by default)."""
    stream = stream or sys.stderr
    for key, msg in sorted(report.failed.items()):
        print(f"failed: {key}: {msg}", file=stream)
    rate = report.frames / report.seconds if report.seconds else 0.0
    print(f"batch: {len(report.written)} written, {len(report.skipped)} up to date, "
          f"{len(report.failed)} failed; {report.frames} frames in {report.seconds:.1f} s "
          f"({rate:.1f} frames/s)", file=stream)
