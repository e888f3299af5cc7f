"""Adaptive sampling (`render.adaptive`, oceanwarp/render/adaptive.py): the adaptive frame
is the 1-spp (centre) frame bit for bit where it does not refine, and the centre plus the
uniform frame's samples where it does; the march of a list of lane groups gives the rows'
hits bit for bit; the frame does not depend on the thread count; it is at least as close
to a 64-spp frame as uniform sampling at the same ``render.samples``; the samples pass
says where it refined; bad settings are one-line config errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import warp as wp

from oceanwarp.util.warp_runtime import init

init()

from oceanwarp.config import ConfigError, load  # noqa: E402
from oceanwarp.ocean import sampling  # noqa: E402
from oceanwarp.render import adaptive, camera, march, scene  # noqa: E402
from oceanwarp.render.passes import PassRenderer  # noqa: E402
from oceanwarp.render.renderer import Renderer  # noqa: E402
from oceanwarp.schema import Camera, Config, Render, Scene, SceneObject  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WAVES = [(0.35, 3, 1, 0.2), (0.12, -5, 7, 1.1), (0.05, 11, -6, 2.0)]
BALL = SceneObject(shape="sphere", position=(1.0, 0.0, -14.0), size=(1.5, 1.5, 1.5),
                   draft=0.5, float=True, material={"albedo": (0.9, 0.2, 0.1)})


def sea():
    return sampling.analytic_frame(WAVES, patch_size=48.0, n=128, choppiness=1.0,
                                   foam_threshold=0.95)


def config(w=64, h=40, objects=(BALL,), **render) -> Config:
    cam = Camera(position=(0.0, 4.0, 0.0), look_at=(0.0, 1.5, -40.0), fov=50.0)
    return Config(camera=cam, render=Render(width=w, height=h, **render),
                  scene=Scene(objects=list(objects)))


def with_render(cfg: Config, **kw) -> Config:
    return cfg.model_copy(update={"render": cfg.render.model_copy(update=kw)})


def render(cfg: Config, frame, threads=2, kind=Renderer):
    r = kind(cfg, threads=threads)
    return r, r.render(frame, 0.0)


def weight_sums(cfg: Config) -> np.ndarray:
    """Per pixel: the sum of the filter weights of its ``render.samples`` samples."""
    return sum(camera.ray_directions(cfg.camera, cfg.render, sample=s)[1]
               for s in range(cfg.render.samples))


def test_adaptive_is_the_centre_frame_or_the_centre_and_the_uniform_samples():
    cfg, frame = config(samples=4, filter="gaussian", filter_width=0.6), sea()
    ra, adaptive = render(cfg, frame)
    _, uniform = render(with_render(cfg, adaptive=False), frame)
    _, centre = render(with_render(cfg, samples=1), frame)
    counts = ra.sample_counts()
    refined = counts > 1
    assert set(np.unique(counts)) == {1.0, 5.0}
    assert 0.02 < refined.mean() < 0.9, refined.mean()
    # A pixel left alone keeps its centre sample (the 1-spp render) exactly; a refined
    # one is the filter-weighted mean of its centre (weight 1) and the uniform render's
    # samples (float rounding of the sums' order apart).
    np.testing.assert_array_equal(adaptive[~refined], centre[~refined])
    wsum = weight_sums(cfg)[..., None]
    expected = (centre + uniform * wsum) / (1.0 + wsum)
    np.testing.assert_allclose(adaptive[refined], expected[refined], rtol=2e-6, atol=1e-9)
    assert np.abs(adaptive[refined] - uniform[refined]).max() > 1e-4  # the centre counts
    # Lane groups: refined pixels come in whole groups of the march's lanes.
    lanes = ra.lanes
    g = refined[:, : (cfg.render.width // lanes) * lanes].reshape(cfg.render.height, -1, lanes)
    assert np.all(g.all(axis=-1) == g.any(axis=-1))


@pytest.mark.parametrize("objects", [(), (BALL,)])
def test_the_march_of_a_list_of_groups_gives_the_rows_hits_bit_for_bit(objects):
    """`march.launch_march` over a list of lane groups (adaptive sampling's refinement,
    beams included) against the same rows marched whole: every listed group's hits,
    object hits and step counts are the rows', the others untouched."""
    cfg, frame = config(w=70, h=40, samples=4, objects=objects), sea()
    r = Renderer(cfg, threads=1)
    r.render(frame, 0.0)  # compiles and prepares the frame's tables
    cam, mp, _sh = r._prepare(frame, 0.0)
    objs = scene.SceneObjects(list(objects))
    objs.update(frame)
    lanes, h, w = r.lanes, cfg.render.height, cfg.render.width
    groups = (w + lanes - 1) // lanes
    entries = np.arange(0, h * groups, 3, dtype=np.int32)  # every third group
    out = {}
    for mode in ("rows", "list"):
        hits = wp.zeros((h, w), dtype=wp.vec4)
        object_hits = wp.zeros((h, w), dtype=wp.vec2)
        steps = wp.zeros((h, w), dtype=wp.int32)
        kw = {"group_list": wp.array(entries, dtype=wp.int32)} if mode == "list" else {}
        march.launch_march(cam, r.sample_params, mp, frame.fields, objs.array, objs.count,
                           hits, object_hits, steps, 0, h, 2, device="cpu", lanes=lanes,
                           **kw)
        out[mode] = (hits.numpy(), object_hits.numpy(), steps.numpy())
    listed = np.zeros((h, groups), bool)
    listed.reshape(-1)[entries] = True
    listed = np.repeat(listed, lanes, axis=1)[:, :w]
    assert (out["rows"][0][listed][..., 3] == march.HIT_SURFACE).any()
    for a, b in zip(out["rows"], out["list"], strict=True):
        np.testing.assert_array_equal(a[listed], b[listed])
        assert not np.any(b[~listed])


