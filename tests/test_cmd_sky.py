"""`oceanwarp sky`: the latlong HDRI, its metadata, its errors, and Blender loading it as
a world environment texture."""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest

from oceanwarp import cli
from oceanwarp.io.images import read_image

from .conftest import files_under
from .test_usd_blender import blender_python

SMALL = "sun:\n  elevation: 20.0\n  azimuth: -70.0\n"


def sky(path, *args):
    return cli.main(["sky", str(path), *map(str, args)])


def test_writes_the_latlong_with_its_metadata(write_config, tmp_path, capsys):
    cfg = write_config(SMALL)
    out = tmp_path / "sky.exr"
    assert sky(cfg, "-o", out, "--size", "128x64", "-q") == 0
    assert capsys.readouterr().err == ""
    img, meta = read_image(out)
    assert img.shape == (64, 128, 3) and np.isfinite(img).all() and (img >= 0).all()
    assert meta["sky_model"] == "physical"
    assert meta["up_axis"] == "Y"
    assert meta["column0_azimuth_deg"] == -180.0
    sun = np.asarray(meta["sun_direction"], dtype=float)
    el, az = math.radians(20.0), math.radians(-70.0)
    np.testing.assert_allclose(sun, [math.cos(el) * math.cos(az), math.sin(el),
                                     math.cos(el) * math.sin(az)], atol=1e-6)
    assert meta["sun_angular_diameter_deg"] == pytest.approx(0.53, abs=1e-5)
    assert np.all(np.asarray(meta["sun_irradiance"], float) > 0.1)
    assert meta["sun_in_image"] == 0
    # Excluded, the sun is nowhere in the pixels: the brightest pixel is a few times
    # the sky near it, not the disk's ~1e4 E0/sr.
    assert img.max() < 1.0
    # With it, one pixel region holds the disk's irradiance.
    out2 = tmp_path / "sun.exr"
    assert sky(cfg, "-o", out2, "--size", "128x64", "--sun", "include", "-q") == 0
    img2, meta2 = read_image(out2)
    assert meta2["sun_in_image"] == 1 and img2.max() > 100.0
    h, w = 64, 128
    omega = np.sin((np.arange(h) + 0.5) * math.pi / h) * (math.pi / h) * (2 * math.pi / w)
    e = ((img2.astype(np.float64) - img) * omega[:, None, None]).sum((0, 1))
    np.testing.assert_allclose(e, meta["sun_irradiance"], rtol=0.01)  # half float


@pytest.mark.parametrize("args, words", [
    (["--size", "abc"], "--size: expected WIDTHxHEIGHT"),
    (["--size", "100x100"], "twice as wide"),
    (["--size", "0x0"], "twice as wide"),
    (["--size", "40000x20000"], "at most 16384x8192"),
    (["--sun", "maybe"], "invalid choice"),
    (["--device", "gpu7"], "--device"),
    (["--set", "sky.aerosol=-3"], "sky.aerosol"),
    (["--set", "sky.fog_density=0.01"], "sky.fog_density"),
])
def test_bad_arguments_are_one_line_and_write_nothing(write_config, tmp_path, capsys, args,
                                                      words):
    cfg = write_config(SMALL)
    out = tmp_path / "out" / "sky.exr"
    out.parent.mkdir()
    code = sky(cfg, "-o", out, *args)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    # One line (after argparse's usage, for its own errors) that names the problem.
    lines = [ln for ln in err.splitlines() if ln and not ln.startswith(("usage:", " "))]
    assert len(lines) == 1 and words in lines[0], err
    assert files_under(out.parent) == []


def test_bad_output_paths(write_config, tmp_path, capsys):
    cfg = write_config(SMALL)
    assert sky(cfg, "-o", tmp_path / "sky.png", "--size", "8x4") == 2
    assert "end the name in .exr" in capsys.readouterr().err
    assert sky(cfg, "-o", tmp_path / "missing" / "sky.exr", "--size", "8x4") == 3
    err = capsys.readouterr().err
    assert "no folder" in err and len(err.strip().splitlines()) == 1
    assert files_under(tmp_path) == [cfg]


BLENDER_WORLD = """
import json, sys
import bpy
path = sys.argv[-1]
img = bpy.data.images.load(path)
world = bpy.data.worlds.new("oceanwarp_sky")
bpy.context.scene.world = world
world.use_nodes = True
nodes, links = world.node_tree.nodes, world.node_tree.links
env = nodes.new("ShaderNodeTexEnvironment")
env.image = img
env.projection = "EQUIRECTANGULAR"
links.new(env.outputs["Color"], nodes["Background"].inputs["Color"])
w, h = img.size
px = list(img.pixels[:])
def at(row_from_top, col):
    i = ((h - 1 - row_from_top) * w + col) * img.channels
    return px[i:i + 3]
print(json.dumps({"size": [w, h], "float": img.is_float, "channels": img.channels,
                  "linked": world.node_tree.nodes["Background"].inputs["Color"].is_linked,
                  "zenith": at(0, 0), "mid": at(h // 2 - 1, w // 3), "nadir": at(h - 1, 5)}))
"""


@pytest.mark.blender
def test_blender_loads_the_hdri_as_a_world_texture(write_config, tmp_path):
    py = blender_python()
    if py is None:
        pytest.skip("Blender's Python module is not installed: run "
                    "`bash tools/setup_blender_venv.sh` or set OCEANWARP_BLENDER_PYTHON")
    cfg = write_config(SMALL)
    out = tmp_path / "sky.exr"
    assert sky(cfg, "-o", out, "--size", "64x32", "-q") == 0
    img, _ = read_image(out)
    r = subprocess.run([str(py), "-c", BLENDER_WORLD, str(out)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["size"] == [64, 32] and got["float"] and got["linked"]
    # Blender's rows start at the bottom; the values are the file's (half float).
    np.testing.assert_allclose(got["zenith"], img[0, 0], rtol=1e-3)
    np.testing.assert_allclose(got["mid"], img[15, 64 // 3], rtol=1e-3)
    np.testing.assert_allclose(got["nadir"], img[31, 5], rtol=1e-3)
