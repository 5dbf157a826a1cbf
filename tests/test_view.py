"""The browser viewer, loaded in a real browser (headless Chromium, WebGL through SwiftShader)."""

import shutil
import socket
import time

import numpy as np
import pytest

pytest.importorskip("viser")
sync_api = pytest.importorskip("playwright.sync_api")

from facerig.cli import main  # noqa: E402
from facerig.errors import FacerigError  # noqa: E402
from facerig.usd import read_mesh_usd  # noqa: E402
from facerig.view import Viewer, check_port_free, free_port  # noqa: E402

CHROMIUM = shutil.which("chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--no-first-run", "--disable-quic"]


@pytest.fixture(scope="module")
def small_rig(default_rig_small):
    return default_rig_small


@pytest.fixture(scope="module")
def default_rig_small():
    from rigs import default_face, default_landmarks
    from rigs.face import build
    mesh = default_face(2000)
    return build(mesh, default_landmarks(mesh))


def _wait(cond, timeout=20.0):
    t0 = time.time()
    while not cond():
        if time.time() - t0 > timeout:
            raise AssertionError("timed out")
        time.sleep(0.05)


def _canvas_pixels(page) -> np.ndarray:
    import io

    import matplotlib.image as mpimg
    png = page.screenshot(clip={"x": 0, "y": 0, "width": 700, "height": 700})
    return mpimg.imread(io.BytesIO(png), format="png")[..., :3]


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed")
def test_page_draws_the_face_poses_and_exports(small_rig, tmp_path):
    rig = small_rig
    viewer = Viewer(rig, port=free_port(), export_dir=tmp_path / "exports")
    try:
        with sync_api.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
            page = browser.new_page(viewport={"width": 1100, "height": 700})
            page.goto(viewer.url)
            page.wait_for_selector("canvas", timeout=30000)
            sliders = page.get_by_role("slider")
            _wait(lambda: sliders.count() >= len(rig.controls))
            time.sleep(3.0)  # the mesh arrives over the websocket after the page
            rest = _canvas_pixels(page)
            background = rest[5, 5]
            face = np.abs(rest - background).sum(-1) > 0.1
            assert face.mean() > 0.2, "the canvas shows no face"

            # jaw_open is the first slider (the jaw folder comes first): drag it to its end.
            sliders.first.focus()
            sliders.first.press("End")
            _wait(lambda: viewer.values["jaw_open"] == 1.0)
            time.sleep(2.0)
            posed = _canvas_pixels(page)
            changed = np.abs(posed - rest).sum(-1) > 0.1
            assert changed.mean() > 0.005, "moving jaw_open did not change the picture"

            page.get_by_role("button", name="export pose (USD)").click()
            _wait(lambda: len(viewer.exports) == 1)
            browser.close()
    finally:
        viewer.stop()

    rig_file = tmp_path / "face.rig.json"
    rig.save(rig_file)
    ref = tmp_path / "ref.usda"
    assert main(["pose", str(rig_file), "--set", "jaw_open=1", "--out", str(ref)]) == 0
    got = read_mesh_usd(viewer.exports[0]).points
    assert np.array_equal(got, read_mesh_usd(ref).points)
    assert not np.allclose(got, rig.rest_points)


def test_expression_reset_and_remap_edit_repose(small_rig, tmp_path):
    viewer = Viewer(small_rig, port=free_port(), export_dir=tmp_path)
    try:
        viewer.set_expression("ah")
        assert viewer.values["jaw_open"] == 1.0
        assert np.array_equal(viewer.points, small_rig.pose(**viewer.values))
        smiling = viewer.points.copy()
        name = "jaw_weight"
        keys = small_rig.remap(name).keys
        viewer.set_remap_key(name, 1, position=keys[1][0] * 0.5)
        assert small_rig.remap(name).keys[1][0] == keys[1][0] * 0.5
        assert not np.array_equal(viewer.points, smiling)
        viewer.set_remap_key(name, 1, position=keys[1][0])
        assert np.array_equal(viewer.points, smiling)
        with pytest.raises(FacerigError, match="no key 9"):
            viewer.set_remap_key(name, 9, value=0.0)
        viewer.reset()
        assert np.array_equal(viewer.points, small_rig.pose())
        assert viewer.last_pose_ms > 0
        with pytest.raises(FacerigError, match="unknown expression"):
            viewer.set_expression("nope")
    finally:
        viewer.stop()


def test_busy_port_is_named(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(FacerigError, match=f"127.0.0.1:{port}"):
            check_port_free("127.0.0.1", port)
        assert main(["view", "--no-browser", "--port", str(port)]) == 1
    assert f"127.0.0.1:{port}" in capsys.readouterr().err
