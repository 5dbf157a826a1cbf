"""A face rig in the browser: sliders, expressions, weight maps, the curvenet, export.

:class:`Viewer` serves a local page (`viser <https://viser.studio>`_: a
maintained three.js viewer driven from Python over a websocket) showing the
posed mesh. Every control is a slider; a move re-poses through the rig's
graph, so only the nodes downstream of that control recompute, and the new
points replace the old ones on the page without a reload. The page also picks
expressions, overlays a weight map (white to red, as the talk's Figure 2) and
the curvenet (hand-set points red, auto-smoothed points white), edits the
remap splines' keys as numbers (no refactorization: remaps sit after the
solve), reports the last pose's time and exports the pose to USD or OBJ,
written atomically exactly as ``facerig pose`` writes it.

viser is an optional dependency (``pip install ".[view]"``).
"""

from __future__ import annotations

import contextlib
import io
import socket
import threading
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .errors import FacerigError
from .remap import RemapNode, RemapSpline

MAP_CHOICES = ("off", "u", "v", "radial", "depth")
_SKIN = (214, 168, 146)
_PARTS = (235, 232, 222)
_BASES = ("constant", "linear", "catmull_rom", "monotone_cubic", "smooth")


def white_to_red(values: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """Colours of a weight map: white at ``lo``, full red at ``hi`` (the talk's Figure 2).

    Parameters
    ----------
    values : (N,) array
        The map.
    lo, hi : float, optional
        The range shown (default: the values' own range).

    Returns
    -------
    (N, 3) uint8 array

    Examples
    --------
    >>> white_to_red(np.array([0.0, 0.5, 1.0])).tolist()
    [[255, 255, 255], [236, 128, 128], [216, 0, 0]]
    """
    v = np.asarray(values, dtype=float)
    lo = float(np.nanmin(v)) if lo is None else lo
    hi = float(np.nanmax(v)) if hi is None else hi
    t = np.clip((v - lo) / (hi - lo if hi > lo else 1.0), 0.0, 1.0)
    t = np.nan_to_num(t)
    white, red = np.array([255.0, 255.0, 255.0]), np.array([216.0, 0.0, 0.0])
    return np.rint(white + t[:, None] * (red - white)).astype(np.uint8)


def control_groups(names) -> dict[str, list[str]]:
    """Sort control names into the page's folders: jaw, lips, corners, other.

    Examples
    --------
    >>> control_groups(["jaw_open", "smile_l", "pucker", "blink"])
    {'jaw': ['jaw_open'], 'lips': ['pucker'], 'corners': ['smile_l'], 'other': ['blink']}
    """
    corners = ("smile", "frown", "dimple", "mouth_side", "lip_stretch")
    lips = ("lip", "pucker", "funnel", "roll", "shrug", "press", "seal", "upper_", "lower_")
    groups: dict[str, list[str]] = {"jaw": [], "lips": [], "corners": [], "other": []}
    for n in names:
        if n.startswith("jaw"):
            groups["jaw"].append(n)
        elif n.startswith(corners):
            groups["corners"].append(n)
        elif any(k in n for k in lips):
            groups["lips"].append(n)
        else:
            groups["other"].append(n)
    return {k: v for k, v in groups.items() if v}


def check_port_free(host: str, port: int) -> None:
    """Refuse a port another program listens on (viser would silently take the next one).

    Raises
    ------
    FacerigError
        Naming the host and port.
    """
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError as e:
            raise FacerigError(f"cannot serve on {host}:{port}: {e.strerror or e} "
                               f"(is another viewer running? choose another --port)") from None


def free_port(host: str = "127.0.0.1") -> int:
    """A port the system says is free now (for tests and ``--port 0``)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


class Viewer:
    """Serve a face rig's page.

    Parameters
    ----------
    rig : rigs.face.FaceRig
        The rig (anything with ``controls``, ``expressions``, ``pose``, ``mesh``,
        ``curvenet``, ``parametrization``, ``remap`` / ``set_remap`` and ``graph``).
    host, port : str, int
        Where to listen (default loopback only).
    export_dir : path
        Where "export pose" writes (``pose_NNN.usda`` / ``.obj``).
    values : mapping of str to float, optional
        The starting pose.

    Examples
    --------
    >>> from rigs import default_face, default_landmarks
    >>> from rigs.face import build
    >>> mesh = default_face(1500)
    >>> viewer = Viewer(build(mesh, default_landmarks(mesh)), port=free_port(), export_dir="/tmp")
    >>> viewer.set_control("jaw_open", 0.5); viewer.values["jaw_open"]
    0.5
    >>> viewer.stop()
    """

    def __init__(self, rig, *, host: str = "127.0.0.1", port: int = 8080, export_dir=".",
                 values: Mapping[str, float] | None = None):
        try:
            import viser
        except ImportError:
            raise FacerigError("the viewer needs viser: pip install \"facerig[view]\" "
                               "(or pip install viser)") from None
        check_port_free(host, port)
        self.rig = rig
        self.export_dir = Path(export_dir)
        self.values = {c.name: c.default for c in rig.controls.values()}
        for k, v in (values or {}).items():
            self.values[k] = rig._control(k).check(v)
        self.last_pose_ms = 0.0
        #: re-poses sent to the page, and when the last one was sent (``time.perf_counter``)
        self.updates, self.last_update = 0, 0.0
        #: when the last slider message reached the server (``time.perf_counter``)
        self.last_event = 0.0
        self.exports: list[Path] = []
        self._lock = threading.RLock()
        self._quiet = False
        # viser prints a banner and a goodbye through rich; the CLI prints its own line.
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=host, port=port, label="facerig", verbose=False)
        self.host, self.port = host, port
        self._setup_scene()
        self._setup_gui()
        self.repose()

    # -- scene ---------------------------------------------------------------

    @property
    def url(self) -> str:
        """The page's address."""
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{host}:{self.port}/"

    def _setup_scene(self) -> None:
        mesh = self.rig.mesh
        tri, _ = mesh.triangles
        comp = mesh.components
        skin_label = np.bincount(comp).argmax()
        on_skin = comp[tri[:, 0]] == skin_label
        self._tri = {"skin": tri[on_skin].astype(np.uint32), "parts": tri[~on_skin].astype(np.uint32)}
        self._maps = {k: np.asarray(v, dtype=float) for k, v in self.rig.parametrization.items()}
        lo, hi = mesh.points.min(0), mesh.points.max(0)
        self._scale = float(np.linalg.norm(hi - lo))
        sc = self.server.scene
        sc.set_up_direction("+y")
        self._frame_camera()
        self._handles = {}
        if len(self._tri["parts"]):
            self._handles["parts"] = sc.add_mesh_simple(
                "/face/parts", mesh.points.astype(np.float32), self._tri["parts"], color=_PARTS,
                side="double", cast_shadow=False, receive_shadow=False)
        self._map_handle = None
        self._net_handles: dict[str, object] = {}

    def _frame_camera(self) -> None:
        """Look at the face from the front (+z), framing the region around the mouth."""
        mesh = self.rig.mesh
        region = getattr(self.rig, "face_region", None)
        faces = region() if region is not None else np.ones(mesh.n_faces, dtype=bool)
        corner_face = np.repeat(np.arange(mesh.n_faces), mesh.face_counts)
        pts = mesh.points[np.unique(mesh.face_indices[faces[corner_face]])]
        lo, hi = pts.min(0), pts.max(0)
        centre = (lo + hi) / 2
        size = float(max(hi[0] - lo[0], hi[1] - lo[1]))
        cam = self.server.initial_camera
        cam.fov = np.radians(40.0)
        cam.look_at = tuple(centre)
        cam.up = (0.0, 1.0, 0.0)
        cam.position = tuple(centre + np.array([0.0, 0.0, hi[2] - centre[2] + 1.6 * size]))

    def _skin_mesh(self, points: np.ndarray) -> None:
        sc = self.server.scene
        name = self.map_name
        if name == "off":
            if self._map_handle is not None:
                self._map_handle.remove()
                self._map_handle = None
            h = self._handles.get("skin")
            if h is None:
                self._handles["skin"] = sc.add_mesh_simple(
                    "/face/skin", points.astype(np.float32), self._tri["skin"], color=_SKIN,
                    side="double", cast_shadow=False, receive_shadow=False)
            else:
                h.vertices = points.astype(np.float32)
            return
        import trimesh
        if "skin" in self._handles:
            self._handles.pop("skin").remove()
        colours = white_to_red(self._maps[name])
        tm = trimesh.Trimesh(points, self._tri["skin"], vertex_colors=colours, process=False)
        tm.vertex_normals  # computed now, so the glTF carries them and the page shades smoothly
        self._map_handle = sc.add_mesh_trimesh("/face/skin_map", tm, cast_shadow=False,
                                               receive_shadow=False)

    def _curvenet(self) -> None:
        sc = self.server.scene
        if not self.show_net:
            for h in self._net_handles.values():
                h.remove()
            self._net_handles = {}
            return
        segs = [np.stack([p[:-1], p[1:]], 1) for p in self.rig.curve_polylines() if len(p) > 1]
        seg = np.concatenate(segs).astype(np.float32)
        net = self.rig.curvenet
        cp = np.asarray(self.rig.graph.get("poser.control_points"), dtype=np.float32)
        map_name = self.map_name if self.map_name != "off" else net.map_names[0]
        hand = np.zeros(len(cp), dtype=bool)
        hand[list(net.set_values(map_name))] = True
        colours = np.where(hand[:, None], np.array([[200, 0, 0]]), np.array([[255, 255, 255]]))
        colours = colours.astype(np.uint8)
        if self._net_handles:
            # in place: the page keeps its scene nodes and only takes the new positions
            self._net_handles["curves"].points = seg
            self._net_handles["points"].points = cp
            self._net_handles["points"].colors = colours
            return
        self._net_handles["curves"] = sc.add_line_segments(
            "/net/curves", seg, colors=(40, 40, 40), thickness=2.0, thickness_units="screen")
        self._net_handles["points"] = sc.add_point_cloud(
            "/net/points", cp, colors=colours, point_size=self._scale * 0.004, point_shape="circle")

    # -- posing --------------------------------------------------------------

    def repose(self) -> np.ndarray:
        """Pose the rig at the current values and update the page; returns the points."""
        with self._lock:
            t0 = time.perf_counter()
            points = np.asarray(self.rig.pose(**self.values))
            self.last_pose_ms = (time.perf_counter() - t0) * 1e3
            self.points = points
            with self.server.atomic():
                if "parts" in self._handles:
                    self._handles["parts"].vertices = points.astype(np.float32)
                self._skin_mesh(points)
                self._curvenet()
                self._readout.value = f"{self.last_pose_ms:.1f} ms"
            self.updates += 1
            self.last_update = time.perf_counter()
            return points

    def set_control(self, name: str, value: float) -> None:
        """Set a control (as a slider move does) and re-pose."""
        with self._lock:
            v = self.rig._control(name).check(value)
            self.values[name] = v
            self._quiet = True
            try:
                self._sliders[name].value = v
            finally:
                self._quiet = False
            self.repose()

    def set_expression(self, name: str) -> None:
        """Move every slider to an expression (controls it does not name to their defaults)."""
        with self._lock:
            vals = {c.name: c.default for c in self.rig.controls.values()}
            vals.update(self.rig.expression_values(name))
            self._set_all(vals)

    def reset(self) -> None:
        """Every control back to its default."""
        self._set_all({c.name: c.default for c in self.rig.controls.values()})

    def _set_all(self, vals: Mapping[str, float]) -> None:
        with self._lock:
            self.values.update(vals)
            self._quiet = True
            try:
                for k, v in vals.items():
                    self._sliders[k].value = v
            finally:
                self._quiet = False
            self.repose()

    def set_map(self, name: str) -> None:
        """Overlay a weight map on the skin (``"off"`` for none)."""
        with self._lock:
            if name != "off" and name not in self._maps:
                raise FacerigError(f"no weight map {name!r}; maps: off, {', '.join(self._maps)}")
            self.map_name = name
            self._colour_bar.content = self._colour_bar_text()
            if self._overlay.value != name:
                self._quiet = True
                try:
                    self._overlay.value = name
                finally:
                    self._quiet = False
            self.repose()

    def export(self, fmt: str = "usda") -> Path:
        """Write the current pose to ``export_dir`` (USD or OBJ), as ``facerig pose`` would."""
        from .cli import export_pose
        if fmt not in ("usda", "usdc", "obj", "ply"):
            raise FacerigError(f"export format must be usda, usdc, obj or ply, not {fmt!r}")
        with self._lock:
            self.export_dir.mkdir(parents=True, exist_ok=True)
            k = len(self.exports)
            path = self.export_dir / f"pose_{k:03d}.{fmt}"
            while path.exists():
                k += 1
                path = self.export_dir / f"pose_{k:03d}.{fmt}"
            export_pose(self.rig, path, np.asarray(self.points))
            self.exports.append(path)
            self._export_path.value = str(path)
            return path

    def set_remap_key(self, name: str, index: int, position: float | None = None,
                      value: float | None = None, basis: str | None = None) -> None:
        """Edit one key of a remap spline and re-pose (no refactorization)."""
        with self._lock:
            keys = [list(k) for k in self.rig.remap(name).keys]
            if not 0 <= index < len(keys):
                raise FacerigError(f"remap {name!r} has {len(keys)} keys, no key {index}")
            for j, new in enumerate((position, value, basis)):
                if new is not None:
                    keys[index][j] = new
            self.rig.set_remap(name, RemapSpline([tuple(k) for k in keys]))
            self.repose()

    # -- page ----------------------------------------------------------------

    def _setup_gui(self) -> None:
        gui = self.server.gui
        rig = self.rig
        self._readout = gui.add_text("last pose", initial_value="", disabled=True)
        self._sliders = {}
        for group, names in control_groups(list(rig.controls)).items():
            with gui.add_folder(group):
                for n in names:
                    c = rig.controls[n]
                    s = gui.add_slider(n, min=c.min, max=c.max, step=(c.max - c.min) / 100,
                                       initial_value=self.values[n],
                                       hint=f"{c.doc + ' ' if c.doc else ''}[{c.min:g}, {c.max:g}]")
                    s.on_update(self._slider_moved(n))
                    self._sliders[n] = s
        with gui.add_folder("expressions"):
            pick = gui.add_dropdown("expression", options=["—", *rig.expressions], initial_value="—")

            @pick.on_update
            def _(_event) -> None:
                if pick.value != "—":
                    self.set_expression(pick.value)

            gui.add_button("reset").on_click(lambda _e: self.reset())
        with gui.add_folder("display"):
            self.map_name = "off"
            self.show_net = True
            maps = [m for m in MAP_CHOICES if m == "off" or m in self._maps]
            overlay = gui.add_dropdown("weight map", options=maps, initial_value="off")
            self._colour_bar = gui.add_markdown("")

            self._overlay = overlay
            overlay.on_update(lambda _e: self.set_map(overlay.value))

            net = gui.add_checkbox("curvenet", initial_value=True)

            @net.on_update
            def _(_event) -> None:
                with self._lock:
                    self.show_net = net.value
                    self.repose()

        with gui.add_folder("export"):
            self._export_path = gui.add_text("written", initial_value="", disabled=True)
            gui.add_button("export pose (USD)").on_click(lambda _e: self.export("usda"))
            gui.add_button("export pose (OBJ)").on_click(lambda _e: self.export("obj"))
        with gui.add_folder("remap splines", expand_by_default=False):
            self._remap_error = gui.add_markdown("")
            for name, node in rig.graph.nodes.items():
                if isinstance(node, RemapNode):
                    self._remap_gui(name)

    def _colour_bar_text(self) -> str:
        if self.map_name == "off":
            return ""
        v = self._maps[self.map_name]
        return (f"**{self.map_name}**: {np.nanmin(v):.2f} "
                "<span style='background:linear-gradient(90deg,#fff,#d80000);"
                "display:inline-block;width:60%;height:0.8em;border:1px solid #999'></span> "
                f"{np.nanmax(v):.2f}")

    def _remap_gui(self, name: str) -> None:
        gui = self.server.gui
        with gui.add_folder(name, expand_by_default=False):
            for i, (pos, val, basis) in enumerate(self.rig.remap(name).keys):
                p = gui.add_number(f"key {i} position", initial_value=float(pos), step=0.01)
                v = gui.add_number(f"key {i} value", initial_value=float(val), step=0.01)
                b = gui.add_dropdown(f"key {i} basis", options=_BASES, initial_value=basis)
                p.on_update(self._remap_edited(name, i, "position", p))
                v.on_update(self._remap_edited(name, i, "value", v))
                b.on_update(self._remap_edited(name, i, "basis", b))

    def _remap_edited(self, name: str, index: int, field: str, handle):
        def callback(_event) -> None:
            try:
                self.set_remap_key(name, index, **{field: handle.value})
                self._remap_error.content = ""
            except FacerigError as e:
                self._remap_error.content = f"**{name}**: {e}"
        return callback

    def _slider_moved(self, name: str):
        def callback(_event) -> None:
            if self._quiet:
                return
            self.last_event = time.perf_counter()
            with self._lock:
                self.values[name] = self.rig._control(name).check(self._sliders[name].value)
                self.repose()
        return callback

    def stop(self) -> None:
        """Stop serving."""
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()
