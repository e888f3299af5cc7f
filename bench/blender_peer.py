"""The Blender peers of `make bench`, run by Blender's Python (bpy 4.2), never oceanwarp's.

    .venv-blender/bin/python bench/blender_peer.py ocean --n 256 --repeats 5
    .venv-blender/bin/python bench/blender_peer.py cycles --width 1920 --height 1080 \\
        --samples 4 --repeats 3

ocean: Blender's Ocean modifier on a plane in Generate mode, evaluated with its mesh
(displacement and normals, no foam, like oceanwarp's 1-cascade fields without the
foam history): the modifier's FFT grid is ``resolution^2`` per side in Blender 4.2
(`BKE_ocean_init_from_modifier` takes resolution * resolution), so N = 256 is
resolution 16 and N = 1024 resolution 32; the grid is checked from the vertex count
of the evaluated mesh. Each timing is one depsgraph evaluation at a new time (the
spectrum is built once, as oceanwarp's is); the first, which builds it, is excluded.

cycles: one Cycles CPU frame of a comparable ocean, the scene of configs/default.yaml
in Blender's Z-up world (x, -z, y): the Ocean modifier mesh (resolution 16, 400 m
patch, wind 10 m/s, choppiness 1) repeated 3 x 3 (1.2 km square; the world beyond), a
Glass BSDF water (Beckmann,
roughness 0.08, IOR 1.333), a Nishita sky world and a sun lamp at elevation 25 deg,
azimuth -80 deg, the camera at (0, 6, 0) looking at (0, 2.5, -100) with a 50 deg
vertical fov. Samples = spp, adaptive sampling, denoising and light tree off, every
CPU thread, default light paths; the time of `bpy.ops.render.render()` (scene sync,
BVH and the path tracing) after one warm-up render.

Prints one JSON line. Timings are wall seconds of this process, on the same machine
and in the same `make bench` run as oceanwarp's rows, for the ratio oceanwarp / peer.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time

import bpy


def _clear() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _ocean_object(resolution: int, size_m: float = 400.0, repeat: int = 1):
    mesh = bpy.data.meshes.new("OceanPlane")
    obj = bpy.data.objects.new("Ocean", mesh)
    bpy.context.scene.collection.objects.link(obj)
    mod = obj.modifiers.new("Ocean", "OCEAN")
    mod.geometry_mode = "GENERATE"
    mod.resolution = resolution
    mod.viewport_resolution = resolution
    mod.spatial_size = int(size_m)
    mod.size = 1.0
    mod.repeat_x = repeat
    mod.repeat_y = repeat
    mod.wind_velocity = 10.0
    mod.choppiness = 1.0
    mod.wave_alignment = 0.0
    mod.use_normals = True
    mod.use_foam = False
    mod.random_seed = 7
    return obj, mod


def bench_ocean(n: int, repeats: int) -> dict:
    _clear()
    resolution = int(round(math.sqrt(n)))
    if resolution * resolution != n:
        raise SystemExit(f"N = {n} is not a square of an Ocean modifier resolution")
    obj, mod = _ocean_object(resolution)
    times = []
    verts = 0
    for i in range(repeats + 1):
        mod.time = 1.0 + 0.37 * i
        t0 = time.perf_counter()
        dg = bpy.context.evaluated_depsgraph_get()
        dg.update()
        ev = obj.evaluated_get(dg)
        verts = len(ev.data.vertices)
        dt = time.perf_counter() - t0
        if i:
            times.append(dt)
    side = int(round(math.sqrt(verts)))
    return {"peer": f"Blender {bpy.app.version_string} Ocean modifier", "n": n,
            "resolution": resolution, "vertices": verts, "grid_side": side,
            "median_ms": 1e3 * statistics.median(times), "min_ms": 1e3 * min(times),
            "max_ms": 1e3 * max(times), "repeats": repeats}


def _look_at(obj, target) -> None:
    from mathutils import Vector

    d = Vector(target) - obj.location
    obj.rotation_euler = d.to_track_quat("-Z", "Y").to_euler()


def _yup(p):
    """oceanwarp's Y-up world (x, y, z) -> Blender's Z-up (x, -z, y)."""
    return (p[0], -p[2], p[1])


def _cycles_scene(width: int, height: int, samples: int) -> None:
    _clear()
    scene = bpy.context.scene
    obj, _mod = _ocean_object(16, repeat=3)
    # the 3 x 3 tiles span x, y in [-200, 1000] m: centred across the view, the camera
    # (at the origin, looking along +y) 200 m from the near edge, 1 km from the far one
    obj.location = (-400.0, 0.0, 0.0)
    mat = bpy.data.materials.new("Water")
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    glass = nt.nodes.new("ShaderNodeBsdfGlass")
    glass.distribution = "BECKMANN"
    glass.inputs["Roughness"].default_value = 0.08
    glass.inputs["IOR"].default_value = 1.333
    glass.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(glass.outputs["BSDF"], out.inputs["Surface"])
    absorb = nt.nodes.new("ShaderNodeVolumeAbsorption")
    absorb.inputs["Color"].default_value = (0.1, 0.4, 0.45, 1.0)
    absorb.inputs["Density"].default_value = 0.2
    nt.links.new(absorb.outputs["Volume"], out.inputs["Volume"])
    obj.data.materials.append(mat)

    world = bpy.data.worlds.new("Sky")
    scene.world = world
    world.use_nodes = True
    wt = world.node_tree
    wt.nodes.clear()
    sky = wt.nodes.new("ShaderNodeTexSky")
    sky.sky_type = "NISHITA"
    sky.sun_elevation = math.radians(25.0)
    # oceanwarp azimuth from +X toward +Z; Blender's sun rotation about +Z from +Y (north)
    sky.sun_rotation = math.radians(-80.0 + 90.0)
    bg = wt.nodes.new("ShaderNodeBackground")
    wout = wt.nodes.new("ShaderNodeOutputWorld")
    wt.links.new(sky.outputs["Color"], bg.inputs["Color"])
    wt.links.new(bg.outputs["Background"], wout.inputs["Surface"])

    sun_data = bpy.data.lights.new("Sun", "SUN")
    sun_data.energy = 3.0
    sun_data.angle = math.radians(0.53)
    sun = bpy.data.objects.new("Sun", sun_data)
    scene.collection.objects.link(sun)
    el, az = math.radians(25.0), math.radians(-80.0)
    to_sun = _yup((math.cos(el) * math.cos(az), math.sin(el), math.cos(el) * math.sin(az)))
    from mathutils import Vector

    sun.rotation_euler = Vector(to_sun).to_track_quat("Z", "Y").to_euler()

    cam_data = bpy.data.cameras.new("Camera")
    cam_data.sensor_fit = "VERTICAL"
    cam_data.angle_y = math.radians(50.0)
    cam_data.clip_end = 20000.0
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = _yup((0.0, 6.0, 0.0))
    _look_at(cam, _yup((0.0, 2.5, -100.0)))
    scene.camera = cam

    scene.render.engine = "CYCLES"
    scene.render.resolution_x = width
    scene.render.resolution_y = height
    scene.render.resolution_percentage = 100
    scene.render.threads_mode = "AUTO"
    c = scene.cycles
    c.device = "CPU"
    c.samples = samples
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.use_light_tree = False
    c.seed = 0
    c.pixel_filter_type = "BOX"
    c.filter_width = 1.0


def bench_cycles(width: int, height: int, samples: int, repeats: int) -> dict:
    _cycles_scene(width, height, samples)
    bpy.ops.render.render()  # warm-up: kernels, the ocean, textures
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        bpy.ops.render.render()
        times.append(time.perf_counter() - t0)
    return {"peer": f"Blender {bpy.app.version_string} Cycles CPU", "width": width,
            "height": height, "samples": samples,
            "threads": bpy.context.scene.render.threads,
            "median_ms": 1e3 * statistics.median(times), "min_ms": 1e3 * min(times),
            "max_ms": 1e3 * max(times), "repeats": repeats}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--" in argv:
        argv = argv[argv.index("--") + 1:]
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    o = sub.add_parser("ocean")
    o.add_argument("--n", type=int, required=True)
    o.add_argument("--repeats", type=int, default=5)
    c = sub.add_parser("cycles")
    c.add_argument("--width", type=int, required=True)
    c.add_argument("--height", type=int, required=True)
    c.add_argument("--samples", type=int, required=True)
    c.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    if a.what == "ocean":
        res = bench_ocean(a.n, a.repeats)
    else:
        res = bench_cycles(a.width, a.height, a.samples, a.repeats)
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
