"""The reference integrator (render/reference.py) against outside references.

Every test states its tolerance next to the assertion; Monte Carlo tolerances are a
multiple of the estimator's own standard error where the test can compute it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import oceanwarp
from oceanwarp.ocean.sampling import analytic_frame
from oceanwarp.render import brdf, camera, optics
from oceanwarp.render import reference as ref
from oceanwarp.render.environment import sky_lookup_np

IOR = 1.333
ABSORBING = ref.MediumRGB(absorption=(0.35, 0.05, 0.01), scattering=(0.0, 0.0, 0.0))
"""A water that only absorbs: nothing that enters comes back."""
UP = np.array([0.0, 1.0, 0.0])


def _cfg(*sets: str):
    base = ["sky.model=preetham", "sky.fog_density=0.0", "render.width=32", "render.height=16",
            "ocean.cascades=1", "ocean.resolution=64", "ocean.patch_size=64.0"]
    return oceanwarp.load_config("configs/default.yaml", base + list(sets))


def _flat(cov=None):
    """A frame with no resolved waves; ``cov`` the microfacet slope covariance."""
    frame = analytic_frame([], patch_size=64.0, n=64)
    if cov is not None:
        xx, zz, xz = cov
        frame = dataclasses.replace(frame, unresolved_slope_covariance=(
            (1.0e-3, xx, zz, xz), (1.0e6, xx, zz, xz)))
    return frame


def _subpixel_dirs(cfg, m: int = 6) -> np.ndarray:
    """(H, W, m*m, 3) ray directions on an m x m grid inside every pixel (the box filter)."""
    w, h = cfg.render.width, cfg.render.height
    pose = camera.camera_pose(cfg.camera, 0.0)
    tan = math.tan(math.radians(pose.fov) / 2.0)
    off = (np.arange(m) + 0.5) / m
    px = (np.arange(w)[:, None] + off[None, :]).reshape(-1)
    py = (np.arange(h)[:, None] + off[None, :]).reshape(-1)
    sx = (2.0 * px / w - 1.0) * tan * w / h
    sy = (1.0 - 2.0 * py / h) * tan
    d = (pose.forward[None, None, :] + sx[None, :, None] * pose.right[None, None, :]
         + sy[:, None, None] * pose.up[None, None, :])
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return d.reshape(h, m, w, m, 3).transpose(0, 2, 1, 3, 4).reshape(h, w, m * m, 3)


# ----------------------------------------------------------------------------- interface


@pytest.mark.parametrize("mu, side, alpha", [(0.9, 1, 0.1), (0.5, 1, 0.2), (0.3, 1, 0.1),
                                             (0.9, -1, 0.1), (0.85, -1, 0.2)])
def test_interface_furnace_and_sampling_weights(mu, side, alpha):
    """White furnace of the rough dielectric: with every direction seeing radiance 1 the
    reflected plus transmitted flux is 1 less the single-scattering microfacet loss, here
    below 2 % (Beckmann, these roughnesses and angles); each sample's weight is exactly
    f |cos| / pdf of `interface_eval` (1e-4), and the mean weights equal a midpoint
    quadrature of int f |cos| over the sphere (2 % + 4 standard errors)."""
    cov = (0.5 * alpha**2, 0.3 * alpha**2, 0.1 * alpha**2)
    wo = np.array([math.sqrt(1 - mu * mu), side * mu, 0.0])
    n_samples = 200_000
    u = np.random.default_rng(7).random((n_samples, 3))
    wi, weight, pdf, kind = ref.interface_sample_np(UP, cov, IOR, wo, u)
    etap = IOR if side > 0 else 1.0 / IOR  # flux = radiance weight x etap^2 across
    flux = np.where(kind == 2, weight * etap**2, np.where(kind == 1, weight, 0.0))
    total = flux.mean()
    assert 0.98 <= total <= 1.0 + 4 * flux.std() / math.sqrt(n_samples), total

    ok = kind > 0
    f, p = ref.interface_eval_np(np.broadcast_to(UP, wi.shape), cov, IOR,
                                 np.broadcast_to(wo, wi.shape), wi)
    ratio = f[ok] * np.abs(wi[ok, 1]) / p[ok] / weight[ok]
    np.testing.assert_allclose(ratio, 1.0, atol=1e-4)

    # Quadrature of the reflected and transmitted halves on a (mu, phi) midpoint grid,
    # finer near the lobes (mu uniform in its square root).
    m = 1200
    s = (np.arange(m) + 0.5) / m
    mus = s * s
    dmu = 2 * s / m
    phis = (np.arange(2 * m) + 0.5) / (2 * m) * 2 * math.pi
    mg, pg = np.meshgrid(mus, phis, indexing="ij")
    st = np.sqrt(1 - mg**2)
    for hemi, k in ((side, 1), (-side, 2)):
        dirs = np.stack([st * np.cos(pg), hemi * mg, st * np.sin(pg)], -1).reshape(-1, 3)
        fv, _ = ref.interface_eval_np(np.broadcast_to(UP, dirs.shape), cov, IOR,
                                      np.broadcast_to(wo, dirs.shape), dirs)
        quad = (fv.reshape(m, 2 * m) * mg * dmu[:, None] * (2 * math.pi / (2 * m))).sum()
        mc = np.where(kind == k, weight, 0.0)
        err = 4 * mc.std() / math.sqrt(n_samples)
        assert abs(mc.mean() - quad) <= 0.02 * quad + err, (k, mc.mean(), quad)


def test_interface_reciprocity():
    """f(a, b) eta_b^2 = f(b, a) eta_a^2 for the radiance BSDF (Veach 1997, sec. 5.2; for
    reflection eta_a = eta_b), eta the index on a direction's side: 1e-4 relative (or 5e-5
    absolute) on random pairs, with an anisotropic lobe (covariance with a cross term)."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(20000, 3))
    b = rng.normal(size=(20000, 3))
    a /= np.linalg.norm(a, axis=1)[:, None]
    b /= np.linalg.norm(b, axis=1)[:, None]
    cov = (0.06, 0.035, 0.012)
    n = np.broadcast_to(UP, a.shape)
    fab, _ = ref.interface_eval_np(n, cov, IOR, a, b)
    fba, _ = ref.interface_eval_np(n, cov, IOR, b, a)
    eta_a = np.where(a[:, 1] > 0, 1.0, IOR)
    eta_b = np.where(b[:, 1] > 0, 1.0, IOR)
    live = fab > 1e-4
    assert live.sum() > 300  # both reflection and transmission pairs are in the sample
    assert ((a[live, 1] * b[live, 1]) < 0).sum() > 100
    np.testing.assert_allclose(fab[live] * eta_b[live] ** 2, fba[live] * eta_a[live] ** 2,
                               rtol=1e-4, atol=5e-5)  # float32 in the lobe's tails
    # ... and without the eta^2 factor transmission is not symmetric (the test can fail).
    cross = live & (a[:, 1] * b[:, 1] < 0)
    assert not np.allclose(fab[cross], fba[cross], rtol=0.1)


