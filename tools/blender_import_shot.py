"""Import an `oceanwarp export-usd --shot` stage into Blender and complete the shot.

    .venv-blender/bin/python tools/blender_import_shot.py SHOT.usd \\
        [--render OUT.exr --size WxH --samples N --frame F] [--save SHOT.blend]
    blender -b --python tools/blender_import_shot.py -- SHOT.usd [...]

Blender's own USD importer (4.2) reads the mesh (with its primvars as attributes), the
camera, the lights and the objects with their UsdPreviewSurface materials. What it
leaves out or changes is completed here from the stage itself (the camera's
``userProperties:oceanwarp:*``, which Blender imports as custom properties of the
camera data):

- the scene camera, the render resolution, the frame range and the frame rate (the
  importer sets none of them from UsdRenderSettings or the stage's rate);
- the sun lamp: strength = the sun's normal irradiance in the renderer's units (1 =
  E0) and its colour, angle = the sun's angular diameter (Blender 4.2's importer makes
  a normalised DistantLight 4x too strong and its angle twice the authored diameter);
- the world: the dome's latlong HDRI (OpenEXR orientation, as USD's DomeLight reads
  it) as an Environment Texture rotated +90 deg about Z, which puts the image centre
  (USD +Z, -Y in Blender's Z-up world) where it belongs; strength 1, so world radiance
  is the HDRI's, in the same units as the sun;
- the water: a transmissive dielectric (a Glass BSDF with a Beckmann lobe -- the sea's
  unresolved slopes are Gaussian -- the stage's ior, roughness from the per-vertex
  ``roughness`` attribute where the mesh has one)
  over a homogeneous volume with the water's absorption and scattering coefficients
  (Volume Absorption + Volume Scatter), so light that enters the sea is absorbed or
  scattered back as in deep water.

With ``--render`` one frame is rendered with Cycles (CPU, box pixel filter 1 px, no
denoising, no clamping, fixed seed) to a linear 32-bit EXR: the same units as
``oceanwarp render``'s EXR. The last line of stdout is a JSON report of what was found.

Runs with Blender's Python, never imports oceanwarp (nor pxr, which bpy does not ship).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

PROPERTY_PREFIX = "oceanwarp:"
WATER_DISTRIBUTION = os.environ.get("OCEANWARP_WATER_DISTRIBUTION", "BECKMANN")
"""Microfacet distribution of the water's Glass BSDF (BECKMANN, GGX or MULTI_GGX)."""
DOME_ROTATION_Z_DEG = 90.0
"""Rotation of the latlong lookup about Blender's Z: Cycles' equirectangular centre
(u = 0.5) looks along +X, OpenEXR's along USD +Z, which is Blender's -Y."""


def _args(argv):
    if "--" in argv:
        argv = argv[argv.index("--") + 1:]
    ap = argparse.ArgumentParser(prog="blender_import_shot.py",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("usd", help="the stage written by oceanwarp export-usd --shot")
    ap.add_argument("--render", metavar="OUT.exr", help="render one frame to this EXR")
    ap.add_argument("--size", metavar="WxH", help="render size (default: the stage's)")
    ap.add_argument("--samples", type=int, default=32, help="Cycles samples (default 32)")
    ap.add_argument("--frame", type=int, help="frame to render (default: the first)")
    ap.add_argument("--save", metavar="FILE.blend", help="save the completed scene")
    args = ap.parse_args(argv)
    if args.size:
        try:
            w, h = (int(x) for x in args.size.lower().split("x"))
            if w < 1 or h < 1:
                raise ValueError
        except ValueError:
            ap.error(f"--size: expected WxH, got {args.size!r}")
        args.size = (w, h)
    if args.samples < 1:
        ap.error(f"--samples: must be >= 1, got {args.samples}")
    if not os.path.isfile(args.usd):
        ap.error(f"{args.usd}: no such file")
    return args


def _props(cam) -> dict:
    """The camera's oceanwarp properties; vectors come as NAME_0, NAME_1, ... (Blender
    imports scalar user properties only) and are gathered into lists."""
    flat = {k[len(PROPERTY_PREFIX):]: v for k, v in cam.data.items()
            if k.startswith(PROPERTY_PREFIX)}
    out = {}
    for key, value in flat.items():
        stem, _, index = key.rpartition("_")
        if stem and index.isdigit():
            out.setdefault(stem, {})[int(index)] = value
        else:
            out[key] = value
    return {k: [v[i] for i in sorted(v)] if isinstance(v, dict) else v
            for k, v in out.items()}


def _find_camera(scene):
    cams = [o for o in scene.objects if o.type == "CAMERA"]
    for o in cams:
        if any(k.startswith(PROPERTY_PREFIX) for k in o.data.keys()):
            return o
    return cams[0] if cams else None


def _setup_world(scene, hdri: str):
    import bpy

    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.use_nodes = True
    nodes, links = world.node_tree.nodes, world.node_tree.links
    nodes.clear()
    coord = nodes.new("ShaderNodeTexCoord")
    mapping = nodes.new("ShaderNodeMapping")
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(DOME_ROTATION_Z_DEG))
    tex = nodes.new("ShaderNodeTexEnvironment")
    tex.image = bpy.data.images.load(hdri, check_existing=True)
    tex.image.colorspace_settings.name = "Linear Rec.709"
    tex.interpolation = "Linear"
    background = nodes.new("ShaderNodeBackground")
    background.inputs["Strength"].default_value = 1.0
    out = nodes.new("ShaderNodeOutputWorld")
    links.new(coord.outputs["Generated"], mapping.inputs["Vector"])
    links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
    links.new(tex.outputs["Color"], background.inputs["Color"])
    links.new(background.outputs["Background"], out.inputs["Surface"])
    return tex.image.filepath


