"""Physics checks of the microfacet building blocks in oceanwarp.render.brdf.

Every value comes from the Warp functions the renderer uses (through the ``*_np``
wrappers); the references are independent numpy formulas. Quadratures are deterministic
(stratified midpoint grids in the sampling variables), so tolerances are tight and fixed.
"""

from __future__ import annotations

import numpy as np
import pytest

from oceanwarp.render import brdf

ETA_WATER = 1.333
UP = np.array([0.0, 1.0, 0.0])


# --------------------------------------------------------------------------------------
# Independent references and quadrature helpers (float64 numpy)
# --------------------------------------------------------------------------------------


def ggx_d_ref(cos_h, alpha):
    a2 = alpha * alpha
    return a2 / (np.pi * (cos_h * cos_h * (a2 - 1.0) + 1.0) ** 2)


def smith_lambda_ref(mu, alpha):
    """Reference formula from water-shading.md."""
    return (-1.0 + np.sqrt(1.0 + alpha**2 * (1.0 - mu**2) / mu**2)) / 2.0


def fresnel_sp_ref(theta_i, n1, n2):
    """Textbook s and p amplitude coefficients; returns (R, T) as power ratios."""
    cos_i = np.cos(theta_i)
    sin_t = n1 / n2 * np.sin(theta_i)
    cos_t = np.sqrt(1.0 - sin_t**2)
    rs = (n1 * cos_i - n2 * cos_t) / (n1 * cos_i + n2 * cos_t)
    rp = (n2 * cos_i - n1 * cos_t) / (n2 * cos_i + n1 * cos_t)
    ts = 2.0 * n1 * cos_i / (n1 * cos_i + n2 * cos_t)
    tp = 2.0 * n1 * cos_i / (n2 * cos_i + n1 * cos_t)
    beam = (n2 * cos_t) / (n1 * cos_i)
    return 0.5 * (rs**2 + rp**2), 0.5 * beam * (ts**2 + tp**2)


def view_dir(mu):
    return np.array([np.sqrt(1.0 - mu * mu), mu, 0.0])


def midpoint_grid(m):
    u = (np.arange(m) + 0.5) / m
    x1, x2 = np.meshgrid(u, u, indexing="ij")
    return x1.reshape(-1), x2.reshape(-1)


def sample_ggx_reflection(v, alpha, m):
    """Directions l = reflect(v, h), h distributed as D(h) (n.h), on an m x m grid."""
    x1, x2 = midpoint_grid(m)
    tan2 = alpha**2 * x1 / (1.0 - x1)
    cos_h = 1.0 / np.sqrt(1.0 + tan2)
    sin_h = np.sqrt(1.0 - cos_h**2)
    phi = 2.0 * np.pi * x2
    h = np.stack([sin_h * np.cos(phi), cos_h, sin_h * np.sin(phi)], axis=-1)
    return 2.0 * (h @ v)[:, None] * h - v


def pdf_ggx_reflection(v, l, alpha):
    """Solid-angle density of ``sample_ggx_reflection`` (0 where not generated)."""
    h = v + l
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    vh = h @ v
    pdf = ggx_d_ref(h[:, 1], alpha) * h[:, 1] / (4.0 * np.maximum(vh, 1e-300))
    return np.where((vh > 0.0) & (l[:, 1] > 0.0), pdf, 0.0)


def sample_cosine(m):
    x1, x2 = midpoint_grid(m)
    r, phi = np.sqrt(x1), 2.0 * np.pi * x2
    return np.stack([r * np.cos(phi), np.sqrt(1.0 - x1), r * np.sin(phi)], axis=-1)


def specular_albedo(alpha, mu, m=256):
    """int f_spec(F=1) |n.l| dl by GGX importance sampling (f from Warp, pdf from numpy)."""
    v = view_dir(mu)
    l = sample_ggx_reflection(v, alpha, m)
    f = brdf.microfacet_specular_np(UP, v, l, alpha, 1.0).astype(np.float64)
    pdf = pdf_ggx_reflection(v, l, alpha)
    ok = pdf > 0.0
    return np.sum(f[ok] * l[ok, 1] / pdf[ok]) / (m * m)


