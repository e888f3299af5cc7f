"""The USD export imported by a real DCC client: Blender as a Python module (PyPI `bpy`).

Blender runs in a subprocess with the interpreter of a separate venv (the wheel is
~1.5 GB installed): create it with `bash tools/setup_blender_venv.sh` (.venv-blender),
or point OCEANWARP_BLENDER_PYTHON at a Python that can `import bpy`. Without it these
tests skip.

What Blender 4.2 does with the file (and what is asserted): the mesh becomes an object
animated by a MeshSequenceCache modifier, `st` a UV map, the material a Principled BSDF,
the scene frame range the stage's start/end time codes (scene frame N reads time code N;
the scene's fps is not taken from the stage). For a Y-up stage the importer
keeps the USD coordinates as the mesh's local coordinates and rotates the root object
by +90 deg about X, so world = (x, -z, y); a Z-up stage is imported unrotated.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from oceanwarp import cli

from .conftest import ROOT

pytestmark = pytest.mark.blender

GRID = 17
FRAMES = (2, 4)
SMALL = """\
ocean:
  resolution: 16
  patch_size: 40.0
  cascades: 2
animation:
  fps: 30
  frames: 6
water:
  ior: 1.34
  roughness: 0.12
"""


def blender_python() -> Path | None:
    env = os.environ.get("OCEANWARP_BLENDER_PYTHON")
    path = Path(env) if env else ROOT / ".venv-blender" / "bin" / "python"
    return path if path.exists() else None


@pytest.fixture(scope="module")
def blender():
    py = blender_python()
    if py is None:
        pytest.skip("Blender's Python module is not installed: run "
                    "`bash tools/setup_blender_venv.sh` (creates .venv-blender with bpy 4.2) "
                    "or set OCEANWARP_BLENDER_PYTHON")
    r = subprocess.run([str(py), "-c", "import bpy; print(bpy.app.version_string)"],
                       capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        pytest.skip(f"{py} cannot import bpy: {r.stderr.strip().splitlines()[-1:]}")
    return py


def import_in_blender(py: Path, usd_file: Path, tmp: Path) -> tuple[dict, dict]:
    npz = tmp / f"{usd_file.stem}.positions.npz"
    r = subprocess.run([str(py), str(ROOT / "tools" / "blender_check.py"), str(usd_file),
                        "--frames", *map(str, FRAMES), "--positions", str(npz)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads(r.stdout.strip().splitlines()[-1])
    with np.load(npz) as data:
        return report, {k: data[k] for k in data.files}


def usd_points(path: Path, frame: int) -> np.ndarray:
    from pxr import Usd

    stage = Usd.Stage.Open(str(path))
    attr = stage.GetPrimAtPath("/Ocean/Geom/OceanSurface").GetAttribute("points")
    return np.array(attr.Get(Usd.TimeCode(frame)), dtype=np.float64)


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    d = tmp_path_factory.mktemp("blender")
    cfg = d / "small.yaml"
    cfg.write_text(SMALL)
    out = {}
    for name, extra in (("y", []), ("z", ["--up-axis", "Z"]), ("clips", ["--clips"])):
        path = d / name / "ocean.usdc"
        assert cli.main(["export-usd", str(cfg), "-o", str(path), "--frames", "2:4",
                         "--grid", str(GRID), "--threads", "1", "-q", *extra]) == 0
        out[name] = path
    return out


@pytest.mark.parametrize("name", ["y", "z", "clips"])
def test_blender_imports_the_animated_mesh(blender, exports, name, tmp_path):
    path = exports[name]
    report, pos = import_in_blender(blender, path, tmp_path)
    assert report["import"] == ["FINISHED"]
    # The stage's start/end time codes became the scene's frame range. (Blender 4.2 leaves
    # the scene's fps at its own default, 24, whatever the stage's rate: scene frame N
    # shows time code N, as the positions below check, so the sequence is intact but
    # plays at the scene's rate.)
    assert (report["frame_start"], report["frame_end"]) == (2, 4)
    (mesh,) = report["meshes"]
    assert mesh["name"] == "OceanSurface"
    assert mesh["vertices"] == GRID * GRID
    assert mesh["faces"] == (GRID - 1) ** 2 and mesh["face_sizes"] == [4]
    assert mesh["edges"] == 2 * GRID * (GRID - 1)  # a proper grid: no degenerate quads
    assert "st" in mesh["uv_maps"]
    assert "foam" in mesh["attributes"]
    assert mesh["materials"] == ["Water"]
    assert "MESH_SEQUENCE_CACHE" in mesh["modifiers"]
    (water,) = [m for m in report["materials"] if m["name"] == "Water"]
    assert water["principled"]["ior"] == pytest.approx(1.34, abs=1e-6)
    assert water["principled"]["roughness"] == pytest.approx(math.sqrt(0.12), abs=1e-6)
    assert water["principled"]["metallic"] == 0.0

    for f in FRAMES:
        p = usd_points(path, f)
        # Mesh-local coordinates are the USD points, bit for bit.
        np.testing.assert_array_equal(pos[f"local_{f}"], p)
        # World: Y up -> Blender's Z up by (x, y, z) -> (x, -z, y); Z up unchanged.
        world = p if name == "z" else np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=-1)
        np.testing.assert_allclose(pos[f"world_{f}"], world, atol=1e-5)
    # Evaluated at two frames, the mesh really moves (the cache is read per frame).
    assert np.abs(pos[f"local_{FRAMES[0]}"] - pos[f"local_{FRAMES[1]}"]).max() > 1e-3
    # Blender's world is Z up in every case: the waves' heights are along world z.
    w = pos[f"world_{FRAMES[0]}"]
    assert np.ptp(w[:, 2]) < 0.5 * np.ptp(w[:, 1])


IMPORTER_REPORT = r"""
import bpy, json, math, sys
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.world = bpy.data.worlds.new("World")
bpy.ops.wm.usd_import(filepath=sys.argv[1])
out = {"cameras": [], "suns": [], "meshes": sorted(o.name for o in scene.objects
                                                    if o.type == "MESH")}
