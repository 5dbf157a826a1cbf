"""A graph and a rig shared between threads: every pose is the one asked for, and the
rig stays correct afterwards."""

import threading
import time

import numpy as np
import pytest

from facerig.graph import Graph, Node, Port, register_node


@register_node
class TSlowAdd(Node):
    """a + b, slowly: widens the window in which another thread edits the inputs."""

    type_name = "test_threads.SlowAdd"
    inputs = {"a": Port("float", 0.0), "b": Port("float", 0.0)}
    outputs = {"sum": Port("float")}

    def compute(self, a, b):
        time.sleep(0.002)
        return {"sum": a + b}


def chain() -> Graph:
    g = Graph()
    g.add(TSlowAdd(), "x")
    g.add(TSlowAdd(), "y")
    g.add(TSlowAdd(), "z")
    g.connect("x.sum", "y.a")
    g.connect("y.sum", "z.a")
    return g


@pytest.fixture(scope="module")
def default_rig():
    from rigs import default_face, default_landmarks
    from rigs.face import build
    mesh = default_face(2000)
    return build(mesh, default_landmarks(mesh), untangle=False)


def run_threads(target, n=2):
    errors = []

    def wrapped(k):
        try:
            target(k)
        except BaseException as e:  # noqa: BLE001 - reported to the main thread
            errors.append(e)
    threads = [threading.Thread(target=wrapped, args=(k,)) for k in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors


def test_graph_set_and_pull_from_two_threads_never_caches_a_stale_result():
    g = chain()
    seen = []

    def work(k):
        for i in range(40):
            v = float(100 * k + i)
            with g.lock:
                g.set("x.a", v)
                seen.append((v, g.get("z.sum")))
    run_threads(work)
    assert all(v == got for v, got in seen)

    # Unsynchronised sets and pulls race on purpose (the values seen are not checked): no
    # stale result may outlive them (before the fix, the graph then answered stale for good).
    def race(k):
        for i in range(40):
            g.set("x.a", float(100 * k + i))
            g.get("z.sum")
    run_threads(race)
    # And single-threaded afterwards, every edit still reaches the end.
    for v in (1.0, -3.0, 7.5):
        g.set("x.a", v)
        assert g.get("z.sum") == v


def test_graph_pulls_from_many_threads_agree():
    g = chain()
    g.set("x.a", 2.0)
    g.set("z.b", 1.0)
    out = []
    run_threads(lambda k: out.extend(g.get("z.sum") for _ in range(10)), n=4)
    assert out == [3.0] * 40
    assert g.stats()["z"]["computes"] == 1


def test_rig_posed_from_two_threads_gives_each_its_pose_and_stays_correct(default_rig):
    rig = default_rig
    rng = np.random.default_rng(7)
    names = ["jaw_open", "smile_l", "pucker", "lips_part"]
    poses = [{n: float(rng.uniform(0, 1)) for n in rng.choice(names, 2, replace=False)} for _ in range(8)]
    expected = [np.array(rig.pose(**p)) for p in poses]
    rest = np.array(rig.pose())

    def work(k):
        for i in range(25):
            j = (i * 3 + k) % len(poses)
            got = rig.pose(**poses[j])
            assert np.array_equal(got, expected[j]), (k, i, poses[j])
    run_threads(work)
    # The rig is not left stale: a single thread still gets every pose right.
    assert np.array_equal(rig.pose(), rest)
    for p, e in zip(poses, expected):
        assert np.array_equal(rig.pose(**p), e)
    assert np.abs(rig.pose(jaw_open=1.0) - rest).max() > 0
