"""The sea interface's pre-integrated lobes (oceanwarp.render.lobes), against outside
references: the directional albedo against an independent quadrature of the same BRDF
(numpy Gauss-Hermite over the slope plane, scipy's erf), the lobe-mean sky table against
brute-force Monte Carlo of the same sky, the glint of a flat-mean sea with Cox and Munk's
slope statistics against their glitter formula, and the glint's and the sea's mean
radiance unchanged by a 10x zoom and by the FFT resolution."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from oceanwarp.util.warp_runtime import init

init()

import warp as wp  # noqa: E402

from oceanwarp.ocean import sampling  # noqa: E402
from oceanwarp.ocean.frame import vec8  # noqa: E402
from oceanwarp.ocean.sampling import sample_normal, world_slope_covariance  # noqa: E402
from oceanwarp.ocean.simulate import OceanSimulation, slope_covariance_above  # noqa: E402
from oceanwarp.render import camera, environment, lobes, reference  # noqa: E402
from oceanwarp.render.passes import PassRenderer  # noqa: E402
from oceanwarp.render.renderer import Renderer  # noqa: E402
from oceanwarp.schema import Camera, Config, Ocean, Render, Sky, Sun, Water  # noqa: E402

ETA = 1.333
UP = np.array([0.0, 1.0, 0.0])


# --------------------------------------------------------------------------------------
# Independent references (float64 numpy / scipy)
# --------------------------------------------------------------------------------------


def fresnel_ref(cos_i, eta=ETA):
    """Unpolarised Fresnel reflectance from the s and p amplitude coefficients."""
    cos_i = np.clip(cos_i, 0.0, 1.0)
    sin_t = np.sqrt(1.0 - cos_i**2) / eta
    cos_t = np.sqrt(np.maximum(1.0 - sin_t**2, 0.0))
    rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    return 0.5 * (rs**2 + rp**2)


def lambda_ref(mu, alpha):
    from scipy.special import erf

    mu = np.clip(mu, 1e-12, 1.0 - 1e-15)
    a = mu / (alpha * np.sqrt(1.0 - mu * mu))
    return 0.5 * (erf(a) - 1.0) + np.exp(-a * a) / (2.0 * a * np.sqrt(np.pi))


def slope_plane(alpha, m):
    """Gauss-Hermite nodes of isotropic slopes N(0, alpha^2 / 2 per axis): unit normals
    h, their cosines and weights."""
    x, w = np.polynomial.hermite_e.hermegauss(m)
    w = w / np.sqrt(2.0 * np.pi)
    s = alpha / np.sqrt(2.0)
    zx, zz = np.meshgrid(x * s, x * s, indexing="ij")
    h = np.stack([-zx.ravel(), np.ones(zx.size), -zz.ravel()], axis=-1)
    cos_h = 1.0 / np.linalg.norm(h, axis=-1)
    return h * cos_h[:, None], cos_h, np.outer(w, w).ravel()


def albedo_ref(mu, alpha, m=240):
    """int f cos(l) dl of the dielectric Beckmann lobe about +Y (exact Fresnel, height-
    correlated Smith): sum over slopes of F G2 (v.h) / (mu cos_h), l leaving upward."""
    if alpha == 0.0:
        return float(fresnel_ref(mu))
    v = np.array([math.sqrt(1.0 - mu * mu), mu, 0.0])
    h, cos_h, w = slope_plane(alpha, m)
    vh = h @ v
    l = 2.0 * vh[:, None] * h - v
    ok = (vh > 0.0) & (l[:, 1] > 0.0)
    lam_l = lambda_ref(np.where(ok, l[:, 1], 0.5), alpha)
    g2 = 1.0 / (1.0 + lambda_ref(mu, alpha) + lam_l)
    return float(np.sum(np.where(ok, w * fresnel_ref(vh) * g2 * vh / (mu * cos_h), 0.0)))


@pytest.fixture(scope="module")
def env():
    return environment.Environment.from_config(Config(sun=Sun(elevation=20.0, azimuth=-90.0)))


@pytest.fixture(scope="module")
def tables(env):
    return lobes.build_lobe_tables(env.table, ETA)


# --------------------------------------------------------------------------------------
# The tables
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("alpha", [0.0, 0.03, 0.1, 0.2, 0.35, 0.6])
def test_directional_albedo_matches_quadrature_of_the_brdf(tables, alpha):
    # Off the table's levels and its n.v grid too; 2 % or 0.003 absolute (the table's
    # linear interpolation between levels and the build's 48^2 stratified samples).
    mus = np.array([0.003, 0.02, 0.06, 0.15, 0.3, 0.5, 0.8, 1.0])
    got, _ = lobes.lookup_np(tables, mus, np.full_like(mus, alpha), UP)
    ref = np.array([albedo_ref(m, alpha) for m in mus])
    np.testing.assert_allclose(got, ref, rtol=0.02, atol=0.003)
    # What enters the water is what is not reflected: 1 - A >= 1 - F(n.v) at normal view.
    assert np.all(got <= 1.0) and np.all(got >= 0.0)


def test_albedo_at_grazing_is_below_the_mirrors_and_falls_with_roughness(tables):
    # View elevations 0.8-16 deg: the facets seen lean toward the eye (smaller Fresnel)
    # and mask each other, so a rough sea reflects less than the flat one's F(n.v) (0.47-0.9
    # there), and less the rougher it is; at normal view the lobe barely matters (1 %).
    mus = np.sin(np.radians([0.8, 4.0, 16.0]))
    prev = fresnel_ref(mus)
    for alpha in (0.05, 0.1, 0.2, 0.3):
        got, _ = lobes.lookup_np(tables, mus, np.full(3, alpha), UP)
        assert np.all(got < prev), alpha
        prev = got
    normal, _ = lobes.lookup_np(tables, np.ones(4), np.array([0.05, 0.1, 0.2, 0.3]), UP)
    np.testing.assert_allclose(normal, fresnel_ref(1.0), rtol=0.01)


def mc_lobe(r, alpha, n, seed):
    """Random facets of the up-normal Beckmann lobe of roughness ``alpha`` (Gaussian
    slopes: their density is the sampling density) seen from v, r mirrored about the up
    normal: (v, mu = v.y, facet normals h, their cosines, v.h, reflected directions l)."""
    rng = np.random.default_rng(seed)
    v = np.array([-r[0], r[1], -r[2]])
    v /= np.linalg.norm(v)
    z = rng.normal(scale=alpha / math.sqrt(2.0), size=(n, 2))
    h = np.stack([-z[:, 0], np.ones(n), -z[:, 1]], axis=-1)
    cos_h = 1.0 / np.linalg.norm(h, axis=-1)
    h *= cos_h[:, None]
    vh = h @ v
    return v, v[1], h, cos_h, vh, 2.0 * vh[:, None] * h - v


def mc_reflected_sky(env, r, alpha, n=400_000, seed=5):
    """Brute-force Monte Carlo of int L_sky D G2 F / (4 mu) dl for the mean normal up and
    the view mirrored from r (`mc_lobe`), the sky read through its own table (what the
    lobe tables integrate)."""
    _v, mu, _h, cos_h, vh, l = mc_lobe(r, alpha, n, seed)
    ok = (vh > 0.0) & (l[:, 1] > 0.0)
    g2 = 1.0 / (1.0 + lambda_ref(mu, alpha) + lambda_ref(np.where(ok, l[:, 1], 0.5), alpha))
    w = np.where(ok, fresnel_ref(vh) * g2 * vh / (mu * cos_h), 0.0)
    sky = environment.sky_lookup_np(env.table, np.where(ok[:, None], l, UP))
    return (w[:, None] * sky).sum(axis=0) / n, w.sum() / n


@pytest.mark.parametrize("alpha", [0.08, 0.2, 0.3, 0.4])
@pytest.mark.parametrize("elevation", [1.5, 6.0, 20.0, 55.0])
@pytest.mark.parametrize("azimuth", [-90.0, -30.0, 90.0])
def test_reflected_sky_table_matches_monte_carlo(env, tables, alpha, elevation, azimuth):
    # The sun at azimuth -90 deg, elevation 20: reflections toward it, across, away.
    # Within 3 % per channel up to alpha 0.3 (the sea's roughness up to a storm's), 4 % at
    # 0.4 (the build's 14^2 stratified slopes per texel; Monte Carlo: 400k samples, its
    # own error below 0.5 %).
    el, az = math.radians(elevation), math.radians(azimuth)
    r = np.array([math.cos(el) * math.cos(az), math.sin(el), math.cos(el) * math.sin(az)])
    ref, ref_albedo = mc_reflected_sky(env, r, alpha)
    v = np.array([-r[0], r[1], -r[2]])
    cov = np.array([alpha**2 / 2, alpha**2 / 2, 0.0])
    got, albedo = lobes.reflected_sky_np(tables, UP, v, cov, ETA)
    assert float(albedo) == pytest.approx(ref_albedo, rel=0.02, abs=0.003)
    np.testing.assert_allclose(got, ref, rtol=0.03 if alpha <= 0.3 else 0.04)


SEA_VAR = 0.02
"""Per-axis slope variance of the sea whose glitter the masked rays meet (a 10 m/s sea)."""
SUN_SIGMA2 = 1.0e-6


@pytest.fixture(scope="module")
def sea_tables(env):
    sg = lobes.sea_glitter(env.params.sun_dir, env.sun_irradiance, (SEA_VAR, SEA_VAR, 0.0),
                           SUN_SIGMA2)
    return lobes.build_lobe_tables(env.table, ETA, sea=sg)


def glitter_ref(v, l, var):
    """Cox and Munk's glitter per unit irradiance of a flat-mean sea of isotropic slope
    variance ``var`` per axis, with its height-correlated Smith masking: p F G2 /
    (4 v.y h.y^4), h the facet that mirrors l into v."""
    h = v + l
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    zx, zz = -h[..., 0] / h[..., 1], -h[..., 2] / h[..., 1]
    p = np.exp(-0.5 * (zx**2 + zz**2) / var) / (2.0 * np.pi * var)
    a = math.sqrt(2.0 * var)
    g2 = 1.0 / (1.0 + lambda_ref(v[..., 1], a) + lambda_ref(l[1], a))
    return p * fresnel_ref(np.sum(v * h, axis=-1)) * g2 / (4.0 * v[..., 1] * h[..., 1] ** 4)


def mc_masked_sea_glitter(env, r, alpha, n=400_000, seed=7):
    """Brute-force Monte Carlo of the light the lobe's masked rays bring back: int E
    glitter(-l made upward) D (G1(v) - G2(v, l)) F / (4 mu) dl over the lobe of Beckmann
    roughness ``alpha`` about the up normal, v mirrored from r (rays reflected below the
    horizon count as masked; `mc_lobe`)."""
    _v, mu, _h, cos_h, vh, l = mc_lobe(r, alpha, n, seed)
    g1 = 1.0 / (1.0 + lambda_ref(mu, alpha))
    up = l[:, 1] > 0.0
    g2 = np.where(up, 1.0 / (1.0 + lambda_ref(mu, alpha)
                             + lambda_ref(np.where(up, l[:, 1], 0.5), alpha)), 0.0)
    w = np.where(vh > 0.0, fresnel_ref(vh) * (g1 - g2) * vh / (mu * cos_h), 0.0)
    vl = np.stack([-l[:, 0], np.maximum(np.abs(l[:, 1]), 1e-3), -l[:, 2]], axis=-1)
    vl /= np.linalg.norm(vl, axis=-1, keepdims=True)
    sun = np.asarray(env.params.sun_dir, dtype=np.float64)
    glint = glitter_ref(vl, sun, SEA_VAR + SUN_SIGMA2)
    e_sun = np.asarray(env.sun_irradiance, dtype=np.float64)
    return e_sun * float(np.mean(w * glint))


LEVEL_ALPHAS = [lobes.ALPHA_MAX * (k / (lobes.LOBE_LEVELS - 1)) ** 2 for k in (5, 7, 8)]
"""Roughness of three of the tables' levels (0.111, 0.218, 0.284): there the masked rays'
term is the build's quadrature, with no interpolation between levels."""