@pytest.mark.parametrize("density", [0.0, 0.003, 0.3, 1.0])
def test_the_device_built_group_list_is_the_hosts(density):
    """`adaptive.DeviceGroupList` (CUDA's list: a prefix sum and a scatter on the device)
    gives `group_list`'s entries, in order, for empty, sparse, dense and full flags, the
    last group set or not; run here on the CPU device, whose scan is the same API."""
    rng = np.random.default_rng(int(density * 1000) + 1)
    shape = (37, 53)
    flags = (rng.random(shape) < density).astype(np.int32)
    if 0.0 < density < 1.0:
        flags[-1, -1] = 1 - flags[-1, -1]
    build = adaptive.DeviceGroupList(shape, "cpu")
    got = build(wp.array(flags, dtype=wp.int32, device="cpu")).numpy()
    np.testing.assert_array_equal(got, adaptive.group_list(flags))
    assert got.size == int(flags.sum())


def test_threshold_zero_refines_everything_and_one_sample_is_the_uniform_path():
    cfg, frame = config(samples=3), sea()
    ra, adaptive = render(with_render(cfg, adaptive_threshold=0.0), frame)
    _, uniform = render(with_render(cfg, adaptive=False), frame)
    _, centre = render(with_render(cfg, samples=1), frame)
    assert np.all(ra.sample_counts() == 4.0)
    np.testing.assert_allclose(adaptive, (centre + 3.0 * uniform) / 4.0, rtol=2e-6, atol=1e-9)
    # One sample per pixel: adaptive sampling has nothing to do.
    one = with_render(cfg, samples=1)
    r1, a1 = render(one, frame)
    _, u1 = render(with_render(one, adaptive=False), frame)
    assert not r1.adaptive
    np.testing.assert_array_equal(a1, u1)


def test_adaptive_frames_are_bit_identical_for_any_thread_count():
    """One thread builds the refined list with `adaptive.DeviceGroupList` (as CUDA does),
    two and three deal the host's list to the threads: the same frame bit for bit."""
    cfg, frame = config(w=72, h=44, samples=4), sea()
    r1, one = render(cfg, frame, threads=1)
    r2, two = render(cfg, frame, threads=2)
    r3, three = render(cfg, frame, threads=3)
    np.testing.assert_array_equal(one, two)
    np.testing.assert_array_equal(one, three)
    np.testing.assert_array_equal(r1.sample_counts(), r3.sample_counts())
    # The same renderer twice: the same frame (no state carried over from the last one).
    np.testing.assert_array_equal(r2.render(frame, 0.0), two)


