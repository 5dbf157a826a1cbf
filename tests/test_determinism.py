"""The same inputs give bit-identical outputs: twice in one process, and in
two separate processes (fresh hash seeds, fresh allocations, fresh BLAS
thread pools)."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parent

# What the cross-process test runs: prints the digest of one kind of output.
SCRIPT = r"""
import sys
sys.path.insert(0, {tests!r})
import test_determinism as t
print(t.DIGESTS[sys.argv[1]]())
"""


def _digest(*parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p if isinstance(p, bytes) else np.ascontiguousarray(p).tobytes())
    return h.hexdigest()


def maps_and_files_digest() -> str:
    """Parametrize a bumpy jittered net, write OBJ, PLY and USDA; digest it all."""
    import facerig
    from facerig.curvenet import Curvenet
    from facerig.io import write_mesh
    from facerig.usd import write_animation

    from tests.conftest import grid_mesh

    flat = grid_mesh(14, 12, "mixed", jitter=0.3, seed=4)
    p = flat.points.copy()
    p[:, 2] = 0.1 * np.sin(5 * p[:, 0]) * np.cos(4 * p[:, 1])
    mesh = flat.with_points(p)
    net = Curvenet(mesh)
    loop = net.add_points(positions=[[0.5 + 0.3 * np.cos(t), 0.5 + 0.3 * np.sin(t), 0]
                                     for t in np.linspace(0, 2 * np.pi, 9)[:-1]])
    net.add_curve(loop, closed=True, name="loop")
    spoke = net.add_points(positions=[[0.1, 0.1, 0], [0.3, 0.25, 0]])
    net.add_curve(spoke + [loop[5]], name="spoke")
    for k, v in zip(loop[::2], [0.0, 0.4, 1.0, 0.7]):
        net.set_weight("u", k, v)
    net.set_weight("u", spoke[0], 0.2)
    result = facerig.parametrize(mesh, net)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        write_mesh(d / "m.obj", mesh, points=mesh.points + result["u"][:, None])
        write_mesh(d / "m.ply", mesh)
        write_animation(d / "a.usda", mesh, [mesh.points, mesh.points * 1.5],
                        primvars={"u": result["u"]})
        files = [(d / n).read_bytes() for n in ("m.obj", "m.ply", "a.usda")]
    return _digest(result["u"], result.residuals["u"], *files)


def rig_pose_digest() -> str:
    """Build the face rig on the built-in face and pose it; digest the poses."""
    from rigs import default_face, default_landmarks
    from rigs.face import build

    mesh = default_face(2000)
    rig = build(mesh, default_landmarks(mesh))
    poses = [rig.pose(jaw_open=0.6, smile_l=0.8), rig.pose_expression("oo"), rig.pose()]
    return _digest(*poses)


DIGESTS = {"maps": maps_and_files_digest, "rig": rig_pose_digest}


def _in_subprocess(kind: str) -> str:
    env = dict(os.environ, PYTHONHASHSEED="random")
    r = subprocess.run([sys.executable, "-c", SCRIPT.format(tests=str(TESTS)), kind],
                       capture_output=True, text=True, timeout=300, env=env, cwd=TESTS.parent)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip().splitlines()[-1]


def test_maps_and_files_identical_in_process():
    assert maps_and_files_digest() == maps_and_files_digest()


def test_maps_and_files_identical_across_processes():
    here = maps_and_files_digest()
    assert _in_subprocess("maps") == here == _in_subprocess("maps")


def test_rig_pose_identical_in_process_and_across_processes():
    here = rig_pose_digest()
    assert rig_pose_digest() == here
    assert _in_subprocess("rig") == here == _in_subprocess("rig")


def test_digest_sees_a_one_ulp_change():
    # The digests compare bits, not values within a tolerance.
    a = np.linspace(0, 1, 5)
    b = a.copy()
    b[2] = np.nextafter(b[2], 2)
    assert _digest(a) != _digest(b)
