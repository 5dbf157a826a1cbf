"""A small dependency graph, like Maya's DG.

Nodes declare typed input and output :class:`Port` s and a pure ``compute``.
A :class:`Graph` wires outputs to inputs, caches every node's outputs and
recomputes on demand (pull) only the nodes made dirty by a ``set``,
``connect`` or ``disconnect`` — that node and everything downstream of it.
A graph may be shared between threads: every public method holds the
graph's re-entrant :attr:`Graph.lock`, and callers that need several calls
to act as one (set controls, then pull) hold it around them.

Rules, chosen once:

- An input has at most one source. Connecting into an input that is already
  connected is refused (disconnect first), and a connection replaces any
  value set on that input. Setting a connected input is refused.
- Setting an input to the value it already holds does not dirty anything.
  "The same value" means the same object, or an equal ``float`` / ``int`` /
  ``bool`` / ``str`` (floats compared bit for bit, so ``-0.0`` differs from
  ``0.0``). Arrays set on inputs are copied and frozen, so setting an array
  always dirties (a caller's later in-place edit can never go unnoticed).
- Arrays returned by ``compute`` are frozen (read-only) before caching, so a
  caller cannot corrupt the cache; copy them to edit.
- A port whose default is ``None`` is required: pulling a node with such an
  input neither connected nor set raises :class:`GraphError`.
- Connections need equal port types, or either side ``"any"``; no coercion.

Saved graphs are JSON (``"format": "facerig.graph"``, ``"version": 1``) with
arrays in an ``.npz`` sidecar; nothing is pickled or evaluated. See
:meth:`Graph.to_json` for the layout.
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from .errors import FormatError, GraphError
from .io import NpzArrays, atomic_write, read_json
from .mesh import PolyMesh

FORMAT = "facerig.graph"
VERSION = 1


# --------------------------------------------------------------------------
# Port types


@dataclass(frozen=True)
class PortType:
    """A named value type for ports.

    Parameters
    ----------
    name : str
        The type's name, as used in :class:`Port`.
    check : callable
        ``check(value) -> bool``: whether a value may be set on a port of
        this type.
    expected : str
        What the type accepts, for error messages ("a float", ...).
    convert : callable, optional
        Normalises an accepted value before it is stored (e.g. ``float``).
    to_json, from_json : callable, optional
        Codec for values that are neither JSON-plain nor arrays (e.g.
        splines): ``to_json(value) -> JSON-plain``, ``from_json(data) ->
        value``. Without one, such values cannot be saved.
    """

    name: str
    check: Callable[[Any], bool]
    expected: str
    convert: Callable[[Any], Any] | None = None
    to_json: Callable[[Any], Any] | None = None
    from_json: Callable[[Any], Any] | None = None


_PORT_TYPES: dict[str, PortType] = {}


def register_port_type(port_type: PortType) -> PortType:
    """Make a port type known, so ``Port(port_type.name)`` can be declared.

    The module that owns a value class registers its type (``facerig.remap``
    registers ``"spline"``).

    Parameters
    ----------
    port_type : PortType
        The type; its name must not be registered yet.

    Returns
    -------
    PortType
        `port_type`, unchanged.

    Raises
    ------
    GraphError
        If a type of that name is already registered.

    Example
    -------
    >>> quat = PortType("quat", lambda v: _is_array(v, 1, (4,)), "a (4,) numpy array")
    >>> register_port_type(quat)  # doctest: +SKIP
    """
    if port_type.name in _PORT_TYPES:
        raise GraphError(f"port type {port_type.name!r} is already registered")
    _PORT_TYPES[port_type.name] = port_type
    return port_type


def is_real_number(v: Any) -> bool:
    """A Python or NumPy int or float, not a bool."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _is_array(v: Any, ndim: int | None = None, tail: tuple[int, ...] = ()) -> bool:
    # Numbers and bools only: a string or object array from a tampered
    # sidecar must be refused on load, not fail deep inside a compute.
    return (
        isinstance(v, np.ndarray)
        and v.dtype.kind in "biufc"
        and (ndim is None or v.ndim == ndim)
        and v.shape[v.ndim - len(tail):] == tail
    )


