"""Tests of facerig.rig on a toy graph shaped like the face rig's data flow.

``solve`` stands in for the parametrization solve (expensive, upstream),
``remap`` turns its weight map into deformer weights, ``deform`` moves rest
points by ``weights * amount`` along a direction, and a sibling branch
(``blink``) deforms independently.
"""

import json

import numpy as np
import pytest

from facerig.errors import FormatError, RigError
from facerig.graph import Graph, Node, Port, register_node
from facerig.mesh import PolyMesh
from facerig.remap import RemapNode, RemapSpline
from facerig.rig import Control, Rig

REST = np.random.default_rng(3).normal(size=(6, 3))
MESH = PolyMesh(REST, [3, 3], [0, 1, 2, 3, 4, 5])


@register_node
class RSolve(Node):
    """Weight map from points, standing in for a parametrization solve.

    Like a Profile Mover it holds a shared mesh and a derived "factorization";
    it saves only its parameters, resolves the mesh from the load context and
    rebuilds the factorization.
    """

    type_name = "test_rig.Solve"
    inputs = {"points": Port("points")}
    outputs = {"map": Port("array")}

    def __init__(self, mesh, axis):
        super().__init__(axis=axis)
        self.mesh = mesh
        self.factor = np.linalg.cholesky(mesh.points.T @ mesh.points + np.eye(3))

    def to_json(self, arrays):
        return {"axis": self.params["axis"]}

    @classmethod
    def from_json(cls, data, arrays, context):
        return cls(context["mesh"], data["axis"])

    def compute(self, points):
        return {"map": np.clip(points[:, self.params["axis"]] * 0.5 + 0.5, 0.0, 1.0)}


@register_node
class RDeform(Node):
    type_name = "test_rig.Deform"
    inputs = {"points": Port("points"), "weights": Port("array"), "amount": Port("float", 0.0)}
    outputs = {"out": Port("points")}

    def __init__(self, direction):
        super().__init__(direction=direction)

    def compute(self, points, weights, amount):
        return {"out": points + (amount * weights)[:, None] * np.asarray(self.params["direction"])}


@register_node
class RRest(Node):
    type_name = "test_rig.Rest"
    inputs = {"points": Port("points")}
    outputs = {"out": Port("points")}

    def compute(self, points):
        return {"out": points}


def build_rig():
    g = Graph()
    g.add(RRest(), "rest")
    g.add(RSolve(MESH, 0), "solve")
    g.add(RemapNode(), "remap")
    g.add(RDeform([0.0, 1.0, 0.0]), "smile")
    g.add(RDeform([0.0, 0.0, -1.0]), "blink")
    g.set("rest.points", REST)
    g.set("remap.spline", RemapSpline([(0.0, 0.0, "smooth"), (1.0, 1.0, "linear")]))
    g.connect("rest.out", "solve.points")
    g.connect("solve.map", "remap.x")
    g.connect("rest.out", "smile.points")
    g.connect("remap.y", "smile.weights")
    g.connect("smile.out", "blink.points")
    g.connect("solve.map", "blink.weights")
    controls = [Control("smile", doc="smile"), Control("blink", max=2.0, clamp=True), Control("unused", 0.5)]
    return Rig(g, controls, {"smile": ["smile.amount"], "blink": ["blink.amount"]}, "blink.out",
               rest_points=REST, expressions={"grin": {"smile": 1.0}, "wink": {"blink": 2.0, "smile": 0.2}},
               metadata={"author": "tests"})


def computed(rig):
    return {n for n, s in rig.graph.stats().items() if s["computes"]}


def test_controls_and_defaults():
    rig = build_rig()
    assert list(rig.controls) == ["smile", "blink", "unused"]
    c = rig.controls["unused"]
    assert (c.default, c.min, c.max) == (0.5, 0.0, 1.0)
    np.testing.assert_array_equal(rig.evaluate(), REST)
    assert rig.get("unused") == 0.5


def test_pose_is_absolute():
    rig = build_rig()
    grin = rig.pose(smile=1.0).copy()
    both = rig.pose(smile=1.0, blink=1.0).copy()
    assert not np.array_equal(grin, both)
    np.testing.assert_array_equal(rig.pose(smile=1.0), grin)    # blink back at its default
    assert rig.get("blink") == 0.0
    np.testing.assert_array_equal(rig.pose(), REST)


def test_set_get_reset_and_expressions():
    rig = build_rig()
    rig.set("smile", 1.0)
    np.testing.assert_array_equal(rig.evaluate(), rig.pose_expression("grin"))
    assert rig.expressions == {"grin": {"smile": 1.0}, "wink": {"blink": 2.0, "smile": 0.2}}
    rig.set("blink", 1.0)
    rig.reset()
    assert [rig.get(n) for n in rig.controls] == [0.0, 0.0, 0.5]
    with pytest.raises(RigError, match="unknown expression 'frown'; expressions: grin, wink"):
        rig.pose_expression("frown")


