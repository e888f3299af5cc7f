"""The rough diffuse lobe (`brdf.fujii_oren_nayar`, `brdf.eon_diffuse`) and its use in
`brdf.object_brdf` and the renderer.

References: Fujii's closed forms of the directional and mean albedo of his Oren-Nayar
form (https://mimosa-pudica.net/improved-oren-nayar.html, also in the OpenPBR Surface
specification's EON diffuse and Portsmouth, Kutz, Hill, JCGT 14(1) 2025), evaluated here
in float64 numpy, against Gauss-Legendre quadrature of the Warp functions; Lambert's
1 / pi; the white furnace of the energy-preserving form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from oceanwarp.util.warp_runtime import init

init()

from oceanwarp.ocean import sampling  # noqa: E402
from oceanwarp.render import brdf, camera  # noqa: E402
from oceanwarp.render.renderer import Renderer  # noqa: E402
from oceanwarp.schema import Camera, Config, Render, Scene, SceneObject, Sky, Sun, Water  # noqa: E402
from tests.test_brdf import (  # noqa: E402
    UP,
    pdf_ggx_reflection,
    random_hemisphere,
    sample_cosine,
    sample_ggx_reflection,
    view_dir,
)

SIGMAS = (0.25, 0.5, 1.0)
MUS = (1.0, 0.7, 0.4, 0.15, 0.03)


def fujii_a(sigma):
    return 1.0 / (1.0 + (0.5 - 2.0 / (3.0 * np.pi)) * sigma)


def fujii_albedo_ref(mu, sigma):
    """Fujii's E(mu) = A + B G(theta) / pi with his G, in the textbook (tan) form."""
    theta = np.arccos(mu)
    s = np.sin(theta)
    g = s * (theta - s * mu) + 2.0 / 3.0 * (np.tan(theta) * (1.0 - s**3) - s)
    return fujii_a(sigma) * (1.0 + sigma * g / np.pi)


def hemisphere_quadrature(m=96, k=256):
    """Directions and weights w with sum w f(l) ~ int f(l) (n.l) dl (Gauss-Legendre in
    mu, midpoint in phi)."""
    x, w = np.polynomial.legendre.leggauss(m)
    mu, wm = 0.5 * (x + 1.0), 0.5 * w
    phi = (np.arange(k) + 0.5) * (2.0 * np.pi / k)
    mm, pp = np.meshgrid(mu, phi, indexing="ij")
    st = np.sqrt(1.0 - mm**2)
    dirs = np.stack([st * np.cos(pp), mm, st * np.sin(pp)], axis=-1).reshape(-1, 3)
    weights = (wm[:, None] * mm * (2.0 * np.pi / k)).reshape(-1)
    return dirs, weights


DIRS, WEIGHTS = hemisphere_quadrature()


def lobe_albedo(mu, sigma, albedo=(1.0, 1.0, 1.0)):
    """(int f_FON (n.l) dl, int f_EON (n.l) dl RGB) for the view at mu, from Warp."""
    fon, eon = brdf.oren_nayar_np(UP, view_dir(mu), DIRS, sigma, albedo)
    return (fon.astype(np.float64) @ WEIGHTS,
            WEIGHTS @ eon.astype(np.float64))


# --------------------------------------------------------------------------------------
# sigma = 0 is Lambert
# --------------------------------------------------------------------------------------