for _t in (
    PortType("any", lambda v: True, "anything"),
    PortType("float", is_real_number, "a real number", float),
    PortType("int", lambda v: isinstance(v, (int, np.integer)) and not isinstance(v, bool), "an integer", int),
    PortType("bool", lambda v: isinstance(v, (bool, np.bool_)), "a bool", bool),
    PortType("str", lambda v: isinstance(v, str), "a string"),
    PortType("array", _is_array, "a numeric numpy array"),
    PortType("points", lambda v: _is_array(v, 2, (3,)), "an (N, 3) numpy array"),
    PortType("matrix", lambda v: _is_array(v, 2, (4, 4)), "a (4, 4) numpy array"),
    PortType("transforms", lambda v: _is_array(v, 3, (4, 4)), "a (J, 4, 4) numpy array"),
    PortType("mesh", lambda v: isinstance(v, PolyMesh), "a PolyMesh"),
    # The curvenet module owns its class; until it is richer, accept any object.
    PortType("curvenet", lambda v: v is not None, "a curvenet"),
):
    register_port_type(_t)


@dataclass(frozen=True)
class Port:
    """A typed input or output of a node type.

    Parameters
    ----------
    type : str
        A registered port type: "float", "int", "bool", "str", "array",
        "points", "matrix", "transforms", "mesh", "curvenet", "spline"
        (from :mod:`facerig.remap`) or "any".
    default : optional
        Value of an input that is neither connected nor set. ``None`` makes
        the input required. Unused on outputs.

    Example
    -------
    >>> Port("float", 0.0)
    Port(type='float', default=0.0)
    """

    type: str
    default: Any = None

    def __post_init__(self):
        if self.type not in _PORT_TYPES:
            raise GraphError(f"unknown port type {self.type!r}; known: {', '.join(sorted(_PORT_TYPES))}")
        if self.default is not None and not _PORT_TYPES[self.type].check(self.default):
            raise GraphError(f"port default {self.default!r} is not {_PORT_TYPES[self.type].expected}")


# --------------------------------------------------------------------------
# Nodes and their registry


class Node:
    """Base class of node types.

    Subclasses declare ``inputs`` and ``outputs`` (name → :class:`Port`) as
    class attributes and implement ``compute(**inputs) -> dict`` returning
    every output. ``compute`` must be pure: its result depends only on its
    inputs and the node's static parameters.

    Parameters
    ----------
    **params
        Static parameters, part of the node's identity, kept in
        ``self.params``. The default :meth:`to_json` / :meth:`from_json`
        save them when they are JSON-plain or numpy arrays, and rebuild the
        node as ``cls(**params)``; nodes holding heavier objects override both.

    Example
    -------
    >>> class Add(Node):
    ...     inputs = {"a": Port("float", 0.0), "b": Port("float", 0.0)}
    ...     outputs = {"sum": Port("float")}
    ...     def compute(self, a, b):
    ...         return {"sum": a + b}
    >>> Add.type_name
    'Add'
    """

    type_name: ClassVar[str] = "Node"
    inputs: ClassVar[dict[str, Port]] = {}
    outputs: ClassVar[dict[str, Port]] = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "type_name" not in cls.__dict__:
            cls.type_name = cls.__name__
        for name in (*cls.inputs, *cls.outputs):
            if not name.isidentifier():
                raise GraphError(f"node type {cls.type_name}: port name {name!r} is not an identifier")
        both = set(cls.inputs) & set(cls.outputs)
        if both:
            raise GraphError(f"node type {cls.type_name}: ports {sorted(both)} are both input and output")

    def __init__(self, **params: Any):
        self.params = params

    def compute(self, **inputs: Any) -> dict[str, Any]:
        """Compute every output from the inputs (given as keyword arguments)."""
        raise NotImplementedError(f"node type {self.type_name} does not implement compute")

    def to_json(self, arrays: dict[str, np.ndarray]) -> dict:
        """Describe the node's parameters as JSON-plain data.

        Parameters
        ----------
        arrays : dict
            Where to put arrays (name → ndarray); this node's own namespace,
            saved in the ``.npz`` sidecar.

        Returns
        -------
        dict
            Data that :meth:`from_json` turns back into an equal node.
        """
        return {"params": {k: _encode(v, arrays, k, f"{self.type_name} parameter {k!r}")
                           for k, v in self.params.items()}}

    @classmethod
    def from_json(cls, data: dict, arrays: Mapping[str, np.ndarray], context: Any) -> Node:
        """Rebuild a node from :meth:`to_json`'s data.

        Parameters
        ----------
        data : dict
            What :meth:`to_json` returned.
        arrays : mapping
            The arrays :meth:`to_json` wrote, by the same names.
        context : any
            Shared objects heavy nodes resolve on load (e.g. ``{"mesh": m}``);
            whatever the caller of :meth:`Graph.load` passes.

        Returns
        -------
        Node
        """
        params = data.get("params", {})
        if not isinstance(params, dict):
            raise FormatError(f"node type {cls.type_name}: 'params' must be an object")
        return cls(**{k: _decode(v, arrays) for k, v in params.items()})