def test_clamping_and_range_errors():
    rig = build_rig()
    rig.set("blink", 5.0)
    assert rig.get("blink") == 2.0
    rig.set("blink", -1)
    assert rig.get("blink") == 0.0
    with pytest.raises(RigError, match=r"control 'smile': value 1.5 outside \[0.0, 1.0\]"):
        rig.set("smile", 1.5)
    with pytest.raises(RigError, match="control 'smile': value must be a number, got nan"):
        rig.pose(smile=float("nan"))
    with pytest.raises(RigError, match="value must be a number"):
        rig.set("smile", "0.5")


def test_bad_pose_leaves_rig_unchanged():
    rig = build_rig()
    rig.set("smile", 0.3)
    with pytest.raises(RigError):
        rig.pose(blink=1.0, smile=2.0)
    assert (rig.get("smile"), rig.get("blink")) == (0.3, 0.0)


def test_unknown_control_lists_names():
    rig = build_rig()
    with pytest.raises(RigError, match="unknown control 'smirk'; controls: smile, blink, unused"):
        rig.set("smirk", 0.1)
    with pytest.raises(RigError, match="unknown control 'smirk'"):
        rig.pose(smirk=0.1)
    with pytest.raises(RigError, match="unknown control 'smirk'"):
        rig.get("smirk")


def test_construction_errors():
    g = build_rig().graph
    with pytest.raises(RigError, match="default 2.0 outside"):
        Control("x", default=2.0)
    with pytest.raises(RigError, match="duplicate control name 'a'"):
        Rig(g, [Control("a"), Control("a")], {}, "blink.out")
    with pytest.raises(RigError, match="unknown control 'b'"):
        Rig(g, [Control("a")], {"b": ["smile.amount"]}, "blink.out")
    with pytest.raises(RigError, match="driven by both 'a' and 'b'"):
        Rig(g, [Control("a"), Control("b")], {"a": ["smile.amount"], "b": ["smile.amount"]}, "blink.out")
    with pytest.raises(RigError, match="control 'a' drives smile.weights: smile.weights is driven by remap.y"):
        Rig(g, [Control("a")], {"a": ["smile.weights"]}, "blink.out")
    with pytest.raises(RigError, match="rig output: .* no port 'pts'"):
        Rig(g, [Control("a")], {}, "blink.pts")
    with pytest.raises(RigError, match=r"expression 'e': control 'a': value 3.0 outside"):
        Rig(g, [Control("a")], {}, "blink.out", expressions={"e": {"a": 3.0}})


def test_control_change_recomputes_only_downstream():
    rig = build_rig()
    rig.evaluate()
    rig.graph.reset_stats()
    rig.evaluate()
    assert computed(rig) == set()                      # cached
    rig.pose(blink=1.0)
    assert computed(rig) == {"blink"}                  # not the smile branch
    rig.graph.reset_stats()
    rig.pose(blink=1.0, smile=0.5)
    assert computed(rig) == {"smile", "blink"}         # not the solve


def test_editing_a_remap_key_skips_the_upstream_solve():
    rig = build_rig()
    before = rig.pose(smile=1.0).copy()
    rig.graph.reset_stats()
    spline = rig.graph.get("remap.spline")
    rig.graph.set("remap.spline", spline.with_key(1, value=0.5))
    after = rig.evaluate()
    assert computed(rig) == {"remap", "smile", "blink"}    # "solve" (the expensive one) did not recompute
    assert not np.array_equal(before, after)


def test_save_load_identical_poses(tmp_path):
    rig = build_rig()
    path = tmp_path / "face.rig.json"
    rig.save(path)
    doc = json.loads(path.read_text())
    assert doc["format"] == "facerig.rig" and doc["version"] == 1
    assert (tmp_path / "face.rig.json.npz").exists()
    assert "factor" not in path.read_text()
    again = Rig.load(path, context={"mesh": MESH})
    assert again.controls == rig.controls and again.expressions == rig.expressions
    assert again.metadata == {"author": "tests"}
    np.testing.assert_array_equal(again.rest_points, REST)
    solve = again.graph.nodes["solve"]
    assert solve.mesh is MESH
    np.testing.assert_array_equal(solve.factor, rig.graph.nodes["solve"].factor)      # rebuilt
    for values in ({}, {"smile": 0.7}, {"smile": 0.1, "blink": 1.9}):
        assert np.array_equal(again.pose(**values), rig.pose(**values))           # bit-identical
    for name in rig.expressions:
        assert np.array_equal(again.pose_expression(name), rig.pose_expression(name))


def test_load_refuses_newer_version_and_other_formats(tmp_path):
    path = tmp_path / "r.json"
    build_rig().save(path)
    doc = json.loads(path.read_text())
    doc["version"] = 3
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match="facerig.rig version 3 is newer"):
        Rig.load(path)
    build_rig().graph.save(path)
    with pytest.raises(FormatError, match="not a facerig.rig file"):
        Rig.load(path)