# ----------------------------------------------------------------------------- images


def _mirror_cfg():
    return _cfg("water.roughness=0.0", "camera.position=[0.0, 10.0, 0.0]",
                "camera.look_at=[0.0, 0.0, -10.0]", "camera.fov=60.0",
                "sun.azimuth=90.0", "sun.elevation=40.0")


def test_flat_mirror_sea_and_absorbing_body():
    """A flat, smooth sea over an infinitely deep, purely absorbing body shows F(theta)
    times the sky in the mirror direction (exact Fresnel, the same sky table) and no
    light from the water: each row's mean within 4 standard errors of the reflect/refract
    choice plus 1 %."""
    cfg = _mirror_cfg()
    spp = 64
    r = ref.ReferenceRenderer(cfg, samples=spp, seed=5, medium=ABSORBING)
    img = r.render(_flat(), 0.0)
    dirs = _subpixel_dirs(cfg)
    assert (dirs[..., 1] < 0).all()  # all sea
    mirror = dirs * np.array([1.0, -1.0, 1.0])
    sky_rgb = sky_lookup_np(r.env.table, mirror)
    fres = brdf.fresnel_dielectric_np(-dirs[..., 1].reshape(-1),
                                      np.full(dirs[..., 1].size, IOR)).reshape(dirs.shape[:3])
    expect = (fres[..., None] * sky_rgb).mean(axis=2)
    # Per sample: the reflection, picked with P = max(F, REFLECT_MIN) and weighted F / P.
    pick = np.maximum(fres, 0.5)
    var = (fres**2 * (1 / pick - 1))[..., None] * sky_rgb**2
    row_sigma = np.sqrt(var.mean(axis=2).sum(axis=1) / spp) / cfg.render.width
    got_rows, want_rows = img.mean(axis=1), expect.mean(axis=1)
    assert np.all(np.abs(got_rows - want_rows) <= 4 * row_sigma + 0.01 * want_rows), (
        got_rows / want_rows)


