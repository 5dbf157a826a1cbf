"""The command line protects the user's files: no output over an input, rig files named
``.rig.json``, read-only targets kept unless ``--force``, errors naming the target."""

from __future__ import annotations

import errno
import json
import os

import numpy as np
import pytest

from facerig.cli import main as cli_main
from facerig.io import write_mesh


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    from rigs import default_face, default_landmarks
    from rigs.face import build
    d = tmp_path_factory.mktemp("inputs")
    mesh = default_face(1500)
    write_mesh(d / "head.obj", mesh)
    lm = default_landmarks(mesh)
    (d / "lm.json").write_text(json.dumps({"landmarks": lm}))
    build(mesh, lm, untangle=False).save(d / "head.rig.json")
    return d


def cli(capsys, *argv):
    code = cli_main(list(map(str, argv)))
    err = capsys.readouterr().err
    if code:
        assert err.startswith("facerig: error: ") and err.count("\n") == 1, err
    return code, err


def test_build_refuses_to_write_over_its_inputs(capsys, inputs):
    before = (inputs / "head.obj").read_bytes()
    for out in ("head.obj", "lm.json"):
        code, err = cli(capsys, "build", inputs / "head.obj", "--landmarks", inputs / "lm.json",
                        "--out", inputs / out)
        # The suffix rule refuses these first; an input under a rig's name is the next test's case.
        assert code == 1 and "must end with .rig.json" in err
    assert (inputs / "head.obj").read_bytes() == before


def test_build_output_over_an_input_by_another_name_is_refused(capsys, inputs, tmp_path):
    os.symlink(inputs / "lm.json", tmp_path / "lm.rig.json")
    code, err = cli(capsys, "build", inputs / "head.obj", "--landmarks", inputs / "lm.json",
                    "--out", tmp_path / "lm.rig.json")
    assert code == 1 and "is an input of this command" in err


def test_build_needs_the_rig_suffix(capsys, inputs, tmp_path):
    code, err = cli(capsys, "build", inputs / "head.obj", "--landmarks", inputs / "lm.json",
                    "--out", tmp_path / "head.json")
    assert code == 1 and "must end with .rig.json" in err
    assert not list(tmp_path.iterdir())


def test_pose_refuses_to_write_over_the_rig(capsys, inputs):
    before = (inputs / "head.rig.json").read_bytes()
    code, err = cli(capsys, "pose", inputs / "head.rig.json", "--out", inputs / "head.rig.json.npz")
    assert code == 1  # not a mesh extension, refused first
    os.symlink(inputs / "head.rig.json", inputs / "alias.obj")
    try:
        code, err = cli(capsys, "pose", inputs / "head.rig.json", "--out", inputs / "alias.obj")
        assert code == 1 and "is an input of this command" in err
    finally:
        os.remove(inputs / "alias.obj")
    assert (inputs / "head.rig.json").read_bytes() == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes read-only files anyway; the check is os.access")
def test_read_only_target_is_kept_unless_force_nonroot(capsys, inputs, tmp_path):
    _read_only_case(capsys, inputs, tmp_path)


def test_read_only_target_is_kept_unless_force(capsys, inputs, tmp_path, monkeypatch):
    # os.access says what the user may do (root may write anything): ask it as a user would.
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **k: False if mode == os.W_OK and
                        not os.stat(p).st_mode & 0o222 else real(p, mode, **k))
    _read_only_case(capsys, inputs, tmp_path)


def _read_only_case(capsys, inputs, tmp_path):
    out = tmp_path / "x.obj"
    out.write_text("precious")
    out.chmod(0o444)
    code, err = cli(capsys, "pose", inputs / "head.rig.json", "--set", "jaw_open=1", "--out", out)
    assert code == 1 and f"{out}: is read-only" in err and "--force" in err
    assert out.read_text() == "precious"
    code, _ = cli(capsys, "pose", inputs / "head.rig.json", "--set", "jaw_open=1", "--out", out, "--force")
    assert code == 0 and out.read_text().startswith("# written by facerig")
    rig = tmp_path / "r.rig.json"
    rig.write_text("{}")
    rig.chmod(0o444)
    code, err = cli(capsys, "build", inputs / "head.obj", "--landmarks", inputs / "lm.json", "--out", rig)
    assert code == 1 and "is read-only" in err and rig.read_text() == "{}"


def test_disk_full_error_names_the_target_in_one_line(capsys, inputs, tmp_path, monkeypatch):
    import facerig.io
    real = os.fsync

    def full(fd):
        if ".tmp" in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd)
    monkeypatch.setattr(facerig.io.os, "fsync", full)
    out = tmp_path / "posed.obj"
    code, err = cli(capsys, "pose", inputs / "head.rig.json", "--out", out)
    assert code == 1 and err == f"facerig: error: No space left on device: {out}\n"
    assert not list(tmp_path.iterdir())


def test_usd_error_report_becomes_one_line(tmp_path):
    from pathlib import Path

    from facerig.usd import _usd_reason
    tmp, path = Path("/d/.x.usdc.ab12.tmp.usdc"), Path("/d/x.usdc")
    long = "\n".join([f"Error in 'pxrInternal::SdfLayer::Export' at line {i} -- writing {tmp}" for i in range(80)]
                     + ["Failed to write: No space left on device"] * 80)
    assert _usd_reason(RuntimeError(long), tmp, path) == "No space left on device"
    other = _usd_reason(RuntimeError(f"Error writing {tmp}\nmore\nlines"), tmp, path)
    assert other == f"Error writing {path}" and "\n" not in other