for o in scene.objects:
    if o.type == "CAMERA":
        out["cameras"].append({"name": o.name, "lens": o.data.lens,
                               "sensor_width": o.data.sensor_width,
                               "sensor_height": o.data.sensor_height,
                               "matrix": [list(r) for r in o.matrix_world]})
    if o.type == "LIGHT" and o.data.type == "SUN":
        out["suns"].append({"direction": list(-o.matrix_world.col[2].xyz),
                            "energy": o.data.energy, "angle": o.data.angle})
images = []
if scene.world and scene.world.use_nodes:
    images = [n.image.filepath for n in scene.world.node_tree.nodes
              if n.type == "TEX_ENVIRONMENT" and n.image is not None]
out["world_images"] = images
sys.stdout.write("\n" + json.dumps(out) + "\n")
"""


@pytest.mark.parametrize("up", ["Y", "Z"])
def test_blender_importer_reads_the_shot(blender, tmp_path, up):
    """Blender's own importer (no completion script) finds the camera with the config's
    field of view and pose, the sun lamp toward the sun, the dome as a world texture of
    the HDRI beside the stage, and the meshes."""
    import math

    from oceanwarp import config
    from oceanwarp.render.environment import Environment

    cfg_path = tmp_path / "shot.yaml"
    cfg_path.write_text(SMALL + "render: {width: 320, height: 180}\n"
                        "scene:\n  objects:\n    - {shape: sphere, position: [0, 0, -20]}\n")
    path = tmp_path / "shot.usdc"
    assert cli.main(["export-usd", str(cfg_path), "-o", str(path), "--frames", "2",
                     "--shot", "--grid", "camera", "--pixels-per-vertex", "6",
                     "--hdri-width", "64", "--up-axis", up, "--threads", "1", "-q"]) == 0
    r = subprocess.run([str(blender), "-c", IMPORTER_REPORT, str(path)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads(r.stdout.strip().splitlines()[-1])
    (cam,) = report["cameras"]
    # Blender's horizontal sensor fit with the stage's apertures: the config's vertical fov
    vfov = 2 * math.degrees(math.atan(cam["sensor_width"] * 180 / 320 / (2 * cam["lens"])))
    assert vfov == pytest.approx(50.0, abs=1e-3)
    # Blender is Z up whatever the stage's axis, (x, y, z) -> (x, -z, y): the eye 6 m up,
    # looking toward the config's -z, Blender's +y, and a little down
    m = np.array(cam["matrix"])
    np.testing.assert_allclose(m[:3, 3], [0.0, 0.0, 6.0], atol=1e-5)
    look = -m[:3, 2]
    assert look[1] > 0.99 and look[2] < 0 and abs(look[0]) < 1e-5
    (sun,) = report["suns"]
    env = Environment.from_config(config.load(cfg_path))
    d = env.sun_dir  # simulation Y up -> Blender Z up: (x, -z, y)
    np.testing.assert_allclose(sun["direction"], -np.array([d[0], -d[2], d[1]]), atol=1e-5)
    assert [Path(p).name for p in report["world_images"]] == ["shot.sky.exr"]
    assert {"OceanSurface", "Object0_sphere"} <= set(report["meshes"])