_NODE_TYPES: dict[str, type[Node]] = {}


@contextmanager
def loading(type_name: str):
    """Report what goes wrong rebuilding a node from saved data as a FormatError naming its type.

    Wrap a node's :meth:`Node.from_json` body in it: a missing field, a value
    of the wrong type or one its constructor refuses becomes ``node type
    T: malformed saved data (…)``; a FormatError passes through.

    Parameters
    ----------
    type_name : str

    Example
    -------
    >>> try:
    ...     with loading("Demo"):
    ...         {}["gain"]
    ... except FormatError as e:
    ...     print(e)
    node type Demo: malformed saved data ('gain')
    """
    try:
        yield
    except FormatError as e:
        if f"node type {type_name}" in str(e):
            raise
        raise FormatError(f"node type {type_name}: {e}") from e
    except (KeyError, TypeError, IndexError, ValueError, AttributeError, OverflowError) as e:
        raise FormatError(f"node type {type_name}: malformed saved data ({e})") from e


def context_mesh(context: Any, type_name: str) -> PolyMesh:
    """The mesh a node is loaded onto: ``context["mesh"]``, or ``context`` itself.

    Parameters
    ----------
    context : mapping or PolyMesh
        What :meth:`Graph.from_json` was given.
    type_name : str
        For the error.

    Returns
    -------
    PolyMesh

    Raises
    ------
    FormatError
        When there is no mesh.

    Example
    -------
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3], [0, 1, 2])
    >>> context_mesh({"mesh": m}, "Demo") is m
    True
    """
    mesh = context.get("mesh") if isinstance(context, Mapping) else context
    if not isinstance(mesh, PolyMesh):
        raise FormatError(f"node type {type_name} needs the mesh in the load context ({{'mesh': PolyMesh}})")
    return mesh


def register_node(cls: type[Node]) -> type[Node]:
    """Register a node type under its ``type_name``; usable as a decorator.

    Parameters
    ----------
    cls : type
        A :class:`Node` subclass.

    Returns
    -------
    type
        `cls`, unchanged.

    Raises
    ------
    GraphError
        If another class is registered under the same ``type_name``
        (re-registering the same module's class, e.g. on reload, is fine).

    Example
    -------
    >>> @register_node
    ... class Scale(Node):
    ...     inputs = {"x": Port("float", 0.0)}
    ...     outputs = {"y": Port("float")}
    ...     def compute(self, x):
    ...         return {"y": 2 * x}
    """
    if not (isinstance(cls, type) and issubclass(cls, Node)):
        raise GraphError(f"register_node expects a Node subclass, got {cls!r}")
    old = _NODE_TYPES.get(cls.type_name)
    if old is not None and (old.__module__, old.__qualname__) != (cls.__module__, cls.__qualname__):
        raise GraphError(
            f"node type {cls.type_name!r} is already registered by {old.__module__}.{old.__qualname__}"
        )
    _NODE_TYPES[cls.type_name] = cls
    return cls


def node_type(type_name: str) -> type[Node]:
    """The registered node class of a ``type_name``.

    Raises
    ------
    FormatError
        If no node type of that name is registered (e.g. in a file being
        loaded); the message lists the registered ones.
    """
    try:
        return _NODE_TYPES[type_name]
    except KeyError:
        raise FormatError(
            f"unknown node type {type_name!r}; registered: {', '.join(sorted(_NODE_TYPES)) or 'none'}"
        ) from None


# --------------------------------------------------------------------------
# The graph


def _locked(method):
    """Run a Graph method holding the graph's lock."""
    def run(self, *args, **kwargs):
        with self._lock:
            return method(self, *args, **kwargs)
    run.__name__, run.__qualname__, run.__doc__ = method.__name__, method.__qualname__, method.__doc__
    return run