def _glint_cfg():
    # The sun 30 degrees up toward -Z, the camera looking at its flat-sea reflection.
    return _cfg("sky.intensity=0.0", "sun.elevation=30.0", "sun.azimuth=-90.0",
                "camera.position=[0.0, 10.0, 0.0]", "camera.look_at=[0.0, 0.0, -17.32]",
                "camera.fov=16.0", "render.width=16", "render.height=16",
                "water.roughness=0.0")


def test_glint_matches_cox_munk_glitter_radiance():
    """Sun glitter of a flat-mean sea with Gaussian slopes (anisotropic covariance):
    L = E F(w) p(zx, zz) / (4 cos(theta_v) cos^4(beta)) (Cox and Munk 1954), per pixel
    averaged over the pixel; the image mean within 3 % and every pixel within 8 %
    (Smith masking, absent from the formula, is above 0.99 here; 64 paths per pixel)."""
    cfg = _glint_cfg()
    cov = (0.020, 0.012, 0.003)
    r = ref.ReferenceRenderer(cfg, samples=64, seed=2, medium=ABSORBING)
    img = r.render(_flat(cov), 0.0)
    e_sun = r.env.sun_irradiance
    l = r.env.sun_dir
    v = -_subpixel_dirs(cfg)
    m = v + l
    m /= np.linalg.norm(m, axis=-1, keepdims=True)
    zx, zz = -m[..., 0] / m[..., 1], -m[..., 2] / m[..., 1]
    xx, cz, xz = cov
    det = xx * cz - xz * xz
    p = np.exp(-0.5 * (cz * zx**2 - 2 * xz * zx * zz + xx * zz**2) / det) / (
        2 * math.pi * math.sqrt(det))
    vm = np.sum(v * m, axis=-1)
    fres = brdf.fresnel_dielectric_np(vm.reshape(-1), np.full(vm.size, IOR)).reshape(vm.shape)
    glitter = fres * p / (4 * v[..., 1] * m[..., 1] ** 4)
    expect = glitter.mean(axis=2)[..., None] * e_sun[None, None, :]
    assert abs(img.mean() / expect.mean() - 1.0) < 0.03, img.mean() / expect.mean()
    np.testing.assert_allclose(img, expect, rtol=0.08)


