"""Exports are atomic: a write that fails midway leaves the previous file at
that path byte for byte, and no partial or temporary file behind.

Tests run as root, so a read-only folder cannot be made with chmod; the
failures are simulated instead: the disk filling up (``os.fsync`` raising
ENOSPC on the temporary file), the rename being refused (``os.replace``
raising EACCES), and an interrupt (KeyboardInterrupt) in the middle of a
writer that has already written part of the file.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

import numpy as np
import pytest

from facerig import io as fio
from facerig.curvenet import Curvenet
from facerig.graph import Graph, Node, Port, register_node
from facerig.io import write_mesh
from facerig.rig import Control, Rig
from facerig.usd import write_animation

from tests.conftest import grid_mesh

MESH = grid_mesh(4, 3, "mixed")
FORMATS = [".obj", ".ply", ".off", ".usda", ".usdc", ".usd"]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _fd_path(fd: int) -> str:
    try:
        return os.readlink(f"/proc/self/fd/{fd}")
    except OSError:
        return ""


@pytest.fixture
def fail(monkeypatch):
    """``fail(kind, only=None)``: make the next writes fail.

    ``kind`` is ``"enospc"`` (fsync of a temporary file, or only of those
    whose name ``only(name)`` accepts, raises ENOSPC), ``"eacces"`` (os.replace raises
    PermissionError) or ``"interrupt"`` (fsync raises KeyboardInterrupt).
    """
    real_fsync = os.fsync

    def arm(kind: str, only=None):
        def fsync(fd):
            p = _fd_path(fd)
            if ".tmp" in p and (only is None or only(Path(p).name)):
                if kind == "interrupt":
                    raise KeyboardInterrupt
                raise OSError(errno.ENOSPC, "No space left on device")
            return real_fsync(fd)

        if kind == "eacces":
            def replace(src, dst):
                raise PermissionError(errno.EACCES, "Permission denied", os.fspath(dst))
            monkeypatch.setattr(os, "replace", replace)
        else:
            monkeypatch.setattr(os, "fsync", fsync)
    return arm


KINDS = ["enospc", "eacces", "interrupt"]


def _raises(kind):
    return pytest.raises(KeyboardInterrupt if kind == "interrupt" else OSError)


@pytest.mark.parametrize("ext", FORMATS)
@pytest.mark.parametrize("kind", KINDS)
def test_write_mesh_failure_keeps_previous_file(tmp_path, fail, ext, kind):
    target = tmp_path / f"m{ext}"
    write_mesh(target, MESH)
    before = snapshot(tmp_path)
    fail(kind)
    with _raises(kind):
        write_mesh(target, MESH, points=MESH.points + 1.0)
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("ext", FORMATS)
def test_write_mesh_failure_without_previous_file_leaves_nothing(tmp_path, fail, ext):
    fail("enospc")
    with pytest.raises(OSError, match="No space left"):
        write_mesh(tmp_path / f"m{ext}", MESH)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("ext", [".obj", ".ply", ".off"])
def test_writer_interrupted_after_partial_output(tmp_path, monkeypatch, ext):
    target = tmp_path / f"m{ext}"
    write_mesh(target, MESH)
    before = snapshot(tmp_path)
    real = fio._MESH_WRITERS[ext]

    def half(f, *args):
        real(f, *args)
        f.seek(f.tell() // 2)
        f.truncate()
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setitem(fio._MESH_WRITERS, ext, half)
    with pytest.raises(OSError):
        write_mesh(target, MESH, points=MESH.points * 2)
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("kind", KINDS)
def test_write_animation_failure_keeps_previous_file(tmp_path, fail, kind):
    target = tmp_path / "anim.usda"
    frames = [MESH.points, MESH.points + 0.1]
    write_animation(target, MESH, frames, primvars={"u": MESH.points[:, 0]})
    before = snapshot(tmp_path)
    fail(kind)
    with _raises(kind):
        write_animation(target, MESH, [MESH.points * 3], primvars={"u": MESH.points[:, 1]})
    assert snapshot(tmp_path) == before


def _net():
    net = Curvenet(MESH)
    ids = net.add_points(positions=[[0.1, 0.2, 0], [0.5, 0.5, 0], [0.9, 0.4, 0]])
    net.add_curve(ids, name="c")
    net.set_weight("u", ids[0], 0.0)
    net.set_weight("u", ids[2], 1.0)
    return net


@pytest.mark.parametrize("kind", KINDS)
def test_curvenet_save_failure_keeps_previous_file(tmp_path, fail, kind):
    net = _net()
    net.save(tmp_path / "n.json")
    before = snapshot(tmp_path)
    net.set_weight("u", 1, 0.25)
    fail(kind)
    with _raises(kind):
        net.save(tmp_path / "n.json")
    assert snapshot(tmp_path) == before
    assert Curvenet.load(tmp_path / "n.json", MESH).set_values("u") == {0: 0.0, 2: 1.0}


@register_node
class _Offset(Node):
    """y = x + amount: an array (saved in the .npz) and a control."""

    type_name = "test_atomic.Offset"
    inputs = {"x": Port("array"), "amount": Port("float", 0.0)}
    outputs = {"y": Port("array")}

    def compute(self, x, amount):
        return {"y": x + amount}


def _rig(x):
    g = Graph()
    g.add(_Offset(), "o")
    g.set("o.x", np.asarray(x, dtype=float))
    return Rig(g, [Control("amount", 0.0, -1.0, 1.0)], {"amount": ["o.amount"]}, "o.y")


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("which", ["npz", "json"])
def test_rig_save_failure_keeps_previous_pair(tmp_path, fail, kind, which):
    # Whichever of the two files fails, neither may change: a new sidecar
    # next to the old JSON would load as a different rig.
    path = tmp_path / "r.rig.json"
    _rig(np.zeros((3, 3))).save(path)
    before = snapshot(tmp_path)
    fail(kind, only=lambda name: (".npz." in name) == (which == "npz"))
    with _raises(kind):
        _rig(np.ones((3, 3))).save(path)
    assert snapshot(tmp_path) == before
    assert np.array_equal(Rig.load(path).pose(), np.zeros((3, 3)))


@pytest.fixture(scope="module")
def face_rig_file(tmp_path_factory):
    from rigs import default_face, default_landmarks
    from rigs.face import build
    m = default_face(2000)
    path = tmp_path_factory.mktemp("rig") / "face.rig.json"
    build(m, default_landmarks(m)).save(path)
    return path


@pytest.mark.parametrize("ext", [".obj", ".usda"])
def test_cli_pose_out_failure_keeps_previous_file(tmp_path, fail, face_rig_file, capsys, ext):
    from facerig.cli import main
    out = tmp_path / f"pose{ext}"
    assert main(["pose", str(face_rig_file), "--out", str(out)]) == 0
    before = snapshot(tmp_path)
    fail("enospc")
    assert main(["pose", str(face_rig_file), "--set", "jaw_open=0.8", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "facerig: error: No space left on device" in err
    assert snapshot(tmp_path) == before