def test_zero_roughness_is_lambert_exactly():
    rng = np.random.default_rng(3)
    v, l = random_hemisphere(rng, 500), random_hemisphere(rng, 500)
    albedo = rng.uniform(0.0, 1.0, size=(500, 3)).astype(np.float32)
    fon, eon = brdf.oren_nayar_np(UP, v, l, 0.0, albedo)
    # Bit for bit the float32 Lambert lobe: 1 / pi and albedo * (1 / pi).
    inv_pi = np.float32(1.0) / np.float32(np.pi)
    np.testing.assert_array_equal(fon, np.full(500, inv_pi, dtype=np.float32))
    np.testing.assert_array_equal(eon, albedo * inv_pi)
    _e, _mean, eon_albedo = brdf.oren_nayar_albedo_np(v[:, 1], 0.0, albedo)
    np.testing.assert_array_equal(eon_albedo, albedo)
    # object_brdf with diffuse_roughness 0 is Cook-Torrance + (1 - F(n.v)) albedo / pi:
    # the same as the default argument, and its diffuse part is Lambert's.
    a = brdf.object_brdf_np(UP, v, l, albedo, 0.6, 0.0, 0.0)
    b = brdf.object_brdf_np(UP, v, l, albedo, 0.6, 0.0)
    np.testing.assert_array_equal(a, b)
    metal = brdf.object_brdf_np(UP, v, l, albedo, 0.6, 1.0, 0.7)  # no diffuse for metals
    np.testing.assert_array_equal(metal, brdf.object_brdf_np(UP, v, l, albedo, 0.6, 1.0, 0.0))


def test_object_brdf_diffuse_part_is_eon():
    # With metallic 0 the object BRDF minus its sigma = 0 self is kd (f_EON - rho / pi) n.l.
    rng = np.random.default_rng(4)
    v, l = random_hemisphere(rng, 400), random_hemisphere(rng, 400)
    albedo = np.array([0.9, 0.5, 0.1], dtype=np.float32)
    rough = brdf.object_brdf_np(UP, v, l, albedo, 0.5, 0.0, 0.8).astype(np.float64)
    smooth = brdf.object_brdf_np(UP, v, l, albedo, 0.5, 0.0, 0.0).astype(np.float64)
    _fon, eon = brdf.oren_nayar_np(UP, v, l, 0.8, albedo)
    f0 = brdf.DEFAULT_DIELECTRIC_F0
    kd = 1.0 - (f0 + (1.0 - f0) * (1.0 - v[:, 1]) ** 5)
    expected = kd[:, None] * (eon - albedo / np.pi) * l[:, 1:2]
    np.testing.assert_allclose(rough - smooth, expected, rtol=1e-4, atol=1e-6)


# --------------------------------------------------------------------------------------
# Energy: directional albedo against Fujii's closed form; the white furnace of EON
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("sigma", SIGMAS)
def test_single_scattering_albedo_matches_fujii_closed_form(sigma):
    for mu in MUS:
        numeric, _ = lobe_albedo(mu, sigma)
        ref = fujii_albedo_ref(mu, sigma)
        # Quadrature error of the lobe's kink at s = 0 is ~1e-4 on this grid.
        assert abs(numeric - ref) < 3e-4, (mu, numeric, ref)
        assert numeric <= 1.0 + 3e-4
        warp_closed, _mean, _eon = brdf.oren_nayar_albedo_np(mu, sigma)
        assert abs(float(warp_closed) - ref) < 2e-6
    # The published limits: A = 1 / (1 + FUJII_A sigma) at normal incidence, 1 at grazing,
    # and the energy lost grows with roughness (A = 0.7765 at sigma = 1).
    assert abs(lobe_albedo(1.0, sigma)[0] - fujii_a(sigma)) < 1e-5
    assert abs(float(brdf.oren_nayar_albedo_np(0.0, sigma)[0]) - 1.0) < 2e-6
    assert abs(fujii_a(1.0) - 0.7765) < 1e-4


def test_mean_albedo_matches_fujii_closed_form():
    x, w = np.polynomial.legendre.leggauss(200)
    mu, wm = 0.5 * (x + 1.0), 0.5 * w
    for sigma in SIGMAS:
        numeric = 2.0 * np.sum(wm * mu * fujii_albedo_ref(mu, sigma))
        closed = fujii_a(sigma) * (1.0 + (2.0 / 3.0 - 28.0 / (15.0 * np.pi)) * sigma)
        assert abs(numeric - closed) < 1e-6
        _e, mean, _eon = brdf.oren_nayar_albedo_np(0.5, sigma)
        assert abs(float(mean) - closed) < 2e-6


