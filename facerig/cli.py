"""The ``facerig`` command: demo, build, pose, animate, fit, view, batch, info.

Errors print one line to stderr and exit with status 1 (``--debug`` shows
the traceback).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from .errors import FacerigError


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def usd_units(rig) -> dict:
    """``meters_per_unit`` and ``up_axis`` for a rig's USD output: its input's, kept by build."""
    meta = rig.metadata
    return {"meters_per_unit": float(meta.get("meters_per_unit") or 0.01), "up_axis": meta.get("up_axis") or "Y"}


def export_pose(rig, path: Path, points: np.ndarray, curves=None) -> None:
    """Write one posed mesh to USD, OBJ or PLY (by extension), atomically.

    ``points`` may also be a list of poses (USD only: one time sample each);
    ``curves`` the posed curvenet's polylines per pose, for USD (default, for
    one pose of a face rig: its curvenet as the rig is posed now).
    """
    from .io import write_mesh
    from .usd import write_animation
    poses = points if isinstance(points, list) else [points]
    if path.suffix.lower() in (".usda", ".usdc", ".usd"):
        if curves is None and len(poses) == 1 and hasattr(rig, "curve_polylines"):
            curves = [rig.curve_polylines()]
        # The input stage's units and up axis, kept by build (older rigs: cm, Y up).
        write_animation(path, rig.mesh, poses, primvars=dict(rig.parametrization), curves=curves,
                        **usd_units(rig))
    elif len(poses) == 1:
        write_mesh(path, rig.mesh, points=poses[0])
    else:
        raise FacerigError(f"{path}: {len(poses)} poses need a USD file (.usda, .usdc, .usd), one time sample each")


def _demo_face_name(args) -> str:
    face = args.face or ("builtin" if args.points is not None else "ict")
    if face == "ict" and args.points is not None:
        raise FacerigError("--points sets the built-in face's resolution; use it with --face builtin")
    return face


def demo_face(args):
    """The demo's mesh and landmarks: ICT-FaceKit's head, or the built-in face."""
    from rigs import default_face, default_landmarks, ict_head
    if _demo_face_name(args) == "ict":
        head = ict_head()
        return head.mesh, head.landmarks
    mesh = default_face(5000 if args.points is None else args.points)
    return mesh, default_landmarks(mesh)


#: Expressions the demo shows in close-up, rest beside them, front and three-quarter.
CLOSEUPS = ("smile", "ah")


def cmd_demo(args) -> int:
    from rigs.face import build

    from .plot import mesh_look, plot_closeup, plot_map, plot_maps, plot_poses
    from .usd import write_animation
    face = _demo_face_name(args)     # refuse bad options before anything is written
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    _progress("[1/5] reading ICT-FaceKit's neutral head" if face == "ict"
              else f"[1/5] generating the built-in face ({args.points or 5000} points)")
    mesh, landmarks = demo_face(args)
    _progress(f"[2/5] building the rig ({mesh.n_points} points, {mesh.n_faces} faces)")
    rig = build(mesh, landmarks)
    names = list(rig.expressions)
    poses, nets = {}, []
    _progress(f"[3/5] posing {len(names)} expressions")
    for i, name in enumerate(names):
        poses[name] = np.array(rig.pose_expression(name))
        nets.append(rig.curve_polylines())
        _progress(f"      {i + 1}/{len(names)} {name}")
    _progress("[4/5] writing expressions.usda and one OBJ per expression")
    maps = dict(rig.parametrization)
    write_animation(out / "expressions.usda", rig.mesh, [poses[n] for n in names],
                    primvars=maps, curves=nets)
    from .io import write_mesh
    for name in names:
        write_mesh(out / f"{name}.obj", rig.mesh, points=poses[name])
    rig.save(out / "face.rig.json")
    shown = [n for n in CLOSEUPS if n in poses]
    _progress("[5/5] rendering expressions.png, maps.png, one map_<name>.png per map and "
              + ", ".join(f"closeup_{n}.png" for n in shown))
    look = mesh_look(rig.mesh)  # the material groups ride on the mesh's surface
    crop = rig.face_region()
    plot_poses(rig.mesh, {n: p for n, p in poses.items() if n != "neutral"}, out / "expressions.png",
               crop=crop, look=look)
    plot_maps(rig.mesh, maps, out / "maps.png", curvenet=rig.curvenet, crop=crop, look=look)
    for name, values in maps.items():
        plot_map(rig.mesh, values, out / f"map_{name}.png", curvenet=rig.curvenet, map_name=name,
                 title=name, crop=crop, look=look)
    mouth = rig.mouth_region()
    for name in shown:
        plot_closeup(rig.mesh, poses[name], out / f"closeup_{name}.png", frame=mouth, look=look)
    _progress(f"done in {time.perf_counter() - t0:.1f} s: {out.resolve()}")
    return 0


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and a.samefile(b)
    except OSError:
        return False


def check_targets(targets, inputs, force: bool = False) -> None:
    """Refuse to write over an input, a non-file, or (without `force`) a read-only file.

    Parameters
    ----------
    targets : list of path
        Files the command will write.
    inputs : list of path
        Files the command reads (a target may not be one of them, by any name).
    force : bool
        Replace read-only targets.

    Raises
    ------
    FacerigError
        Naming the target.

    Example
    -------
    >>> check_targets([Path("/tmp/new.rig.json")], [Path("/tmp/head.obj")])
    """
    for t in map(Path, targets):
        for i in map(Path, inputs):
            if _same_file(t, i) or t.resolve() == i.resolve():
                raise FacerigError(f"{t}: is an input of this command ({i}); refusing to overwrite it")
        if t.exists() or t.is_symlink():
            if not t.is_file():
                raise FacerigError(f"{t}: exists and is not a regular file; refusing to replace it")
            if not force and not os.access(t, os.W_OK):
                raise FacerigError(f"{t}: is read-only; refusing to replace it (use --force)")


RIG_SUFFIX = ".rig.json"


def _units_arg(text: str | None):
    if text is None:
        return None
    try:
        return float(text)
    except ValueError:
        return text


def cmd_build(args) -> int:
    from rigs.face import build

    from .io import read_mesh
    out = Path(args.out)
    if not out.name.endswith(RIG_SUFFIX) or out.name == RIG_SUFFIX:
        raise FacerigError(f"{out}: a rig file name must end with {RIG_SUFFIX} (e.g. head{RIG_SUFFIX})")
    check_targets([out, Path(f"{out}.npz")], [args.mesh, args.landmarks], args.force)
    from .io import USD_EXTENSIONS
    mesh = read_mesh(args.mesh, prim=args.prim)
    units, up_axis = _units_arg(args.units), None
    if Path(args.mesh).suffix.lower() in USD_EXTENSIONS:
        from .usd import stage_info
        info = stage_info(args.mesh)
        up_axis = info["up_axis"]
        if units is None:
            units = info["meters_per_unit"]
    _progress(f"building the rig on {args.mesh} ({mesh.n_points} points, {mesh.n_faces} faces)")
    rig = build(mesh, args.landmarks, contact=not args.no_contact, untangle=not args.no_untangle,
                units=units, up_axis=up_axis)
    rig.save(args.out)
    _progress(f"wrote {args.out}")
    return 0


def _parse_set(items) -> dict[str, float]:
    values = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise FacerigError(f"--set expects name=value, got {item!r}")
        try:
            values[name] = float(value)
        except ValueError:
            raise FacerigError(f"--set {name}: {value!r} is not a number") from None
    return values


def _check_out_extension(path: Path) -> None:
    # Refuse an unknown format before the (slow) load and pose, not after.
    from .io import MESH_EXTENSIONS, USD_EXTENSIONS
    supported = MESH_EXTENSIONS + USD_EXTENSIONS
    if path.suffix.lower() not in supported:
        raise FacerigError(f"{path}: unknown mesh format {path.suffix!r}; supported: {', '.join(supported)}")


def cmd_pose(args) -> int:
    from rigs.face import load
    _check_out_extension(Path(args.out))
    names = args.expression or [None]
    if len(names) > 1 and Path(args.out).suffix.lower() not in (".usda", ".usdc", ".usd"):
        raise FacerigError(f"{args.out}: several --expression flags write one USD file (.usda, .usdc, .usd), "
                           "one time sample per expression")
    check_targets([Path(args.out)], [args.rig, f"{args.rig}.npz"], args.force)
    rig = load(args.rig)
    overrides = _parse_set(args.set)
    poses, nets = [], []
    for name in names:
        # A library expression, or (face rigs) an ARKit shape in either spelling.
        values = rig.expression_values(name) if name is not None else {}
        values.update(overrides)
        poses.append(np.array(rig.pose(**values)))
        nets.append(rig.curve_polylines())
    export_pose(rig, Path(args.out), poses, curves=nets)
    _progress(f"wrote {args.out}" + (f" ({len(poses)} time samples: {', '.join(names)})" if len(poses) > 1 else ""))
    return 0


def cmd_animate(args) -> int:
    from rigs.face import load
    from rigs.face.arkit import ARKIT, arkit_controls, canonical_name

    from .animation import ProgressBar, frames_from, read_arkit_csv, read_keys, write_frames
    from .io import USD_EXTENSIONS
    out = Path(args.out)
    if out.suffix.lower() not in USD_EXTENSIONS:
        raise FacerigError(f"{out}: animate writes USD; use one of {', '.join(USD_EXTENSIONS)}")
    check_targets([out], [args.rig, f"{args.rig}.npz", args.arkit or args.keys], args.force)
    if args.fps is not None and not (np.isfinite(args.fps) and args.fps > 0):
        raise FacerigError(f"--fps must be positive, got {args.fps:g}")
    # Read the animation before the (slower) rig, so a bad file fails at once.
    if args.arkit:
        take = read_arkit_csv(args.arkit, rename=lambda h: n if (n := canonical_name(h)) in ARKIT else None)
        if take.ignored:
            _progress(f"ignoring {len(take.ignored)} columns the face rig does not use: {', '.join(take.ignored)}")
        source = f"{args.arkit} ({take.duration:.2f} s at {take.rate:g} fps)"
    else:
        take = read_keys(args.keys)
        source = f"{args.keys} (frames {take.first:g}-{take.last:g} at {take.fps:g} fps)"
    rig = load(args.rig)
    frames, fps, start, lacking = frames_from(rig, take, args.fps, args.start, to_controls=arkit_controls)
    if lacking:
        _progress(f"ignoring controls this rig lacks: {', '.join(lacking)}")
    _progress(f"posing {len(frames)} frames at {fps:g} fps from {source}")
    bar = ProgressBar(len(frames)) if len(frames) >= 48 else None
    t0 = time.perf_counter()
    write_frames(out, rig, frames, fps=fps, start_frame=start, progress=bar.update if bar else None,
                 **usd_units(rig))
    if bar:
        bar.close()
    _progress(f"wrote {out}: frames {start}-{start + len(frames) - 1} at "
              f"{len(frames) / (time.perf_counter() - t0):.1f} frames/s (posed and written)")
    return 0


def cmd_fit(args) -> int:
    import json

    from rigs.face import load

    from .io import atomic_write, read_mesh
    rig = load(args.rig)
    target = read_mesh(args.target)
    if target.n_points != rig.mesh.n_points:
        raise FacerigError(f"{args.target}: {target.n_points} points, the rig's mesh has {rig.mesh.n_points}; "
                           "a fit target needs the rig's connectivity")
    controls = [c.strip() for c in args.controls.split(",") if c.strip()] if args.controls else None
    r = rig.fit(target.points, controls=controls)
    doc = {"format": "facerig.fit", "version": 1, "target": str(args.target), "values": r.values,
           "residual": r.residual, "start_residual": r.start_residual, "error": r.error,
           "evaluations": r.evaluations, "seconds": r.seconds}
    with atomic_write(args.out, "w") as f:
        json.dump(doc, f, indent=2)
        f.write("\n")
    _progress(f"fit {len(r.values)} controls in {r.seconds:.1f} s: residual {r.residual:.4g} "
              f"(rest {r.start_residual:.4g}), error over moved points {r.error:.3f}; wrote {args.out}")
    return 0


def cmd_info(args) -> int:
    from rigs.face import load
    rig = load(args.rig)
    m = rig.mesh
    print(f"mesh: {m.n_points} points, {m.n_faces} faces, {m.n_components} parts, "
          f"mean edge {m.mean_edge_length():.4g}")
    print(f"curvenet: {rig.curvenet.n_points} points, {len(rig.curvenet.curves)} curves "
          f"({', '.join(c.name for c in rig.curvenet.curves)})")
    print(f"maps: {', '.join(rig.curvenet.map_names)}; parts no curve reaches: {len(rig.binding.unreached)}")
    clean = [n for n in ("contact", "untangle") if n in rig.graph.nodes]
    print(f"graph: {len(rig.graph.nodes)} nodes, output {rig.output}; clean-up nodes: {', '.join(clean) or 'none'}")
    print("controls:")
    for c in rig.controls.values():
        print(f"  {c.name:22s} [{c.min:g}, {c.max:g}] default {c.default:g}")
    print(f"expressions: {', '.join(rig.expressions)}")
    return 0


def cmd_view(args) -> int:
    from .view import Viewer
    if args.rig:
        from rigs.face import load
        rig = load(args.rig)
    else:
        from rigs import default_face, default_landmarks
        from rigs.face import build
        _progress("building the rig on the built-in face")
        mesh = default_face(5000)
        rig = build(mesh, default_landmarks(mesh))
    values = {}
    if args.expression:
        values.update(rig.expression_values(args.expression))
    values.update(_parse_set(args.set))
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        _progress(f"warning: serving on {args.host}: the page has no authentication; anyone who "
                  "can reach this address can pose the rig and write into the export folder")
    viewer = Viewer(rig, host=args.host, port=args.port, export_dir=args.export_dir, values=values)
    _progress(f"facerig view: {viewer.url} (exports go to {Path(args.export_dir).resolve()}; Ctrl-C stops)")
    if not args.no_browser:
        import webbrowser
        webbrowser.open(viewer.url)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        _progress("stopping")
    finally:
        viewer.stop()
    return 0


def cmd_batch(args) -> int:
    from .batch import dashboard, local_client, print_report, read_jobs, require_distributed, run_batch
    require_distributed()
    jobs = read_jobs(args.jobs)
    if args.workers is not None and args.workers < 1:
        raise FacerigError(f"--workers must be at least 1, not {args.workers}")
    if args.chunk is not None and args.chunk < 1:
        raise FacerigError(f"--chunk must be at least 1, not {args.chunk}")
    cluster = None
    if args.scheduler:
        from distributed import Client
        try:
            client = Client(args.scheduler, timeout=args.connect_timeout)
        except OSError as e:
            raise FacerigError(f"cannot reach the Dask scheduler at {args.scheduler}: {e}") from None
    else:
        client, cluster = local_client(args.workers, args.threads_per_worker)
    try:
        link = dashboard(client)
        if link and not args.quiet:
            _progress(f"Dask dashboard: {link}")
        n = len(jobs.characters) * len(jobs.shots)

        def bar(msg: str) -> None:
            if args.quiet:
                return
            if msg.startswith("["):
                k = int(msg[1:msg.index("/")])
                width = 24
                fill = round(width * k / max(n, 1))
                msg = f"[{'#' * fill}{'.' * (width - fill)}] {msg}"
            _progress(msg)

        report = run_batch(jobs, args.out, client, chunk=args.chunk, progress=bar)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    print_report(report)
    return 0 if report.ok else 1


def parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    p = argparse.ArgumentParser(prog="facerig", description="Face rigs from curvenets.")
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="build the rig on ICT-FaceKit's head (or the built-in face), "
                                    "pose, export, render")
    d.add_argument("--out", default="facerig-demo", help="output folder (default facerig-demo)")
    d.add_argument("--face", choices=("ict", "builtin"),
                   help="ICT-FaceKit's neutral head (default) or the procedural built-in face")
    d.add_argument("--points", type=int,
                   help="resolution of the built-in face (default 5000; implies --face builtin)")
    d.set_defaults(run=cmd_demo)
    b = sub.add_parser("build", help="build a rig on a mesh from landmarks")
    b.add_argument("mesh")
    b.add_argument("--landmarks", required=True)
    b.add_argument("--out", required=True, help="rig file to write, NAME.rig.json (JSON + .npz)")
    b.add_argument("--no-contact", action="store_true",
                   help="leave out the lip-contact node (faster posing; lips may pass through each other)")
    b.add_argument("--no-untangle", action="store_true",
                   help="leave out the untangle node (faster posing; skin may fold through itself)")
    b.add_argument("--force", action="store_true", help="replace a read-only rig file")
    b.add_argument("--units", help="the mesh's units: mm, cm, dm, m, in, ft or metres per unit "
                   "(default: the landmarks file's units, USD's metersPerUnit, else cm)")
    b.add_argument("--prim", help="USD only: path of the mesh prim (needed when the stage has several)")
    b.set_defaults(run=cmd_build)
    q = sub.add_parser("pose", help="pose a rig and export the mesh")
    q.add_argument("rig")
    q.add_argument("--expression", action="append",
                   help="an expression of the rig; give several for one USD with a time sample each")
    q.add_argument("--set", action="append", metavar="NAME=VALUE")
    q.add_argument("--out", required=True, help=".usda/.usdc/.usd/.obj/.ply")
    q.add_argument("--force", action="store_true", help="replace a read-only output file")
    q.set_defaults(run=cmd_pose)
    a = sub.add_parser("animate", help="animate a rig from an ARKit / Live Link Face take or keyed curves into USD")
    a.add_argument("rig")
    src = a.add_mutually_exclusive_group(required=True)
    src.add_argument("--arkit", metavar="TAKE.csv", help="ARKit / Live Link Face blendshape CSV")
    src.add_argument("--keys", metavar="KEYS.json",
                     help='keyed controls {"fps": 24, "controls": {name: [[frame, value], ...]}}')
    a.add_argument("--out", required=True, help=".usda/.usdc/.usd")
    a.add_argument("--fps", type=float, help="output frame rate (default: the take's or the keys' own)")
    a.add_argument("--start", type=int, help="time code of the first frame (default 1, or the first key)")
    a.add_argument("--force", action="store_true", help="replace a read-only output file")
    a.set_defaults(run=cmd_animate)
    f = sub.add_parser("fit", help="fit a rig's controls to a target mesh of its connectivity")
    f.add_argument("rig")
    f.add_argument("--target", required=True, help="OBJ/PLY/USD mesh with the rig's points (a sculpt, a scan)")
    f.add_argument("--controls", help="comma-separated controls to fit (default: all)")
    f.add_argument("--out", required=True, help="JSON file for the fitted values and residual")
    f.set_defaults(run=cmd_fit)
    v = sub.add_parser("view", help="pose a rig in the browser (needs the view extra: viser)")
    v.add_argument("rig", nargs="?", help="rig file (default: the built-in face)")
    v.add_argument("--expression")
    v.add_argument("--set", action="append", metavar="NAME=VALUE")
    v.add_argument("--port", type=int, default=8080)
    v.add_argument("--host", default="127.0.0.1", help="address to listen on (default loopback only)")
    v.add_argument("--export-dir", default="facerig-exports", help="where 'export pose' writes")
    v.add_argument("--no-browser", action="store_true", help="do not open a browser")
    v.set_defaults(run=cmd_view)
    bt = sub.add_parser("batch", help="export many characters x shots on Dask")
    bt.add_argument("jobs", help="jobs file (JSON: characters and shots)")
    bt.add_argument("--out", required=True, help="output folder: <character>/<shot>.usdc")
    bt.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://HOST:PORT); "
                    "default: a local cluster")
    bt.add_argument("--workers", type=int, help="local worker processes (default: the core count)")
    bt.add_argument("--threads-per-worker", type=int, default=1)
    bt.add_argument("--chunk", type=int, help="frames per task (default: automatic)")
    bt.add_argument("--connect-timeout", type=float, default=10.0, help=argparse.SUPPRESS)
    bt.add_argument("--quiet", action="store_true", help="no progress bar")
    bt.set_defaults(run=cmd_batch)
    i = sub.add_parser("info", help="describe a rig")
    i.add_argument("rig")
    i.set_defaults(run=cmd_info)
    return p


def main(argv=None) -> int:
    """Run the command line; returns the exit status."""
    args = parser().parse_args(argv)
    try:
        return args.run(args)
    except FacerigError as e:
        if args.debug:
            raise
        print(f"facerig: error: {e}", file=sys.stderr)
        return 1
    except MemoryError:
        if args.debug:
            raise
        print("facerig: error: out of memory", file=sys.stderr)
        return 1
    except BrokenPipeError:
        # The reader went away (e.g. `facerig info RIG | head`): nothing to report.
        return 0
    except OSError as e:
        if args.debug:
            raise
        print(f"facerig: error: {e.strerror or e}: {e.filename or ''}".rstrip(": "), file=sys.stderr)
        return 1