@pytest.mark.parametrize("alpha,rtol", [(a, 0.08) for a in LEVEL_ALPHAS] + [(0.16, 0.25)])
@pytest.mark.parametrize("elevation,azimuth", [(1.5, -90.0), (6.0, -90.0), (20.0, -90.0),
                                               (35.0, -90.0), (6.0, -45.0), (6.0, 90.0)])
def test_masked_rays_bring_back_the_seas_glitter(env, tables, sea_tables, alpha, rtol,
                                                elevation, azimuth):
    # The lobe table with the sea's glitter less the table of the sky alone is the light
    # of the masked rays, against 400k Monte Carlo samples of it (their own error below
    # 1 %): within 8 % on the tables' levels (its 32 x 8 slope nodes, the texel
    # interpolation), 25 % between levels (alpha 0.16: levels at 0.111 and 0.218; the term
    # grows faster than linearly with the roughness), or within 1 % of the reflected sky
    # (where the term is small: across and away from the sun, steep views).
    el, az = math.radians(elevation), math.radians(azimuth)
    r = np.array([math.cos(el) * math.cos(az), math.sin(el), math.cos(el) * math.sin(az)])
    v = np.array([-r[0], r[1], -r[2]])
    cov = np.array([alpha**2 / 2, alpha**2 / 2, 0.0])
    with_sea, _ = lobes.reflected_sky_np(sea_tables, UP, v, cov, ETA)
    sky_alone, _ = lobes.reflected_sky_np(tables, UP, v, cov, ETA)
    ref = mc_masked_sea_glitter(env, r, alpha)
    np.testing.assert_allclose(with_sea - sky_alone, ref, rtol=rtol,
                               atol=0.01 * float(np.max(sky_alone)))


