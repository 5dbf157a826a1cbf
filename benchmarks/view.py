"""The viewer's latency on the ICT head: a slider key press in the browser to the new mesh sent.

Run ``python -m benchmarks.view`` (``--moves N``); writes ``benchmarks/results/view.md``.
Headless Chromium (Debian's ``chromium``) loads the page; each round presses
the right-arrow key on the ``jaw_open`` slider (one step) and waits until the
server has re-posed and pushed the new points. The clock runs in this process
from just before the key press to just after the push (``Viewer.last_update``),
so it holds the browser → websocket → pose → websocket path but not the
browser's own redraw. The pose alone (``Viewer.last_pose_ms``) is reported
beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from .cases import ICT, load_case
from .timing import machine, progress

RESULTS = Path(__file__).resolve().parent / "results"
ARGS = ["--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--no-first-run", "--disable-quic"]


def measure(moves: int = 20) -> dict:
    """Latency of ``moves`` slider steps on the ICT head's rig; medians in ms."""
    from playwright.sync_api import sync_playwright

    from facerig.view import Viewer, free_port
    from rigs.face import build
    name, mesh, landmarks = load_case("ict")
    progress(f"building the rig on {name}")
    rig = build(mesh, landmarks)
    latency, browser_ms, server_ms, pose = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        viewer = Viewer(rig, port=free_port(), export_dir=tmp)
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=ARGS)
                page = browser.new_page(viewport={"width": 1100, "height": 700})
                page.goto(viewer.url)
                slider = page.get_by_role("slider").first
                slider.wait_for(timeout=30000)
                time.sleep(3.0)
                slider.focus()
                for _ in range(moves):
                    before = viewer.updates
                    t0 = time.perf_counter()
                    slider.press("ArrowRight")
                    while viewer.updates == before:
                        time.sleep(0.0005)
                    latency.append((viewer.last_update - t0) * 1e3)
                    browser_ms.append((viewer.last_event - t0) * 1e3)
                    server_ms.append((viewer.last_update - viewer.last_event) * 1e3)
                    pose.append(viewer.last_pose_ms)
                browser.close()
        finally:
            viewer.stop()
    return {"mesh": name, "points": mesh.n_points, "moves": moves,
            "latency_ms": float(np.median(latency)), "latency_max_ms": float(np.max(latency)),
            "browser_ms": float(np.median(browser_ms)), "server_ms": float(np.median(server_ms)),
            "server_max_ms": float(np.max(server_ms)), "pose_ms": float(np.median(pose)),
            "load_average": os.getloadavg()[0]}


def write(result: dict, path: Path) -> None:
    """The results as a BENCHMARKS.md section."""
    m = machine()
    lines = [
        "## Viewer: slider to new mesh",
        "",
        f"`python -m benchmarks.view` on {result['mesh']} ({result['points']:,} points), "
        f"{m['cpu_count']} cores, headless Chromium with SwiftShader WebGL: {result['moves']} "
        "one-step key presses on the `jaw_open` slider. From the key press to the re-posed points "
        "pushed to the page (the browser's redraw not included), split into the browser's part "
        "(key press to the slider message reaching the server: SwiftShader draws WebGL on the CPU "
        "here, so this part measures the machine, not the viewer) and the server's part (message "
        "to points pushed: the pose and its encoding); medians, ms. Load average during the run: "
        f"{result['load_average']:.1f}.",
        "",
        "| slider → mesh sent | worst | browser part | server part | server worst | pose alone |",
        "|---:|---:|---:|---:|---:|---:|",
        f"| {result['latency_ms']:.1f} | {result['latency_max_ms']:.1f} | {result['browser_ms']:.1f} "
        f"| {result['server_ms']:.1f} | {result['server_max_ms']:.1f} | {result['pose_ms']:.1f} |",
        "",
    ]
    path.write_text("\n".join(lines))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=20)
    args = ap.parse_args(argv)
    if not ICT.exists() or shutil.which("chromium") is None:
        progress("benchmarks.view needs the ICT head and Debian's chromium; skipped")
        return 0
    result = measure(args.moves)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "view.json").write_text(json.dumps(result, indent=1))
    write(result, RESULTS / "view.md")
    progress(f"wrote {RESULTS / 'view.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
