"""render/environment.py: the one interface to the sky and the sun, for both models --
the Preetham wrapper unchanged, the latlong layout, the sun disk's irradiance, below the
horizon, the aerial-perspective table, the config rules of sky.fog_density."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oceanwarp.util.warp_runtime import init

init()

from oceanwarp import config  # noqa: E402
from oceanwarp.render import atmosphere, environment, sky  # noqa: E402
from oceanwarp.render.environment import Environment  # noqa: E402
from oceanwarp.schema import Camera, Config, Sky, Sun  # noqa: E402


def cfg_of(**sky_kw) -> Config:
    return Config(sun=Sun(elevation=sky_kw.pop("el", 25.0), azimuth=sky_kw.pop("az", -80.0)),
                  camera=Camera(position=(0.0, 6.0, 0.0)), sky=Sky(**sky_kw))


@pytest.fixture(scope="module")
def physical():
    return Environment.from_config(cfg_of())


@pytest.fixture(scope="module")
def preetham():
    return Environment.from_config(cfg_of(model="preetham"))


def solid_angles(h, w):
    return np.sin((np.arange(h) + 0.5) * math.pi / h) * (math.pi / h) * (2 * math.pi / w)


def test_preetham_environment_is_the_preetham_sky(preetham):
    p = preetham.params
    dirs = environment.latlong_directions(32, 16).reshape(-1, 3)
    np.testing.assert_array_equal(preetham.radiance_np(dirs),
                                  sky.preetham_sky_np(dirs, p).astype(np.float64))
    table = preetham.table.numpy()
    m = table.shape[0]
    u = 2.0 * np.arange(m) / (m - 1) - 1.0
    px, pz = 0.5 * (u[None, :] + u[:, None]), 0.5 * (u[None, :] - u[:, None])
    py = np.maximum(1.0 - np.abs(px) - np.abs(pz), 0.0)
    d = np.stack([px, py, pz], -1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    np.testing.assert_allclose(table, sky.preetham_sky_np(d.reshape(-1, 3), p).reshape(m, m, 3),
                               rtol=1e-5, atol=1e-7)
    assert preetham.model == "preetham"
    assert np.allclose(preetham.sun_dir, sky.sun_direction(25, -80))


@pytest.mark.parametrize("which", ["physical", "preetham"])
def test_latlong_layout(which, request):
    env = request.getfixturevalue(which)
    w, h = 64, 32
    img = env.latlong(w, h)
    assert img.shape == (h, w, 3) and img.dtype == np.float32 and np.isfinite(img).all()
    dirs = environment.latlong_directions(w, h)
    # Row 0 next to the zenith, the horizon between rows h/2 - 1 and h/2, the last row
    # next to the nadir; column 0's left edge toward -X (the metadata says so).
    assert dirs[0, :, 1].min() > math.cos(math.pi / h) - 1e-9
    assert (dirs[h // 2 - 1, :, 1] > 0).all() and (dirs[h // 2, :, 1] < 0).all()
    assert dirs[-1, :, 1].max() < -math.cos(math.pi / h) + 1e-9
    meta = env.hdri_metadata()
    az0 = math.radians(meta["column0_azimuth_deg"])
    np.testing.assert_allclose(meta["column0_direction"], [math.cos(az0), 0, math.sin(az0)])
    left_edge = np.array([math.cos(az0), 0.0, math.sin(az0)])
    assert np.dot(dirs[h // 2, 0] * [1, 0, 1], left_edge) > 0.99
    # Columns grow in azimuth toward +Z (from -X: through -Z at a quarter of the width).
    assert dirs[h // 4, w // 4, 2] < -0.6 and dirs[h // 4, 3 * w // 4, 2] > 0.6
    # The pixels are the model's radiance toward the pixel centres (the physical one
    # through its elevation x azimuth table: 3 %).
    ref = env.radiance_np(dirs.reshape(-1, 3)).reshape(h, w, 3)
    np.testing.assert_allclose(img, ref, rtol=0.03, atol=2e-5)
    # The sky is symmetric about the sun's vertical plane; the brightest sky column near
    # the horizon is the sun's azimuth.
    sun_az = math.degrees(math.atan2(env.sun_dir[2], env.sun_dir[0]))
    col = int(((sun_az - meta["column0_azimuth_deg"]) % 360.0) / 360.0 * w)
    row = int(h * 0.4)
    assert abs(int(np.argmax(img[row].sum(-1))) - col) <= 1


@pytest.mark.parametrize("which", ["physical", "preetham"])
def test_included_sun_keeps_its_irradiance(which, request):
    env = request.getfixturevalue(which)
    for w in (64, 1024):
        h = w // 2
        diff = env.latlong(w, h, include_sun=True) - env.latlong(w, h)
        e = (diff * solid_angles(h, w)[:, None, None]).sum((0, 1))
        np.testing.assert_allclose(e, env.sun_irradiance, rtol=2e-3)
        el = math.asin(env.sun_dir[1])
        i, j = np.unravel_index(np.argmax(diff.sum(-1)), diff.shape[:2])
        assert abs((i + 0.5) / h * math.pi - (math.pi / 2 - el)) < 2 * math.pi / h


def test_physical_sky_numbers_are_in_the_renderers_units(physical):
    # Daylight, sun 25 deg: sky irradiance on the ground 10-25 klx (0.08-0.2 E0), a
    # direct normal sun of 60-100 klx, a zenith of 1-5 kcd/m^2 (Preetham at T 2.5: 4.3).
    y = np.array([0.2126, 0.7152, 0.0722])
    assert 0.08 < physical.sky_irradiance @ y < 0.2
    assert 0.45 < physical.sun_irradiance @ y < 0.8
    zen = physical.radiance_np(np.array([[0.0, 1.0, 0.0]]))[0] @ y
    assert 1000 / 128000 < zen < 5000 / 128000
    assert physical.sky_irradiance[2] > physical.sky_irradiance[0]  # skylight is blue
    assert physical.sun_irradiance[0] > physical.sun_irradiance[2]  # the sun yellow


@pytest.mark.parametrize("model", ["physical", "preetham"])
@pytest.mark.parametrize("el", [60.0, 2.0, -3.0, -6.0])
def test_every_direction_is_finite_for_every_sun(model, el):
    env = Environment.from_config(cfg_of(model=model, el=el))
    dirs = environment.latlong_directions(48, 24).reshape(-1, 3)
    rad = env.radiance_np(dirs)
    assert np.isfinite(rad).all() and (rad >= 0).all()
    assert np.isfinite(env.table.numpy()).all()
    ins, tr = env.aerial_np(dirs, np.full(len(dirs), 3000.0))
    assert np.isfinite(ins).all() and (ins >= 0).all() and ((tr >= 0) & (tr <= 1)).all()
    if el < -1.0:
        assert np.all(env.sun_irradiance == 0.0)


def test_aerial_perspective_against_the_air(physical):
    # Transmittance of a nearly horizontal path from the camera against Beer-Lambert
    # over the same path on the sphere (numpy quadrature of the extinction): 2 %.
    atm = physical.atmosphere
    p = atm.params
    ray, mie = np.array(p.rayleigh_scattering), np.array(p.mie_extinction)
    r0 = atmosphere.BOTTOM_RADIUS_M + physical.altitude
    d = np.array([[math.cos(0.001), math.sin(0.001), 0.0]])
    for t in (0.0, 500.0, 5000.0, 20000.0):
        s = np.linspace(0.0, t, 2001)
        h = np.sqrt(r0 * r0 + s * s + 2.0 * r0 * math.sin(0.001) * s) - atmosphere.BOTTOM_RADIUS_M
        ext = (np.outer(np.exp(-h / atmosphere.RAYLEIGH_SCALE_HEIGHT_M), ray)
               + np.outer(np.exp(-h / atmosphere.MIE_SCALE_HEIGHT_M), mie))
        tau = np.trapezoid(ext, s, axis=0) if t > 0 else np.zeros_like(ray)
        ins, tr = physical.aerial_np(d, t)
        ref = atmosphere.transmittance_to_rgb(np.exp(-tau))
        np.testing.assert_allclose(tr[0], ref, rtol=0.02, atol=1e-4, err_msg=f"t = {t} m")
        if t == 0.0:
            np.testing.assert_allclose(ins[0], 0.0, atol=1e-7)
    # Far away along an upward view the air's light becomes the sky's (10 %).
    up = np.array([[math.cos(0.3), math.sin(0.3), 0.0]])
    ins, tr = physical.aerial_np(up, 1.0e6)
    np.testing.assert_allclose(ins[0], physical.radiance_np(up)[0], rtol=0.10)
    # More air, less transmittance and more haze, monotonically.
    ts = np.linspace(0.0, 50000.0, 40)
    ins, tr = physical.aerial_np(np.repeat(d, len(ts), 0), ts)
    assert np.all(np.diff(tr, axis=0) <= 1e-7) and np.all(np.diff(ins, axis=0) >= -1e-7)


def test_aerial_perspective_off_and_the_preetham_fog():
    off = Environment.from_config(cfg_of(aerial_perspective=False))
    assert off.aerial.enabled == 0
    fog = Environment.from_config(cfg_of(model="preetham", fog_density=1e-3))
    d = np.array([[0.0, -0.1, -1.0]]) / math.hypot(0.1, 1.0)
    for t in (10.0, 1000.0, 5000.0):
        _ins, tr = fog.aerial_np(d, t)
        np.testing.assert_allclose(tr[0], math.exp(-1e-3 * t), rtol=0.02)


@pytest.mark.parametrize("key, value", [("fog_density", 0.001), ("turbidity", 4.0)])
def test_preetham_keys_are_refused_under_the_physical_model(tmp_path, key, value):
    # The Preetham model's own keys would do nothing under the physical sky, so setting
    # them there is an error that names the key that does the job.
    path = tmp_path / "sky.yaml"
    path.write_text(f"sky:\n  {key}: {value}\n")
    with pytest.raises(config.ConfigError) as err:
        config.load(path)
    msg = str(err.value)
    assert "sky.yaml:2" in msg and f"sky.{key}" in msg and "sky.aerosol" in msg
    assert "\n" not in msg.strip()
    path.write_text(f"sky:\n  model: preetham\n  {key}: {value}\n")
    assert getattr(config.load(path).sky, key) == value


def test_a_new_sun_reuses_the_constituents_tables(physical):
    # Transmittance and multiple scattering depend only on the air: a second sun
    # position with the same sky.* reuses them and builds only its sky and haze tables.
    other = Environment.from_config(cfg_of(el=40.0, az=10.0))
    assert other.atmosphere is physical.atmosphere
    assert other.timings["transmittance_and_multiple_scattering_s"] < 0.05
    assert set(other.timings) == {"transmittance_and_multiple_scattering_s", "sky_table_s",
                                  "aerial_perspective_s"}
    hazier = Environment.from_config(cfg_of(aerosol=10.0))
    assert hazier.atmosphere is not physical.atmosphere


def test_the_renderer_sees_the_far_sea_through_the_air():
    # The same frame with and without aerial perspective in a 2 km haze (the sun behind
    # the camera): near water barely changes, the far sea 300-700 m away (just under the
    # horizon) turns toward the horizon sky.
    from oceanwarp.ocean import sampling
    from oceanwarp.render import camera, march
    from oceanwarp.render.renderer import Renderer
    from oceanwarp.schema import Render

    frame = sampling.analytic_frame([(0.3, 3, 1, 0.2), (0.1, -5, 7, 1.1)], patch_size=48.0,
                                    n=64, choppiness=1.0, foam_threshold=0.95)
    cam = Camera(position=(0.0, 6.0, 0.0), yaw=-90.0, pitch=-2.0, fov=30.0)
    images = {}
    for ap in (True, False):
        cfg = Config(camera=cam, render=Render(width=48, height=32),
                     sun=Sun(elevation=20.0, azimuth=90.0),
                     sky=Sky(aerial_perspective=ap, aerosol=2.0))
        r = Renderer(cfg, threads=2)
        images[ap] = (r.render(frame, 0.0), r.hits(), r)
    (with_air, hits, r), (without, _h, _r) = images[True], images[False]
    water = hits[..., 3] == march.HIT_SURFACE
    t = np.where(water, hits[..., 0], np.nan)
    far = water & (t > 300.0)
    assert far.sum() > 10
    # Every water pixel is the same pixel without air, times the table's transmittance,
    # plus its in-scattering, along the pixel's ray over its hit distance (1 spp: the
    # pixel centre's ray).
    dirs, _ = camera.ray_directions(cfg.camera, cfg.render)
    mid = water & (t < 250.0)  # the horizon row's far sea is seen along another ray
    ins, tr = r.env.aerial_np(dirs[mid], t[mid])
    np.testing.assert_allclose(with_air[mid], without[mid] * tr + ins, rtol=2e-3, atol=1e-6)
    assert np.all(tr[t[mid] > 100.0] < 0.9)  # 2 km visibility: e^(-2 x 0.1) = 0.82
    horizon = r.env.radiance_np(np.array([[0.0, 0.001, -1.0]]))[0]
    gap_with = np.abs(with_air[far] - horizon).mean()
    gap_without = np.abs(without[far] - horizon).mean()
    assert gap_with < 0.6 * gap_without


@pytest.mark.parametrize("model", ["physical", "preetham"])
def test_rays_leaving_the_scene_downward_see_a_darkened_horizon(model):
    import warp as wp

    @wp.kernel
    def below(table: wp.array2d(dtype=wp.vec3), params: sky.SkyParams,
              dirs: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
        i = wp.tid()
        out[i] = environment.below_horizon(table, params, dirs[i])

    env = Environment.from_config(cfg_of(model=model))
    el = np.radians(np.linspace(-89.0, -0.01, 30))
    dirs = np.stack([np.cos(el) * 0.6, np.sin(el), np.cos(el) * -0.8], -1).astype(np.float32)
    out = wp.empty(len(dirs), dtype=wp.vec3)
    wp.launch(below, dim=len(dirs), inputs=[env.table, env.params, wp.array(dirs, dtype=wp.vec3),
                                            out])
    rad = out.numpy()
    horizon = environment.sky_lookup_np(env.table, np.array([[0.6, 0.0, -0.8]]))[0]
    assert np.isfinite(rad).all() and (rad >= 0).all()
    np.testing.assert_allclose(rad[-1], horizon, rtol=3e-3)  # continuous at the horizon
    lum = rad.sum(-1)
    assert np.all(np.diff(lum) >= -1e-9)  # darker with depth
    assert lum[0] >= 0.29 * horizon.sum()  # toward below_horizon_factor (0.3), not black
