"""The display transform through OpenColorIO (issue #20): names checked against the
config, the render.tonemap aliases, the baked LUT against OCIO itself, and the PNG that
oiiotool makes from our EXR with the EXR's own metadata."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from oceanwarp import cli, config, scheduler
from oceanwarp.util import ocio
from oceanwarp.util.frames import FrameRange
from oceanwarp.util.warp_runtime import init

from .conftest import ROOT

init()

from oceanwarp.pipeline import render  # noqa: E402
from oceanwarp.render import colour, tonemap  # noqa: E402
from oceanwarp.render.renderer import DAYLIGHT_EXPOSURE_EV  # noqa: E402

STUDIO = ocio.STUDIO_CONFIG
ACES = "ACES 2.0 - SDR 100 nits (Rec.709)"
RAW = "Un-tone-mapped"
OIIOTOOL = ROOT / ".venv" / "bin" / "oiiotool"
SMALL = ["render.width=96", "render.height=54"]
SHIPPED = sorted((ROOT / "configs").glob("*.yaml"))

# A config file of our own: Blender-like names, an AgX view (a stand-in curve) and a
# look, to check that render.tonemap agx takes a config's AgX and that any config file
# round-trips through oiiotool.
AGX_CONFIG = """\
ocio_profile_version: 2
roles:
  default: Linear Rec.709
  scene_linear: Linear Rec.709
displays:
  sRGB:
    - !<View> {name: Standard, colorspace: sRGB}
    - !<View> {name: AgX, colorspace: AgX Base sRGB}
looks:
  - !<Look>
    name: Punchy
    process_space: Linear Rec.709
    transform: !<ExponentTransform> {value: [1.2, 1.2, 1.2, 1]}
colorspaces:
  - !<ColorSpace>
    name: Linear Rec.709
    aliases: [lin_rec709]
  - !<ColorSpace>
    name: sRGB
    from_scene_reference: !<ExponentWithLinearTransform>
      {gamma: 2.4, offset: 0.055, direction: inverse}
  - !<ColorSpace>
    name: AgX Base sRGB
    from_scene_reference: !<GroupTransform>
      children:
        - !<AllocationTransform> {allocation: lg2, vars: [-12.47393, 4.026069]}
        - !<ExponentTransform> {value: [1.6, 1.6, 1.6, 1], direction: inverse}
"""


@pytest.fixture(scope="module")
def agx_config(tmp_path_factory) -> str:
    p = tmp_path_factory.mktemp("ocio") / "config.ocio"
    p.write_text(AGX_CONFIG)
    return str(p)


def _validate(write_config, text: str, capsys) -> tuple[int, str]:
    """`oceanwarp validate` of `text`: exit code and stderr, the file's path as FILE."""
    path = write_config(text)
    code = cli.main(["validate", str(path)])
    return code, capsys.readouterr().err.strip().replace(str(path), "FILE")


# --------------------------------------------------------------------------- names


def test_unknown_view_is_one_line_at_its_key_listing_the_views(write_config, capsys):
    code, err = _validate(write_config, f"render:\n  ocio:\n    config: {STUDIO}\n"
                          "    view: ACES 1.0 - SDR Video\n", capsys)
    assert code == 2
    (line,) = err.splitlines()
    assert line.startswith("FILE:4:11: render.ocio.view: unknown view 'ACES 1.0 - SDR Video' "
                           "of display 'sRGB - Display'")
    assert f"'{ACES}', '{RAW}', 'Video (colorimetric)', 'Raw'" in line
    assert "Traceback" not in err


@pytest.mark.parametrize("key, value, listed", [
    ("display", "sRGB", "'sRGB - Display', 'Display P3 - Display'"),
    ("look", "Punchy", "'ACES 1.3 Reference Gamut Compression'"),
])
def test_unknown_display_and_look_list_what_the_config_offers(write_config, capsys, key,
                                                              value, listed):
    code, err = _validate(write_config, f"render:\n  ocio:\n    config: {STUDIO}\n"
                          f"    {key}: {value}\n", capsys)
    assert code == 2
    (line,) = err.splitlines()
    assert f":4:{7 + len(key)}: render.ocio.{key}: unknown {key} '{value}'" in line
    assert listed in line


