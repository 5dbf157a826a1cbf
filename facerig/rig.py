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
from collections.abc import Mapping
from dataclasses import asdict, dataclass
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
        if name not in self._expressions:
            raise RigError(f"unknown expression {name!r}; expressions: {', '.join(self._expressions) or 'none'}")
        return self.pose(**self._expressions[name])

    def _apply(self, values: Mapping[str, float]) -> None:
        for name, value in values.items():
            for port in self._inputs.get(name, ()):
                try:
                    self._graph.set(port, value)
                except GraphError as e:
                    raise RigError(f"control {name!r} drives {port}: {e}") from e
            self._values[name] = value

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
        except (TypeError, AttributeError, RigError) as e:
            raise FormatError(f"invalid rig: {e}") from e
        except (KeyError, ValueError, IndexError, OverflowError) as e:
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