def test_samples_pass_refines_silhouettes_and_glints_and_leaves_the_open_sky_alone():
    cfg = with_render(config(w=96, h=56, samples=4), passes=["samples", "object_id"])
    frame = sea()
    r, img = render(cfg, frame, kind=PassRenderer)
    layers = r.passes()
    counts = layers["samples"][..., 0]
    np.testing.assert_array_equal(counts, r.sample_counts())
    assert set(np.unique(counts)) <= {1.0, 5.0}
    # The ball's silhouette: pixels whose 8 neighbours see another object.
    oid = layers["object_id"][..., 0]
    pad = np.pad(oid, 1, mode="edge")
    edge = np.zeros(oid.shape, bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            edge |= pad[1 + dy:1 + dy + oid.shape[0], 1 + dx:1 + dx + oid.shape[1]] != oid
    assert edge.sum() > 10
    assert np.all(counts[edge] == 5.0)
    # Open sky: rows wholly above the horizon, away from the ball and the sun, vary
    # smoothly and keep their one sample.
    status = r.hits()[..., 3]
    sky_rows = np.flatnonzero((status == march.HIT_NONE).all(axis=1) & (oid == 0).all(axis=1))
    assert sky_rows.size >= 5
    assert np.all(counts[sky_rows[:-2]] == 1.0)
    # The brightest water pixel, the sun's glint, is refined.
    lum = img @ np.array([0.2126, 0.7152, 0.0722])
    water = (status == march.HIT_SURFACE) & (oid == 0)
    j, i = np.unravel_index(np.argmax(np.where(water, lum, 0.0)), lum.shape)
    assert counts[j, i] == 5.0


def test_adaptive_quality_against_64_spp_is_no_worse_than_uniform():
    """configs/default.yaml at 320x180, 4 spp: the adaptive frame's mean absolute error
    (display values) and mean FLIP against a 64-spp uniform frame are at most 3 % above
    the uniform 4-spp frame's (measured: MAE 22 % and FLIP 2 % below it, 29 % of the
    pixels refined)."""
    from oceanwarp.ocean.simulate import make_ocean
    from oceanwarp.regress.compare import flip

    def cfg_for(samples, *extra):
        return load(ROOT / "configs/default.yaml", ["render.width=320", "render.height=180",
                                                     f"render.samples={samples}", *extra])

    frame = make_ocean(cfg_for(1)).frame(0.0)
    _, ref = render(cfg_for(64, "render.adaptive=false"), frame)
    _, uniform = render(cfg_for(4, "render.adaptive=false"), frame)
    ra, adaptive = render(cfg_for(4), frame)
    assert ra.refined_fraction() < 0.6
    display = ra.display
    d_ref = display(ref)

    def errors(img):
        d = display(img)
        return float(np.abs(d - d_ref).mean()), flip(d_ref, d)[0]

    mae_u, flip_u = errors(uniform)
    mae_a, flip_a = errors(adaptive)
    assert mae_a <= 1.03 * mae_u, (mae_a, mae_u)
    assert flip_a <= 1.03 * flip_u, (flip_a, flip_u)


@pytest.mark.parametrize(("setting", "message"), [
    ("render.adaptive=maybe", "render.adaptive"),
    ("render.adaptive=\"true\"", "render.adaptive"),
    ("render.adaptive=1", "render.adaptive"),
    ("render.adaptive_threshold=-0.1", "render.adaptive_threshold"),
    ("render.adaptive_threshold=2", "render.adaptive_threshold"),
])
def test_bad_adaptive_settings_are_config_errors(setting, message):
    with pytest.raises(ConfigError) as e:
        load(ROOT / "configs/default.yaml", [setting])
    lines = str(e.value).splitlines()
    assert len(lines) == 1 and message in lines[0], lines


def test_bad_adaptive_setting_on_the_command_line_is_one_line_exit_2(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("render:\n  samples: 4\n  adaptive: maybe\n")
    proc = subprocess.run([sys.executable, "-m", "oceanwarp", "validate", str(cfg)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = [x for x in (proc.stderr + proc.stdout).splitlines() if "render.adaptive" in x]
    assert len(lines) == 1 and f"{cfg}:3:" in lines[0], lines

