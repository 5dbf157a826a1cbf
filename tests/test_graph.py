"""Tests of facerig.graph: wiring, caching, dirty propagation, saving."""

import json
import os

import numpy as np
import pytest

from facerig.errors import FormatError, GraphError
from facerig.graph import Graph, Node, Port, node_type, register_node


@register_node
class GAdd(Node):
    type_name = "test_graph.Add"
    inputs = {"a": Port("float", 0.0), "b": Port("float", 0.0)}
    outputs = {"sum": Port("float")}

    def compute(self, a, b):
        return {"sum": a + b}


@register_node
class GScale(Node):
    """Scales by a static parameter, so params round trip through JSON."""

    type_name = "test_graph.Scale"
    inputs = {"x": Port("float", 0.0)}
    outputs = {"y": Port("float")}

    def __init__(self, factor=2.0):
        super().__init__(factor=factor)

    def compute(self, x):
        return {"y": self.params["factor"] * x}


@register_node
class GOffsetPoints(Node):
    """Points + a parameter array * weight; exercises arrays in params and values."""

    type_name = "test_graph.OffsetPoints"
    inputs = {"points": Port("points"), "w": Port("float", 0.0)}
    outputs = {"out": Port("points")}

    def __init__(self, offset):
        super().__init__(offset=offset)

    def compute(self, points, w):
        return {"out": points + w * self.params["offset"]}


@register_node
class GBad(Node):
    type_name = "test_graph.Bad"
    outputs = {"y": Port("float")}

    def compute(self):
        return {"z": 1.0}


def diamond():
    """a -> (left, right) -> join; counts recomputes per node."""
    g = Graph()
    for n in ("a", "left", "right", "join"):
        g.add(GAdd(), n)
    g.connect("a.sum", "left.a")
    g.connect("a.sum", "right.a")
    g.connect("left.sum", "join.a")
    g.connect("right.sum", "join.b")
    return g


def computed(g):
    return {n for n, s in g.stats().items() if s["computes"]}


def test_add_names_are_unique():
    g = Graph()
    assert g.add(GAdd()) == "Add1"
    assert g.add(GAdd()) == "Add2"
    g.add(GAdd(), "x")
    with pytest.raises(GraphError, match="'x' already exists"):
        g.add(GAdd(), "x")
    with pytest.raises(GraphError, match="without '.'"):
        g.add(GAdd(), "a.b")


def test_values_defaults_and_get():
    g = diamond()
    g.set("a.a", 1.0)
    g.set("left.b", 10)          # ints are accepted as floats
    assert g.get("join.sum") == 1.0 + 11.0
    assert g.get("left.b") == 10.0 and isinstance(g.get("left.b"), float)
    assert g.get("right.b") == 0.0          # port default
    assert g.get("join.a") == 11.0          # a connected input reads its source
    assert g.evaluate(["left.sum", "right.sum"]) == {"left.sum": 11.0, "right.sum": 1.0}


def test_cached_reevaluation_computes_nothing():
    g = diamond()
    g.get("join.sum")
    assert computed(g) == {"a", "left", "right", "join"}
    g.reset_stats()
    g.get("join.sum")
    assert computed(g) == set()
    assert all(s == {"computes": 0, "seconds": 0.0} for s in g.stats().values())


def test_set_recomputes_exactly_downstream():
    g = diamond()
    g.get("join.sum")
    g.reset_stats()
    g.set("left.b", 5.0)
    assert g.get("join.sum") == 5.0
    assert computed(g) == {"left", "join"}      # not a, not the sibling right
    assert g.stats()["left"]["seconds"] > 0.0


def test_pull_computes_only_what_is_requested():
    g = diamond()
    g.get("left.sum")
    assert computed(g) == {"a", "left"}


def test_equal_value_does_not_dirty():
    g = diamond()
    g.set("a.a", 1.0)
    g.get("join.sum")
    g.reset_stats()
    g.set("a.a", 1)                 # same float after conversion
    g.get("join.sum")
    assert computed(g) == set()
    g.set("a.a", 2.0)
    g.get("join.sum")
    assert computed(g) == {"a", "left", "right", "join"}


