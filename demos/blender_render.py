"""Render meshes side by side with Blender (bpy), headless, Cycles on the CPU: how we look at
the rig's shapes beside artist sculpts in a real renderer.

bpy is not a dependency of facerig: put Blender's Python module in a virtual environment of its
own (``python3 -m venv bpyenv && bpyenv/bin/pip install bpy``, about 370 MB, Python 3.11).

Usage (from any folder):
  bpyenv/bin/python demos/blender_render.py A.obj B.obj [C.usda ...] --out cmp.png
      [--view front|three_quarter|side] [--center X,Y,Z] [--size S] [--res 900] [--samples 16]
      [--frame N]

Inputs are in the mesh's own coordinates (+y up, face looking down +z, as facerig
and ICT use). Each input is placed side by side (offset in x), all seen from the
same orthographic camera. --center/--size choose the framed region of EACH panel in
mesh coordinates (e.g. ICT's mouth: --center 0,-4.5,9 --size 9); default: the whole
first mesh. USD inputs: --frame picks the time sample (default: the first).
Renders take ~5-30 s depending on --res and --samples (2 cores shared: keep them small).
"""

import argparse
import math
import sys

import bpy
import numpy as np
from mathutils import Vector


def parse():
    argv = sys.argv[1:]
    p = argparse.ArgumentParser()
    p.add_argument("inputs", nargs="+")
    p.add_argument("--out", required=True)
    p.add_argument("--view", default="front", choices=["front", "three_quarter", "side"])
    p.add_argument("--center", default=None)
    p.add_argument("--size", type=float, default=None)
    p.add_argument("--res", type=int, default=700, help="height of one panel in pixels")
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--frame", type=float, default=None)
    return p.parse_args(argv)


def clear():
    bpy.ops.wm.read_factory_settings(use_empty=True)


def import_one(path, frame):
    before = set(bpy.data.objects)
    if path.lower().endswith(".obj"):
        bpy.ops.wm.obj_import(filepath=path, forward_axis="NEGATIVE_Z", up_axis="Y")
    elif path.lower().endswith(".ply"):
        bpy.ops.wm.ply_import(filepath=path, forward_axis="NEGATIVE_Z", up_axis="Y")
    else:
        bpy.ops.wm.usd_import(filepath=path, import_cameras=False, import_lights=False,
                              import_materials=False)
        if frame is not None:
            bpy.context.scene.frame_set(int(frame))
    objs = [o for o in bpy.data.objects if o not in before and o.type == "MESH"]
    return objs


def skin_material():
    m = bpy.data.materials.new("skin")
    m.use_nodes = True
    b = m.node_tree.nodes["Principled BSDF"]
    b.inputs["Base Color"].default_value = (0.80, 0.62, 0.52, 1)
    b.inputs["Roughness"].default_value = 0.55
    if "Subsurface Weight" in b.inputs:
        b.inputs["Subsurface Weight"].default_value = 0.0
    return m


def world_bbox(objs):
    pts = []
    for o in objs:
        dg = bpy.context.evaluated_depsgraph_get()
        eo = o.evaluated_get(dg)
        me = eo.to_mesh()
        co = np.empty(len(me.vertices) * 3)
        me.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3)
        M = np.array(o.matrix_world)
        co = co @ M[:3, :3].T + M[:3, 3]
        pts.append(co)
        eo.to_mesh_clear()
    pts = np.concatenate(pts)
    return pts.min(0), pts.max(0)


def main():
    a = parse()
    clear()
    scene = bpy.context.scene
    mat = skin_material()
    groups = []
    for path in a.inputs:
        objs = import_one(path, a.frame)
        if not objs:
            sys.exit(f"render.py: no mesh in {path}")
        for o in objs:
            o.data.materials.clear()
            o.data.materials.append(mat)
            for poly in o.data.polygons:
                poly.use_smooth = True
        groups.append(objs)
    # mesh coords (x, y, z) -> blender (x, -z, y)
    lo, hi = world_bbox(groups[0])
    if a.center:
        cx, cy, cz = (float(v) for v in a.center.split(","))
        center = Vector((cx, -cz, cy))
    else:
        center = Vector(((lo + hi) / 2).tolist())
    size = a.size if a.size else float(max(hi[0] - lo[0], hi[2] - lo[2])) * 1.05
    gap = size * 1.0
    yaw = {"front": 0.0, "three_quarter": math.radians(35), "side": math.radians(90)}[a.view]
    c, s_ = math.cos(-yaw), math.sin(-yaw)
    rc = Vector((c * center.x - s_ * center.y, s_ * center.x + c * center.y, center.z))
    for i, objs in enumerate(groups):
        for o in objs:
            # turn the mesh about the vertical through `center`, then shift it to panel i
            o.rotation_euler.z = -yaw
            o.location = center - rc + Vector((i * gap, 0, 0))
    n = len(groups)
    cam_data = bpy.data.cameras.new("cam")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = size * n
    cam = bpy.data.objects.new("cam", cam_data)
    scene.collection.objects.link(cam)
    scene.camera = cam
    mid = center + Vector(((n - 1) * gap / 2, 0, 0))
    d = size * 20
    cam.location = mid + Vector((0, -d, 0))
    cam.rotation_euler = (math.radians(90), 0, 0)
    cam_data.clip_end = d * 4
    for name, energy, rot in (("key", 2.2, (50, 0, -35)), ("fill", 0.8, (70, 0, 50)),
                              ("rim", 1.2, (120, 0, 180))):
        ld = bpy.data.lights.new(name, "SUN")
        ld.energy = energy
        lo_ = bpy.data.objects.new(name, ld)
        lo_.rotation_euler = tuple(math.radians(v) for v in rot)
        scene.collection.objects.link(lo_)
    world = bpy.data.worlds.new("w")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.18, 0.19, 0.21, 1)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.6
    scene.world = world
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = a.samples
    scene.cycles.use_denoising = True
    scene.render.resolution_y = a.res
    scene.render.resolution_x = a.res * n
    scene.render.film_transparent = False
    scene.render.filepath = a.out
    scene.render.image_settings.file_format = "PNG"
    bpy.ops.render.render(write_still=True)
    print("wrote", a.out)


main()