def test_a_flat_sea_brings_back_no_glitter(env, tables):
    # Below lobes.SEA_VARIANCE_MIN the sea's glitter is nearly the sun's mirror image,
    # which the build's slope nodes cannot resolve: the term is off and the tables are
    # the sky's alone, bit for bit.
    sg = lobes.sea_glitter(env.params.sun_dir, env.sun_irradiance, (2e-5, 2e-5, 0.0),
                           SUN_SIGMA2)
    assert sg.on == 0
    flat = lobes.build_lobe_tables(env.table, ETA, sea=sg)
    np.testing.assert_array_equal(flat.sky.numpy(), tables.sky.numpy())


def test_the_renderer_builds_its_lobe_tables_once_per_spectrum():
    # The tables hold the sea's glitter, so they belong to the frame's spectrum: built on
    # the first frame, kept for the later frames of the same sea (a sequence builds them
    # once), built anew for a frame of another sea, whose glitter they then hold.
    cfg = view_config(-90.0, -10.0, 30.0, 16, 9)
    r = Renderer(cfg)
    assert r.lobes is None
    sim = OceanSimulation(cfg)
    r.render(sim.frame(0.0), 0.0)
    first = r.lobes
    r.render(sim.frame(0.5), 0.5)
    assert r.lobes is first
    rough = cfg.model_copy(update={"ocean": cfg.ocean.model_copy(
        update={"spectrum": cfg.ocean.spectrum.model_copy(update={"wind_speed": 20.0})})})
    r.render(OceanSimulation(rough).frame(0.0), 0.0)
    assert r.lobes is not first
    assert not np.array_equal(r.lobes.sky.numpy(), first.sky.numpy())
    np.testing.assert_array_equal(r.lobes.albedo.numpy(), first.albedo.numpy())