def test_connect_and_disconnect_dirty_downstream():
    g = diamond()
    g.add(GAdd(), "extra")
    g.set("extra.a", 100.0)
    g.get("join.sum")
    g.reset_stats()
    g.disconnect("right.sum", "join.b")
    assert g.get("join.sum") == 0.0
    assert computed(g) == {"join"}
    g.connect("extra.sum", "join.b")
    assert g.get("join.sum") == 100.0
    assert computed(g) == {"join", "extra"}
    with pytest.raises(GraphError, match="right.sum is not connected to join.b"):
        g.disconnect("right.sum", "join.b")


def test_second_connection_is_refused():
    g = diamond()
    with pytest.raises(GraphError, match="join.a is already connected from left.sum"):
        g.connect("right.sum", "join.a")


def test_connection_replaces_set_value_and_set_on_connected_is_refused():
    g = Graph()
    g.add(GAdd(), "a"), g.add(GAdd(), "b")
    g.set("b.a", 7.0)
    g.connect("a.sum", "b.a")
    with pytest.raises(GraphError, match="b.a is driven by a.sum"):
        g.set("b.a", 1.0)
    g.disconnect("a.sum", "b.a")
    assert g.get("b.a") == 0.0


def test_cycle_is_refused_naming_it():
    g = Graph()
    for n in ("a", "b", "c"):
        g.add(GAdd(), n)
    g.connect("a.sum", "b.a")
    g.connect("b.sum", "c.a")
    with pytest.raises(GraphError, match=r"cycle: c\.sum -> a\.a -> a\.sum -> b\.a -> b\.sum -> c\.a -> c"):
        g.connect("c.sum", "a.a")
    with pytest.raises(GraphError, match="cycle: a.sum -> a.b -> a"):
        g.connect("a.sum", "a.b")
    assert g.connections == [("a.sum", "b.a"), ("b.sum", "c.a")]


def test_wiring_errors_name_node_and_port():
    g = diamond()
    g.add(GOffsetPoints(np.zeros(3)), "pts")
    with pytest.raises(GraphError, match=r"a.sum \(float\) to pts.points \(points\)"):
        g.connect("a.sum", "pts.points")
    with pytest.raises(GraphError, match="node 'a' .* has no port 'nope'"):
        g.connect("a.nope", "left.b")
    with pytest.raises(GraphError, match="unknown node 'zz'"):
        g.get("zz.sum")
    with pytest.raises(GraphError, match="left.b is an input, not an output"):
        g.connect("left.b", "right.b")
    with pytest.raises(GraphError, match="a.sum is an output, not an input"):
        g.set("a.sum", 1.0)
    with pytest.raises(GraphError, match=r"a.a \(float\) expects a real number, got str"):
        g.set("a.a", "1")
    with pytest.raises(GraphError, match=r"pts.points \(points\) expects an \(N, 3\)"):
        g.set("pts.points", np.zeros((4, 2)))
    with pytest.raises(GraphError, match="input pts.points is required"):
        g.get("pts.out")
    with pytest.raises(GraphError, match="unknown port type 'flot'"):
        Port("flot")


def test_bad_compute_result_is_reported():
    g = Graph()
    g.add(GBad(), "bad")
    with pytest.raises(GraphError, match=r"'bad' .* returned \['z'\], expected outputs \['y'\]"):
        g.get("bad.y")


def test_arrays_are_copied_in_and_frozen_out():
    g = Graph()
    g.add(GOffsetPoints(np.array([0.0, 0.0, 1.0])), "pts")
    p = np.zeros((2, 3))
    g.set("pts.points", p)
    g.set("pts.w", 2.0)
    p[:] = 5.0                      # the caller's array is not the graph's
    out = g.get("pts.out")
    np.testing.assert_array_equal(out, [[0, 0, 2], [0, 0, 2]])
    with pytest.raises(ValueError):
        out[0, 0] = 1.0


def test_register_conflict_and_lookup():
    assert node_type("test_graph.Add") is GAdd

    class Other(Node):
        type_name = "test_graph.Add"

    with pytest.raises(GraphError, match="already registered"):
        register_node(Other)
    with pytest.raises(FormatError, match="unknown node type 'Nope'"):
        node_type("Nope")


def test_to_dot_mentions_every_node_and_edge():
    g = diamond()
    dot = g.to_dot()
    assert dot.startswith("digraph")
    for n in g.nodes:
        assert f'"{n}" [label=' in dot
    for src, dst in g.connections:
        (s, so), (d, di) = src.split("."), dst.split(".")
        assert f'"{s}" -> "{d}" [label="{so} -> {di}"]' in dot