@pytest.mark.parametrize("value, reason", [
    ("/no/such/config.ocio", "non-existent"),
    ("ocio://no-such-builtin", "Could not find"),
])
def test_a_config_that_cannot_load_is_an_error_not_a_fallback(write_config, capsys, value,
                                                             reason):
    code, err = _validate(write_config, f"render:\n  ocio:\n    config: {value}\n", capsys)
    assert code == 2
    (line,) = err.splitlines()
    assert ":3:13: render.ocio.config: cannot load OCIO config" in line and reason in line


def test_a_malformed_config_file_is_an_error(write_config, capsys, tmp_path):
    bad = tmp_path / "bad.ocio"
    bad.write_text("ocio_profile_version: 2\ndisplays: [\n")
    code, err = _validate(write_config, f"render:\n  ocio:\n    config: {bad}\n", capsys)
    assert code == 2 and len(err.splitlines()) == 1
    assert "render.ocio.config: cannot load OCIO config" in err


def test_the_default_display_is_the_studio_config_aces_view():
    cfg = config.from_dict({})
    assert cfg.render.ocio.config == STUDIO and cfg.render.tonemap.value == "aces"
    t = colour.Display.from_config(cfg.render).transform
    assert (t.config, t.display, t.view, t.is_ocio) == (STUDIO, "sRGB - Display", ACES, True)


def test_names_without_a_config_and_bad_lut_sizes_are_errors():
    with pytest.raises(config.ConfigError, match="render.ocio.view: needs render.ocio.config"):
        config.from_dict({"render": {"ocio": {"config": None, "view": RAW}}})
    with pytest.raises(config.ConfigError, match="render.ocio.lut_size: must be one of"):
        config.from_dict({"render": {"ocio": {"lut_size": 64}}})


def test_a_tonemap_alias_the_config_lacks_names_the_views(agx_config):
    with pytest.raises(config.ConfigError) as e:
        config.from_dict({"render": {"tonemap": "aces", "ocio": {"config": agx_config}}})
    assert f"tonemap aces is the view '{ACES}'" in str(e.value)
    assert "set render.ocio.view to one of: 'Standard', 'AgX'" in str(e.value)


@pytest.mark.parametrize("tonemap_, cfg_name, view, builtin", [
    ("aces", STUDIO, ACES, None),
    ("none", STUDIO, RAW, None),
    ("agx", STUDIO, "", "agx"),  # the studio config has no AgX: the approximation
    ("agx", "agx", "AgX", None),
    ("none", "agx", "Standard", None),
    ("aces", None, "", "aces"),  # no OCIO config: the built-in fit
])
def test_tonemap_aliases(agx_config, tonemap_, cfg_name, view, builtin):
    name = agx_config if cfg_name == "agx" else cfg_name
    t = ocio.resolve(name, None, None, "", tonemap_)
    assert (t.view, t.builtin, t.is_ocio) == (view, builtin, builtin is None)
    if builtin:
        assert "built-in" in t.describe() and "not OCIO" in t.describe()
    else:
        assert t.describe().startswith(f"OCIO {name}: ")


def test_working_space_is_linear_rec709_of_the_config(agx_config):
    assert ocio.working_space(STUDIO) == "Linear Rec.709 (sRGB)"
    assert ocio.working_space("ocio://cg-config-latest") == "Linear Rec.709 (sRGB)"
    assert ocio.working_space(agx_config) == "Linear Rec.709"
    # The studio config's scene_linear role is ACEScg: the source must be named.
    assert ocio.load(STUDIO).getColorSpaceNameByRole("scene_linear") == "ACEScg"


# --------------------------------------------------------------------------- the LUT