class Graph:
    """Nodes, connections, set values and the output cache.

    Ports are addressed as ``"node.port"`` strings throughout.

    Example
    -------
    >>> g = Graph()                                   # doctest: +SKIP
    >>> g.add(Add(), "a"); g.add(Add(), "b")          # doctest: +SKIP
    >>> g.connect("a.sum", "b.a")                     # doctest: +SKIP
    >>> g.set("a.a", 1.0); g.set("b.b", 2.0)          # doctest: +SKIP
    >>> g.get("b.sum")                                # doctest: +SKIP
    3.0
    """

    def __init__(self):
        self._nodes: dict[str, Node] = {}
        self._values: dict[tuple[str, str], Any] = {}           # set inputs
        self._sources: dict[tuple[str, str], tuple[str, str]] = {}  # (dst, in) -> (src, out)
        self._cache: dict[str, dict[str, Any]] = {}             # clean nodes only
        self._stats: dict[str, dict[str, float]] = {}
        # Bumped by every invalidation: a compute that saw its inputs change
        # while it ran (a compute that edits the graph) must not be cached.
        self._epoch = 0
        self._lock = threading.RLock()

    @property
    def lock(self) -> threading.RLock:
        """The graph's re-entrant lock, held by every public method.

        Hold it around several calls that must see no other thread's edits
        in between, e.g. setting inputs and then pulling an output.

        Example
        -------
        >>> g = Graph()
        >>> with g.lock:
        ...     len(g.nodes)
        0
        """
        return self._lock

    # ---- building

    @property
    def nodes(self) -> Mapping[str, Node]:
        """Read-only name → node mapping, in insertion order."""
        return MappingProxyType(self._nodes)

    @property
    def connections(self) -> list[tuple[str, str]]:
        """Every connection as ``("src.out", "dst.in")``."""
        return [(f"{s}.{o}", f"{d}.{i}") for (d, i), (s, o) in self._sources.items()]

    @_locked
    def add(self, node: Node, name: str | None = None) -> str:
        """Add a node; return its name.

        Parameters
        ----------
        node : Node
            A node instance not yet in this graph.
        name : str, optional
            Its name (no ``"."``); by default the type name (after its last
            ``"."``) plus a number.

        Returns
        -------
        str
            The node's unique name.

        Raises
        ------
        GraphError
            If the name is taken or malformed, or the node is already added.
        """
        if not isinstance(node, Node):
            raise GraphError(f"can only add Node instances, got {type(node).__name__}")
        if any(n is node for n in self._nodes.values()):
            raise GraphError(f"this {node.type_name} node is already in the graph")
        if name is None:
            stem, i = node.type_name.rsplit(".", 1)[-1], 1
            while f"{stem}{i}" in self._nodes:
                i += 1
            name = f"{stem}{i}"
        if not isinstance(name, str) or not name or "." in name:
            raise GraphError(f"node name {name!r} must be a non-empty string without '.'")
        if name in self._nodes:
            raise GraphError(f"a node named {name!r} already exists")
        self._nodes[name] = node
        self._stats[name] = {"computes": 0, "seconds": 0.0}
        return name

    def port(self, path: str) -> tuple[str, Port]:
        """Whether "node.port" is an ``"input"`` or an ``"output"``, and its :class:`Port`.

        Raises
        ------
        GraphError
            For an unknown node or port (the message lists what exists).
        """
        _, _, port, kind = self._port(path)
        return kind, port

    def _port(self, path: str, kind: str | None = None) -> tuple[str, str, Port, str]:
        """Resolve "node.port" to (node, port, Port, "input"|"output")."""
        if not isinstance(path, str) or path.count(".") != 1:
            raise GraphError(f"port address {path!r} must be 'node.port'")
        name, port = path.split(".")
        node = self._nodes.get(name)
        if node is None:
            raise GraphError(f"unknown node {name!r} in {path!r}; nodes: {', '.join(self._nodes) or 'none'}")
        if port in node.inputs:
            found = ("input", node.inputs[port])
        elif port in node.outputs:
            found = ("output", node.outputs[port])
        else:
            raise GraphError(
                f"node {name!r} ({node.type_name}) has no port {port!r}; "
                f"inputs: {', '.join(node.inputs) or 'none'}; outputs: {', '.join(node.outputs) or 'none'}"
            )
        if kind is not None and found[0] != kind:
            raise GraphError(f"{path} is an {found[0]}, not an {kind}")
        return name, port, found[1], found[0]

    @_locked
    def connect(self, src: str, dst: str) -> None:
        """Connect output `src` ("node.out") to input `dst` ("node.in").

        Raises
        ------
        GraphError
            For an unknown node or port, an output/input mix-up, mismatched
            types, an input already connected, or a connection that would
            close a cycle (the message spells the cycle out).
        """
        s, so, sport, _ = self._port(src, "output")
        d, di, dport, _ = self._port(dst, "input")
        if sport.type != dport.type and "any" not in (sport.type, dport.type):
            raise GraphError(f"cannot connect {src} ({sport.type}) to {dst} ({dport.type}): types differ")
        if (d, di) in self._sources:
            old = "{}.{}".format(*self._sources[(d, di)])
            raise GraphError(f"{dst} is already connected from {old}; disconnect it first")
        path = self._path(d, s)
        if path is not None:
            steps = [src, dst] + [x for e in path for x in e] + [s]
            raise GraphError(f"connecting {src} -> {dst} would close a cycle: {' -> '.join(steps)}")
        self._values.pop((d, di), None)
        self._sources[(d, di)] = (s, so)
        self._invalidate(d)

    @_locked
    def disconnect(self, src: str, dst: str) -> None:
        """Remove the connection `src` → `dst`; `dst` falls back to its default.

        Raises
        ------
        GraphError
            If the ports are unknown or not connected to each other.
        """
        s, so, _, _ = self._port(src, "output")
        d, di, _, _ = self._port(dst, "input")
        if self._sources.get((d, di)) != (s, so):
            raise GraphError(f"{src} is not connected to {dst}")
        del self._sources[(d, di)]
        self._invalidate(d)

    def _path(self, start: str, goal: str) -> list[tuple[str, str]] | None:
        """Edges ("a.out", "b.in") of a downstream path start → goal, if any."""
        if start == goal:
            return []
        parent: dict[str, tuple[str, tuple[str, str]]] = {}
        frontier, seen = [start], {start}
        while frontier:
            nxt = []
            for n in frontier:
                for (d, di), (s, so) in self._sources.items():
                    if s == n and d not in seen:
                        seen.add(d)
                        parent[d] = (n, (f"{s}.{so}", f"{d}.{di}"))
                        nxt.append(d)
            if goal in seen:
                edges, n = [], goal
                while n != start:
                    n, e = parent[n]
                    edges.append(e)
                return edges[::-1]
            frontier = nxt
        return None

    def _invalidate(self, name: str) -> None:
        # Clear the whole downstream closure, cached or not: stopping at an
        # uncached node would leave stale entries below it whenever a result
        # was cached out of order (an edit made while a compute ran).
        self._epoch += 1
        downstream: dict[str, list[str]] = {}
        for (d, _), (s, _) in self._sources.items():
            downstream.setdefault(s, []).append(d)
        stack, seen = [name], {name}
        while stack:
            n = stack.pop()
            self._cache.pop(n, None)
            for d in downstream.get(n, ()):
                if d not in seen:
                    seen.add(d)
                    stack.append(d)

    # ---- values

    def set(self, path: str, value: Any) -> None:
        """Set an unconnected input's value; dirty its node and downstream.

        Setting the value the input already holds (see the module notes)
        dirties nothing.

        Raises
        ------
        GraphError
            If `path` is not an input, is connected, or `value` does not
            fit the port's type.
        """
        with self._lock:
            self._set(path, value)

    def _set(self, path: str, value: Any) -> None:
        name, port, p, _ = self._port(path, "input")
        if (name, port) in self._sources:
            raise GraphError("{} is driven by {}.{}; disconnect it to set a value".format(
                path, *self._sources[(name, port)]))
        ptype = _PORT_TYPES[p.type]
        if not ptype.check(value):
            raise GraphError(f"{path} ({p.type}) expects {ptype.expected}, got {type(value).__name__}")
        if isinstance(value, np.ndarray):
            value = _frozen(value.copy())
        elif ptype.convert is not None:
            try:
                value = ptype.convert(value)
            except OverflowError:  # float(10**400)
                raise GraphError(f"{path} ({p.type}): {value!r} is too large") from None
        key = (name, port)
        if key in self._values and _same(self._values[key], value):
            return
        self._values[key] = value
        self._invalidate(name)

    def get(self, path: str) -> Any:
        """An output's value (evaluated as needed) or an input's value.

        An input's value is its source's output if connected, else the value
        set on it, else its port default.
        """
        with self._lock:
            name, port, _, kind = self._port(path)
            if kind == "output":
                return self._pull(name)[port]
            return self._input_value(name, port)

    def evaluate(self, paths: Iterable[str]) -> dict[str, Any]:
        """Values of several ports, as ``{"node.port": value}``, all from one state of the graph."""
        with self._lock:
            return {p: self.get(p) for p in paths}

    def _input_value(self, name: str, port: str) -> Any:
        src = self._sources.get((name, port))
        if src is not None:
            return self._pull(src[0])[src[1]]
        if (name, port) in self._values:
            return self._values[(name, port)]
        default = self._nodes[name].inputs[port].default
        if default is None:
            raise GraphError(f"input {name}.{port} is required: connect it or set a value")
        return default

    def _pull(self, name: str) -> dict[str, Any]:
        cached = self._cache.get(name)
        if cached is not None:
            return cached
        node = self._nodes[name]
        epoch = self._epoch
        kwargs = {port: self._input_value(name, port) for port in node.inputs}
        start = time.perf_counter()
        try:
            result = node.compute(**kwargs)
        except Exception as e:
            e.add_note(f"while computing node {name!r} ({node.type_name})")
            raise
        seconds = time.perf_counter() - start
        if not isinstance(result, dict) or set(result) != set(node.outputs):
            got = sorted(result) if isinstance(result, dict) else type(result).__name__
            raise GraphError(
                f"node {name!r} ({node.type_name}) compute returned {got}, expected outputs {sorted(node.outputs)}"
            )
        for port, value in result.items():
            if isinstance(value, np.ndarray):
                _frozen(value)
            ptype = _PORT_TYPES[node.outputs[port].type]
            if not ptype.check(value):
                raise GraphError(
                    f"node {name!r} computed {name}.{port} as {type(value).__name__}, expected {ptype.expected}"
                )
        stats = self._stats[name]
        stats["computes"] += 1
        stats["seconds"] += seconds
        if self._epoch == epoch:
            self._cache[name] = result
        return result

    # ---- introspection

    @_locked
    def stats(self) -> dict[str, dict[str, float]]:
        """Per node: ``{"computes": int, "seconds": float}`` since the last reset.

        ``seconds`` is the node's own ``compute`` time, excluding its inputs'.
        """
        return {n: dict(s) for n, s in self._stats.items()}

    @_locked
    def reset_stats(self) -> None:
        """Zero every node's compute count and time."""
        for s in self._stats.values():
            s["computes"], s["seconds"] = 0, 0.0

    def to_dot(self) -> str:
        """The graph in Graphviz dot: one box per node, one labelled edge per connection."""
        q = json.dumps  # a JSON string is a valid dot quoted string ("\n" included)
        lines = ["digraph facerig {", "  node [shape=box];"]
        for n, node in self._nodes.items():
            label = f"{n}\n{node.type_name}"
            lines.append(f"  {q(n)} [label={q(label)}];")
        for (d, di), (s, so) in self._sources.items():
            lines.append(f"  {q(s)} -> {q(d)} [label={q(f'{so} -> {di}')}];")
        return "\n".join(lines + ["}"]) + "\n"

    # ---- saving

    @_locked
    def to_json(self, arrays: dict[str, np.ndarray]) -> dict:
        """The graph as JSON-plain data; arrays go into `arrays`.

        Layout: ``{"nodes": [{"name", "type", "data", "values"}],
        "connections": [["src.out", "dst.in"], ...]}``, where ``data`` is the
        node's :meth:`Node.to_json` (its arrays named ``"nodes/<name>/<key>"``)
        and ``values`` holds the inputs' set values (arrays named
        ``"values/<node>.<port>"``; an array appears in JSON as
        ``{"$array": name}``).
        """
        nodes = []
        for name, node in self._nodes.items():
            own: dict[str, np.ndarray] = {}
            data = node.to_json(own)
            arrays.update({f"nodes/{name}/{k}": v for k, v in own.items()})
            values = {}
            for (n, port), value in self._values.items():
                if n == name:
                    codec = _PORT_TYPES[node.inputs[port].type].to_json
                    where = f"value of {name}.{port}"
                    values[port] = (codec(value) if codec is not None
                                    else _encode(value, arrays, f"values/{name}.{port}", where))
            nodes.append({"name": name, "type": node.type_name, "data": data, "values": values})
        return {"nodes": nodes, "connections": [list(c) for c in self.connections]}

    @classmethod
    def from_json(cls, data: dict, arrays: Mapping[str, np.ndarray], context: Any = None) -> Graph:
        """Rebuild a graph from :meth:`to_json`'s data, validating it.

        Raises
        ------
        FormatError
            For a malformed layout, an unknown node type, a value or
            connection naming a missing node or port, or a value of the
            wrong type.
        """
        if not isinstance(data, dict) or not isinstance(data.get("nodes"), list) \
                or not isinstance(data.get("connections"), list):
            raise FormatError("graph data needs 'nodes' and 'connections' lists")
        graph = cls()
        for entry in data["nodes"]:
            if not isinstance(entry, dict) or not isinstance(entry.get("name"), str) \
                    or not isinstance(entry.get("type"), str):
                raise FormatError(f"graph node entry {entry!r} needs a 'name' and a 'type'")
            name, ntype = entry["name"], node_type(entry["type"])
            node_data, values = entry.get("data", {}), entry.get("values", {})
            if not isinstance(node_data, dict) or not isinstance(values, dict):
                raise FormatError(f"graph node {name!r}: 'data' and 'values' must be objects")
            prefix = f"nodes/{name}/"
            own = _Prefixed(arrays, prefix)
            try:
                graph.add(ntype.from_json(node_data, own, context), name)
            except (GraphError, TypeError) as e:  # TypeError: parameters the class does not take
                raise FormatError(f"graph node {name!r}: {e}") from e
            for port, raw in values.items():
                p = ntype.inputs.get(port)
                if p is None:
                    raise FormatError(f"graph value for unknown input {name}.{port} ({ntype.type_name})")
                codec = _PORT_TYPES[p.type].from_json
                try:
                    graph.set(f"{name}.{port}", codec(raw) if codec is not None else _decode(raw, arrays))
                except GraphError as e:
                    raise FormatError(f"graph value {name}.{port}: {e}") from e
        for conn in data["connections"]:
            if not (isinstance(conn, list) and len(conn) == 2 and all(isinstance(c, str) for c in conn)):
                raise FormatError(f"graph connection {conn!r} must be ['src.out', 'dst.in']")
            try:
                graph.connect(*conn)
            except GraphError as e:
                raise FormatError(f"graph connection {conn[0]} -> {conn[1]}: {e}") from e
        return graph

    def save(self, path: str | os.PathLike) -> None:
        """Write the graph to `path` (JSON) and ``path + ".npz"`` if it has arrays.

        Both files are written atomically. Cached outputs are not saved.
        """
        arrays: dict[str, np.ndarray] = {}
        body = self.to_json(arrays)
        write_document(path, {"format": FORMAT, "version": VERSION, **body}, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike, context: Any = None) -> Graph:
        """Read a graph written by :meth:`save`.

        Parameters
        ----------
        path : path-like
            The JSON file; its ``.npz`` sidecar is read if present.
        context : any, optional
            Passed to every node's :meth:`Node.from_json`.

        Raises
        ------
        FormatError
            If the file is not a facerig graph, is of a newer version, or is
            invalid (see :meth:`from_json`); the message names the file.
        """
        doc, arrays = read_document(path, FORMAT, VERSION)
        try:
            return cls.from_json(doc, arrays, context)
        except FormatError as e:
            if str(e).startswith(os.fspath(path)):  # already names the file (or its sidecar)
                raise
            raise FormatError(f"{os.fspath(path)}: {e}") from e


