"""Render a headless picture of an exported ocean imported into Blender (PyPI `bpy`).

    .venv/bin/oceanwarp export-usd configs/default.yaml -o out/usd/ocean.usdc \\
        --frames 0 --grid 512 --extent 240 240
    .venv-blender/bin/python tools/blender_screenshot.py out/usd/ocean.usdc \\
        docs/blender_usd.png

The USD file is imported with `bpy.ops.wm.usd_import` as a DCC user would, then a
camera is aimed at the imported mesh from a three-quarter view above, a sun lamp and a
physical (Nishita) sky are added, and one frame is rendered with Cycles on the CPU (EEVEE and
Workbench need a GPU context, which a headless `bpy` does not have). The material is
the one the importer made from the file's UsdPreviewSurface.
"""

from __future__ import annotations

import argparse
import math
import sys


def _look_at(obj, target) -> None:
    from mathutils import Vector

    direction = Vector(target) - obj.location
    obj.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("usd", help="USD file from `oceanwarp export-usd`")
    ap.add_argument("png", help="output picture")
    ap.add_argument("--frame", type=int, help="frame to show (default: the first)")
    ap.add_argument("--size", type=int, nargs=2, default=(960, 540), metavar=("W", "H"))
    ap.add_argument("--samples", type=int, default=24, help="Cycles samples per pixel")
    ap.add_argument("--sun-elevation", type=float, default=22.0, help="[deg]")
    ap.add_argument("--sun-azimuth", type=float, default=200.0,
                    help="[deg] about Blender's +Z, from +X")
    args = ap.parse_args(argv)

    import bpy
    from mathutils import Vector

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.usd_import(filepath=args.usd)
    scene = bpy.context.scene
    scene.frame_set(scene.frame_start if args.frame is None else args.frame)
    mesh = next(o for o in scene.objects if o.type == "MESH")
    dg = bpy.context.evaluated_depsgraph_get()
    ev = mesh.evaluated_get(dg)
    corners = [ev.matrix_world @ Vector(c) for c in ev.bound_box]
    lo = Vector([min(c[i] for c in corners) for i in range(3)])
    hi = Vector([max(c[i] for c in corners) for i in range(3)])
    center, size = (lo + hi) / 2, max(hi.x - lo.x, hi.y - lo.y)

    cam_data = bpy.data.cameras.new("Camera")
    cam_data.lens = 35.0
    cam_data.clip_end = 10.0 * size
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = center + Vector((-0.42 * size, -0.62 * size, 0.16 * size))
    _look_at(cam, center + Vector((0.05 * size, 0.12 * size, -0.02 * size)))
    scene.camera = cam

    sun_data = bpy.data.lights.new("Sun", type="SUN")
    sun_data.energy = 4.0
    sun_data.angle = math.radians(0.53)
    sun = bpy.data.objects.new("Sun", sun_data)
    scene.collection.objects.link(sun)
    el, az = math.radians(args.sun_elevation), math.radians(args.sun_azimuth)
    sun.rotation_euler = (0.0, math.pi / 2 - el, az)  # -Z toward the ground

    world = bpy.data.worlds.new("Sky")
    world.use_nodes = True
    nodes, links = world.node_tree.nodes, world.node_tree.links
    sky = nodes.new("ShaderNodeTexSky")
    sky.sky_type = "NISHITA"
    sky.sun_elevation, sky.sun_rotation = el, az
    sky.sun_disc = False
    # Below the horizon the physical sky is dark ground: reflect the horizon instead
    # (the mesh is a finite patch, the sea would continue there).
    coords = nodes.new("ShaderNodeTexCoord")
    xyz = nodes.new("ShaderNodeSeparateXYZ")
    clamp = nodes.new("ShaderNodeMath")
    clamp.operation = "MAXIMUM"
    clamp.inputs[1].default_value = 0.02
    back = nodes.new("ShaderNodeCombineXYZ")
    links.new(coords.outputs["Generated"], xyz.inputs["Vector"])
    links.new(xyz.outputs["Z"], clamp.inputs[0])
    links.new(xyz.outputs["X"], back.inputs["X"])
    links.new(xyz.outputs["Y"], back.inputs["Y"])
    links.new(clamp.outputs["Value"], back.inputs["Z"])
    links.new(back.outputs["Vector"], sky.inputs["Vector"])
    bg = nodes["Background"]
    bg.inputs["Strength"].default_value = 0.35
    links.new(sky.outputs["Color"], bg.inputs["Color"])
    scene.world = world

    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = args.samples
    scene.cycles.use_denoising = True
    scene.render.resolution_x, scene.render.resolution_y = args.size
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "AgX"
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = args.png
    bpy.ops.render.render(write_still=True)
    print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