def test_medium_reflectance_gordon():
    """Irradiance reflectance just below a flat sea of a deep, scattering water with
    b_b << a, sun at the zenith: R = 0.0001 + 0.3244 X + 0.1425 X^2 + 0.1308 X^3,
    X = b_b / (a + b_b) (Gordon, Brown and Jacobs 1975), about 0.33 b_b / a; within 10 %
    (their fit spans phase functions to about that), from the integrator's own
    free-flight and phase sampling. A purely absorbing water gives exactly 0."""
    g = 0.92
    for frac, a, b in ((0.1, 0.8, 0.6), (0.3, 0.4, 0.1), (1.0, 0.5, 0.03)):
        medium = ref.MediumRGB((a, a, a), (b, b, b), (frac,) * 3, (g,) * 3)
        bb = b * (0.5 * frac + (1 - frac) * float(optics.henyey_greenstein_backscatter(g)))
        x = bb / (a + bb)
        assert x < 0.06  # b_b << a
        want = 0.0001 + 0.3244 * x + 0.1425 * x**2 + 0.1308 * x**3
        got = ref.medium_reflectance(medium, 1.0, photons=200_000, seed=1)
        assert np.allclose(got, want, rtol=0.10), (frac, got, want, 0.33 * bb / a)
    assert np.all(ref.medium_reflectance(ABSORBING, 1.0, photons=1000) == 0.0)


def test_scattering_body_is_blue_and_adds_light():
    """With the config's water (sea water and its chlorophyll) the flat mirror sea of the
    first test gets brighter than F x sky by its upwelling body, bluer than green and
    green than red (clear water; `optics.water_medium` may give red no scattering)."""
    cfg = _mirror_cfg()
    flat = _flat()
    base = ref.ReferenceRenderer(cfg, samples=32, seed=5, medium=ABSORBING).render(flat, 0.0)
    body = ref.ReferenceRenderer(cfg, samples=32, seed=5).render(flat, 0.0) - base
    mean = body.mean(axis=(0, 1))
    assert mean[2] > mean[1] > mean[0] >= 0.0, mean  # clear water's red: none or hardly any


# ----------------------------------------------------------------------------- estimator


def _small_default(w=24, h=14):
    cfg = oceanwarp.load_config("configs/default.yaml", [
        f"render.width={w}", f"render.height={h}", "sky.model=preetham", "sky.fog_density=0.0"])
    renderer = oceanwarp.Renderer(cfg)
    return cfg, renderer.ocean.frame(0.0)


