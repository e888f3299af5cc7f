"""The documented Python API (`oceanwarp.load_config`, `Renderer`, `Ocean`, ...): it is what
the command line is built on, it is cheap to import, and its old names keep working."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import oceanwarp
from oceanwarp import cli

from .conftest import ROOT

SMALL = ["render.width=64", "render.height=36", "ocean.resolution=64", "ocean.cascades=1"]


def test_import_is_cheap_and_names_resolve_on_use():
    code = ("import sys, oceanwarp; names = list(oceanwarp.__all__); "
            "heavy = [m for m in ('warp', 'pxr', 'OpenImageIO', 'skimage', 'numpy', 'pydantic') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout.strip()
    assert out == "[]"
    assert set(oceanwarp.__all__) <= set(dir(oceanwarp))
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        oceanwarp.Nope  # noqa: B018


def test_renderer_render_is_what_the_cli_writes(tmp_path):
    """`Renderer(cfg).render(frame)`, displayed and quantised, is the CLI's PNG code for code."""
    from oceanwarp.io import images

    path = ROOT / "configs" / "ci" / "calm.yaml"
    cfg = oceanwarp.load_config(path, SMALL + ["render.png_bits=16"])
    linear = oceanwarp.Renderer(cfg).render(1)
    assert linear.shape == (36, 64, 3) and linear.dtype == np.float32
    assert np.isfinite(linear).all() and linear.min() >= 0.0
    out = tmp_path / "out"
    sets = [a for s in SMALL + ["render.png_bits=16"] for a in ("--set", s)]
    assert cli.main(["render", str(path), "-o", str(out), "--frames", "1", "-q", *sets]) == 0
    png = images.read_png_codes(out / f"{cfg.output.name}.0001.png")
    display = oceanwarp.Renderer(cfg).display(linear)
    ours = np.rint(np.clip(display, 0.0, 1.0) * 65535.0).astype(np.uint16)
    np.testing.assert_array_equal(png[..., :3], ours)


def test_render_writes_the_configs_exr_compression(tmp_path):
    """``render.exr_compression`` reaches the frame's EXR: the file says piz, and its
    pixels are the default zip file's, bit for bit (both lossless)."""
    import OpenImageIO as oiio

    from oceanwarp.io import images

    path = ROOT / "configs" / "ci" / "calm.yaml"
    files = {}
    for method in ("zip", "piz"):
        out = tmp_path / method
        sets = [a for s in SMALL + ["output.exr=true", f"render.exr_compression={method}"]
                for a in ("--set", s)]
        assert cli.main(["render", str(path), "-o", str(out), "--frames", "1", "-q", *sets]) == 0
        (files[method],) = out.glob("*.exr")
        inp = oiio.ImageInput.open(str(files[method]))
        try:
            assert inp.spec().getattribute("compression") == method
        finally:
            inp.close()
    np.testing.assert_array_equal(images.read_image(files["zip"])[0],
                                  images.read_image(files["piz"])[0])


def test_ocean_fields_carry_the_spectrums_energy():
    """`Ocean(cfg).fields(t)`: (cascades, N, N, 8) whose height variance is the discrete
    spectrum's m0 = sum Psi dk^2 (Tessendorf's amplitudes have <|h|^2> = Psi dk^2): the
    sample variance of one 128^2 realisation is within 15 % of it."""
    from oceanwarp.ocean import spectrum
    from oceanwarp.ocean.frame import F_H

    cfg = oceanwarp.config_from_dict({"seed": 3, "ocean": {"resolution": 128, "cascades": 1,
                                                           "patch_size": 200.0}})
    ocean = oceanwarp.Ocean(cfg)
    fields = ocean.fields(2.0)
    assert fields.shape == (1, 128, 128, 8) and ocean.resolution == 128
    m0 = spectrum.discrete_m0(cfg.ocean, 128, ocean.patch_sizes[0])
    assert float(np.var(fields[0, ..., F_H])) == pytest.approx(m0, rel=0.15)
    assert ocean.foam(2.0).shape == (1, 128, 128)
    # an owned copy: the next frame does not change it
    again = fields.copy()
    ocean.fields(5.0)
    np.testing.assert_array_equal(fields, again)


def test_names_used_from_outside_keep_working():
    from oceanwarp import pipeline
    from oceanwarp.ocean.simulate import OceanSimulation

    assert pipeline.FrameRenderer is oceanwarp.Renderer
    assert callable(pipeline.render_sequence)
    cfg = oceanwarp.config_from_dict({"ocean": {"resolution": 16, "cascades": 1}})
    assert isinstance(oceanwarp.Ocean(cfg).source, OceanSimulation)
    with pytest.raises(AttributeError):
        pipeline.Nope  # noqa: B018


def test_load_config_reports_errors_like_the_cli(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("ocean:\n  resolution: 300\n")
    with pytest.raises(oceanwarp.ConfigError) as e:
        oceanwarp.load_config(p)
    assert str(e.value.issues[0]).startswith(f"{p}:2:15: ocean.resolution:")