def _setup_sun(scene, props: dict):
    suns = [o for o in scene.objects if o.type == "LIGHT" and o.data.type == "SUN"]
    if not suns:
        return None
    sun = suns[0].data
    e = [float(x) for x in props.get("sun_irradiance", (1.0, 1.0, 1.0))]
    peak = max(max(e), 1e-30)
    sun.energy = peak  # W/m^2 in Blender's terms: the irradiance, in the renderer's units
    sun.color = [c / peak for c in e]
    sun.angle = math.radians(float(props.get("sun_angle_deg", 0.53)))
    return suns[0]


def _setup_water(scene, props: dict):
    import bpy

    oceans = [o for o in scene.objects if o.type == "MESH" and o.name.startswith("OceanSurface")]
    if not oceans:
        return None
    ocean = oceans[0]
    mat = bpy.data.materials.get("Water") or bpy.data.materials.new("Water")
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    # A dielectric interface with a Beckmann lobe: the unresolved sea slopes are Gaussian
    # (Cox and Munk 1954), which is Beckmann's microfacet distribution; the roughness is
    # Blender's perceptual one (alpha = r^2), as the stage's primvar is.
    bsdf = nodes.new("ShaderNodeBsdfGlass")
    bsdf.distribution = WATER_DISTRIBUTION
    bsdf.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    bsdf.inputs["IOR"].default_value = float(props.get("water_ior", 1.333))
    # water.roughness is a Beckmann alpha; Blender's roughness input is perceptual.
    bsdf.inputs["Roughness"].default_value = math.sqrt(float(props.get("water_roughness",
                                                                       0.05)))
    has_roughness = "roughness" in ocean.data.attributes
    if has_roughness:
        attr = nodes.new("ShaderNodeAttribute")
        attr.attribute_name = "roughness"
        links.new(attr.outputs["Fac"], bsdf.inputs["Roughness"])
    out = nodes.new("ShaderNodeOutputMaterial")
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    a = [float(x) for x in props.get("water_absorption", (0.0, 0.0, 0.0))]
    b = [float(x) for x in props.get("water_scattering", (0.0, 0.0, 0.0))]
    volumes = []
    if max(a) > 0.0:
        absorb = nodes.new("ShaderNodeVolumeAbsorption")
        # Cycles: sigma_a = density (1 - color)
        absorb.inputs["Density"].default_value = max(a)
        absorb.inputs["Color"].default_value = (*[1.0 - x / max(a) for x in a], 1.0)
        volumes.append(absorb.outputs["Volume"])
    if max(b) > 0.0:
        scatter = nodes.new("ShaderNodeVolumeScatter")
        # Cycles: sigma_s = density color; molecular scattering is symmetric (g = 0)
        scatter.inputs["Density"].default_value = max(b)
        scatter.inputs["Color"].default_value = (*[x / max(b) for x in b], 1.0)
        scatter.inputs["Anisotropy"].default_value = 0.0
        volumes.append(scatter.outputs["Volume"])
    if len(volumes) == 2:
        add = nodes.new("ShaderNodeAddShader")
        links.new(volumes[0], add.inputs[0])
        links.new(volumes[1], add.inputs[1])
        volumes = [add.outputs["Shader"]]
    if volumes:
        links.new(volumes[0], out.inputs["Volume"])
    mat.blend_method = "OPAQUE"
    ocean.data.materials.clear()
    ocean.data.materials.append(mat)
    return {"name": mat.name, "roughness_attribute": has_roughness,
            "ior": bsdf.inputs["IOR"].default_value}