# --------------------------------------------------------------------------------------
# The sun's glitter against Cox and Munk
# --------------------------------------------------------------------------------------


def cox_munk(u):
    """Up-wind (x) and cross-wind (z) slope variances of Cox and Munk (1954), clean
    surface, wind u [m/s] (light-transport.md)."""
    return 0.00316 * u, 0.003 + 0.00192 * u


def flat_frame(var_x, var_z):
    """A flat mean sea whose unresolved slopes (at every k) have the given variances."""
    frame = sampling.analytic_frame([(0.0, 1, 0, 0.0)], patch_size=64.0, n=64)
    ks = (1.0e-3, 1.0e5)
    return dataclasses.replace(
        frame, unresolved_slope_variance=tuple((k, var_x + var_z) for k in ks),
        unresolved_slope_covariance=tuple((k, var_x, var_z, 0.0) for k in ks))


@pytest.mark.parametrize("wind", [5.0, 10.0])
@pytest.mark.parametrize("sun_elevation", [30.0, 60.0])
def test_glint_of_a_flat_sea_is_cox_and_munks_glitter(wind, sun_elevation):
    var_x, var_z = cox_munk(wind)
    sun = Sun(elevation=sun_elevation, azimuth=-90.0, angular_diameter=0.01)
    cam = Camera(position=(0.0, 20.0, 0.0), yaw=-90.0, pitch=-sun_elevation, fov=60.0)
    cfg = Config(camera=cam, sun=sun, water=Water(roughness=0.0, shadows=False),
                 sky=Sky(aerial_perspective=False),
                 render=Render(width=64, height=48, passes=["specular"]))
    pr = PassRenderer(cfg)
    pr.render(flat_frame(var_x, var_z), 0.0)
    spec = pr.passes()["specular"]
    e_sun = np.asarray(pr.env.sun_irradiance, dtype=np.float64)
    # Cox and Munk: L = E F(w) p(zx, zz) / (4 cos(theta_v) cos^4(beta)), h the facet
    # normal that mirrors the sun into the eye.
    from oceanwarp.render import camera

    dirs, _ = camera.ray_directions(cfg.camera, cfg.render)
    v = -dirs.astype(np.float64)
    l = np.asarray(pr.env.sun_dir, dtype=np.float64)
    h = v + l
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    zx, zz = -h[..., 0] / h[..., 1], -h[..., 2] / h[..., 1]
    p = np.exp(-0.5 * (zx**2 / var_x + zz**2 / var_z)) / (2 * np.pi * np.sqrt(var_x * var_z))
    w = np.sum(v * h, axis=-1)
    ref = (fresnel_ref(w)[..., None] * e_sun * p[..., None]
           / (4.0 * v[..., 1:2] * h[..., 1:2] ** 4))
    sea = (dirs[..., 1] < -0.2) & (ref[..., 1] > 0.02 * ref[..., 1].max())
    assert sea.sum() > 200
    # The lobe also has Smith masking (1 / (1 + Lambda(v) + Lambda(l)), at most 2 % here
    # for views 11 deg or more below the horizon): 3 %.
    np.testing.assert_allclose(spec[sea], ref[sea], rtol=0.03)


