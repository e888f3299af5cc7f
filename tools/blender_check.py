"""Import a USD file headless in Blender (the PyPI `bpy` module) and report what it made.

    .venv-blender/bin/python tools/blender_check.py FILE.usdc [--frames 0 2]
        [--positions OUT.npz]

Prints one JSON object on the last line of stdout: the scene's frame range and fps,
and for every mesh object its vertex, edge and face counts, UV map names, attribute names,
material names, modifiers, parent chain and world matrix. With `--positions`, saves
the depsgraph-evaluated vertex positions (local and world, float64 (V, 3)) of the
first mesh at each of `--frames` to an .npz (keys ``local_F`` and ``world_F``).

Runs with Blender's Python, never imports oceanwarp.
"""

from __future__ import annotations

import argparse
import json
import sys


def _mesh_info(obj) -> dict:
    me = obj.data
    chain, p = [], obj.parent
    while p is not None:
        chain.append(p.name)
        p = p.parent
    return {
        "name": obj.name,
        "vertices": len(me.vertices),
        "edges": len(me.edges),
        "faces": len(me.polygons),
        "face_sizes": sorted({len(poly.vertices) for poly in me.polygons}),
        "uv_maps": [uv.name for uv in me.uv_layers],
        "attributes": sorted(a.name for a in me.attributes),
        "materials": [m.name for m in me.materials if m is not None],
        "modifiers": [m.type for m in obj.modifiers],
        "parents": chain,
        "matrix_world": [list(row) for row in obj.matrix_world],
    }


def _material_info(mat) -> dict:
    info = {"name": mat.name, "use_nodes": bool(mat.use_nodes)}
    if mat.use_nodes:
        for node in mat.node_tree.nodes:
            if node.type == "BSDF_PRINCIPLED":
                ins = node.inputs
                info["principled"] = {
                    "base_color": list(ins["Base Color"].default_value)[:3],
                    "roughness": float(ins["Roughness"].default_value),
                    "metallic": float(ins["Metallic"].default_value),
                    "ior": float(ins["IOR"].default_value),
                    "alpha": float(ins["Alpha"].default_value),
                }
    return info


def _evaluated_positions(obj, frame: int):
    import bpy
    import numpy as np

    scene = bpy.context.scene
    scene.frame_set(frame)
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    me = ev.to_mesh()
    try:
        co = np.empty(len(me.vertices) * 3, dtype=np.float32)
        me.vertices.foreach_get("co", co)
        local = co.reshape(-1, 3).astype(np.float64)
        m = np.array(ev.matrix_world, dtype=np.float64)
        world = local @ m[:3, :3].T + m[:3, 3]
    finally:
        ev.to_mesh_clear()
    return local, world


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("usd", help="USD file to import")
    ap.add_argument("--frames", type=int, nargs="*", default=[],
                    help="frames at which to evaluate the first mesh")
    ap.add_argument("--positions", help="write evaluated positions to this .npz")
    args = ap.parse_args(argv)

    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.wm.usd_import(filepath=args.usd)
    scene = bpy.context.scene
    meshes = [o for o in scene.objects if o.type == "MESH"]
    report = {
        "blender": bpy.app.version_string,
        "import": sorted(result),
        "frame_start": scene.frame_start,
        "frame_end": scene.frame_end,
        "fps": scene.render.fps / scene.render.fps_base,
        "objects": sorted(o.name for o in scene.objects),
        "meshes": [_mesh_info(o) for o in meshes],
        "materials": [_material_info(m) for m in bpy.data.materials],
    }
    if args.positions and meshes and args.frames:
        import numpy as np

        arrays = {}
        for f in args.frames:
            arrays[f"local_{f}"], arrays[f"world_{f}"] = _evaluated_positions(meshes[0], f)
        np.savez(args.positions, **arrays)
        report["positions"] = args.positions
    sys.stdout.write("\n" + json.dumps(report) + "\n")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    # Blender's module keeps running atexit handlers that can be slow; exit directly.
    sys.exit(main(sys.argv[1:]))