@pytest.mark.parametrize("sigma", SIGMAS)
def test_energy_preserving_lobe_passes_the_white_furnace(sigma):
    for mu in MUS:
        _, white = lobe_albedo(mu, sigma)
        np.testing.assert_allclose(white, 1.0, atol=3e-4)  # the quadrature's error
        # A coloured surface reflects at most its albedo, exactly the closed form.
        rho = np.array([0.9, 0.5, 0.1])
        _, coloured = lobe_albedo(mu, sigma, rho)
        _e, _m, closed = brdf.oren_nayar_albedo_np(mu, sigma, rho)
        np.testing.assert_allclose(coloured, closed, atol=3e-4)
        assert np.all(coloured <= rho + 3e-4)
        # ... and more than the single-scattering lobe alone.
        assert np.all(coloured >= rho * lobe_albedo(mu, sigma)[0] - 3e-4)


def object_albedo(roughness, diffuse_roughness, mu, m=192):
    """int object_brdf dl for a white dielectric, MIS of GGX and cosine sampling."""
    v = view_dir(mu)
    alpha = max(roughness**2, brdf.DEFAULT_ALPHA_MIN)
    l = np.concatenate([sample_ggx_reflection(v, alpha, m), sample_cosine(m)])
    g = brdf.object_brdf_np(UP, v, l, (1.0, 1.0, 1.0), roughness, 0.0,
                            diffuse_roughness).astype(np.float64)
    p = pdf_ggx_reflection(v, l, alpha) + np.maximum(l[:, 1], 0.0) / np.pi
    ok = (l[:, 1] > 0.0) & (p > 0.0)
    return np.sum(g[ok] / p[ok, None], axis=0) / (m * m)


@pytest.mark.parametrize("roughness", [0.3, 0.7, 1.0])
def test_object_brdf_stays_energy_conserving_with_diffuse_roughness(roughness):
    for mu in (1.0, 0.5, 0.1):
        lambert = object_albedo(roughness, 0.0, mu)
        rough = object_albedo(roughness, 1.0, mu)
        assert np.all(rough <= 1.002), (mu, rough)  # the estimator's error, as test_brdf
        # EON reflects what Lambert does in total (albedo rho for a white surface).
        np.testing.assert_allclose(rough, lambert, atol=4e-3)


# --------------------------------------------------------------------------------------
# Shape: retro-reflection at grazing grows with roughness; reciprocity
# --------------------------------------------------------------------------------------


def test_retro_reflection_at_grazing_grows_with_roughness():
    # Light and view together at grazing (l = v, mu = 0.15): Fujii's form gives
    # f pi = A (1 + sigma (1 - mu^2) / mu), far above Lambert's 1 for a rough surface;
    # opposite azimuths (forward scattering) fall below it. Oren-Nayar 1994, fig. 7.
    mu = 0.15
    v = view_dir(mu)
    forward = v * np.array([-1.0, 1.0, 1.0])
    back, fwd = [], []
    for sigma in (0.0, 0.25, 0.5, 0.75, 1.0):
        fon_b, eon_b = brdf.oren_nayar_np(UP, v, v, sigma)
        fon_f, eon_f = brdf.oren_nayar_np(UP, v, forward, sigma)
        ref = fujii_a(sigma) * (1.0 + sigma * (1.0 - mu * mu) / mu) / np.pi
        assert abs(float(fon_b) - ref) < 1e-6 * ref + 1e-7
        back.append(float(eon_b[0]) * np.pi)
        fwd.append(float(eon_f[0]) * np.pi)
    assert back[0] == pytest.approx(1.0, abs=1e-6) and fwd[0] == pytest.approx(1.0, abs=1e-6)
    assert np.all(np.diff(back) > 0.3)  # strictly growing, by a lot
    assert back[-1] > 5.0
    assert np.all(np.diff(fwd) < 0.0) and fwd[-1] < 0.9


