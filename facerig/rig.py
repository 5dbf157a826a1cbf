"""The Rig: named controls driving a node graph whose output is the posed mesh.

A :class:`Rig` owns a :class:`~facerig.graph.Graph`. Each :class:`Control`
drives one or more graph inputs; the rig's output port produces the posed
``(N, 3)`` points. Posing sets controls and pulls the output, so only the part
of the graph that depends on the changed controls recomputes.

Saved rigs are one JSON file (``"format": "facerig.rig"``, ``"version": 1``)
with the graph embedded, plus one ``.npz`` sidecar for every array (the
graph's and the rig's rest points). Heavy nodes save their parameters and
rebuild derived state (e.g. a factorization) in their ``from_json``; a
subclass of :class:`Rig` extends :meth:`Rig.to_json` / :meth:`Rig.from_json`.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .errors import FormatError, GraphError, RigError
from .graph import Graph, is_real_number, read_document, write_document

FORMAT = "facerig.rig"
VERSION = 1


def _finite(x) -> bool:
    try:
        return math.isfinite(x)
    except OverflowError:  # an int too large for a float
        return False


@dataclass(frozen=True)
class Control:
    """A named rig control with a default and a range.

    Parameters
    ----------
    name : str
        The control's name.
    default : float
        Its value at rest; within [min, max].
    min, max : float
        The allowed range.
    clamp : bool
        Clamp out-of-range values instead of refusing them.
    doc : str
        What the control does.

    Raises
    ------
    RigError
        For a non-finite bound or default, min > max, or a default outside
        the range.

    Example
    -------
    >>> Control("jaw_open", max=1.0, doc="opens the jaw").default
    0.0
    """

    name: str
    default: float = 0.0
    min: float = 0.0
    max: float = 1.0
    clamp: bool = False
    doc: str = ""

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise RigError(f"control name must be a non-empty string, got {self.name!r}")
        for field in ("default", "min", "max"):
            x = getattr(self, field)
            if not is_real_number(x) or not _finite(x):
                raise RigError(f"control {self.name!r}: {field} must be a finite number, got {x!r}")
            object.__setattr__(self, field, float(x))  # frozen: normalise once here
        if self.min > self.max:
            raise RigError(f"control {self.name!r}: min {self.min} > max {self.max}")
        if not self.min <= self.default <= self.max:
            raise RigError(f"control {self.name!r}: default {self.default} outside [{self.min}, {self.max}]")

    def check(self, value: Any) -> float:
        """`value` as a float within range (clamped if :attr:`clamp`).

        Raises
        ------
        RigError
            For a non-number, NaN, or (without clamping) an out-of-range value.
        """
        if not is_real_number(value):
            raise RigError(f"control {self.name!r}: value must be a number, got {value!r}")
        try:
            value = float(value)
        except OverflowError:  # an int beyond float's range: out of range, or clamped
            value = math.inf if value > 0 else -math.inf
        if math.isnan(value):
            raise RigError(f"control {self.name!r}: value must be a number, got {value!r}")
        if self.min <= value <= self.max:
            return value
        if self.clamp:
            return min(max(value, self.min), self.max)
        raise RigError(f"control {self.name!r}: value {value} outside [{self.min}, {self.max}]")


@dataclass
class FitResult:
    """What :meth:`Rig.fit` found.

    Attributes
    ----------
    values : dict of str to float
        The fitted control values (every fitted control; others at defaults).
    residual : float
        RMS distance from the target over the fitted points, at ``values``,
        through the rig's full output.
    start_residual : float
        The same at the controls' defaults.
    error : float
        Mean distance from the target over the fitted points the target moves
        (more than 5 % of its largest move), over the target's mean
        displacement there (0 is a perfect fit; 1 is as far as rest).
    evaluations : int
        Poses evaluated.
    seconds : float
        Wall time of the fit.
    """

    values: dict[str, float]
    residual: float
    start_residual: float
    error: float
    evaluations: int
    seconds: float
    controls: list[str] = field(default_factory=list)


def moved_error(posed: np.ndarray, target: np.ndarray, rest: np.ndarray, mask: np.ndarray | None = None,
                threshold: float = 0.05) -> float:
    """Mean distance from a target over the points it moves, over its mean displacement there.

    A point counts as moved when the target moves it more than ``threshold``
    times its largest displacement (within ``mask``).

    Parameters
    ----------
    posed, target, rest : (N, 3) array_like
    mask : (N,) bool array, optional
        The points considered (all by default).
    threshold : float

    Returns
    -------
    float
        0 for a perfect match, 1 for the rest pose (its error is the
        displacement itself); NaN if the target moves nothing.

    Examples
    --------
    >>> rest = np.zeros((3, 3)); target = np.array([[1.0, 0, 0], [2.0, 0, 0], [0, 0, 0]])
    >>> moved_error(rest, target, rest), moved_error(target, target, rest)
    (1.0, 0.0)
    """
    posed, target, rest = (np.asarray(a, float) for a in (posed, target, rest))
    disp = np.linalg.norm(target - rest, axis=1)
    keep = np.ones(len(disp), bool) if mask is None else np.asarray(mask, bool)
    if not keep.any() or disp[keep].max() <= 0:
        return float("nan")
    moved = keep & (disp > threshold * disp[keep].max())
    return float(np.linalg.norm(posed - target, axis=1)[moved].mean() / disp[moved].mean())


def _bounded_levenberg_marquardt(residual, x: np.ndarray, r: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                                 tolerance: float, max_evaluations: int) -> np.ndarray:
    """Minimise ``|residual(x)|²`` over ``lo <= x <= hi`` from ``x`` (with ``r = residual(x)``).

    Each iteration takes a forward-difference Jacobian (backward at an upper
    bound; steps of a thousandth of each range: small against the shapes,
    large against the solves' round-off), then damped steps
    ``min |J dx + r|² + λ|diag(JᵀJ)^½ dx|²`` within the bounds, λ shrinking
    after a step that lowers the cost and growing after one that does not.
    """
    from scipy.optimize import lsq_linear

    n = len(x)
    h = 1e-3 * np.maximum(hi - lo, 1e-12)
    cost = float(r @ r)
    lam, evaluations = 1e-3, 0
    while evaluations + n + 1 <= max_evaluations:
        J = np.empty((len(r), n), order="F")
        for j in range(n):
            step = h[j] if x[j] + h[j] <= hi[j] else -h[j]
            xj = x.copy()
            xj[j] += step
            J[:, j] = (residual(xj) - r) / step
        evaluations += n
        # Most of a head is out of every control's reach (held, or gated to
        # rest): those rows are exactly 0 and only cost time in JᵀJ.
        live = np.flatnonzero(np.any(J != 0.0, axis=1))
        J = J[live]
        # einsum, not BLAS: a tall, thin product that multithreaded BLAS runs
        # up to a thousand times slower on a busy machine (measured: 2 ms → 2 s).
        JtJ = np.einsum("ki,kj->ij", J, J, optimize=False)
        Jtr = np.einsum("ki,k->i", J, r[live], optimize=False)
        scale = np.maximum(np.diag(JtJ), 1e-12 * max(np.diag(JtJ).max(), 1e-300))
        improved = False
        while evaluations < max_evaluations and lam < 1e8:
            # |J dx + r|² = dxᵀJᵀJ dx + 2 dxᵀJᵀr + |r|²: a small bounded problem in the factor of JᵀJ + λD.
            A = np.linalg.cholesky(JtJ + lam * np.diag(scale)).T
            dx = lsq_linear(A, -np.linalg.solve(A.T, Jtr), bounds=(lo - x, hi - x), method="bvls").x
            x_new = np.clip(x + dx, lo, hi)
            r_new = residual(x_new)
            evaluations += 1
            c_new = float(r_new @ r_new)
            if c_new < cost:
                improved = True
                done = cost - c_new <= tolerance * cost
                x, r, cost, lam = x_new, r_new, c_new, max(lam / 4.0, 1e-9)
                break
            lam *= 4.0
        if not improved or done:
            break
    return x


class Rig:
    """Controls, expressions and a graph producing posed points.

    Parameters
    ----------
    graph : Graph
        The node graph.
    controls : list of Control
        The controls, in display order; names unique.
    control_inputs : dict of str to list of str
        Control name → the graph inputs ("node.port") it drives. Controls
        left out drive nothing; an input is driven by one control at most.
    output : str
        The graph output ("node.port") producing the posed ``(N, 3)`` points.
    rest_points : (N, 3) array_like, optional
        The neutral points, kept for exporters.
    expressions : dict of str to dict of str to float, optional
        Named poses: expression → control values (others at defaults).
    metadata : dict, optional
        JSON-plain information saved with the rig.

    Raises
    ------
    RigError
        For duplicate or unknown control names, a bad graph address, an
        input driven twice, or an expression with an unknown control or an
        out-of-range value.

    Example
    -------
    >>> rig = Rig(graph, [Control("smile")], {"smile": ["blend.w"]}, "blend.points")  # doctest: +SKIP
    >>> rig.pose(smile=0.5).shape                                                     # doctest: +SKIP
    (26719, 3)
    """

    def __init__(self, graph: Graph, controls: list[Control], control_inputs: Mapping[str, list[str]],
                 output: str, rest_points: Any = None,
                 expressions: Mapping[str, Mapping[str, float]] | None = None,
                 metadata: Mapping[str, Any] | None = None):
        self._graph = graph
        self._controls: dict[str, Control] = {}
        for c in controls:
            if not isinstance(c, Control):
                raise RigError(f"controls must be Control instances, got {c!r}")
            if c.name in self._controls:
                raise RigError(f"duplicate control name {c.name!r}")
            self._controls[c.name] = c
        self._inputs: dict[str, tuple[str, ...]] = {}
        driven: dict[str, str] = {}
        for name, ports in control_inputs.items():
            self._control(name)
            if isinstance(ports, str) or not all(isinstance(p, str) for p in ports):
                raise RigError(f"control {name!r}: inputs must be a list of 'node.port' strings, got {ports!r}")
            for port in ports:
                if port in driven:
                    raise RigError(f"graph input {port!r} is driven by both {driven[port]!r} and {name!r}")
                driven[port] = name
            self._inputs[name] = tuple(ports)
        try:
            kind = graph.port(output)[0]
        except GraphError as e:
            raise RigError(f"rig output: {e}") from e
        if kind != "output":
            raise RigError(f"rig output {output!r} is a graph input, not an output")
        self._output = output
        if rest_points is not None:
            rest_points = np.array(rest_points, dtype=np.float64)
            if rest_points.ndim != 2 or rest_points.shape[1] != 3:
                raise RigError(f"rest_points must have shape (N, 3), got {rest_points.shape}")
            rest_points.flags.writeable = False
        self._rest_points = rest_points
        self._expressions: dict[str, dict[str, float]] = {}
        for ename, values in (expressions or {}).items():
            try:
                self._expressions[ename] = {k: self._control(k).check(v) for k, v in values.items()}
            except RigError as e:
                raise RigError(f"expression {ename!r}: {e}") from e
        self._metadata = dict(metadata or {})
        self._values: dict[str, float] = {}
        self.reset()

    # ---- access

    @property
    def graph(self) -> Graph:
        """The node graph."""
        return self._graph

    @property
    def controls(self) -> Mapping[str, Control]:
        """Control name → :class:`Control`, in order."""
        return dict(self._controls)

    @property
    def control_inputs(self) -> dict[str, list[str]]:
        """Control name → the graph inputs it drives."""
        return {k: list(v) for k, v in self._inputs.items()}

    @property
    def output(self) -> str:
        """The graph output producing the posed points."""
        return self._output

    @property
    def rest_points(self) -> np.ndarray | None:
        """The neutral points (read-only), if given."""
        return self._rest_points

    @property
    def expressions(self) -> dict[str, dict[str, float]]:
        """Expression name → control values."""
        return {k: dict(v) for k, v in self._expressions.items()}

    @property
    def metadata(self) -> dict[str, Any]:
        """The metadata given at construction."""
        return dict(self._metadata)

    def _control(self, name: str) -> Control:
        try:
            return self._controls[name]
        except (KeyError, TypeError):
            raise RigError(f"unknown control {name!r}; controls: {', '.join(self._controls) or 'none'}") from None

    # ---- posing

    def set(self, name: str, value: float) -> None:
        """Set one control (clamped or refused when out of range)."""
        checked = {name: self._control(name).check(value)}
        with self._graph.lock:
            self._apply(checked)

    def get(self, name: str) -> float:
        """A control's current value."""
        return self._values[self._control(name).name]

    def reset(self) -> None:
        """Put every control at its default."""
        with self._graph.lock:
            self._apply({n: c.default for n, c in self._controls.items()})

    def evaluate(self) -> np.ndarray:
        """The posed points at the current control values (read-only array)."""
        return self._graph.get(self._output)

    def pose(self, **values: float) -> np.ndarray:
        """The posed points with the named controls set and all others at defaults.

        Absolute, not incremental. Every value is checked before any is
        applied, so a bad one leaves the rig unchanged. Safe to call from
        several threads at once: setting the controls and pulling the output
        happen under the graph's lock, so each call gets its own pose.
        """
        checked = {n: c.default for n, c in self._controls.items()}
        checked.update({n: self._control(n).check(v) for n, v in values.items()})
        with self._graph.lock:
            self._apply(checked)
            return self.evaluate()

    def pose_expression(self, name: str) -> np.ndarray:
        """The posed points of a named expression (see :meth:`pose`)."""
        return self.pose(**self.expression_values(name))

    def expression_values(self, name: str) -> dict[str, float]:
        """The control values of a named expression.

        Raises
        ------
        RigError
            An unknown name, listing the expressions.
        """
        if name not in self._expressions:
            raise RigError(f"unknown expression {name!r}; expressions: {', '.join(self._expressions) or 'none'}")
        return dict(self._expressions[name])

    def _apply(self, values: Mapping[str, float]) -> None:
        for name, value in values.items():
            for port in self._inputs.get(name, ()):
                try:
                    self._graph.set(port, value)
                except GraphError as e:
                    raise RigError(f"control {name!r} drives {port}: {e}") from e
            self._values[name] = value

    # ---- fitting

    def _fit_output(self) -> str:
        """The graph output :meth:`fit` differentiates through (the rig's output here;
        a subclass may name an earlier, smoother and cheaper one)."""
        return self._output

    def fit(self, target_points: Any, controls: Iterable[str] | None = None, mask: Any = None, *,
            start: Mapping[str, float] | None = None, tolerance: float = 1e-4,
            max_evaluations: int = 300) -> FitResult:
        """The control values whose pose best reproduces a target, within the control ranges.

        Bounded nonlinear least squares over the points' positions:
        Levenberg–Marquardt steps, each a bounded linear least-squares
        problem in the controls (``scipy.optimize.lsq_linear`` on the damped
        normal equations, so a control at its bound stays there or leaves it
        in one step), with a finite-difference Jacobian: each column poses one
        control a step away, and the graph recomputes only what that control
        drives. Face rigs are nearly linear in their lip controls, so a few
        steps suffice. The
        derivative is taken through :meth:`_fit_output` (for the face rig, the
        gated Profile Mover, before the lip-contact and untangle clean-ups,
        which are not smooth); the reported residual is through the full
        output. On return the rig is posed at the fitted values.

        Parameters
        ----------
        target_points : (N, 3) array_like
            A target of the rig's connectivity (a sculpt, a scan in
            correspondence, a blendshape).
        controls : iterable of str, optional
            The controls to fit (default: every control that drives an input
            and has a range); the others stay at their defaults.
        mask : (N,) bool or int array, optional
            The points whose distance counts (default: all).
        start : mapping of str to float, optional
            Starting values (default: the controls' defaults).
        tolerance : float
            Relative decrease of the cost below which the search stops.
        max_evaluations : int
            Bound on the poses the search evaluates, the Jacobian's included
            (so about this over the number of controls + 1 iterations).

        Returns
        -------
        FitResult

        Raises
        ------
        RigError
            For a target of the wrong shape or with non-finite numbers, a bad
            mask, an unknown control, or nothing to fit.

        Examples
        --------
        >>> from rigs import default_face, default_landmarks
        >>> from rigs.face import build
        >>> rig = build(default_face(2000), default_landmarks(default_face(2000)), contact=False, untangle=False)
        >>> target = rig.pose(jaw_open=0.4, smile_l=0.7).copy()
        >>> r = rig.fit(target, controls=["jaw_open", "smile_l", "smile_r"])
        >>> [round(r.values[k], 2) for k in ("jaw_open", "smile_l", "smile_r")]
        [0.4, 0.7, 0.0]
        """
        t0 = time.perf_counter()
        shape = np.shape(self.pose())
        try:
            target = np.array(target_points, dtype=np.float64)
        except (TypeError, ValueError):
            raise RigError("fit: target points must be an (N, 3) array of numbers") from None
        if target.shape != shape:
            raise RigError(f"fit: target points have shape {target.shape}, the rig's pose has {shape}")
        if not np.isfinite(target).all():
            bad = int(np.flatnonzero(~np.isfinite(target).all(axis=1))[0])
            raise RigError(f"fit: target point {bad} is not finite")
        idx = self._fit_points(mask, shape[0])
        if controls is None:
            names = [n for n, c in self._controls.items() if self._inputs.get(n) and c.max > c.min]
        else:
            if isinstance(controls, str):
                controls = [controls]
            names = [self._control(n).name for n in controls]
            flat = [n for n in names if self._controls[n].max <= self._controls[n].min]
            if flat:
                raise RigError(f"fit: control {flat[0]!r} has an empty range")
        if not names:
            raise RigError("fit: no control to fit")
        lo = np.array([self._controls[n].min for n in names])
        hi = np.array([self._controls[n].max for n in names])
        x0 = np.array([self._controls[n].default for n in names])
        for n, v in (start or {}).items():
            if n in names:
                x0[names.index(n)] = self._control(n).check(v)
        defaults = {n: c.default for n, c in self._controls.items()}
        port = self._fit_output()
        goal = target[idx]
        calls = [0]

        def set_values(x):
            values = dict(defaults)
            values.update(zip(names, (float(v) for v in np.clip(x, lo, hi))))
            self._apply(values)

        def residual(x):
            calls[0] += 1
            set_values(x)
            return (np.asarray(self._graph.get(port))[idx] - goal).ravel()

        x, r = x0, residual(x0)
        start_res = self._rms(np.asarray(self.pose(**{n: float(v) for n, v in zip(names, x0)}))[idx] - goal)
        x = _bounded_levenberg_marquardt(residual, x, r, lo, hi, tolerance, max_evaluations)
        values = {n: float(v) for n, v in zip(names, np.clip(x, lo, hi))}
        posed = np.asarray(self.pose(**values))
        if self._rest_points is not None and self._rest_points.shape == shape:
            rest = self._rest_points
        else:
            rest = np.asarray(self.pose())
            self.pose(**values)
        keep = np.zeros(shape[0], bool)
        keep[idx] = True
        return FitResult(values, self._rms(posed[idx] - goal), start_res,
                         moved_error(posed, target, rest, keep), calls[0] + 2,
                         time.perf_counter() - t0, names)

    @staticmethod
    def _rms(d: np.ndarray) -> float:
        return float(np.sqrt((np.asarray(d) ** 2).sum(axis=-1).mean())) if len(d) else 0.0

    @staticmethod
    def _fit_points(mask: Any, n: int) -> np.ndarray:
        """Indices of the points a fit counts, from a boolean or index mask."""
        if mask is None:
            return np.arange(n)
        m = np.asarray(mask)
        if m.dtype == bool:
            if m.shape != (n,):
                raise RigError(f"fit: a boolean mask needs shape ({n},), got {m.shape}")
            idx = np.flatnonzero(m)
        elif np.issubdtype(m.dtype, np.integer) and m.ndim == 1:
            if len(m) and (m.min() < 0 or m.max() >= n):
                bad = int(m[(m < 0) | (m >= n)][0])
                raise RigError(f"fit: mask index {bad} is outside 0..{n - 1}")
            idx = np.unique(m)
        else:
            raise RigError(f"fit: mask must be (N,) bool or a 1-D array of point indices, got dtype {m.dtype}")
        if not len(idx):
            raise RigError("fit: the mask selects no point")
        return idx

    # ---- saving

    def to_json(self, arrays: dict[str, np.ndarray]) -> dict:
        """The rig as JSON-plain data (graph embedded); arrays go into `arrays`.

        Subclasses add their fields to the returned dict and read them back
        in :meth:`from_json`.
        """
        data: dict[str, Any] = {
            "controls": [asdict(c) for c in self._controls.values()],
            "control_inputs": self.control_inputs,
            "output": self._output,
            "expressions": self.expressions,
            "metadata": self._metadata,
            "rest_points": None,
            "graph": self._graph.to_json(arrays),
        }
        if self._rest_points is not None:
            arrays["rest_points"] = self._rest_points
            data["rest_points"] = {"$array": "rest_points"}
        return data

    @classmethod
    def from_json(cls, data: Mapping, arrays: Mapping[str, np.ndarray], context: Any = None) -> Rig:
        """Rebuild a rig from :meth:`to_json`'s data.

        Raises
        ------
        FormatError
            For missing or malformed fields.
        """
        if not isinstance(data, Mapping):
            raise FormatError("rig data must be an object")
        missing = [k for k in ("controls", "control_inputs", "output", "graph") if k not in data]
        if missing:
            raise FormatError(f"rig data lacks {', '.join(missing)}")
        for field, kind, what, optional in (
                ("controls", list, "a list of objects", False), ("control_inputs", dict, "an object", False),
                ("output", str, "a string", False), ("graph", dict, "an object", False),
                ("expressions", dict, "an object", True), ("metadata", dict, "an object", True)):
            value = data.get(field)
            if not (isinstance(value, kind) or (optional and value is None)):
                raise FormatError(f"rig field '{field}' must be {what}, got {type(value).__name__}")
        for i, c in enumerate(data["controls"]):
            if not isinstance(c, dict):
                raise FormatError(f"rig field 'controls[{i}]' must be an object, got {type(c).__name__}")
        for name, values in (data.get("expressions") or {}).items():
            if not isinstance(values, dict):
                raise FormatError(f"rig field 'expressions.{name}' must be an object, got {type(values).__name__}")
        rest = data.get("rest_points")
        if rest is not None:
            if rest != {"$array": "rest_points"} or "rest_points" not in arrays:
                raise FormatError("rig rest_points must be stored in the .npz sidecar as 'rest_points'")
            rest = arrays["rest_points"]
        try:
            controls = [Control(**c) for c in data["controls"]]
            return cls(Graph.from_json(data["graph"], arrays, context), controls, data["control_inputs"],
                       data["output"], rest, data.get("expressions"), data.get("metadata"))
        except (TypeError, AttributeError, RigError, KeyError, ValueError, IndexError, OverflowError) as e:
            raise FormatError(f"invalid rig: {e}") from e

    def save(self, path: str | os.PathLike) -> None:
        """Write the rig to `path` (JSON) plus ``path + ".npz"``, atomically.

        Control values are not saved: a loaded rig starts at its defaults.
        """
        arrays: dict[str, np.ndarray] = {}
        body = self.to_json(arrays)
        write_document(path, {"format": FORMAT, "version": VERSION, **body}, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike, context: Any = None) -> Rig:
        """Read a rig written by :meth:`save`.

        Parameters
        ----------
        path : path-like
            The JSON file; its ``.npz`` sidecar is read if present.
        context : any, optional
            Passed to the graph's nodes on load (e.g. ``{"mesh": mesh}``).

        Raises
        ------
        FormatError
            Naming the file, if it is not a valid rig of a supported version.
        """
        doc, arrays = read_document(path, FORMAT, VERSION)
        try:
            return cls.from_json(doc, arrays, context)
        except FormatError as e:
            if str(e).startswith(os.fspath(path)):  # already names the file (or its sidecar)
                raise
            raise FormatError(f"{os.fspath(path)}: {e}") from e
        except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError) as e:
            # A check a subclass's from_json lacks: still one line naming the file.
            raise FormatError(f"{os.fspath(path)}: malformed rig data ({type(e).__name__}: {e})") from e
