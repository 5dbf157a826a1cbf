"""Animation in: face-capture takes (ARKit / Live Link Face CSV) and keyed control curves.

Two readers, each giving per-frame values at an output frame rate:

- :func:`read_arkit_csv` reads the CSV Live Link Face records: a header
  ``Timecode,BlendShapeCount,`` then one column per blendshape
  (``JawOpen``, ``MouthSmileLeft``, …; values 0–1), one row per captured
  frame with a timecode ``HH:MM:SS:FF.mmm`` (``FF`` the frame within the
  second, ``.mmm`` a fraction of a frame). Which columns to use is the
  caller's choice (a ``rename`` function), so the reader knows nothing of a
  particular rig.
- :func:`read_keys` reads keyed control curves from JSON,
  ``{"fps": 24, "controls": {"jaw_open": [[frame, value], …], …}}``, each key
  optionally ``[frame, value, basis]`` with a basis of
  :data:`facerig.remap.BASES` (default ``"linear"``, or the document's
  ``"basis"``); between keys a curve is a :class:`facerig.remap.RemapSpline`.

:func:`bake` poses a rig frame by frame into arrays for
:func:`facerig.usd.write_animation`.
"""

from __future__ import annotations

import csv
import math
import os
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import FormatError, RigError
from .graph import is_real_number
from .remap import BASES, RemapSpline

__all__ = ["Take", "read_arkit_csv", "Keys", "read_keys", "bake", "write_frames", "ProgressBar"]

#: Capture rates a take's rate is snapped to when it is inferred from its timecodes.
STANDARD_RATES = (24.0, 25.0, 30.0, 48.0, 50.0, 60.0, 90.0, 100.0, 120.0)
#: Live Link Face's default capture rate: assumed for a take too short to show its rate.
DEFAULT_TAKE_RATE = 60.0
_TIMECODE = re.compile(r"^\s*(\d+):(\d{1,2}):(\d{1,2})[:;](\d+)(?:\.(\d+))?\s*$")
# ARKit weights are 0-1; a capture may round a hair past either end.
_WEIGHT_SLACK = 1e-6


# -- ARKit / Live Link Face takes ---------------------------------------------


@dataclass(frozen=True)
class Take:
    """A face-capture take: per captured frame, its time and the weights used.

    Attributes
    ----------
    times : (T,) float64
        Seconds from the first frame, strictly increasing.
    rate : float
        The capture frame rate (frames per second).
    weights : dict of str to (T,) float64
        Shape name (as ``rename`` gave it) → weight per frame, in [0, 1].
    ignored : tuple of str
        The columns no shape name came from, as the header spells them.
    """

    times: np.ndarray
    rate: float
    weights: dict
    ignored: tuple

    @property
    def duration(self) -> float:
        """Seconds from the first frame to the last."""
        return float(self.times[-1])

    def sample(self, fps: float | None = None) -> list[dict[str, float]]:
        """Weights at ``fps`` (default the capture rate), linearly interpolated in time.

        Frame ``k`` is at ``k / fps`` seconds after the first captured frame;
        the last frame is the last whole frame within the take.

        Parameters
        ----------
        fps : float, optional

        Returns
        -------
        list of dict of str to float
            One dict per output frame.

        Examples
        --------
        >>> t = Take(np.array([0.0, 1.0]), 1.0, {"jawOpen": np.array([0.0, 1.0])}, ())
        >>> [round(f["jawOpen"], 2) for f in t.sample(4)]
        [0.0, 0.25, 0.5, 0.75, 1.0]
        """
        fps = self.rate if fps is None else _positive(fps, "fps")
        n = int(math.floor(self.duration * fps + 1e-6)) + 1
        at = np.arange(n) / fps
        cols = {k: np.interp(at, self.times, v) for k, v in self.weights.items()}
        return [{k: float(c[i]) for k, c in cols.items()} for i in range(n)]