def _render(scene, args) -> str:
    scene.render.engine = "CYCLES"
    cy = scene.cycles
    cy.device = "CPU"
    cy.samples = int(args.samples)
    cy.use_adaptive_sampling = False
    cy.use_denoising = False
    cy.seed = 0
    cy.pixel_filter_type = "BOX"
    cy.filter_width = 1.0
    cy.sample_clamp_direct = 0.0
    cy.sample_clamp_indirect = 0.0
    cy.light_sampling_threshold = 0.0
    cy.blur_glossy = 0.0
    cy.max_bounces = 8
    cy.volume_bounces = 2
    cy.transmission_bounces = 8
    cy.caustics_reflective = True
    cy.caustics_refractive = True
    scene.render.use_persistent_data = False
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    scene.render.image_settings.exr_codec = "ZIP"
    scene.render.filepath = os.path.abspath(args.render)
    import bpy

    bpy.ops.render.render(write_still=True)
    return scene.render.filepath


def main(argv) -> int:
    args = _args(argv)
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.world = bpy.data.worlds.new("World")
    result = bpy.ops.wm.usd_import(filepath=os.path.abspath(args.usd), set_frame_range=True,
                                   import_usd_preview=True, create_world_material=True)
    report = {"blender": bpy.app.version_string, "import": sorted(result)}
    cam = _find_camera(scene)
    if cam is None:
        sys.stderr.write(f"{args.usd}: the stage has no camera (export it with --shot)\n")
        return 2
    props = _props(cam)
    if "resolution" not in props:
        sys.stderr.write(f"{args.usd}: the camera carries no oceanwarp shot properties "
                         "(export it with oceanwarp export-usd --shot)\n")
        return 2
    scene.camera = cam
    w, h = args.size or (int(round(props["resolution"][0])), int(round(props["resolution"][1])))
    scene.render.resolution_x, scene.render.resolution_y = w, h
    scene.render.resolution_percentage = 100
    cam.data.sensor_fit = "VERTICAL" if w < h else "HORIZONTAL"
    fps = float(props.get("fps", 24.0))
    scene.render.fps = max(1, int(round(fps)))
    scene.render.fps_base = scene.render.fps / fps
    first, last = (int(round(x)) for x in props.get("frame_range", (scene.frame_start,
                                                                   scene.frame_end)))
    scene.frame_start, scene.frame_end = first, last
    frame = first if args.frame is None else int(args.frame)
    scene.frame_set(frame)

    hdri = os.path.join(os.path.dirname(os.path.abspath(args.usd)), props.get("hdri", ""))
    if not props.get("hdri") or not os.path.isfile(hdri):
        sys.stderr.write(f"{hdri}: the dome light's HDRI is missing\n")
        return 3
    world_image = _setup_world(scene, hdri)
    sun = _setup_sun(scene, props)
    water = _setup_water(scene, props)
    report.update({
        "camera": cam.name, "lens_mm": cam.data.lens, "sensor_mm": cam.data.sensor_width,
        "sensor_fit": cam.data.sensor_fit,
        "clip": [cam.data.clip_start, cam.data.clip_end],
        "camera_matrix": [list(r) for r in cam.matrix_world],
        "resolution": [w, h], "fps": scene.render.fps / scene.render.fps_base,
        "frame_range": [scene.frame_start, scene.frame_end], "frame": frame,
        "world_image": world_image,
        "sun": None if sun is None else {
            "name": sun.name, "energy": sun.data.energy, "color": list(sun.data.color),
            "angle_deg": math.degrees(sun.data.angle),
            "direction": list(-sun.matrix_world.col[2].xyz)},
        "water": water,
        "lights": sorted(o.name for o in scene.objects if o.type == "LIGHT"),
        "meshes": sorted(o.name for o in scene.objects if o.type == "MESH"),
        "objects": sorted(o.name for o in scene.objects),
    })
    if args.save:
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(args.save))
        report["saved"] = os.path.abspath(args.save)
    if args.render:
        report["render"] = _render(scene, args)
    sys.stdout.write("\n" + json.dumps(report) + "\n")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    code = main(sys.argv[1:])
    if "bpy" in sys.modules and not sys.argv[0].endswith(".py"):
        pass
    sys.stdout.flush()
    os._exit(code)  # Blender's module keeps running slow atexit handlers; exit directly