def object_albedo(roughness, mu, m=256):
    """int object_brdf dl (RGB), multi-sample MIS of GGX and cosine sampling (balance)."""
    v = view_dir(mu)
    alpha = max(roughness**2, brdf.DEFAULT_ALPHA_MIN)
    l = np.concatenate([sample_ggx_reflection(v, alpha, m), sample_cosine(m)])
    g = brdf.object_brdf_np(UP, v, l, (1.0, 1.0, 1.0), roughness, 0.0).astype(np.float64)
    p = pdf_ggx_reflection(v, l, alpha) + np.maximum(l[:, 1], 0.0) / np.pi
    ok = (l[:, 1] > 0.0) & (p > 0.0)
    return np.sum(g[ok] / p[ok, None], axis=0) / (m * m)


def random_hemisphere(rng, count):
    d = rng.normal(size=(count, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    d[:, 1] = np.abs(d[:, 1]) + 1e-3
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


# --------------------------------------------------------------------------------------
# Fresnel
# --------------------------------------------------------------------------------------


def test_fresnel_normal_incidence_water():
    r = brdf.fresnel_dielectric_np(1.0, ETA_WATER)
    assert abs(r - 0.0204) < 1e-4
    assert abs(r - ((ETA_WATER - 1.0) / (ETA_WATER + 1.0)) ** 2) < 1e-6
    # Same reflectance seen from inside at normal incidence.
    assert abs(brdf.fresnel_dielectric_np(-1.0, ETA_WATER) - r) < 1e-6


@pytest.mark.parametrize("eta", [1.333, 1.5, 2.4])
def test_fresnel_matches_s_and_p_polarisations(eta):
    # References are evaluated at the float32-rounded cosines the kernel actually sees.
    cos_i = np.cos(np.radians(np.linspace(0.0, 89.5, 60))).astype(np.float32)
    theta = np.arccos(cos_i.astype(np.float64))
    r_warp = brdf.fresnel_dielectric_np(cos_i, eta)
    r_ref, t_ref = fresnel_sp_ref(theta, 1.0, eta)
    np.testing.assert_allclose(r_warp, r_ref, atol=2e-6)
    # R + T = 1 with T computed independently from the transmission amplitudes.
    np.testing.assert_allclose(r_warp + t_ref, 1.0, atol=2e-6)

    # From inside, below the critical angle.
    theta_c = np.arcsin(1.0 / eta)
    cos_in = np.cos(np.linspace(0.0, theta_c * 0.999, 40)).astype(np.float32)
    theta_in = np.arccos(cos_in.astype(np.float64))
    r_in = brdf.fresnel_dielectric_np(-cos_in, eta)
    r_in_ref, t_in_ref = fresnel_sp_ref(theta_in, eta, 1.0)
    # Near the critical angle cos_t = sqrt(1 - sin^2_t) amplifies float32 rounding.
    np.testing.assert_allclose(r_in, r_in_ref, atol=2e-5)
    np.testing.assert_allclose(r_in + t_in_ref, 1.0, atol=2e-5)


def test_total_internal_reflection_from_inside():
    theta_c = np.degrees(np.arcsin(1.0 / ETA_WATER))
    assert abs(theta_c - 48.6) < 0.05
    before = brdf.fresnel_dielectric_np(-np.cos(np.radians(theta_c - 0.1)), ETA_WATER)
    after = brdf.fresnel_dielectric_np(-np.cos(np.radians(theta_c + 0.1)), ETA_WATER)
    assert before < 1.0
    assert after == 1.0
    beyond = brdf.fresnel_dielectric_np(-np.cos(np.radians(np.linspace(49, 90, 30))), ETA_WATER)
    assert np.all(beyond == 1.0)
    # No TIR from outside, at any angle.
    outside = brdf.fresnel_dielectric_np(np.cos(np.radians(np.linspace(0, 89.9, 50))), ETA_WATER)
    assert np.all(outside < 1.0)


def test_schlick_endpoints():
    f0 = np.array([0.9, 0.6, 0.1])
    np.testing.assert_allclose(brdf.fresnel_schlick_np(1.0, f0), f0, atol=1e-7)
    np.testing.assert_allclose(brdf.fresnel_schlick_np(0.0, f0), 1.0, atol=1e-7)


# --------------------------------------------------------------------------------------
# Snell
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("eta", [1.333, 1.0 / 1.333])
def test_refract_obeys_snell(eta):
    rng = np.random.default_rng(7)
    wi = rng.normal(size=(4000, 3))
    wi /= np.linalg.norm(wi, axis=-1, keepdims=True)
    n = np.broadcast_to(UP, wi.shape)
    wt, valid = brdf.refract_np(wi, n, eta)

    cos_i = wi[:, 1]
    n1 = np.where(cos_i > 0, 1.0, eta)  # medium of wi
    n2 = np.where(cos_i > 0, eta, 1.0)  # medium of wt
    sin_i = np.sqrt(1.0 - cos_i**2)
    tir = (n1 / n2 * sin_i) >= 1.0
    margin = np.abs(n1 / n2 * sin_i - 1.0) > 1e-4
    np.testing.assert_array_equal(valid[margin], ~tir[margin])
    assert np.all(np.linalg.norm(wt[~valid], axis=-1) == 0.0)

    ok = valid
    np.testing.assert_allclose(np.linalg.norm(wt[ok], axis=-1), 1.0, atol=1e-6)
    sin_t = np.sqrt(np.maximum(1.0 - wt[ok, 1] ** 2, 0.0))
    np.testing.assert_allclose(n1[ok] * sin_i[ok], n2[ok] * sin_t, atol=2e-5)
    # Transmitted to the other side, in the plane of incidence, azimuth flipped.
    assert np.all(np.sign(wt[ok, 1]) == -np.sign(cos_i[ok]))
    coplanar = np.einsum("ij,ij->i", np.cross(wi[ok], n[ok]), wt[ok])
    np.testing.assert_allclose(coplanar, 0.0, atol=2e-6)
    tangential = np.einsum("ij,ij->i", wi[ok][:, [0, 2]], wt[ok][:, [0, 2]])
    assert np.all(tangential <= 1e-7)


def test_refract_invalid_under_tir():
    theta = np.radians([50.0, 60.0, 89.0])
    wi = np.stack([np.sin(theta), -np.cos(theta), np.zeros(3)], axis=-1)  # from inside water
    wt, valid = brdf.refract_np(wi, UP, ETA_WATER)
    assert not valid.any()
    wt, valid = brdf.refract_np(wi, UP, 1.0)
    assert valid.all()  # index-matched: never TIR


# --------------------------------------------------------------------------------------
# Microfacet distribution, masking, furnace
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("alpha", [0.01, 0.05, 0.2, 0.5, 1.0])
def test_ggx_d_is_normalised(alpha):
    u = np.linspace(0.0, 1.0, 40001)
    theta = 0.5 * np.pi * u**3  # dense near the peak
    cos_h = np.cos(theta).astype(np.float32)
    d = brdf.ggx_d_np(cos_h, alpha).astype(np.float64)
    integrand = 2.0 * np.pi * d * np.cos(theta) * np.sin(theta)
    integral = np.trapezoid(integrand, theta)
    assert abs(integral - 1.0) < 1e-3, integral
    # Pointwise against the textbook form at the same (float32) cosines; float32 rounding
    # of sin^2 = 1 - cos^2 limits the agreement near the peak of narrow lobes.
    np.testing.assert_allclose(d, ggx_d_ref(cos_h.astype(np.float64), alpha), rtol=1e-3)


def test_ggx_d_smooth_peak_is_finite():
    alpha = np.array([1e-4, 1e-3, 1e-2])
    peak = brdf.ggx_d_np(1.0, alpha)
    np.testing.assert_allclose(peak, 1.0 / (np.pi * alpha**2), rtol=1e-5)
    assert brdf.ggx_d_np(-0.5, 0.3) == 0.0


def test_smith_matches_reference_formula():
    mu = np.linspace(0.02, 1.0, 50)
    for alpha in (0.05, 0.3, 1.0):
        lam, g2 = brdf.smith_np(mu, mu[::-1], alpha)
        np.testing.assert_allclose(lam, smith_lambda_ref(mu, alpha), rtol=1e-5, atol=1e-7)
        g2_ref = 1.0 / (1.0 + smith_lambda_ref(mu, alpha) + smith_lambda_ref(mu[::-1], alpha))
        np.testing.assert_allclose(g2, g2_ref, rtol=1e-5)
    lam, g2 = brdf.smith_np(0.0, 0.0, 0.5)
    assert np.isfinite(lam) and 0.0 <= g2 < 1e-5


ROUGHNESS = [0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 1.0]
MU = [1.0, 0.7, 0.4, 0.15]


def test_white_furnace_specular_albedo_at_most_one():
    albedo = np.array([[specular_albedo(r * r, mu) for mu in MU] for r in ROUGHNESS])
    assert np.all(albedo <= 1.0 + 2e-3), albedo
    # Single scattering loses energy with roughness and at grazing, never gains it back.
    assert np.all(np.diff(albedo[:, 0]) < 0.0)
    assert albedo[0, 0] > 0.99  # near-mirror: almost nothing is masked
    # Masking at grazing: smooth lobes lose energy there ...
    assert albedo[1, -1] < albedo[1, 0] - 0.03
    # ... while at alpha = 1 the 1 / (4 n.v) factor wins and E(mu) rises toward grazing
    # (0.307, 0.379, 0.499, 0.694 for mu = 1, 0.7, 0.4, 0.15; two quadratures agree).
    assert np.all(np.diff(albedo[-1]) > 0.0)


def test_white_furnace_alpha_one_normal_incidence():
    exact = 1.0 - np.log(2.0)  # 0.3069 (water-shading.md, check 2)
    assert abs(specular_albedo(1.0, 1.0) - exact) < 0.003 * exact

    # Independently of D sampling: midpoint quadrature over l in (mu_l, phi).
    m = 512
    x1, x2 = midpoint_grid(m)
    mu_l, phi = x1, 2.0 * np.pi * x2
    s = np.sqrt(1.0 - mu_l**2)
    l = np.stack([s * np.cos(phi), mu_l, s * np.sin(phi)], axis=-1)
    f = brdf.microfacet_specular_np(UP, UP, l, 1.0, 1.0).astype(np.float64)
    albedo = np.sum(f * mu_l) * 2.0 * np.pi / (m * m)
    assert abs(albedo - exact) < 0.003 * exact


def test_reciprocity():
    rng = np.random.default_rng(3)
    v = random_hemisphere(rng, 2000)
    l = random_hemisphere(rng, 2000)
    alpha = rng.uniform(0.02, 1.0, 2000)
    f_vl = brdf.dielectric_specular_np(UP, v, l, alpha, ETA_WATER)
    f_lv = brdf.dielectric_specular_np(UP, l, v, alpha, ETA_WATER)
    np.testing.assert_allclose(f_vl, f_lv, rtol=2e-5)
    # Also from inside the water (both directions below the surface, TIR in the lobe).
    f_vl = brdf.dielectric_specular_np(UP, -v, -l, alpha, ETA_WATER)
    f_lv = brdf.dielectric_specular_np(UP, -l, -v, alpha, ETA_WATER)
    np.testing.assert_allclose(f_vl, f_lv, rtol=2e-5)
    assert np.all(f_vl > 0.0)


def test_dielectric_specular_uses_exact_fresnel():
    v = view_dir(0.5)
    l = v * [-1, 1, 1]  # mirror direction: h = n, so F = F(n.v)
    f = brdf.dielectric_specular_np(UP, v, l, 0.3, ETA_WATER)
    f1 = brdf.microfacet_specular_np(UP, v, l, 0.3, 1.0)
    np.testing.assert_allclose(f / f1, brdf.fresnel_dielectric_np(0.5, ETA_WATER), rtol=1e-5)
    # Below the surface with v.h past the critical angle the lobe is fully reflected.
    v_in = -view_dir(np.cos(np.radians(60.0)))
    l_in = v_in * [-1, 1, 1]
    f_in = brdf.dielectric_specular_np(UP, v_in, l_in, 0.3, ETA_WATER)
    f1_in = brdf.microfacet_specular_np(UP, v_in, l_in, 0.3, 1.0)
    np.testing.assert_allclose(f_in, f1_in, rtol=1e-6)


def test_specular_is_zero_across_the_interface():
    f = brdf.microfacet_specular_np(UP, view_dir(0.5), -view_dir(0.5), 0.5, 1.0)
    assert f == 0.0


# --------------------------------------------------------------------------------------
# Object material
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("roughness", [0.05, 0.3, 0.6, 1.0])
def test_object_brdf_energy_white_dielectric(roughness):
    albedo = np.array([object_albedo(roughness, mu) for mu in (1.0, 0.7, 0.4, 0.15, 0.03)])
    assert np.all(albedo <= 1.0 + 2e-3), albedo
    # Most of the light comes back at normal incidence (Lambert + 4 % specular).
    assert albedo[0, 0] > 0.95


def test_object_brdf_smooth_highlight_is_finite_and_large():
    v = view_dir(0.8)
    mirror = v * [-1, 1, 1]
    peak = brdf.object_brdf_np(UP, v, mirror, (0.8, 0.8, 0.8), 0.01, 0.0)
    assert np.all(np.isfinite(peak))
    assert np.all(peak > 1e5)  # D = 1 / (pi alpha^2) = 3.2e7 at alpha = 1e-4
    # ... and the lobe is narrow: 1 degree off the mirror it is only the diffuse floor.
    off = brdf.object_brdf_np(
        UP, v, view_dir(np.cos(np.arccos(0.8) + 0.0175)) * [-1, 1, 1], (0.8, 0.8, 0.8), 0.01, 0.0
    )
    assert np.all(off < 1.0)
    rng = np.random.default_rng(11)
    vs, ls = random_hemisphere(rng, 3000), random_hemisphere(rng, 3000)
    for r in (0.0, 0.01, 0.5):
        out = brdf.object_brdf_np(UP, vs, ls, (1.0, 1.0, 1.0), r, 0.5)
        assert np.all(np.isfinite(out)) and np.all(out >= 0.0)


def test_object_brdf_metal_takes_albedo_tint():
    v = view_dir(1.0)
    gold = np.array([1.0, 0.78, 0.34])
    out = brdf.object_brdf_np(UP, v, v, gold, 0.4, 1.0)
    np.testing.assert_allclose(out / out[0], gold, rtol=1e-5)
    below = brdf.object_brdf_np(UP, v, -v, gold, 0.4, 1.0)
    assert np.all(below == 0.0)


# --------------------------------------------------------------------------------------
# Unresolved slope variance
# --------------------------------------------------------------------------------------


def test_roughness_with_slope_variance():
    alpha = np.array([0.0, 0.1, 0.3, 0.3])
    sigma2 = np.array([0.01, 0.0, 0.02, -1.0])
    out = brdf.roughness_with_slope_variance_np(alpha, sigma2)
    np.testing.assert_allclose(out, [np.sqrt(0.02), 0.1, np.sqrt(0.09 + 0.04), 0.3], rtol=1e-6)


# --------------------------------------------------------------------------------------
# Beckmann (Gaussian-slope) microfacets: the sea's unresolved slopes
# --------------------------------------------------------------------------------------
# References: Walter et al. 2007 (Beckmann D and its Smith Lambda, erf form), Heitz 2014
# (the G1 normalisation identity, anisotropic Lambda). Quadratures are over the slope
# plane with Gauss-Hermite nodes (exact for the Gaussian weight), in float64.


def beckmann_lambda_ref(mu, alpha):
    from scipy.special import erf

    a = mu / (alpha * np.sqrt(1.0 - mu * mu))
    return 0.5 * (erf(a) - 1.0) + np.exp(-a * a) / (2.0 * a * np.sqrt(np.pi))


def slope_nodes(cov, m=48):
    """Gauss-Hermite nodes (zx, zz) and weights of the bivariate normal N(0, cov)."""
    x, w = np.polynomial.hermite_e.hermegauss(m)
    w = w / np.sqrt(2.0 * np.pi)
    gx, gz = np.meshgrid(x, x, indexing="ij")
    ww = np.outer(w, w).reshape(-1)
    chol = np.linalg.cholesky(np.array([[cov[0], cov[2]], [cov[2], cov[1]]]))
    z = np.stack([gx.reshape(-1), gz.reshape(-1)], axis=-1) @ chol.T
    return z[:, 0], z[:, 1], ww


COVS = [(0.02, 0.02, 0.0), (0.03, 0.008, 0.0), (0.025, 0.012, 0.009), (0.1, 0.04, -0.03)]


@pytest.mark.parametrize("alpha", [0.05, 0.2, 0.5, 1.0])
def test_beckmann_d_is_normalised(alpha):
    # int D(h) (n.h) dw_h = 1: midpoint rule in theta_h (fine near 0), azimuth exact.
    m = 200000
    th = (np.arange(m) + 0.5) / m * (0.5 * np.pi)
    c = np.cos(th).astype(np.float32)
    d, _, _ = brdf.beckmann_np(c, 1.0, alpha)
    total = np.sum(d.astype(np.float64) * np.cos(th) * np.sin(th)) * (0.5 * np.pi / m) * 2 * np.pi
    assert abs(total - 1.0) < 2e-4
    # And D is the Gaussian slope density over cos^4.
    tan2 = np.tan(th) ** 2
    ref = np.exp(-tan2 / alpha**2) / (np.pi * alpha**2 * np.cos(th) ** 4)
    big = ref > 1e-6 * ref.max()
    np.testing.assert_allclose(d[big], ref[big], rtol=2e-4)


@pytest.mark.parametrize("alpha", [0.02, 0.1, 0.3, 0.8])
def test_beckmann_lambda_matches_erf_closed_form(alpha):
    mu = np.cos(np.radians(np.linspace(1.0, 89.9, 200))).astype(np.float32)
    _, lam, g2 = brdf.beckmann_np(mu, mu, alpha)
    ref = beckmann_lambda_ref(mu.astype(np.float64), alpha)
    np.testing.assert_allclose(lam, ref, rtol=2e-4, atol=2e-7)
    np.testing.assert_allclose(g2, 1.0 / (1.0 + 2.0 * ref), rtol=2e-4)
    assert np.all(np.diff(lam) >= -1e-7)  # masking grows toward grazing


@pytest.mark.parametrize("cov", COVS)
def test_beckmann_aniso_reduces_and_is_normalised(cov):
    # Isotropic covariance alpha^2 / 2 per axis: the same D and Lambda as the isotropic form.
    rng = np.random.default_rng(3)
    w = random_hemisphere(rng, 400)
    alpha = 0.3
    d_a, lam_a = brdf.beckmann_aniso_np(w, (alpha**2 / 2, alpha**2 / 2, 0.0))
    d_i, lam_i, _ = brdf.beckmann_np(w[:, 1], 1.0, alpha)
    np.testing.assert_allclose(d_a, d_i, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(lam_a, lam_i, rtol=1e-4, atol=1e-7)
    # int D(h) (n.h) dw_h = int p(z) dz = 1 over the slope plane (dw_h = cos^3 dz).
    zx, zz, ww = slope_nodes(cov)
    h = np.stack([-zx, np.ones_like(zx), -zz], axis=-1)
    cos_h = 1.0 / np.linalg.norm(h, axis=-1)
    h = h * cos_h[:, None]
    d, _ = brdf.beckmann_aniso_np(h, cov)
    pdf = np.exp(-0.5 * np.einsum("ni,ij,nj->n", np.stack([zx, zz], -1),
                                  np.linalg.inv([[cov[0], cov[2]], [cov[2], cov[1]]]),
                                  np.stack([zx, zz], -1)))
    pdf /= 2 * np.pi * np.sqrt(cov[0] * cov[1] - cov[2] ** 2)
    # D cos^4 is the density: compare pointwise, and its integral against N(0, cov).
    np.testing.assert_allclose(d * cos_h**4, pdf, rtol=1e-4, atol=1e-6 * pdf.max())
    assert abs(np.sum(ww) - 1.0) < 1e-9


@pytest.mark.parametrize("cov", COVS)
@pytest.mark.parametrize("theta_deg", [0.0, 40.0, 70.0, 85.0, 89.0])
@pytest.mark.parametrize("phi_deg", [0.0, 35.0, 90.0])
def test_beckmann_g1_normalisation(cov, theta_deg, phi_deg):
    # Heitz 2014, eq. 18: int G1(v, h) D(h) max(v.h, 0) dw_h = n.v with
    # G1 = 1 / (1 + Lambda(v)): D and Lambda are consistent (Lambda is exact for Gaussian
    # slopes). Integrated over the slope plane: D dw_h = p(z) dz / cos(theta_h).
    th, ph = np.radians(theta_deg), np.radians(phi_deg)
    v = np.array([np.sin(th) * np.cos(ph), np.cos(th), np.sin(th) * np.sin(ph)])
    zx, zz, ww = slope_nodes(cov, m=96)
    h = np.stack([-zx, np.ones_like(zx), -zz], axis=-1)
    cos_h = 1.0 / np.linalg.norm(h, axis=-1)
    h = h * cos_h[:, None]
    _, lam = brdf.beckmann_aniso_np(v, cov)
    vh = np.maximum(h @ v, 0.0)
    total = float(np.sum(ww * vh / cos_h)) / (1.0 + float(lam))
    # The max(v.h, 0) kink limits Gauss-Hermite to ~1e-3 relative at 89 degrees.
    assert total == pytest.approx(v[1], rel=3e-3, abs=2e-4)


@pytest.mark.parametrize("cov", COVS)
def test_beckmann_specular_reciprocal(cov):
    rng = np.random.default_rng(11)
    v = random_hemisphere(rng, 300)
    l = random_hemisphere(rng, 300)
    n = np.array([0.2, 0.95, -0.1])
    n /= np.linalg.norm(n)
    f_vl = brdf.beckmann_specular_np(n, v, l, cov, eta=ETA_WATER)
    f_lv = brdf.beckmann_specular_np(n, l, v, cov, eta=ETA_WATER)
    ok = (v @ n > 0.05) & (l @ n > 0.05)
    np.testing.assert_allclose(f_vl[ok], f_lv[ok], rtol=1e-4, atol=1e-6)
    assert np.all(f_vl[~ok & ((v @ n <= 0) | (l @ n <= 0))] == 0.0)


def beckmann_albedo_ref(mu, cov, fresnel_eta=None, m=96):
    """int f cos(l) dl of the Beckmann lobe about +Y, over the slope plane (float64):
    D G2 F (v.h) / (n.v) / cos(theta_h) p-weighted; the reflected l must leave upward."""
    v = view_dir(mu)
    zx, zz, ww = slope_nodes(cov, m)
    h = np.stack([-zx, np.ones_like(zx), -zz], axis=-1)
    cos_h = 1.0 / np.linalg.norm(h, axis=-1)
    h = h * cos_h[:, None]
    vh = h @ v
    l = 2.0 * vh[:, None] * h - v
    ok = (vh > 0.0) & (l[:, 1] > 0.0)

    def lam(w):
        r2 = w[..., 0] ** 2 + w[..., 2] ** 2
        s2 = (w[..., 0] ** 2 * cov[0] + w[..., 2] ** 2 * cov[1]
              + 2 * w[..., 0] * w[..., 2] * cov[2]) / np.maximum(r2, 1e-300)
        muw = np.clip(w[..., 1], 1e-12, 1.0)
        return beckmann_lambda_ref(muw, np.sqrt(2.0 * s2))

    g2 = 1.0 / (1.0 + lam(v) + lam(l))
    f = 1.0
    if fresnel_eta is not None:
        r, _ = fresnel_sp_ref(np.arccos(np.clip(vh, 0.0, 1.0)), 1.0, fresnel_eta)
        f = r
    return float(np.sum(np.where(ok, ww * f * g2 * vh / (mu * cos_h), 0.0)))


@pytest.mark.parametrize("cov", COVS[:3])
@pytest.mark.parametrize("mu", [0.9, 0.5, 0.2, 0.05])
def test_beckmann_white_furnace(cov, mu):
    # F = 1: the single-scattering lobe reflects at most 1 and loses energy toward grazing
    # only (masking); the Warp BRDF integrated by cosine-weighted quadrature of l agrees
    # with the slope-plane quadrature of the same model (numpy, scipy erf).
    m = 800
    x1, x2 = midpoint_grid(m)
    ct = np.sqrt(1.0 - x1)
    st = np.sqrt(x1)
    l = np.stack([st * np.cos(2 * np.pi * x2), ct, st * np.sin(2 * np.pi * x2)], axis=-1)
    v = view_dir(mu)
    f = brdf.beckmann_specular_np(UP, v, l, cov, fresnel=1.0).astype(np.float64)
    albedo_warp = np.sum(f * np.pi) / (m * m)  # cos-weighted: pdf = cos / pi
    ref = beckmann_albedo_ref(mu, cov)
    assert ref <= 1.0 + 1e-6
    assert albedo_warp == pytest.approx(ref, rel=0.01)
    if mu >= 0.9:
        assert ref > 0.995  # near normal view nothing is masked or reflected downward