def _positive(x, what: str) -> float:
    if not is_real_number(x) or not math.isfinite(x) or x <= 0:
        raise FormatError(f"{what} must be a positive number, got {x!r}")
    return float(x)


def _parse_timecode(text: str) -> tuple[int, float] | None:
    """(whole seconds, frame within the second incl. its fraction), or None if malformed."""
    m = _TIMECODE.match(text)
    if m is None:
        return None
    h, mi, s, ff, frac = m.groups()
    if int(mi) > 59 or int(s) > 59:
        return None
    sub = int(frac) / 10 ** len(frac) if frac else 0.0
    return int(h) * 3600 + int(mi) * 60 + int(s), int(ff) + sub


def _infer_rate(seconds: np.ndarray, frames: np.ndarray) -> float:
    """The capture rate from the frame field: it counts up to rate − 1 before the seconds tick."""
    wraps = np.flatnonzero(np.diff(seconds) > 0)
    top = float(np.floor(frames.max())) + 1
    if len(wraps) == 0 and top <= DEFAULT_TAKE_RATE:
        return DEFAULT_TAKE_RATE
    return next((r for r in STANDARD_RATES if r >= top), top)


def read_arkit_csv(path: str | os.PathLike, rename: Callable[[str], str | None] | None = None,
                   rate: float | None = None) -> Take:
    """Read an ARKit / Live Link Face CSV take.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV: ``Timecode`` first, then optionally ``BlendShapeCount``, then
        one column per blendshape (and any others, e.g. head rotation).
    rename : callable, optional
        Column header → the shape name to keep it under, or None to ignore
        the column. Default: every column is kept under its own header.
        Two columns naming the same shape are an error.
    rate : float, optional
        The capture rate. Default: inferred from the timecodes' frame field
        (the highest frame number seen, snapped up to a standard rate; 60, Live
        Link Face's default, for a take shorter than a second).

    Returns
    -------
    Take

    Raises
    ------
    FormatError
        Naming the file, the line and the column: a missing or unreadable
        header, a row with the wrong number of fields, a malformed or
        non-advancing timecode, a ``BlendShapeCount`` that does not match,
        or a kept weight that is not a number in [0, 1].

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "take.csv"
    >>> _ = p.write_text("Timecode,BlendShapeCount,JawOpen\\n"
    ...                  "00:00:00:00.000,1,0.0\\n00:00:00:30.000,1,1.0\\n")
    >>> t = read_arkit_csv(p, rate=60)
    >>> t.duration, t.weights["JawOpen"].tolist()
    (0.5, [0.0, 1.0])
    """
    from .io import MAX_JSON_BYTES, check_regular_file
    path = Path(path)
    rename = rename or (lambda h: h)
    # A take is text like a rig file: the same guard against devices, FIFOs and huge files.
    check_regular_file(path, MAX_JSON_BYTES)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise FormatError(f"{path}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError:
        raise FormatError(f"{path}: not a text (UTF-8) CSV file") from None
    rows = list(csv.reader(text.splitlines()))
    # Line numbers are the file's (1-based); blank lines are skipped.
    numbered = [(i + 1, r) for i, r in enumerate(rows) if any(c.strip() for c in r)]
    if not numbered:
        raise FormatError(f"{path}: the file is empty")
    head_line, header = numbered[0]
    header = [h.strip() for h in header]
    # Some writers end every line with a comma: an empty last column is no column.
    trailing = 0
    while trailing < len(header) - 1 and header[-1 - trailing] == "":
        trailing += 1
    if trailing:
        header = header[:-trailing]
        numbered = [numbered[0]] + [(i, r[:-trailing] if len(r) == len(header) + trailing
                                     and not any(c.strip() for c in r[-trailing:]) else r)
                                    for i, r in numbered[1:]]
    if header[0].lower() != "timecode":
        raise FormatError(f"{path}, line {head_line}, column 1: expected the header 'Timecode', got {header[0]!r}")
    first = 2 if len(header) > 1 and header[1].lower() == "blendshapecount" else 1
    keep: dict[int, str] = {}
    ignored = []
    for col in range(first, len(header)):
        name = rename(header[col])
        if name is None:
            ignored.append(header[col])
            continue
        if name in keep.values():
            other = header[next(c for c, n in keep.items() if n == name)]
            raise FormatError(f"{path}, line {head_line}, column {col + 1}: {header[col]!r} names the same "
                              f"shape as {other!r}")
        keep[col] = name
    data = numbered[1:]
    if not data:
        raise FormatError(f"{path}: the take has a header but no frames")
    seconds = np.empty(len(data), dtype=np.int64)
    frames = np.empty(len(data))
    weights = np.empty((len(keep), len(data)))
    for k, (line, row) in enumerate(data):
        if len(row) != len(header):
            raise FormatError(f"{path}, line {line}: {len(row)} fields, but the header has {len(header)}")
        tc = _parse_timecode(row[0])
        if tc is None:
            raise FormatError(f"{path}, line {line}, column 1 (Timecode): {row[0]!r} is not a timecode "
                              "HH:MM:SS:FF[.mmm]")
        seconds[k], frames[k] = tc
        if first == 2:
            count = row[1].strip()
            if not count.isdigit() or int(count) != len(header) - 2:
                raise FormatError(f"{path}, line {line}, column 2 (BlendShapeCount): {row[1]!r}, but the "
                                  f"header has {len(header) - 2} columns after it")
        for j, (col, _) in enumerate(keep.items()):
            try:
                w = float(row[col])
            except ValueError:
                w = math.nan
            if not (-_WEIGHT_SLACK <= w <= 1 + _WEIGHT_SLACK):
                raise FormatError(f"{path}, line {line}, column {col + 1} ({header[col]}): {row[col]!r} "
                                  "is not a weight in [0, 1]")
            weights[j, k] = min(max(w, 0.0), 1.0)
    # A take recorded across midnight: the clock starts again at 0.
    seconds = seconds + 86400 * np.cumsum(np.r_[0, np.diff(seconds) < -43200])
    rate = _infer_rate(seconds, frames) if rate is None else _positive(rate, "take rate")
    if frames.max() >= rate:
        line = data[int(np.argmax(frames))][0]
        raise FormatError(f"{path}, line {line}, column 1 (Timecode): frame {frames.max():g} does not exist "
                          f"at {rate:g} frames per second")
    t = (seconds - seconds[0]) + (frames - frames[0]) / rate
    step = np.diff(t)
    if (step <= 0).any():
        k = int(np.flatnonzero(step <= 0)[0]) + 1
        raise FormatError(f"{path}, line {data[k][0]}, column 1 (Timecode): {data[k][1][0].strip()!r} does "
                          f"not come after the previous frame's {data[k - 1][1][0].strip()!r}")
    return Take(t, rate, {name: weights[j] for j, name in enumerate(keep.values())}, tuple(ignored))


# -- keyed control curves -----------------------------------------------------


@dataclass(frozen=True)
class Keys:
    """Keyed control curves: per control a :class:`~facerig.remap.RemapSpline` over frames.

    Attributes
    ----------
    fps : float
        The frame rate the key frames count in.
    curves : dict of str to RemapSpline
        Control → its curve (position = frame, value = control value).
    """

    fps: float
    curves: dict

    @property
    def first(self) -> float:
        """The earliest keyed frame."""
        return min(c.keys[0][0] for c in self.curves.values())

    @property
    def last(self) -> float:
        """The latest keyed frame."""
        return max(c.keys[-1][0] for c in self.curves.values())

    def sample(self, fps: float | None = None, ranges: Mapping[str, tuple[float, float]] | None = None
               ) -> list[dict[str, float]]:
        """Control values from the first keyed frame to the last, at ``fps`` (default the keys').

        Output frame ``k`` is ``k / fps`` seconds after the first key. Values
        are clipped to ``ranges`` (a cubic basis may overshoot its keys).

        Examples
        --------
        >>> k = Keys(24.0, {"jaw_open": RemapSpline([(0, 0, "linear"), (2, 1, "linear")])})
        >>> [f["jaw_open"] for f in k.sample()]
        [0.0, 0.5, 1.0]
        """
        fps = self.fps if fps is None else _positive(fps, "fps")
        span = (self.last - self.first) / self.fps
        n = int(math.floor(span * fps + 1e-6)) + 1
        at = self.first + np.arange(n) * (self.fps / fps)
        cols = {}
        for name, spline in self.curves.items():
            v = spline(at)
            if ranges and name in ranges:
                v = np.clip(v, *ranges[name])
            cols[name] = v
        return [{k: float(c[i]) for k, c in cols.items()} for i in range(n)]

    def check(self, controls: Mapping) -> None:
        """Refuse a curve for a control the rig lacks, or a key outside its range.

        Parameters
        ----------
        controls : mapping of str to facerig.rig.Control

        Raises
        ------
        RigError
        """
        for name, spline in self.curves.items():
            if name not in controls:
                raise RigError(f"keys: unknown control {name!r}; controls: {', '.join(controls)}")
            c = controls[name]
            for i, (frame, value, _) in enumerate(spline.keys):
                if not c.min <= value <= c.max:
                    raise RigError(f"keys: {name} key at frame {frame:g}: value {value:g} outside "
                                   f"[{c.min:g}, {c.max:g}]")


def read_keys(path: str | os.PathLike) -> Keys:
    """Read keyed control curves from JSON.

    Parameters
    ----------
    path : str or os.PathLike
        ``{"fps": 24, "basis": "linear", "controls": {"jaw_open": [[1, 0], [12, 1, "smooth"], …]}}``;
        ``basis`` (optional) is the default for keys that name none.

    Returns
    -------
    Keys

    Raises
    ------
    FormatError
        Naming the file and the field (``controls.jaw_open[2]``).

    Examples
    --------
    >>> import tempfile, pathlib, json
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "k.json"
    >>> _ = p.write_text(json.dumps({"fps": 24, "controls": {"jaw_open": [[1, 0], [13, 1]]}}))
    >>> k = read_keys(p)
    >>> k.first, k.last, float(k.curves["jaw_open"](7))
    (1.0, 13.0, 0.5)
    """
    from .io import read_json
    path = Path(path)
    doc = read_json(path)
    if not isinstance(doc, dict):
        raise FormatError(f"{path}: expected a JSON object with 'fps' and 'controls'")
    try:
        fps = _positive(doc.get("fps"), "fps")
    except FormatError as e:
        raise FormatError(f"{path}: field {e}") from None
    basis = doc.get("basis", "linear")
    if basis not in BASES:
        raise FormatError(f"{path}: field basis: unknown basis {basis!r}; valid: {', '.join(BASES)}")
    controls = doc.get("controls")
    if not isinstance(controls, dict) or not controls:
        raise FormatError(f"{path}: field 'controls' must be a non-empty object of control → keys")
    curves = {}
    for name, keys in controls.items():
        if not isinstance(keys, list) or not keys:
            raise FormatError(f"{path}: controls.{name} must be a non-empty list of [frame, value] keys")
        parsed = []
        for i, key in enumerate(keys):
            where = f"{path}: controls.{name}[{i}]"
            if not isinstance(key, list) or len(key) not in (2, 3):
                raise FormatError(f"{where}: a key is [frame, value] or [frame, value, basis], got {key!r}")
            for field, x in zip(("frame", "value"), key[:2]):
                if not is_real_number(x) or not math.isfinite(x):
                    raise FormatError(f"{where}: {field} must be a finite number, got {x!r}")
            b = key[2] if len(key) == 3 else basis
            if b not in BASES:
                raise FormatError(f"{where}: unknown basis {b!r}; valid: {', '.join(BASES)}")
            parsed.append((float(key[0]), float(key[1]), b))
        curves[name] = RemapSpline(parsed)
    return Keys(fps, curves)


# -- baking -------------------------------------------------------------------


def frames_from(rig, source: "Take | Keys", fps: float | None = None, start: int | None = None,
                to_controls: Callable | None = None) -> tuple[list[dict[str, float]], float, int, list[str]]:
    """A take's or keyed curves' control values per frame for a rig, as ``facerig animate`` poses them.

    Parameters
    ----------
    rig : facerig.Rig
        The rig (its controls' ranges clip the values).
    source : Take or Keys
        From :func:`read_arkit_csv` or :func:`read_keys`.
    fps : float, optional
        Output frame rate (default: the take's capture rate, or the keys' rate).
    start : int, optional
        Time code of the first frame (default 1 for a take; for keys, their
        first keyed frame at the output rate).
    to_controls : callable, optional
        For a take: ``to_controls(weights, ranges=...)`` → control values
        (the face rig's :func:`rigs.face.arkit.arkit_controls`).

    Returns
    -------
    frames : list of dict of str to float
    fps : float
    start : int
    lacking : list of str
        Controls the take drives that the rig lacks (left out of ``frames``).

    Raises
    ------
    FormatError
        Keys naming controls the rig lacks, or a take without ``to_controls``.

    Examples
    --------
    >>> from rigs import default_face, default_landmarks
    >>> from rigs.face import build
    >>> rig = build(default_face(1500), default_landmarks(default_face(1500)))
    >>> from facerig.remap import RemapSpline
    >>> keys = Keys(24.0, {"jaw_open": RemapSpline([(1, 0.0, "linear"), (3, 1.0, "linear")])})
    >>> frames, fps, start, _ = frames_from(rig, keys)
    >>> [f["jaw_open"] for f in frames], fps, start
    ([0.0, 0.5, 1.0], 24.0, 1)
    """
    ranges = {n: (c.min, c.max) for n, c in rig.controls.items()}
    if isinstance(source, Take):
        if to_controls is None:
            raise FormatError("a capture take needs to_controls: its shapes are not the rig's controls")
        fps = source.rate if fps is None else fps
        start = 1 if start is None else start
        frames = [to_controls(w, ranges=ranges) for w in source.sample(fps)]
        lacking = sorted({k for f in frames for k in f} - set(rig.controls))
        if lacking:
            frames = [{k: v for k, v in f.items() if k in rig.controls} for f in frames]
        return frames, fps, start, lacking
    fps = source.fps if fps is None else fps
    start = round(source.first * fps / source.fps) if start is None else start
    source.check(rig.controls)
    return source.sample(fps, ranges=ranges), fps, start, []


class ProgressBar:
    """A one-line progress bar on stderr, redrawn at most a few times a second.

    On a terminal it redraws in place; otherwise it prints a line every tenth.

    Parameters
    ----------
    total : int
        Number of steps.
    label : str
        What is counted.
    stream : file, optional
        Default ``sys.stderr``.

    Examples
    --------
    >>> import io
    >>> out = io.StringIO(); bar = ProgressBar(2, "frames", stream=out)
    >>> bar.update(1); bar.update(2); bar.close()
    >>> "2/2 frames" in out.getvalue()
    True
    """

    def __init__(self, total: int, label: str = "frames", stream=None, width: int = 30):
        self.total, self.label, self.width = max(int(total), 1), label, width
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = self._last = time.perf_counter()
        self._tenth = -1

    def update(self, done: int) -> None:
        """Show ``done`` steps finished."""
        now = time.perf_counter()
        tenth = 10 * done // self.total
        if self.tty and (now - self._last < 0.2 and done < self.total):
            return
        if not self.tty and tenth == self._tenth and done < self.total:
            return
        self._last, self._tenth = now, tenth
        filled = self.width * done // self.total
        rate = done / max(now - self.t0, 1e-9)
        line = (f"[{'#' * filled}{'.' * (self.width - filled)}] {done}/{self.total} {self.label} "
                f"{rate:.1f}/s")
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line."""
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def bake(rig, frames: Sequence[Mapping[str, float]], progress: Callable[[int], None] | None = None
         ) -> tuple[np.ndarray, list | None]:
    """Pose a rig at each frame's control values.

    Parameters
    ----------
    rig : facerig.Rig
        Any rig; a rig with ``curve_polylines()`` (the face rig) also gives
        its posed curvenet per frame.
    frames : sequence of mapping of str to float
        Control values per frame (others at their defaults).
    progress : callable, optional
        Called with the number of frames done after each one.

    Returns
    -------
    points : (T, N, 3) float32
        The posed points per frame.
    curves : list of list of (K, 3) arrays, or None
        The posed curvenet's polylines per frame, for rigs that have one.

    Examples
    --------
    >>> from rigs import default_face, default_landmarks
    >>> from rigs.face import build
    >>> rig = build(default_face(2000), default_landmarks(default_face(2000)))
    >>> pts, nets = bake(rig, [{}, {"jaw_open": 1.0}])
    >>> pts.shape[0], len(nets)
    (2, 2)
    """
    polylines = getattr(rig, "curve_polylines", None)
    out = None
    curves = [] if polylines is not None else None
    for k, values in enumerate(frames):
        p = rig.pose(**values)
        if out is None:
            # float32 is what USD stores: a long take at float64 would double the memory.
            out = np.empty((len(frames), *np.shape(p)), dtype=np.float32)
        out[k] = p
        if curves is not None:
            curves.append(polylines())
        if progress is not None:
            progress(k + 1)
    if out is None:
        raise RigError("no frames to pose")
    return out, curves


def write_frames(path: str | os.PathLike, rig, frames: Sequence[Mapping[str, float]], *, fps: float = 24.0,
                 start_frame: int = 1, progress: Callable[[int], None] | None = None,
                 meters_per_unit: float = 0.01, up_axis: str = "Y") -> None:
    """Pose a rig frame by frame straight into one USD file (flat memory for ``.usdc``).

    What :func:`bake` then :func:`facerig.usd.write_animation` would write,
    without holding the frames: each is posed, written and let go
    (:class:`facerig.usd.AnimationWriter`). The file appears only once every
    frame is written.

    Parameters
    ----------
    path : str or os.PathLike
        ``.usda``, ``.usdc`` or ``.usd``.
    rig : facerig.Rig
        A rig with a ``mesh`` (the face rig); its ``parametrization`` maps
        and posed curvenet (``curve_polylines()``) go along where it has them.
    frames : sequence of mapping of str to float
        Control values per frame.
    fps : float
        ``timeCodesPerSecond``.
    start_frame : int
        Time code of the first frame.
    progress : callable, optional
        Called with the number of frames done after each one.
    meters_per_unit, up_axis
        The stage's units and up axis (as :func:`facerig.usd.write_animation`).

    Examples
    --------
    >>> from rigs import default_face, default_landmarks
    >>> from rigs.face import build
    >>> import tempfile, pathlib
    >>> rig = build(default_face(2000), default_landmarks(default_face(2000)))
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "jaw.usdc"
    >>> write_frames(out, rig, [{}, {"jaw_open": 1.0}], fps=24)
    >>> out.stat().st_size > 0
    True
    """
    from .usd import AnimationWriter
    polylines = getattr(rig, "curve_polylines", None)
    maps = getattr(rig, "parametrization", None)
    with AnimationWriter(path, rig.mesh, primvars=None if maps is None else dict(maps), fps=fps,
                         start_frame=start_frame, meters_per_unit=meters_per_unit, up_axis=up_axis) as writer:
        for k, values in enumerate(frames):
            writer.add(rig.pose(**values), None if polylines is None else polylines())
            if progress is not None:
                progress(k + 1)