# --------------------------------------------------------------------------
# Values, arrays and files (shared with facerig.rig)


class _Prefixed(Mapping):
    """The arrays under ``prefix``, without it, looked up (and so read) on demand."""

    def __init__(self, arrays: Mapping[str, np.ndarray], prefix: str):
        self._arrays, self._prefix = arrays, prefix

    def __getitem__(self, key: str) -> np.ndarray:
        if not isinstance(key, str):
            raise KeyError(key)
        return self._arrays[self._prefix + key]

    def __iter__(self):
        n = len(self._prefix)
        return (k[n:] for k in self._arrays if k.startswith(self._prefix))

    def __len__(self) -> int:
        return sum(1 for _ in self)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _same(a: Any, b: Any) -> bool:
    if a is b:
        return True
    if type(a) is not type(b) or type(a) not in (float, int, bool, str):
        return False
    return a.hex() == b.hex() if type(a) is float else a == b


def _encode(value: Any, arrays: dict[str, np.ndarray], key: str, where: str) -> Any:
    """JSON-plain form of `value`, arrays moved into `arrays` under `key`."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        if not np.isfinite(value):
            raise FormatError(f"cannot save {where}: {value} is not finite")
        return value
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject:
            raise FormatError(f"cannot save {where}: object arrays are not supported")
        arrays[key] = value
        return {"$array": key}
    if isinstance(value, (list, tuple)):  # tuples come back as lists
        return [_encode(v, arrays, f"{key}[{i}]", where) for i, v in enumerate(value)]
    if isinstance(value, dict) and all(isinstance(k, str) for k in value) and "$array" not in value:
        return {k: _encode(v, arrays, f"{key}[{k}]", where) for k, v in value.items()}
    raise FormatError(f"cannot save {where}: {type(value).__name__} is not JSON-plain or an array")


def _decode(data: Any, arrays: Mapping[str, np.ndarray]) -> Any:
    if isinstance(data, list):
        return [_decode(v, arrays) for v in data]
    if isinstance(data, dict):
        if set(data) == {"$array"}:
            try:
                return arrays[data["$array"]]
            except KeyError:
                raise FormatError(f"array {data['$array']!r} is missing from the .npz sidecar") from None
        return {k: _decode(v, arrays) for k, v in data.items()}
    return data


def write_document(path: str | os.PathLike, doc: dict, arrays: Mapping[str, np.ndarray]) -> None:
    """Atomically write `doc` as JSON to `path` and `arrays` to ``path + ".npz"``.

    Both files are written in full to temporary files before either replaces
    its target (the sidecar first, so the JSON never names arrays that are
    not there): a write that fails midway (a full disk) leaves the previous
    pair as it was, rather than a new sidecar next to an old JSON. (Only a
    failure of the JSON's final rename, after the sidecar's, can still
    split the pair.) A stale sidecar is removed when there are no arrays.
    """
    path = os.fspath(path)
    try:
        text = json.dumps(doc, indent=1, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise FormatError(f"{path}: cannot write as JSON: {e}") from e
    sidecar = path + ".npz"
    with atomic_write(path, "w") as f:
        f.write(text)
        # Make the JSON durable before the sidecar replaces the old one, so
        # a full disk fails here, with both old files still in place.
        f.flush()
        os.fsync(f.fileno())
        if arrays:
            with atomic_write(sidecar) as z:
                np.savez(z, **arrays)
    if not arrays and os.path.exists(sidecar):
        os.remove(sidecar)


def read_document(path: str | os.PathLike, fmt: str, version: int) -> tuple[dict, dict[str, np.ndarray]]:
    """Read and check a JSON document written by :func:`write_document`.

    Returns
    -------
    doc : dict
        The JSON object, whose ``"format"`` is `fmt` and ``"version"`` at
        most `version`.
    arrays : mapping
        The sidecar's arrays (empty without a sidecar), each read and
        checked only when looked up (:class:`facerig.io.NpzArrays`).

    Raises
    ------
    FormatError
        Naming the file, for a file that is not regular or too large,
        unreadable JSON, another format, or a version newer than `version`.
    """
    path = os.fspath(path)
    doc = read_json(path)
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        got = doc.get("format") if isinstance(doc, dict) else None
        raise FormatError(f"{path}: not a {fmt} file (format {got!r})")
    v = doc.get("version")
    if not isinstance(v, int) or isinstance(v, bool) or v < 1:
        raise FormatError(f"{path}: invalid version {v!r}")
    if v > version:
        raise FormatError(f"{path}: {fmt} version {v} is newer than this facerig reads ({version})")
    sidecar = path + ".npz"
    # Arrays are read when a node asks for them, each checked first (see NpzArrays).
    arrays = NpzArrays(sidecar) if os.path.exists(sidecar) else {}
    return doc, arrays