# --------------------------------------------------------------------------------------
# The glint and the sea, independent of zoom and resolution
# --------------------------------------------------------------------------------------

SUN = Sun(elevation=25.0, azimuth=-90.0)


def view_config(yaw, pitch, fov, w, h, resolution=256, samples=4):
    return Config(
        camera=Camera(position=(0.0, 8.0, 0.0), yaw=yaw, pitch=pitch, fov=fov),
        sun=SUN, sky=Sky(aerial_perspective=False),
        ocean=Ocean(resolution=resolution, foam={"coverage": 0.0}),
        render=Render(width=w, height=h, samples=samples))


TIMES = (0.0, 0.7, 1.4, 2.1)
"""Frames averaged by the zoom and resolution checks [s]: one patch of small waves is one
draw of their statistics (a 1 m patch at 4 spp varied by 3-12 % from frame to frame)."""


@pytest.fixture(scope="module")
def frames():
    """The simulations at 256 and 512 (a frame's arrays are the simulation's own, so each
    time is computed right before it is rendered)."""
    return {n: OceanSimulation(view_config(-90.0, -10.0, 30.0, 16, 9, resolution=n))
            for n in (256, 512)}


def field_mean(cfg, sim, fraction=1.0):
    """Luminance of the mean linear radiance of the central `fraction` of the image width
    and height, over the frames at TIMES."""
    total = np.zeros(3)
    r = Renderer(cfg)
    for t in TIMES:
        img = r.render(sim.frame(t), t).astype(np.float64)
        h, w = img.shape[:2]
        bh, bw = max(1, round(h * fraction)), max(1, round(w * fraction))
        y0, x0 = (h - bh) // 2, (w - bw) // 2
        total += img[y0:y0 + bh, x0:x0 + bw].reshape(-1, 3).mean(axis=0)
    return float(total @ np.array([0.2126, 0.7152, 0.0722])) / len(TIMES)


