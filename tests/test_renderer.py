"""Rendered images: finite, sky above and sea below, glitter where the mirror says,
deterministic for any thread count, objects where they project, floats on the surface."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oceanwarp.util.warp_runtime import init

init()

from oceanwarp.ocean import sampling  # noqa: E402
from oceanwarp.render import camera, march, sky  # noqa: E402
from oceanwarp.render.renderer import Renderer  # noqa: E402
from oceanwarp.schema import Camera, Config, Ocean, Render, Scene, SceneObject, Sun, Water  # noqa: E402, E501

WAVES = [(0.35, 3, 1, 0.2), (0.12, -5, 7, 1.1), (0.05, 11, -6, 2.0)]


def sea(phase: float = 0.0, scale: float = 1.0):
    waves = [(a * scale, mx, mz, p + phase * (1 + i)) for i, (a, mx, mz, p) in enumerate(WAVES)]
    return sampling.analytic_frame(waves, patch_size=48.0, n=128, choppiness=1.0,
                                   foam_threshold=0.95)


def config(w=48, h=32, **kw) -> Config:
    cam = kw.pop("camera", Camera(position=(0.0, 4.0, 0.0), look_at=(0.0, 1.0, -40.0), fov=50.0))
    render = Render(width=w, height=h, **kw.pop("render", {}))
    return Config(camera=cam, render=render, **kw)


def render(cfg: Config, frame=None, threads=None, t=0.0):
    r = Renderer(cfg, device="cpu", threads=threads)
    img = r.render(sea() if frame is None else frame, t)
    return r, img


def test_sky_above_the_horizon_and_sea_below():
    cfg = config(camera=Camera(position=(0.0, 5.0, 0.0), yaw=-90.0, pitch=0.0, fov=40.0))
    r, img = render(cfg)
    assert img.shape == (32, 48, 3) and img.dtype == np.float32
    assert np.isfinite(img).all() and (img >= 0).all()
    status = r.hits()[..., 3]
    assert np.all(status[:12] == march.HIT_NONE)  # sky
    assert np.all(status[-12:] == march.HIT_SURFACE)  # sea
    # Sky pixels are the sky model's radiance (through the renderer's table, to ~2 %).
    dirs, _ = camera.ray_directions(cfg.camera, cfg.render)
    expected = r.env.radiance_np(dirs[:10].reshape(-1, 3)).reshape(10, 48, 3)
    np.testing.assert_allclose(img[:10], expected, rtol=0.02, atol=1e-5)
    disp = r.display(img)
    assert disp.shape == img.shape and 0.0 <= disp.min() and disp.max() <= 1.0
    # The sea is darker and bluer-green than the sky above it.
    assert img[-1].mean() < img[0].mean()


def test_sun_glitter_is_at_the_mirror_direction():
    # A nearly flat sea (waves a tenth of the default) with the sun ahead and up.
    sun = Sun(elevation=25.0, azimuth=-100.0)
    cam = Camera(position=(0.0, 8.0, 0.0), yaw=-90.0, pitch=-22.0, fov=50.0)
    cfg = config(w=96, h=64, camera=cam, sun=sun)
    r, img = render(cfg, frame=sea(scale=0.1))
    lum = img @ np.array([0.2126, 0.7152, 0.0722])
    water = r.hits()[..., 3] == march.HIT_SURFACE
    s = sky.sun_direction(sun.elevation, sun.azimuth)
    mirror = np.array([s[0], -s[1], s[2]])
    expected = camera.project(cam, 96, 64, np.array(cam.position) + 100.0 * mirror)
    assert 0 <= expected[0] < 96 and 0 <= expected[1] < 64
    lum = np.where(water, lum, 0.0)
    # Smooth over 5 x 5 pixels, then the brightest water pixel.
    k = np.ones(5) / 5
    sm = np.apply_along_axis(lambda v: np.convolve(v, k, "same"), 0, lum)
    sm = np.apply_along_axis(lambda v: np.convolve(v, k, "same"), 1, sm)
    j, i = np.unravel_index(np.argmax(sm), sm.shape)
    assert math.hypot(i + 0.5 - expected[0], j + 0.5 - expected[1]) < 6.0, (i, j, expected)
    # And it is a glint: far brighter than the median water pixel.
    assert lum[j, i] > 20 * np.median(lum[water])


def test_renders_are_bit_identical_across_runs_and_thread_counts():
    cfg = config(w=40, h=30, render={"samples": 3, "filter": "gaussian", "filter_width": 0.6})
    frame = sea()
    r1 = Renderer(cfg, threads=1)
    r2 = Renderer(cfg, threads=2)
    a = r1.render(frame, 0.0)
    b = r1.render(frame, 0.0)
    c = r2.render(frame, 0.0)
    assert np.array_equal(a, b)
    assert np.array_equal(a, c)
    one = Renderer(config(w=40, h=30), threads=2).render(frame, 0.0)
    assert not np.array_equal(a, one)  # the samples and the filter do change the image
    assert np.isfinite(a).all()


EXTREMES = {
    "under_water": {"camera": Camera(position=(0.0, -2.0, 0.0), look_at=(0.0, 1.0, -10.0))},
    "straight_up": {"camera": Camera(position=(0.0, 3.0, 0.0), look_at=(0.0, 100.0, 0.0))},
    "straight_down": {"camera": Camera(position=(0.0, 3.0, 0.0), look_at=(0.0, -100.0, 0.0))},
    "under_water_up": {"camera": Camera(position=(0.0, -2.0, 0.0), look_at=(0.0, 100.0, 0.0))},
    "under_water_down": {"camera": Camera(position=(0.0, -2.0, 0.0), look_at=(0.0, -9.0, 0.0))},
    "fov_1": {"camera": Camera(position=(0.0, 3.0, 0.0), look_at=(0.0, 0.0, -60.0), fov=1.0)},
    "fov_170": {"camera": Camera(position=(0.0, 3.0, 0.0), look_at=(0.0, 0.0, -60.0),
                                 fov=170.0)},
    "on_the_surface": {"camera": Camera(position=(0.0, 0.0, 0.0), look_at=(0.0, 0.0, -60.0))},
    "image_1x1": {"w": 1, "h": 1},
    "image_1024x8": {"w": 1024, "h": 8},
    "sun_below_horizon": {"sun": Sun(elevation=-10.0)},
}


@pytest.mark.parametrize("name", sorted(EXTREMES))
def test_extreme_views_render_finite(name):
    kw = dict(EXTREMES[name])
    w, h = kw.pop("w", 24), kw.pop("h", 16)
    cfg = config(w=w, h=h, **kw)
    r, img = render(cfg)
    assert img.shape == (h, w, 3)
    assert np.isfinite(img).all(), name
    assert (img >= 0).all(), name
    disp = r.display(img)
    assert np.isfinite(disp).all() and 0.0 <= disp.min() and disp.max() <= 1.0


def test_camera_under_water_sees_the_surface_from_below():
    cfg = config(camera=Camera(position=(0.0, -2.0, 0.0), look_at=(0.0, 5.0, -10.0),
                               fov=60.0))
    r, img = render(cfg)
    status = r.hits()[..., 3]
    assert (status == march.HIT_SURFACE).mean() > 0.5
    # Under water everything is tinted by the water: green-blue over red.
    assert img[..., 2].mean() > img[..., 0].mean()


def test_a_sphere_covers_the_pixels_it_projects_to():
    ball = SceneObject(shape="sphere", position=(1.0, 2.0, -12.0), size=(1.0, 1.0, 1.0),
                       material={"albedo": (0.9, 0.1, 0.1), "roughness": 0.5})
    cam = Camera(position=(0.0, 2.5, 0.0), look_at=(1.0, 2.0, -12.0), fov=30.0)
    cfg = config(w=64, h=48, camera=cam, scene=Scene(objects=[ball]))
    r, img = render(cfg)
    oh = r.object_hits()
    centre = camera.project(cam, 64, 48, np.array(ball.position))
    dist = np.linalg.norm(np.array(ball.position) - np.array(cam.position))
    radius_px = math.asin(1.0 / dist) / (2 * math.tan(math.radians(15)) / 48)
    jj, ii = np.mgrid[0:48, 0:64]
    rr = np.hypot(ii + 0.5 - centre[0], jj + 0.5 - centre[1])
    inside = rr < 0.8 * radius_px
    outside = rr > 1.2 * radius_px
    assert inside.sum() > 50
    assert np.all(oh[..., 1][inside] == 0)
    assert np.all(oh[..., 1][outside] == -1)
    # The sphere is red and lit: its pixels differ from the scene without it.
    _r0, empty = render(config(w=64, h=48, camera=cam))
    assert np.all(np.any(img[inside] != empty[inside], axis=-1))
    assert img[inside][:, 0].mean() > 2 * img[inside][:, 2].mean()
    assert np.isfinite(img).all()


def test_objects_cast_shadows_on_the_water():
    sun = Sun(elevation=40.0, azimuth=-90.0)
    # A large box between the sun and the sea in front of the camera.
    box = SceneObject(shape="box", position=(0.0, 6.0, -26.0), size=(3.0, 0.3, 3.0))
    cam = Camera(position=(0.0, 3.0, 0.0), look_at=(0.0, 0.0, -20.0), fov=40.0)
    lit = config(w=48, h=32, camera=cam, sun=sun, scene=Scene(objects=[box]),
                 water={"shadows": False})
    shaded = lit.model_copy(update={"water": lit.water.model_copy(update={"shadows": True})})
    frame = sea(scale=0.3)
    r, a = render(lit, frame=frame)
    _r, b = render(shaded, frame=frame)
    water = (r.hits()[..., 3] == march.HIT_SURFACE) & (r.object_hits()[..., 1] < 0)
    darker = (b.sum(-1) < a.sum(-1) - 1e-6) & water
    assert darker.sum() > 10
    assert np.all(b[water] <= a[water] + 1e-6)


def test_floating_objects_stay_on_the_surface():
    buoy = SceneObject(shape="capsule", position=(2.0, 0.0, -9.0), size=(0.4, 0.6, 0.4),
                       draft=0.3, float=True)
    fixed = SceneObject(shape="box", position=(-3.0, 1.0, -12.0), size=(0.5, 0.5, 0.5))
    cfg = config(w=32, h=24, scene=Scene(objects=[buoy, fixed]))
    r = Renderer(cfg)
    ys = []
    for step in range(5):
        frame = sea(phase=0.7 * step)
        img = r.render(frame, 0.3 * step)
        assert np.isfinite(img).all()
        placed = r.objects.placed[0]
        h, n = sampling.surface_at(frame, [2.0], [-9.0], iterations=8)
        assert placed.center[0] == 2.0 and placed.center[2] == -9.0
        assert abs(placed.center[1] - (h[0] - 0.3)) < 1e-4
        # Tilted to the normal: the local +Y axis is the surface normal.
        np.testing.assert_allclose(placed.rotation @ [0.0, 1.0, 0.0], n[0], atol=1e-5)
        np.testing.assert_allclose(r.objects.placed[1].center, fixed.position)
        ys.append(placed.center[1])
    assert np.ptp(ys) > 0.05  # it really moves with the waves


def test_foam_whitens_the_water_where_the_frame_has_it():
    cam = Camera(position=(0.0, 6.0, 0.0), look_at=(0.0, 0.0, -12.0), fov=50.0)
    cfg = config(w=48, h=32, camera=cam)
    frame = sampling.analytic_frame([(1.6, 3, 1, 0.0)], patch_size=48.0, n=128,
                                    choppiness=1.2, foam_threshold=0.8)
    assert frame.foam.numpy().max() > 0.5
    bare = sampling.analytic_frame([(1.6, 3, 1, 0.0)], patch_size=48.0, n=128,
                                   choppiness=1.2)
    r, foamy = render(cfg, frame=frame)
    _r, plain = render(cfg, frame=bare)
    water = r.hits()[..., 3] == march.HIT_SURFACE
    lum_foamy = foamy[water] @ np.array([0.2126, 0.7152, 0.0722])
    lum_plain = plain[water] @ np.array([0.2126, 0.7152, 0.0722])
    brighter = lum_foamy > 1.5 * lum_plain
    assert brighter.mean() > 0.05
    # Foam is near white: where it brightens the water, red catches up with blue.
    sel = foamy[water][brighter]
    assert (sel[:, 0] / sel[:, 2]).mean() > (plain[water][brighter][:, 0]
                                             / plain[water][brighter][:, 2]).mean()


def test_the_seabed_colour_shows_through_shallow_water_only():
    cam = Camera(position=(0.0, 5.0, 0.0), look_at=(0.0, 0.0, -4.0), fov=40.0)
    red, blue = (0.9, 0.25, 0.1), (0.1, 0.25, 0.9)

    def look(depth, albedo):
        cfg = config(w=32, h=24, camera=cam, ocean=Ocean(depth=depth),
                     water=Water(seabed_albedo=albedo))
        r, img = render(cfg, frame=sea(scale=0.3))
        return img[r.hits()[..., 3] == march.HIT_SURFACE]

    # Through 1.5 m of water the bed tints the sea toward its own colour ...
    on_red, on_blue = look(1.5, red), look(1.5, blue)
    assert on_red.size > 0
    assert np.all(on_red[:, 0] > on_blue[:, 0]) and np.all(on_red[:, 2] < on_blue[:, 2])
    # ... which fades with depth (Beer-Lambert), red far faster than blue (water absorbs
    # red), and deep water never sees it.
    deep_red, deep_blue = look(8.0, red), look(8.0, blue)
    shallow_diff = np.abs(on_red - on_blue).mean(axis=0)
    deep_diff = np.abs(deep_red - deep_blue).mean(axis=0)
    fade = deep_diff[[0, 2]] / shallow_diff[[0, 2]]
    assert np.all(fade < 1.0) and fade[0] < 0.2 * fade[1]
    np.testing.assert_array_equal(look(math.inf, red), look(math.inf, blue))


@pytest.mark.parametrize("key, low, high", [("sss_crest_power", 4, 8),
                                            ("sss_back_power", 3, 6),
                                            ("sss_view_power", 2, 5)])
def test_higher_scattering_exponents_narrow_the_glow(key, low, high):
    # Looking toward a low sun: every term of the scattered body light is a power of a
    # number in [0, 1], so a higher exponent can only darken, and it does somewhere.
    cam = Camera(position=(0.0, 4.0, 0.0), look_at=(0.0, 1.0, -40.0), fov=50.0)

    def look(power):
        cfg = config(w=48, h=32, camera=cam, sun=Sun(elevation=8.0, azimuth=-90.0),
                     water=Water(sss_crest=20.0, sss_view=0.5, sss_height_scale=2.0,
                                 **{key: power}))
        r, img = render(cfg)
        return img[r.hits()[..., 3] == march.HIT_SURFACE]

    a, b = look(low), look(high)
    assert np.all(b <= a + 1e-6)
    assert ((a - b) / np.maximum(a, 1e-6)).max() > 0.01


@pytest.mark.parametrize("filt", ["box", "gaussian"])
@pytest.mark.parametrize("roll", [0.0, 25.0, 180.0])
def test_rows_looking_up_are_exactly_the_rows_whose_rays_all_point_up(filt, roll):
    cam = Camera(position=(0.0, 5.0, 0.0), yaw=-90.0, pitch=6.0, roll=roll, fov=40.0)
    rnd = Render(width=64, height=48, samples=4, filter=filt)
    cp = camera.camera_params(cam, 64, 48)
    up = camera.rows_looking_up(cp, camera.sample_params(rnd))
    lowest = np.min([camera.ray_directions(cam, rnd, sample=s)[0][..., 1].min(axis=1)
                     for s in range(4)], axis=0)
    assert np.all(lowest[up] > 0.0)  # never a row with a ray that points down
    if roll == 180.0:
        assert up[-1] and not up[0]  # upside down: the sky is at the bottom
    else:
        assert up[0] and not up[-1]
    # Conservative by at most the filter's reach: a row whose sampled rays all point up
    # by more than the change of d.y over that reach (in x and y) is flagged.
    per_pixel = 2.0 * math.tan(math.radians(20.0)) / 48
    reach = 1.0 if filt == "box" else 2.0 * camera.GAUSSIAN_SUPPORT * rnd.filter_width
    assert np.all(up[lowest > 2.0 * reach * per_pixel])
    assert up.sum() > 10


def test_skipping_the_sky_rows_changes_no_pixel(monkeypatch):
    cfg = config(w=64, h=40, camera=Camera(position=(0.0, 5.0, 0.0), yaw=-90.0, pitch=-2.0,
                                           fov=40.0), render={"samples": 2})
    r, img = render(cfg)
    skipped = r._sky_rows_host.copy()
    assert 5 < skipped.sum() < 35
    monkeypatch.setattr(camera, "rows_looking_up",
                        lambda cp, sp: np.zeros(int(cp.height), dtype=bool))
    r2, full = render(cfg)
    assert not r2._sky_rows_host.any()
    assert np.array_equal(img, full)
    np.testing.assert_array_equal(r.hits(), r2.hits())
    np.testing.assert_array_equal(r.march_steps(), r2.march_steps())