def test_error_falls_as_one_over_sqrt_spp():
    """RMS error against a 512-path render of the default sea (24 x 14): the slope of
    log error over log spp at 4, 16, 64 paths (mean squared error over 32, 8, 2 renders
    of other seeds) is within [-0.6, -0.4]."""
    cfg, frame = _small_default()
    truth = ref.render_reference(cfg, frame, 0.0, spp=512, seed=100)
    spps = np.array([4, 16, 64])
    errors = []
    for spp in spps:
        # As many paths at every level (128 per pixel), so that the rare bright paths
        # (glitter) weigh alike in each level's mean squared error.
        trials = [ref.render_reference(cfg, frame, 0.0, spp=int(spp), seed=s)
                  for s in range(1, 1 + 128 // int(spp))]
        errors.append(np.sqrt(np.mean([np.mean((t - truth) ** 2) for t in trials])))
    slope = np.polyfit(np.log(spps), np.log(errors), 1)[0]
    assert -0.6 <= slope <= -0.4, (slope, errors)


def test_determinism_seed_and_threads():
    """Same seed, same image bit for bit, whatever the thread count; another seed differs."""
    cfg, frame = _small_default(16, 9)
    a = ref.render_reference(cfg, frame, 0.0, spp=2, seed=1, threads=1)
    b = ref.render_reference(cfg, frame, 0.0, spp=2, seed=1, threads=2)
    c = ref.render_reference(cfg, frame, 0.0, spp=2, seed=2, threads=2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.isfinite(a).all() and (a >= 0).all()


def test_camera_under_water():
    """An eye below the surface: finite, non-negative, the surface above it lit (Snell's
    window brighter than the water seen looking down)."""
    cfg, frame = _small_default(16, 16)
    cfg = oceanwarp.load_config("configs/default.yaml", [
        "render.width=16", "render.height=16", "sky.model=preetham", "sky.fog_density=0.0",
        "camera.position=[0.0, -4.0, 0.0]", "camera.look_at=[0.0, 10.0, -0.1]",
        "camera.fov=40.0"])
    up = ref.render_reference(cfg, frame, 0.0, spp=8, seed=1)
    assert np.isfinite(up).all() and (up >= 0).all()
    cfg_down = oceanwarp.load_config("configs/default.yaml", [
        "render.width=16", "render.height=16", "sky.model=preetham", "sky.fog_density=0.0",
        "camera.position=[0.0, -4.0, 0.0]", "camera.look_at=[0.0, -20.0, -0.1]",
        "camera.fov=40.0"])
    down = ref.render_reference(cfg_down, frame, 0.0, spp=8, seed=1)
    assert up.mean() > 5 * down.mean() > 0.0


def test_aureole_lobe_changes_the_noise_not_the_mean():
    """`scatter_sample`'s lobe about the refracted sun is importance sampling only: on a
    level sea of microfacets seen level from 3 m down (sun 60 degrees, Chl 1, 32 x 18,
    8 seeds of 256 paths) the image means with half the directions from the lobe and
    with none agree within 8 % (three standard errors of their difference: 2.2 % and
    1.3 % measured; the mixture's pdf left out of the weight gave 150x), and the lobe
    lowers the spread of the seeds' means."""
    cfg = oceanwarp.load_config("configs/ci/underwater.yaml", [
        "ocean.cascades=1", "ocean.resolution=64", "ocean.patch_size=64.0",
        "water.roughness=0.0", "render.width=32", "render.height=18", "camera.fov=60.0",
        "camera.position=[0.0, -3.0, 0.0]", "camera.look_at=[0.0, -3.0, -10.0]",
        "sun.elevation=60.0", "water.chlorophyll=1.0", "sky.aerial_perspective=false"])
    frame = _flat((0.01, 0.01, 0.0))
    means = {}
    for share in (0.0, 0.5):
        r = ref.ReferenceRenderer(cfg, samples=256, aureole_share=share)
        runs = []
        for seed in range(1, 9):
            r.seed = seed
            runs.append(float(r.render(frame, 0.0).mean()))
        means[share] = np.array(runs)
    a, b = means[0.0].mean(), means[0.5].mean()
    assert b == pytest.approx(a, rel=0.08), (a, b)
    assert means[0.5].std() / b < means[0.0].std() / a, means
    with pytest.raises(ValueError, match="aureole_share"):
        ref.ReferenceRenderer(cfg, aureole_share=1.0)


# ----------------------------------------------------------------------------- pipeline


def test_render_integrator_reference_pipeline(tmp_path):
    """render.integrator: reference through the normal FrameRenderer: the beauty is the
    reference image of the same seed; passes are refused by the config with one line."""
    cfg = oceanwarp.load_config("configs/default.yaml", [
        "render.width=16", "render.height=9", "sky.model=preetham", "sky.fog_density=0.0",
        "render.integrator=reference", "render.reference_samples=2"])
    fr = oceanwarp.Renderer(cfg)
    assert isinstance(fr.renderer, ref.ReferenceRenderer)
    img = fr.render(0)
    want = ref.render_reference(cfg, fr.ocean.frame(0.0), 0.0)
    np.testing.assert_array_equal(img, want)
    with pytest.raises(oceanwarp.config.ConfigError, match="render.passes: render passes need"):
        oceanwarp.load_config("configs/default.yaml", [
            "render.integrator=reference", "render.passes=[depth]"])


@pytest.mark.slow
def test_kernels_compile_for_cuda(tmp_path):
    """The reference module builds for CUDA (sm_90 PTX through NVRTC, no GPU needed): no
    CPU-only construct in its kernels. 1-2 minutes on a 2-core host (slow)."""
    import warp as wp

    wp.init()
    try:
        paths = wp.compile_aot_module(ref.reference_kernel.module, arch=90,
                                      module_dir=tmp_path, use_ptx=True)
    except RuntimeError as e:
        if "nvrtc" in str(e).lower():
            pytest.skip(f"this Warp cannot compile CUDA here: {e}")
        raise
    assert paths and all(p.stat().st_size > 100_000 for p in paths)