# Directions: the glint core (the sun's mirror, 25 deg down), the sea across the sun
# (60 deg to its side, 10 deg down) and away from it (behind, 4 deg down, 115 m off).
VIEWS = {"glint": (-90.0, -25.0), "across": (-30.0, -10.0), "away": (90.0, -4.0)}
ZOOM_GAP: dict[str, str] = {}
"""Views whose zoom misses 5 % (strict xfails). The glint read 1.06 until the lobe's
ripples were carried by the surface's Jacobian (`sampling.world_slope_covariance`): 1.048
now, at the edge; across 1.04, away 0.98."""


@pytest.mark.parametrize("view", [pytest.param(v, marks=pytest.mark.xfail(
    strict=True, reason=ZOOM_GAP[v])) if v in ZOOM_GAP else v for v in sorted(VIEWS)])
def test_zoom_does_not_change_the_mean_radiance(frames, view):
    # The same directions seen through a 30 deg lens (their central 1/10 of the frame,
    # 16 x 9 pixels at 4 spp) and a 3 deg telephoto (64 x 36 pixels): what the shading
    # normal resolves at 10x is what the lobe held at 1x. Within 5 % (#14), 4 frames.
    yaw, pitch = VIEWS[view]
    wide = field_mean(view_config(yaw, pitch, 30.0, 160, 90), frames[256], 0.1)
    tele = field_mean(view_config(yaw, pitch, 3.0, 64, 36), frames[256])
    assert tele == pytest.approx(wide, rel=0.05)


@pytest.mark.parametrize("view", sorted(VIEWS))
def test_fft_resolution_does_not_change_the_mean_radiance(frames, view):
    # ocean.resolution 256 vs 512 (the same spectrum; 512 resolves twice the wavenumber,
    # the lobe holds less): within 5 % (#14), 64 x 36 at 4 spp over a 10 deg field.
    yaw, pitch = VIEWS[view]
    a = field_mean(view_config(yaw, pitch, 10.0, 64, 36, 256), frames[256])
    b = field_mean(view_config(yaw, pitch, 10.0, 64, 36, 512), frames[512])
    assert b == pytest.approx(a, rel=0.05)


def test_slope_covariance_sums_to_the_spectrums_slope_variance():
    # Per-axis statistics from the directional spectrum add up to the radial integral
    # (spectrum.slope_variance_above, an independent quadrature) within 1 %; a wind
    # along +X makes the x slopes the up-wind ones, and turning it 90 deg swaps them.
    from oceanwarp.ocean import spectrum

    ocean = Ocean(spectrum={"wind_speed": 12.0, "spreading": "mitsuyasu", "spread": 4.0})
    ks = np.array([0.01, 0.5, 5.0, 60.0])
    cov = slope_covariance_above(ocean, ks)
    total = np.asarray(spectrum.slope_variance_above(ocean, ks))
    np.testing.assert_allclose(cov[:, 0] + cov[:, 1], total, rtol=0.01)
    assert np.all(cov[:2, 0] > 1.2 * cov[:2, 1])
    np.testing.assert_allclose(cov[:, 2], 0.0, atol=1e-6 * total.max())
    turned = ocean.model_copy(update={"spectrum": ocean.spectrum.model_copy(
        update={"wind_direction": 90.0})})
    cov90 = slope_covariance_above(turned, ks)
    np.testing.assert_allclose(cov90[:, [1, 0]], cov[:, :2], rtol=1e-3, atol=1e-9)


# --------------------------------------------------------------------------------------
# The reference's glint against a brute-force integral over the frame's own normals
# --------------------------------------------------------------------------------------