def test_lobes_are_reciprocal():
    rng = np.random.default_rng(9)
    v, l = random_hemisphere(rng, 2000), random_hemisphere(rng, 2000)
    albedo = rng.uniform(0.05, 1.0, size=(2000, 3))
    sigma = rng.uniform(0.0, 1.0, 2000)
    fon_vl, eon_vl = brdf.oren_nayar_np(UP, v, l, sigma, albedo)
    fon_lv, eon_lv = brdf.oren_nayar_np(UP, l, v, sigma, albedo)
    np.testing.assert_allclose(fon_vl, fon_lv, rtol=2e-6)
    np.testing.assert_allclose(eon_vl, eon_lv, rtol=2e-6)
    assert np.all(np.isfinite(eon_vl)) and np.all(eon_vl >= 0.0)
    # Below the surface: nothing.
    below = l * np.array([1.0, -1.0, 1.0])
    fon, eon = brdf.oren_nayar_np(UP, v, below, sigma, albedo)
    assert np.all(fon == 0.0) and np.all(eon == 0.0)


# --------------------------------------------------------------------------------------
# A rendered sphere: Oren-Nayar's flattening (the full moon)
# --------------------------------------------------------------------------------------


def render_sphere(diffuse_roughness: float):
    """A grey sphere lit from straight behind the camera, with the sky and the sea's
    body colour turned off so the sun's diffuse light dominates: (image, mu per pixel,
    the sphere's mask)."""
    eye = np.array([0.0, 12.0, 0.0])
    centre = np.array([0.0, 2.0, -25.0])
    to_eye = (eye - centre) / np.linalg.norm(eye - centre)
    elevation = math.degrees(math.asin(to_eye[1]))
    azimuth = math.degrees(math.atan2(to_eye[2], to_eye[0]))
    ball = SceneObject(shape="sphere", position=tuple(centre), size=(1.5, 1.5, 1.5),
                       material={"albedo": (0.7, 0.7, 0.7), "roughness": 1.0,
                                 "diffuse_roughness": diffuse_roughness})
    cfg = Config(
        camera=Camera(position=tuple(eye), look_at=tuple(centre), fov=8.0),
        render=Render(width=64, height=64),
        sun=Sun(elevation=elevation, azimuth=azimuth),
        sky=Sky(intensity=0.0),
        water=Water(scatter_color=(0.0, 0.0, 0.0)),
        scene=Scene(objects=[ball]),
    )
    r = Renderer(cfg, device="cpu")
    sea = sampling.analytic_frame([(0.2, 3, 1, 0.2)], patch_size=48.0, n=64, choppiness=1.0,
                                  foam_threshold=0.95)
    img = r.render(sea, 0.0)
    oh = r.object_hits()
    dirs, _ = camera.ray_directions(cfg.camera, cfg.render)
    p = eye + oh[..., :1] * dirs
    n = (p - centre) / np.linalg.norm(p - centre, axis=-1, keepdims=True)
    mu = np.sum(n * -dirs, axis=-1)
    return img, mu, oh[..., 1] == 0


def test_rendered_sphere_limb_darkens_less_with_roughness():
    ratios = []
    for sigma in (0.0, 1.0):
        img, mu, mask = render_sphere(sigma)
        lum = img.astype(np.float64) @ np.array([0.2126, 0.7152, 0.0722])
        centre = mask & (mu > 0.95)
        limb = mask & (mu > 0.45) & (mu < 0.55)
        assert centre.sum() > 20 and limb.sum() > 20
        ratios.append(lum[limb].mean() / lum[centre].mean())
    lambert, rough = ratios
    # Lambert under a light at the eye: radiance ~ mu, so ~0.5 at mu = 0.5 (a little
    # ambient and the rough specular lift it). Fujii/EON at sigma = 1: A (mu + 1 - mu^2)
    # = 1.25 A at mu = 0.5 against A at the centre, before the multiple scattering: flat.
    assert 0.45 < lambert < 0.62
    assert rough > 0.95