def _codes(x: np.ndarray) -> np.ndarray:
    return np.rint(np.clip(x, 0.0, 1.0) * 255.0).astype(int)


def test_shaper_nodes_hold_black_and_one_exactly():
    for size in colour.LUT_SIZES[1:]:
        x = colour.Shaper(size).nodes()
        assert x[0] == 0.0 and x[(size - 1) // 2] == 1.0
        assert np.all(np.diff(x) > 0) and 250 < x[-1] < 270
    with pytest.raises(ValueError, match="LUT size must be one of"):
        colour.Shaper(64).step  # noqa: B018


@pytest.mark.parametrize("view", [ACES, RAW])
def test_lut_is_within_one_code_of_ocio(view):
    """Moderately saturated colours over 16 stops, and black, grey and clipped white."""
    t = ocio.resolve(STUDIO, None, view, "", "aces")
    rng = np.random.default_rng(20)
    rgb = rng.uniform(0.3, 1.0, (40000, 3)) * 10.0 ** rng.uniform(-4, 2.4, (40000, 1))
    rgb = np.concatenate([rgb, np.zeros((1, 3)), np.full((1, 3), 0.18), np.full((1, 3), 1e4)])
    rgb = colour.half_rounded(rgb)
    got = colour.Display(t, 65, threads=2).apply(rgb.reshape(1, -1, 3), 0.0)[0]
    want = colour.ocio_apply(rgb, t)
    assert np.abs(_codes(got) - _codes(want)).max() <= 1
    assert np.abs(got - np.clip(want, 0, 1)).mean() < 1e-3
    np.testing.assert_array_equal(got[-3], 0.0)


def test_a_builtin_configs_lut_is_kept_between_processes_and_a_files_is_not(
        agx_config, tmp_path, monkeypatch):
    """The LUT of an ``ocio://`` config is baked once per machine (kept in the kernel
    cache, `table_cache`) and read back bit for bit; a config file's, which may name LUT
    files of its own, is baked by every process and never kept."""
    import warp as wp

    from oceanwarp.util import table_cache

    monkeypatch.setattr(wp.config, "kernel_cache_dir", str(tmp_path))
    builtin = ocio.resolve(STUDIO, None, RAW, "", "aces")
    own = ocio.resolve(agx_config, None, None, "", "none")
    colour._baked.cache_clear()
    baked = colour.bake(builtin, 17)
    assert len(list((tmp_path / table_cache.FOLDER).glob("ocio-lut-*.npz"))) == 1
    colour.bake(own, 17)
    assert len(list((tmp_path / table_cache.FOLDER).glob("*.npz"))) == 1  # not the file's
    colour._baked.cache_clear()

    def no_bake(*_args):
        raise AssertionError("baked again")

    monkeypatch.setattr(colour, "_bake_now", no_bake)
    kept = colour.bake(builtin, 17)  # a "new process": read back, not baked
    np.testing.assert_array_equal(kept, baked)
    assert kept.dtype == np.float32 and kept.shape == (17, 17, 17, 3)
    with pytest.raises(AssertionError, match="baked again"):
        colour.bake(own, 17)
    colour._baked.cache_clear()


def test_exact_mode_is_ocio_itself_and_lut_input_is_the_half_exr():
    t = ocio.resolve(STUDIO, None, None, "", "aces")
    rgb = np.random.default_rng(1).uniform(0, 3, (8, 9, 3)).astype(np.float32)
    exact = colour.Display(t, 0).apply(rgb, 1.5)
    want = colour.ocio_apply(colour.half_rounded(rgb) * np.float32(2**1.5), t)
    np.testing.assert_array_equal(exact, np.clip(want, 0, 1))
    # The LUT reads the half-rounded values: nudging within a half step changes nothing.
    d = colour.Display(t, 65)
    nudged = np.nextafter(colour.half_rounded(rgb), np.inf)
    np.testing.assert_array_equal(d.apply(nudged, 1.5), d.apply(colour.half_rounded(rgb), 1.5))


def test_nan_and_negative_inputs_are_black_and_threads_do_not_change_pixels():
    t = ocio.resolve(STUDIO, None, None, "", "aces")
    rgb = np.random.default_rng(2).uniform(0, 5, (37, 41, 3)).astype(np.float32)
    rgb[0, 0] = (np.nan, -1.0, np.inf)
    one = colour.Display(t, 65, threads=1).apply(rgb, 0.5)
    np.testing.assert_array_equal(one, colour.Display(t, 65, threads=2).apply(rgb, 0.5))
    # NaN and negatives read as 0, anything above the lattice as its top (x ~ 258).
    tame = rgb.copy()
    tame[0, 0] = (0.0, 0.0, 1000.0)
    np.testing.assert_array_equal(one, colour.Display(t, 65).apply(tame, 0.5))
    assert np.isfinite(one).all()


def test_without_a_config_the_display_is_the_builtin_tonemap():
    cfg = config.from_dict({"render": {"tonemap": "agx", "ocio": {"config": None}}})
    rgb = np.random.default_rng(3).uniform(0, 2, (5, 6, 3)).astype(np.float32)
    d = colour.Display.from_config(cfg.render)
    np.testing.assert_array_equal(d.apply(rgb, 1.0),
                                  tonemap.display_encode(rgb, 1.0, tonemap.Tonemap.agx))


# --------------------------------------------------------------------------- oiiotool


def _render(cfg_path: Path, out: Path, overrides: list[str]) -> tuple[Path, Path]:
    cfg = config.load(cfg_path, SMALL + overrides)
    (res,) = render.render_sequence(cfg, FrameRange(0, 0), out, plan=scheduler.Plan(workers=1))
    return res.exr, res.png


def _exr_attributes(path: Path) -> dict:
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        return {a.name: a.value for a in inp.spec().extra_attribs}
    finally:
        inp.close()


def _oiiotool_png(exr: Path, out: Path, *erase: str) -> np.ndarray:
    """What a compositor does with our EXR, every setting read from the EXR itself."""
    a = _exr_attributes(exr)
    cmd = [str(OIIOTOOL), str(exr)]
    for name in erase:
        cmd += ["--eraseattrib", name]
    cmd += ["--mulc", repr(2.0 ** a["oceanwarp:display_exposure_ev"]),
            "--colorconfig", a["oceanwarp:ocio_config"]]
    if a.get("oceanwarp:ocio_look"):
        cmd += ["--ociolook", a["oceanwarp:ocio_look"]]
    cmd += ["--ociodisplay", a["oceanwarp:ocio_display"], a["oceanwarp:ocio_view"],
            "-d", "uint8", "-o", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return _png_codes(out)


def _png_codes(path: Path) -> np.ndarray:
    return np.asarray(oiio.ImageBuf(str(path)).get_pixels(oiio.UINT8), dtype=int)


@pytest.mark.parametrize("view", [ACES, RAW])
@pytest.mark.parametrize("cfg_path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_oiiotool_reproduces_our_png_from_our_exr(tmp_path, cfg_path, view):
    exr, png = _render(cfg_path, tmp_path, [f"render.ocio.config={STUDIO}",
                                            f"render.ocio.view={view}"])
    theirs = _oiiotool_png(exr, tmp_path / "oiiotool.png")
    ours = _png_codes(png)
    assert ours.shape == theirs.shape == (54, 96, 3)
    assert np.abs(ours - theirs).max() <= 1
    if view == ACES:  # the tolerance is the LUT's: the image is far from trivial
        assert np.ptp(ours) > 50


def test_the_exr_declares_its_colour_space_and_oiiotool_needs_it(tmp_path):
    exr, png = _render(ROOT / "configs" / "default.yaml", tmp_path,
                       [f"render.ocio.config={STUDIO}"])
    a = _exr_attributes(exr)
    assert a["oiio:ColorSpace"] == "lin_rec709_scene"  # OpenImageIO's name, read back
    assert a["colorInteropID"] == "lin_rec709_scene"  # OpenEXR's attribute in the file
    assert a["oceanwarp:ocio_display"] == "sRGB - Display"
    assert a["oceanwarp:ocio_view"] == ACES
    assert a["oceanwarp:display_exposure_ev"] == pytest.approx(DAYLIGHT_EXPOSURE_EV, abs=1e-6)
    assert a["oceanwarp:display_transform"].startswith(f"OCIO {STUDIO}: Linear Rec.709 (sRGB)")
    # Read as the studio config's scene_linear (ACEScg), the same EXR displays otherwise.
    wrong = _oiiotool_png(exr, tmp_path / "wrong.png", "oiio:ColorSpace", "colorInteropID")
    assert np.abs(wrong - _png_codes(png)).max() > 5


def test_exposure_is_recorded_and_reproduced(tmp_path):
    exr, png = _render(ROOT / "configs" / "sunset.yaml", tmp_path,
                       [f"render.ocio.config={STUDIO}", "render.exposure=-1.25"])
    a = _exr_attributes(exr)
    assert a["oceanwarp:display_exposure_ev"] == pytest.approx(
        -1.25 + DAYLIGHT_EXPOSURE_EV, abs=1e-6)  # --set replaces sunset.yaml's 0.5
    assert np.abs(_oiiotool_png(exr, tmp_path / "o.png") - _png_codes(png)).max() <= 1


@pytest.mark.parametrize("tonemap_, look", [("agx", ""), ("none", "Punchy")])
def test_oiiotool_reproduces_a_config_file_of_our_own(tmp_path, agx_config, tonemap_, look):
    exr, png = _render(ROOT / "configs" / "default.yaml", tmp_path,
                       [f"render.ocio.config={agx_config}", f"render.tonemap={tonemap_}",
                        f"render.ocio.look={look}" if look else "render.ocio.look=''"])
    a = _exr_attributes(exr)
    assert a["oceanwarp:ocio_view"] == ("AgX" if tonemap_ == "agx" else "Standard")
    assert a.get("oceanwarp:ocio_look", "") == look
    assert np.abs(_oiiotool_png(exr, tmp_path / "o.png") - _png_codes(png)).max() <= 1


def test_agx_with_the_studio_config_is_the_named_approximation(tmp_path):
    exr, png = _render(ROOT / "configs" / "default.yaml", tmp_path,
                       [f"render.ocio.config={STUDIO}", "render.tonemap=agx"])
    a = _exr_attributes(exr)
    assert "built-in AgX approximation" in a["oceanwarp:display_transform"]
    assert "oceanwarp:ocio_view" not in a or a["oceanwarp:ocio_view"] == ""


def test_a_relative_ocio_config_is_relative_to_its_yaml(tmp_path, monkeypatch):
    """Like `extends:`, a relative render.ocio.config in a YAML file names a file beside
    that YAML, whatever the working directory; on --set it is the working directory's."""
    shot = tmp_path / "shots" / "a"
    shot.mkdir(parents=True)
    (shot / "looks").mkdir()
    (shot / "looks" / "studio.ocio").write_text(AGX_CONFIG)
    (shot / "shot.yaml").write_text("render:\n  ocio:\n    config: looks/studio.ocio\n"
                                    "    view: AgX\n")
    monkeypatch.chdir(tmp_path)
    cfg = config.load(shot / "shot.yaml")
    assert Path(cfg.render.ocio.config).resolve() == (shot / "looks" / "studio.ocio").resolve()
    assert cfg.render.ocio.view == "AgX"
    with pytest.raises(config.ConfigError, match="render.ocio.config: cannot load"):
        config.load(shot / "shot.yaml", ["render.ocio.config=looks/studio.ocio"])
    monkeypatch.chdir(shot)
    assert config.load("shot.yaml", ["render.ocio.config=looks/studio.ocio"]).render.ocio.view