def build_saveable():
    g = Graph()
    g.add(GAdd(), "a")
    g.add(GScale(3.0), "s")
    g.add(GOffsetPoints(np.array([0.5, -1.0, 2.0])), "pts")
    g.connect("a.sum", "s.x")
    g.connect("s.y", "pts.w")
    g.set("a.a", 0.1)
    g.set("a.b", 0.2)
    g.set("pts.points", np.random.default_rng(0).normal(size=(5, 3)))
    return g


def test_save_load_round_trip(tmp_path):
    g = build_saveable()
    path = tmp_path / "g.json"
    g.save(path)
    doc = json.loads(path.read_text())
    assert doc["format"] == "facerig.graph" and doc["version"] == 1
    assert os.path.exists(str(path) + ".npz")
    assert sorted(os.listdir(tmp_path)) == ["g.json", "g.json.npz"]   # no temp files left
    h = Graph.load(path)
    assert list(h.nodes) == list(g.nodes) and h.connections == g.connections
    assert h.nodes["s"].params == {"factor": 3.0}
    np.testing.assert_array_equal(h.get("pts.out"), g.get("pts.out"))   # bit-identical
    assert h.get("a.a") == 0.1


def test_save_without_arrays_writes_no_sidecar(tmp_path):
    g = Graph()
    g.add(GAdd(), "a")
    g.set("a.a", 1.5)
    path = tmp_path / "g.json"
    g.save(path)
    assert not os.path.exists(str(path) + ".npz")
    assert Graph.load(path).get("a.sum") == 1.5


def _rewrite(path, edit):
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(format="other"), "not a facerig.graph file"),
    (lambda d: d.update(version=2), "version 2 is newer"),
    (lambda d: d["nodes"][0].update(type="Missing"), "unknown node type 'Missing'"),
    (lambda d: d["connections"].append(["a.sum", "zz.x"]), "unknown node 'zz'"),
    (lambda d: d["connections"].append(["a.sum", "pts.points"]), "types differ"),
    (lambda d: d["nodes"][0]["values"].update(c=1.0), "unknown input a.c"),
    (lambda d: d["nodes"][0]["values"].update(a="x"), "a.a"),
])
def test_load_validates(tmp_path, edit, message):
    path = tmp_path / "g.json"
    build_saveable().save(path)
    _rewrite(path, edit)
    with pytest.raises(FormatError, match=message):
        Graph.load(path)


def test_load_reports_missing_sidecar(tmp_path):
    path = tmp_path / "g.json"
    build_saveable().save(path)
    os.remove(str(path) + ".npz")
    with pytest.raises(FormatError, match="missing from the .npz sidecar"):
        Graph.load(path)


@register_node
class GEditsUpstream(Node):
    """Reads x, then (once) edits the graph it runs in: its result is stale on return."""

    type_name = "test_graph.EditsUpstream"
    inputs = {"x": Port("float", 0.0)}
    outputs = {"y": Port("float")}

    def __init__(self):
        super().__init__()
        self.graph, self.edit = None, None

    def compute(self, x):
        if self.edit is not None:
            path, value, self.edit = *self.edit, None
            self.graph.set(path, value)
        return {"y": x}


def test_a_result_computed_from_inputs_changed_meanwhile_is_not_cached():
    # src -> mid -> end; mid's compute changes src's input after reading it.
    g = Graph()
    g.add(GAdd(), "src")
    mid = GEditsUpstream()
    g.add(mid, "mid")
    g.add(GScale(1.0), "end")
    g.connect("src.sum", "mid.x")
    g.connect("mid.y", "end.x")
    mid.graph, mid.edit = g, ("src.a", 5.0)
    assert g.get("end.y") == 0.0  # computed from what src held when read
    # The edit made meanwhile is seen by the next pull, not hidden by a stale cache.
    assert g.get("end.y") == 5.0
    g.set("src.a", 2.0)
    assert g.get("end.y") == 2.0


def test_invalidation_reaches_past_an_uncached_node():
    g = Graph()
    for n in ("a", "b", "c"):
        g.add(GScale(1.0), n)
    g.connect("a.y", "b.x")
    g.connect("b.y", "c.x")
    g.set("a.x", 1.0)
    assert g.get("c.y") == 1.0
    g._cache.pop("b")  # a cache dropped out of order (what a race left behind)
    g.set("a.x", 3.0)
    assert g.get("c.y") == 3.0