@wp.kernel
def _resolved_glitter_kernel(cam: camera.CameraParams, rp: reference.RefParams,
                             fields: wp.array3d(dtype=vec8), spp: int, sun_sigma2: float,
                             out: wp.array2d(dtype=float)):
    """Per pixel the mean over ``spp`` jittered rays of the sun's glitter (per unit
    irradiance) of the exact resolved surface (the reference's own tracer and finest
    normals) with the unresolved Beckmann lobe above the grid (carried into the world by
    the surface's Jacobian, as the reference's): no shadows, no
    inter-reflection, a pixel with a ray that misses the sea is -1."""
    row, col = wp.tid()
    acc = wp.float32(0.0)
    for s in range(spp):
        key = reference.path_key(rp.seed, row * cam.width + col, s)
        d = camera.primary_ray(cam, float(col) + reference.rand01(key, 0),
                               float(row) + reference.rand01(key, 1))
        status, t, wx, wz = reference.trace_ocean(fields, rp, cam.origin, d, 1.0, 0.0,
                                                  rp.max_distance, 0.0, 0.0)
        if status != reference.HIT:
            acc = -1.0e30
        else:
            p = cam.origin + t * d
            smp, _gx, _gz = reference.surface_sample(fields, rp, p[0], p[2], wx, wz)
            acc += lobes.glitter(sample_normal(smp), -d, rp.sun_dir,
                                 world_slope_covariance(smp, rp.slope_cov), sun_sigma2, rp.ior)
    out[row, col] = wp.max(acc / float(spp), -1.0)


def resolved_glitter(cfg, frame, spp: int, device="cpu") -> np.ndarray:
    """`_resolved_glitter_kernel` over the image of ``cfg`` (H x W, per unit irradiance)."""
    rr = reference.ReferenceRenderer(cfg, device=device, samples=1, seed=3)
    cam, rp = rr.reference_params(frame, 0.0)
    out = wp.zeros((cam.height, cam.width), dtype=float, device=device)
    sun_sigma2 = lobes.sun_slope_variance(float(rr.env.params.sun_angular_radius))
    wp.launch(_resolved_glitter_kernel, dim=(cam.height, cam.width),
              inputs=[cam, rp, frame.fields, int(spp), sun_sigma2, out], device=device)
    return out.numpy()


def test_reference_glint_is_the_integral_over_the_resolved_normals():
    # The default config into the sun (96 x 54, the #14 region test's view): the
    # reference's sun light after one interface event (next-event estimation of the
    # disk with shadow rays; sun on minus sun off, same random numbers) against the
    # numerical integral of the Beckmann glitter over the frame's resolved normals
    # plus the unresolved lobe above the grid's Nyquist wavenumber. Measured
    # 0.985 (core) and 0.996 (halo); within 3 % (64 reference paths a pixel). This pins
    # down the glint of the reference, so the fast path's remaining gap in the halo
    # (tests/test_fast_vs_reference.py, ("into_sun", "glint_halo")) is its own filtered
    # normal + lobe, not the reference.
    import oceanwarp

    common = ["render.width=96", "render.height=54", "sky.aerial_perspective=false",
              "ocean.foam.coverage=0.0"]
    cfg = oceanwarp.load_config("configs/default.yaml", common)
    frame = OceanSimulation(cfg).frame(0.0)
    off = oceanwarp.load_config("configs/default.yaml", [*common, "sun.intensity=0.0"])
    ref = [reference.render_reference(c, frame, 0.0, spp=64, seed=3, bounces=1)
           .astype(np.float64) for c in (cfg, off)]
    lum = np.array([0.2126, 0.7152, 0.0722])
    ref_sun = (ref[0] - ref[1]) @ lum
    e_sun = float(np.asarray(Renderer(cfg).env.sun_irradiance, dtype=np.float64) @ lum)
    brute = resolved_glitter(cfg, frame, 256)
    # The glint by the tilt beta of the facet that mirrors the sun into the eye (pixel
    # centres) against the spectrum's total per-axis slope deviation sigma.
    d, _ = camera.ray_directions(cfg.camera, cfg.render.model_copy(update={"samples": 1}))
    sun = np.asarray(Renderer(cfg).env.sun_dir, dtype=np.float64)
    h = -d.astype(np.float64) + sun
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    tan_beta = np.sqrt(np.maximum(1.0 - h[..., 1] ** 2, 0.0)) / h[..., 1]
    sigma = math.sqrt(0.5 * frame.unresolved_slope_variance[0][1])
    sea = brute >= 0.0
    for lo, hi in ((0.0, 1.0), (1.0, 2.5)):
        m = sea & (tan_beta >= lo * sigma) & (tan_beta < hi * sigma)
        assert m.sum() > 150
        assert e_sun * brute[m].mean() == pytest.approx(ref_sun[m].mean(), rel=0.03), (lo, hi)
