"""Microfacet shading building blocks: GGX, Beckmann (isotropic and anisotropic Gaussian
slopes, the sea's unresolved waves), Smith masking, Fresnel, Snell refraction.

Every shading term is a Warp ``@wp.func`` so that renderer kernels call exactly the code
the tests check. Names follow pbrt-v4 (``src/pbrt/util/scattering.h``) and its
conventions:

- All directions are unit vectors pointing *away* from the shading point: ``v`` (pbrt's
  ``wo``) toward the viewer, ``l`` (``wi``) toward the light, ``n`` the unit normal.
- ``cos_*`` arguments are signed cosines with respect to ``n``; a negative cosine means
  the direction is on the back (inside) side of the interface.
- ``eta`` is the relative index of refraction n_inside / n_outside (1.333 for air ->
  water); the "outside" is the side ``n`` points into.
- GGX (Trowbridge-Reitz) roughness: ``alpha = roughness**2`` (Burley/Karis remapping).
  Functions taking ``alpha`` expect the already-remapped value.

The ``*_np`` wrappers at the end evaluate the same ``@wp.func`` on numpy arrays through a
small kernel (``device=`` selects where); they exist for tests and host-side checks, the
renderer calls the functions from its own kernels.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from oceanwarp.util.elementwise import broadcast_flat as _broadcast
from oceanwarp.util.elementwise import launch_elementwise as _launch
from oceanwarp.util.trig import acos_poly

wp.set_module_options({"enable_backward": False})

# Numerical guards (not physical parameters): floor on cos^2(theta) in the Smith tan^2
# term, and on the 4 |n.l| |n.v| microfacet denominator. Both are far below any value a
# render can resolve, so they only keep grazing directions finite.
COS2_MIN = wp.constant(1.0e-14)
SPECULAR_DENOM_MIN = wp.constant(1.0e-7)

# Default floor on GGX alpha for the object material: roughness 0.01. In the
# cancellation-free form of D below, alpha^4 = 1e-16 is still a normal float32, so the
# highlight peak 1 / (pi alpha^2) = 3.2e7 stays finite.
DEFAULT_ALPHA_MIN = 1.0e-4
# Default F0 of non-metals (IOR ~1.5) for the object material.
DEFAULT_DIELECTRIC_F0 = 0.04


# --------------------------------------------------------------------------------------
# Microfacet distribution and masking
# --------------------------------------------------------------------------------------


@wp.func
def ggx_d(cos_theta_h: float, alpha: float) -> float:
    """GGX / Trowbridge-Reitz NDF D(h), normalised so that int D(h) (n.h) dw_h = 1.

    D = a^2 / (pi ((n.h)^2 (a^2 - 1) + 1)^2), evaluated with the denominator written as
    sin^2 + cos^2 a^2: the textbook form cancels catastrophically in float32 at n.h = 1
    for alpha < 2.4e-4 (a^2 - 1 + 1 == 0) and returns inf; this form is exact there and
    needs no epsilon that would cap the highlight of smooth surfaces.
    Microfacets facing away from n (cos_theta_h <= 0) have D = 0.
    """
    if cos_theta_h <= 0.0:
        return 0.0
    c2 = cos_theta_h * cos_theta_h
    s2 = wp.max(1.0 - c2, 0.0)
    a2 = alpha * alpha
    d = s2 + c2 * a2
    return a2 / (wp.pi * d * d)


@wp.func
def smith_lambda(cos_theta: float, alpha: float) -> float:
    """Smith Lambda(w) for GGX: (-1 + sqrt(1 + a^2 tan^2(theta))) / 2.

    Written as x / (2 (1 + sqrt(1 + x))) with x = a^2 tan^2 to avoid cancellation for
    small alpha. Uses |cos_theta|, so it serves both sides of the interface.
    """
    c2 = wp.max(cos_theta * cos_theta, COS2_MIN)
    s2 = wp.max(1.0 - c2, 0.0)
    x = alpha * alpha * s2 / c2
    return x / (2.0 * (1.0 + wp.sqrt(1.0 + x)))


@wp.func
def smith_g2_height_correlated(cos_v: float, cos_l: float, alpha: float) -> float:
    """Height-correlated Smith masking-shadowing G2 = 1 / (1 + Lambda(v) + Lambda(l))."""
    return 1.0 / (1.0 + smith_lambda(cos_v, alpha) + smith_lambda(cos_l, alpha))


@wp.func
def roughness_with_slope_variance(alpha: float, sigma2: float) -> float:
    """Widen GGX alpha by an unresolved slope variance: sqrt(alpha^2 + 2 sigma2).

    ``sigma2`` is the *per-axis* slope variance of the waves finer than the pixel
    footprint (Bruneton, Neyret, Holzschuch 2010 use sigma_x^2, sigma_y^2 per axis; pass
    their mean for an isotropic lobe, or half the total variance <sx^2 + sy^2>).
    Bruneton's BRDF is a Beckmann (Gaussian-slope) lobe where variances simply add and
    a Beckmann alpha has per-axis slope variance alpha^2 / 2. GGX slopes have no finite
    variance, so we moment-match through the Beckmann alpha (the usual GGX <-> Beckmann
    equivalence): alpha'^2 / 2 = alpha^2 / 2 + sigma2.
    """
    return wp.sqrt(alpha * alpha + 2.0 * wp.max(sigma2, 0.0))


# --------------------------------------------------------------------------------------
# Beckmann (Gaussian-slope) microfacets, isotropic and anisotropic
# --------------------------------------------------------------------------------------
# Sea-surface slopes finer than the grid are a Gaussian random field (Cox and Munk 1954),
# so their microfacet lobe is Beckmann's: slopes (zx, zz) = (dh/dx, dh/dz) with density
# p(zx, zz) a bivariate normal of covariance [[var_xx, cov_xz], [cov_xz, var_zz]], and
# D(h) = p(zx, zz) / cos^4(theta_h), h = (-zx, 1, -zz) / sqrt(1 + zx^2 + zz^2) in the
# frame of the mean normal (Walter et al. 2007, eq. 25; Bruneton, Neyret, Holzschuch
# 2010, eq. 6). The isotropic Beckmann alpha has per-axis slope variance alpha^2 / 2.
# Anisotropic functions take the covariance as ``slope_cov = (var_xx, var_zz, cov_xz)``
# in the tangent frame of `slope_frame` (world x and z for an upward mean normal).

SLOPE_VAR_MIN = wp.constant(1.0e-12)
"""Floor on a slope variance (a mirror has 0): keeps the Gaussian finite [1]."""
SQRT_PI = wp.constant(1.7724538509055159)
SQRT_2 = wp.constant(1.4142135623730951)
HEIGHT_CDF_MIN = wp.constant(1.0e-30)
"""Floor of the height distribution's cumulative value in `smith_height_masking` (the
deepest trough still raises it to a finite power) [1]."""
SLOPE_EXPONENT_MAX = wp.constant(40.0)
"""Mahalanobis distance squared of a slope beyond which a Gaussian lobe reflects nothing
[1]: exp(-20) = 2e-9 of its peak, and the lobe's mass beyond it is the same 2e-9 (the
radial law of a 2-D Gaussian), so the glint's Smith and Fresnel terms are skipped there
(most of a frame). Even a lobe of 1e-5 slope variance per axis, whose peak density is
1.6e4, is cut at 3e-5 per unit sun irradiance, far below the sky it sits on. From 80
(exp(-40)) to 40 the 1080p frame's shading took 5 % less time."""


@wp.func
def beckmann_d(cos_theta_h: float, alpha: float) -> float:
    """Isotropic Beckmann NDF exp(-tan^2 / a^2) / (pi a^2 cos^4), int D (n.h) dw_h = 1.

    Walter et al. 2007, eq. 25. D = 0 for microfacets facing away (cos_theta_h <= 0).
    """
    if cos_theta_h <= 0.0:
        return 0.0
    c2 = cos_theta_h * cos_theta_h
    a2 = wp.max(alpha * alpha, 2.0 * SLOPE_VAR_MIN)
    tan2 = wp.max(1.0 - c2, 0.0) / c2
    return wp.exp(-tan2 / a2) / (wp.pi * a2 * c2 * c2)


@wp.func
def beckmann_lambda(cos_theta: float, alpha: float) -> float:
    """Smith Lambda of the Beckmann NDF, the exact erf form (Walter et al. 2007, eq. 27 ff.):

    Lambda = (erf(a) - 1) / 2 + exp(-a^2) / (2 a sqrt(pi)),  a = 1 / (alpha tan(theta)),

    written as (exp(-a^2) / (a sqrt(pi)) - erfc(a)) / 2 (no 1 - erf cancellation); 0 at
    normal incidence and for alpha = 0. Uses |cos_theta|, so it serves both sides.
    """
    c2 = wp.max(cos_theta * cos_theta, COS2_MIN)
    s = wp.sqrt(wp.max(1.0 - c2, 0.0))
    at = alpha * s  # alpha tan(theta) cos(theta)
    if at <= 0.0:
        return 0.0
    a = wp.sqrt(c2) / at
    if a > 9.0:  # Lambda < 1e-37: below float32
        return 0.0
    return 0.5 * (wp.exp(-a * a) / (a * SQRT_PI) - wp.erfc(a))


@wp.func
def smith_height_masking(lam: float, h: float, sigma_h: float) -> float:
    """Smith's height-dependent masking G1(w, h) = C(h)^Lambda(w) of a point at height h
    [m] on a surface of Gaussian heights of deviation ``sigma_h`` [m] (C their cumulative
    distribution, Lambda the direction's Smith Lambda): the chance that a ray leaving the
    point toward w meets no other part of the surface, a crest seeing farther than a
    trough (Heitz 2014, "Understanding the masking-shadowing function in microfacet-based
    BRDFs", sec. 5.1; Smith 1967). Its mean over the heights is Smith's G1 = 1 / (1 +
    Lambda). 1 where Lambda = 0 or the surface is flat."""
    if lam <= 0.0 or sigma_h <= 0.0:
        return 1.0
    c = 0.5 * wp.erfc(-h / (SQRT_2 * sigma_h))
    return wp.pow(wp.max(c, HEIGHT_CDF_MIN), lam)


@wp.func
def beckmann_g2_height_correlated(cos_v: float, cos_l: float, alpha: float) -> float:
    """Height-correlated Smith G2 = 1 / (1 + Lambda(v) + Lambda(l)) for Beckmann."""
    return 1.0 / (1.0 + beckmann_lambda(cos_v, alpha) + beckmann_lambda(cos_l, alpha))


@wp.func
def slope_frame(n: wp.vec3):
    """Tangent frame (tx, tz) of the mean normal ``n``: tx is world +X projected onto the
    plane of n (world +Z where n is along X), tz = tx x n, so that (tx, n, tz) is world
    (x, y, z) for n = +Y. Slope covariances are given in this frame."""
    ax = wp.vec3(1.0, 0.0, 0.0)
    if wp.abs(n[0]) > 0.999:
        ax = wp.vec3(0.0, 0.0, 1.0)
    tx = wp.normalize(ax - wp.dot(ax, n) * n)
    tz = wp.cross(tx, n)
    return tx, tz


@wp.func
def gaussian_slope_pdf(zx: float, zz: float, slope_cov: wp.vec3) -> float:
    """Bivariate normal density of the slopes (zx, zz) with covariance
    (var_xx, var_zz, cov_xz) [1]: Cox and Munk's first-order glitter statistics."""
    q, det = gaussian_slope_exponent(zx, zz, slope_cov)
    return wp.exp(-0.5 * q) / (2.0 * wp.pi * wp.sqrt(det))


@wp.func
def gaussian_slope_exponent(zx: float, zz: float, slope_cov: wp.vec3):
    """(q, det): the squared Mahalanobis distance s^T Sigma^-1 s of the slopes (zx, zz)
    and det Sigma, Sigma = (var_xx, var_zz, cov_xz) (`gaussian_slope_pdf` is
    exp(-q / 2) / (2 pi sqrt(det)))."""
    vxx = wp.max(slope_cov[0], SLOPE_VAR_MIN)
    vzz = wp.max(slope_cov[1], SLOPE_VAR_MIN)
    cxz = slope_cov[2]
    det = wp.max(vxx * vzz - cxz * cxz, SLOPE_VAR_MIN * SLOPE_VAR_MIN)
    q = (vzz * zx * zx - 2.0 * cxz * zx * zz + vxx * zz * zz) / det
    return q, det


@wp.func
def beckmann_d_aniso(h: wp.vec3, slope_cov: wp.vec3) -> float:
    """Anisotropic Beckmann NDF D(h) = p(zx, zz) / cos^4(theta_h) of a microfacet normal
    ``h`` given in the slope frame (x, mean normal, z) = (tx, n, tz); zx = -h.x / h.y,
    zz = -h.z / h.y. Reduces to `beckmann_d` for var_xx = var_zz = alpha^2 / 2."""
    hl = wp.length(h)
    if hl <= 0.0 or h[1] <= 0.0:
        return 0.0
    c = h[1] / hl
    zx = -h[0] / h[1]
    zz = -h[2] / h[1]
    c2 = c * c
    return gaussian_slope_pdf(zx, zz, slope_cov) / (c2 * c2)


@wp.func
def slope_variance_along(w: wp.vec3, slope_cov: wp.vec3) -> float:
    """Variance of the slope in the azimuth of ``w`` (slope frame): u^T Sigma u with
    u = (w.x, w.z) / |(w.x, w.z)|; the mean of the two variances where w is the normal."""
    r2 = w[0] * w[0] + w[2] * w[2]
    if r2 <= 0.0:
        return 0.5 * (slope_cov[0] + slope_cov[1])
    return (w[0] * w[0] * slope_cov[0] + w[2] * w[2] * slope_cov[1]
            + 2.0 * w[0] * w[2] * slope_cov[2]) / r2


@wp.func
def beckmann_lambda_aniso(w: wp.vec3, slope_cov: wp.vec3) -> float:
    """Smith Lambda of the anisotropic Beckmann NDF for direction ``w`` (slope frame):
    the isotropic form with alpha^2 = 2 u^T Sigma u, the slope variance in the azimuth
    of w (Heitz 2014, "Understanding the masking-shadowing function", sec. 5.3)."""
    wl = wp.length(w)
    if wl <= 0.0:
        return 0.0
    alpha = wp.sqrt(2.0 * wp.max(slope_variance_along(w, slope_cov), 0.0))
    return beckmann_lambda(w[1] / wl, alpha)


@wp.func
def to_slope_frame(w: wp.vec3, n: wp.vec3, tx: wp.vec3, tz: wp.vec3) -> wp.vec3:
    """World direction ``w`` in the slope frame (tx, n, tz) of a mean normal n."""
    return wp.vec3(wp.dot(w, tx), wp.dot(w, n), wp.dot(w, tz))


@wp.func
def reflection_half_vector(n: wp.vec3, v: wp.vec3, l: wp.vec3):
    """(ok, unit half vector h, n.v, n.l) of a reflection between ``v`` and ``l`` off the
    side of ``n`` both face; ok is False where either is behind n (or l = -v)."""
    cos_v = wp.dot(n, v)
    cos_l = wp.dot(n, l)
    h = v + l
    hl = wp.length(h)
    ok = cos_v > 0.0 and cos_l > 0.0 and hl > 0.0
    if ok:
        h = h / hl
    return ok, h, cos_v, cos_l


@wp.func
def beckmann_specular(n: wp.vec3, v: wp.vec3, l: wp.vec3, slope_cov: wp.vec3,
                      fresnel: float) -> float:
    """Anisotropic Beckmann reflection f = D G2 F / (4 |n.l| |n.v|) about the mean normal
    ``n`` (covariance in `slope_frame`(n)), height-correlated Smith G2, a given Fresnel
    factor (1: the white-furnace lobe). Zero unless v and l are on n's side. Does not
    include the cosine of ``l``. Times (n.l) E_sun it is the glitter radiance
    E F p(zx, zz) G2 / (4 cos(theta_v) cos^4(beta)) of Cox and Munk (1954)."""
    ok, h, cos_v, cos_l = reflection_half_vector(n, v, l)
    if not ok:
        return 0.0
    tx, tz = slope_frame(n)
    hs = to_slope_frame(h, n, tx, tz)
    d = beckmann_d_aniso(hs, slope_cov)
    g = beckmann_g2_in_frame(v, l, n, tx, tz, slope_cov)
    return d * g * fresnel / wp.max(4.0 * cos_v * cos_l, SPECULAR_DENOM_MIN)


@wp.func
def beckmann_g2_in_frame(v: wp.vec3, l: wp.vec3, n: wp.vec3, tx: wp.vec3, tz: wp.vec3,
                         slope_cov: wp.vec3) -> float:
    """Height-correlated Smith G2 = 1 / (1 + Lambda(v) + Lambda(l)) of the anisotropic
    Beckmann lobe about ``n`` (covariance in its `slope_frame` (tx, tz))."""
    return 1.0 / (1.0 + beckmann_lambda_aniso(to_slope_frame(v, n, tx, tz), slope_cov)
                  + beckmann_lambda_aniso(to_slope_frame(l, n, tx, tz), slope_cov))


@wp.func
def facet_slope_offset(h: wp.vec3, n: wp.vec3):
    """World slopes of a microfacet normal ``h`` less those of the facet ``n`` (both
    with positive y): s_h - s_n, s = -(x, z) / y."""
    return n[0] / n[1] - h[0] / h[1], n[2] / n[1] - h[2] / h[1]


@wp.func
def beckmann_d_slope_space(h: wp.vec3, n: wp.vec3, slope_cov: wp.vec3) -> float:
    """NDF of unresolved Gaussian slopes that add to a resolved facet's own slopes in world
    slope space (a surface is a sum of waves, so its slopes add): for a unit mean normal
    ``n`` (world slopes s_n = -(n.x, n.z) / n.y) and a microfacet normal ``h`` (s_h),
    D(h) = n.y p(s_h - s_n) / cos^4(theta_h), with p the Gaussian of ``slope_cov`` in world
    (x, z) slopes and theta_h h's angle from the vertical: LEAN / LEADR mapping's
    composition of meso- and micro-scale slopes (Olano and Baker 2010; Dupuy et al. 2013,
    "Linear efficient antialiased displacement and reflectance mapping"). Normalised over
    the facet, int D (h.n) dw_h = 1 (the n.y factor turns density per horizontal area
    into density per facet area); `beckmann_d_aniso` for n = +Y. Rotating the lobe into
    n's tangent frame instead adds the tilts as angles, which spreads a tilted facet's
    lobe into heavier slope tails the wider the lobe is."""
    hl = wp.length(h)
    if hl <= 0.0 or h[1] <= 0.0 or n[1] <= 0.0:
        return 0.0
    c = h[1] / hl
    zx, zz = facet_slope_offset(h, n)
    c2 = c * c
    return n[1] * gaussian_slope_pdf(zx, zz, slope_cov) / (c2 * c2)


@wp.func
def slope_space_beckmann_specular(n: wp.vec3, v: wp.vec3, l: wp.vec3, slope_cov: wp.vec3,
                                  eta: float) -> float:
    """Reflection f = D F(v.h) G2 / (4 |n.l| |n.v|) off a resolved facet of normal ``n``
    whose unresolved slopes (world covariance ``slope_cov``) add in slope space
    (`beckmann_d_slope_space`), exact dielectric Fresnel, height-correlated Smith G2 of
    the lobe about n (masking is a small part of a glint). Times (n.l) E_sun it is Cox
    and Munk's glitter E F p G2 / (4 cos(theta_v) cos^4(beta)) for n = +Y."""
    ok, h, cos_v, cos_l = reflection_half_vector(n, v, l)
    if not ok or h[1] <= 0.0 or n[1] <= 0.0:
        return 0.0
    zx, zz = facet_slope_offset(h, n)
    q, det = gaussian_slope_exponent(zx, zz, slope_cov)
    if q > SLOPE_EXPONENT_MAX:  # far off the glint (most pixels): nothing to reflect
        return 0.0
    c2 = h[1] * h[1]
    d = n[1] * wp.exp(-0.5 * q) / (2.0 * wp.pi * wp.sqrt(det) * c2 * c2)
    tx, tz = slope_frame(n)
    g = beckmann_g2_in_frame(v, l, n, tx, tz, slope_cov)
    f = fresnel_dielectric(wp.dot(v, h), eta)
    return d * g * f / wp.max(4.0 * cos_v * cos_l, SPECULAR_DENOM_MIN)


@wp.func
def dielectric_beckmann_specular(n: wp.vec3, v: wp.vec3, l: wp.vec3, slope_cov: wp.vec3,
                                 eta: float) -> float:
    """`beckmann_specular` with the exact dielectric Fresnel F(v.h) (``eta`` = n_in/n_out)."""
    h = v + l
    hl = wp.length(h)
    if hl <= 0.0:
        return 0.0
    f = fresnel_dielectric(wp.dot(v, h) / hl, eta)
    return beckmann_specular(n, v, l, slope_cov, f)


# --------------------------------------------------------------------------------------
# Fresnel and Snell
# --------------------------------------------------------------------------------------


@wp.func
def fresnel_dielectric(cos_theta_i: float, eta: float) -> float:
    """Exact unpolarised Fresnel reflectance of a dielectric interface (pbrt FrDielectric).

    ``cos_theta_i`` is the signed cosine of the incident direction with the normal; a
    negative value means the light arrives from the inside (the ``eta`` side), in which
    case the relative IOR is inverted. Returns 1 under total internal reflection.
    Transmittance is 1 - R.
    """
    cos_i = wp.clamp(cos_theta_i, -1.0, 1.0)
    e = eta
    if cos_i < 0.0:
        e = 1.0 / eta
        cos_i = -cos_i
    sin2_i = wp.max(1.0 - cos_i * cos_i, 0.0)
    sin2_t = sin2_i / (e * e)
    if sin2_t >= 1.0:
        return 1.0
    cos_t = wp.sqrt(wp.max(1.0 - sin2_t, 0.0))
    r_parl = (e * cos_i - cos_t) / (e * cos_i + cos_t)
    r_perp = (cos_i - e * cos_t) / (cos_i + e * cos_t)
    return 0.5 * (r_parl * r_parl + r_perp * r_perp)


@wp.func
def fresnel_schlick(cos_theta: float, f0: wp.vec3) -> wp.vec3:
    """Schlick's approximation F0 + (1 - F0)(1 - cos)^5, for tinted F0 (metals, objects).

    Not for water: it is 22 % low at Brewster's angle, use ``fresnel_dielectric``.
    """
    m = wp.clamp(1.0 - cos_theta, 0.0, 1.0)
    m2 = m * m
    w = m2 * m2 * m
    return f0 + (wp.vec3(1.0) - f0) * w


@wp.func
def reflect(wo: wp.vec3, n: wp.vec3) -> wp.vec3:
    """Mirror direction of ``wo`` about ``n`` (pbrt Reflect), pointing away from the surface."""
    return -wo + 2.0 * wp.dot(wo, n) * n


@wp.func
def refract(wi: wp.vec3, n: wp.vec3, eta: float):
    """Snell refraction of ``wi`` (pointing away from the surface) through the interface.

    Returns ``(wt, valid)``: the unit transmitted direction (on the opposite side of the
    interface, pointing away from it) and False under total internal reflection, where
    ``wt`` is the zero vector. ``wi`` on the back side of ``n`` is handled by flipping
    the normal and inverting ``eta`` (pbrt Refract).
    """
    cos_i = wp.dot(n, wi)
    e = eta
    nn = n
    if cos_i < 0.0:
        e = 1.0 / eta
        cos_i = -cos_i
        nn = -n
    sin2_i = wp.max(1.0 - cos_i * cos_i, 0.0)
    sin2_t = sin2_i / (e * e)
    if sin2_t >= 1.0:
        return wp.vec3(0.0), False
    cos_t = wp.sqrt(wp.max(1.0 - sin2_t, 0.0))
    wt = -wi / e + (cos_i / e - cos_t) * nn
    return wp.normalize(wt), True


# --------------------------------------------------------------------------------------
# Microfacet BRDFs
# --------------------------------------------------------------------------------------


@wp.func
def microfacet_specular(n: wp.vec3, v: wp.vec3, l: wp.vec3, alpha: float, fresnel: float) -> float:
    """Microfacet reflection f = D G2 F / (4 |n.l| |n.v|) for a given Fresnel factor.

    Zero unless ``v`` and ``l`` are on the same side of the surface (works from below,
    as for an underwater camera). ``fresnel = 1`` gives the white-furnace lobe.
    Does not include the cosine of ``l``.
    """
    cos_v = wp.dot(n, v)
    cos_l = wp.dot(n, l)
    if cos_v * cos_l <= 0.0:
        return 0.0
    h = v + l
    hl = wp.length(h)
    if hl <= 0.0:
        return 0.0
    cos_h = wp.abs(wp.dot(n, h)) / hl
    d = ggx_d(cos_h, alpha)
    g = smith_g2_height_correlated(cos_v, cos_l, alpha)
    return d * g * fresnel / wp.max(4.0 * wp.abs(cos_v * cos_l), SPECULAR_DENOM_MIN)


@wp.func
def dielectric_specular(n: wp.vec3, v: wp.vec3, l: wp.vec3, alpha: float, eta: float) -> float:
    """Microfacet reflection of a dielectric interface with exact Fresnel on v.h.

    The half vector is oriented to the side of ``n``, so from inside (both ``v`` and
    ``l`` below the surface) the Fresnel term sees the inverted IOR and TIR.
    """
    cos_v = wp.dot(n, v)
    cos_l = wp.dot(n, l)
    if cos_v * cos_l <= 0.0:
        return 0.0
    h = v + l
    hl = wp.length(h)
    if hl <= 0.0:
        return 0.0
    h = h / hl
    if wp.dot(n, h) < 0.0:
        h = -h
    f = fresnel_dielectric(wp.dot(v, h), eta)
    return microfacet_specular(n, v, l, alpha, f)


# --------------------------------------------------------------------------------------
# Rough diffuse: Oren-Nayar (Fujii's form) and its energy-preserving extension (EON)
# --------------------------------------------------------------------------------------

# Fujii's constants: A = 1 / (1 + FUJII_A sigma) makes the single-scattering lobe's
# directional albedo at normal incidence A, and the cosine-weighted mean albedo is
# A (1 + FUJII_MEAN sigma). Y. Fujii, "A tiny improvement of Oren-Nayar reflectance model"
# (2013, https://mimosa-pudica.net/improved-oren-nayar.html); the same constants in the
# OpenPBR Surface specification (2024, EON diffuse) and Portsmouth, Kutz, Hill, "EON: A
# practical energy-preserving rough diffuse BRDF", JCGT 14(1), 2025, eq. 5-8.
FUJII_A = wp.constant(0.5 - 2.0 / (3.0 * np.pi))
FUJII_MEAN = wp.constant(2.0 / 3.0 - 28.0 / (15.0 * np.pi))


@wp.func
def _fujii_g(cos_theta: float) -> float:
    """Fujii's G(theta) = sin(theta - sin cos) + 2/3 (tan (1 - sin^3) - sin), written as
    sin c (1 + sin + sin^2) / (1 + sin) for tan (1 - sin^3), finite at grazing (c = 0)."""
    c = wp.clamp(cos_theta, 0.0, 1.0)
    s = wp.sqrt(wp.max(1.0 - c * c, 0.0))
    tan_term = s * c * (1.0 + s + s * s) / (1.0 + s)
    return s * (acos_poly(c) - s * c) + (2.0 / 3.0) * (tan_term - s)


@wp.func
def fujii_oren_nayar(n: wp.vec3, v: wp.vec3, l: wp.vec3, sigma: float) -> float:
    """Fujii's Oren-Nayar lobe per unit albedo: f / rho = A (1 + sigma s / t) / pi.

    s = l.v - (n.l)(n.v), t = max(n.l, n.v) where s > 0 and 1 otherwise (Fujii 2013),
    A = 1 / (1 + FUJII_A sigma). ``sigma`` in [0, 1] is the diffuse roughness (OpenPBR's
    ``base_diffuse_roughness``; not the slope angle of the 1994 paper). Single scattering
    only: it loses energy as sigma grows (A = 0.7765 at sigma = 1). Reciprocal in (v, l);
    sigma = 0 is Lambert's 1 / pi exactly. Zero when v or l is below the surface. No
    cosine of l.
    """
    cos_v = wp.dot(n, v)
    cos_l = wp.dot(n, l)
    if cos_v <= 0.0 or cos_l <= 0.0:
        return 0.0
    s = wp.dot(l, v) - cos_l * cos_v
    st = s
    if s > 0.0:
        st = s / wp.max(cos_l, cos_v)
    a = 1.0 / (1.0 + FUJII_A * sigma)
    return a * (1.0 + sigma * st) / wp.pi


@wp.func
def fujii_oren_nayar_albedo(cos_theta: float, sigma: float) -> float:
    """Directional albedo E(mu) = int f_FON / rho (n.l) dl = A + sigma A G(theta) / pi.

    Fujii's closed form (exact for ``fujii_oren_nayar``): A at normal incidence, 1 at
    grazing, for any sigma.
    """
    a = 1.0 / (1.0 + FUJII_A * sigma)
    return a + sigma * a * _fujii_g(cos_theta) / wp.pi


@wp.func
def fujii_oren_nayar_mean_albedo(sigma: float) -> float:
    """Cosine-weighted mean of ``fujii_oren_nayar_albedo``: 2 int E(mu) mu dmu =
    A (1 + FUJII_MEAN sigma) (Fujii 2013)."""
    return (1.0 + FUJII_MEAN * sigma) / (1.0 + FUJII_A * sigma)


@wp.func
def _eon_multiple_scatter(albedo: wp.vec3, sigma: float) -> wp.vec3:
    """EON's multiple-scattering albedo rho_ms = rho^2 E_avg / (1 - rho (1 - E_avg))."""
    e_avg = fujii_oren_nayar_mean_albedo(sigma)
    return wp.vec3(
        albedo[0] * albedo[0] * e_avg / (1.0 - albedo[0] * (1.0 - e_avg)),
        albedo[1] * albedo[1] * e_avg / (1.0 - albedo[1] * (1.0 - e_avg)),
        albedo[2] * albedo[2] * e_avg / (1.0 - albedo[2] * (1.0 - e_avg)),
    )


@wp.func
def eon_diffuse(n: wp.vec3, v: wp.vec3, l: wp.vec3, albedo: wp.vec3, sigma: float) -> wp.vec3:
    """Energy-preserving Oren-Nayar (EON, Portsmouth, Kutz, Hill 2025; OpenPBR's diffuse):
    f = rho f_FON + rho_ms (1 - E(mu_l)) (1 - E(mu_v)) / (pi (1 - E_avg)).

    The second lobe returns the energy the single-scattering lobe loses, so a white
    surface (rho = 1) reflects exactly all it receives from any direction (white
    furnace). Reciprocal in (v, l). The factors 1 - E = sigma A (FUJII_A - G / pi) and
    1 - E_avg = sigma A (FUJII_A - FUJII_MEAN) are written without cancellation, so the
    sigma in them divides out and sigma = 0 is Lambert's rho / pi exactly. No cosine of l.
    """
    f = fujii_oren_nayar(n, v, l, sigma)
    if f <= 0.0:
        return wp.vec3(0.0)
    single = albedo * f
    if sigma <= 0.0:
        return single
    a = 1.0 / (1.0 + FUJII_A * sigma)
    lose_v = FUJII_A - _fujii_g(wp.dot(n, v)) / wp.pi
    lose_l = FUJII_A - _fujii_g(wp.dot(n, l)) / wp.pi
    w = sigma * a * lose_v * lose_l / ((FUJII_A - FUJII_MEAN) * wp.pi)
    return single + _eon_multiple_scatter(albedo, sigma) * w


@wp.func
def eon_diffuse_albedo(cos_theta: float, albedo: wp.vec3, sigma: float) -> wp.vec3:
    """Directional albedo of ``eon_diffuse``: rho E(mu) + rho_ms (1 - E(mu)) (RGB).

    By reciprocity also the radiance it reflects toward a viewer at mu under uniform
    unit radiance (the ambient of objects and foam). sigma = 0 gives rho.
    """
    if sigma <= 0.0:
        return albedo
    e = fujii_oren_nayar_albedo(cos_theta, sigma)
    return albedo * e + _eon_multiple_scatter(albedo, sigma) * (1.0 - e)


@wp.func
def object_brdf(
    n: wp.vec3,
    v: wp.vec3,
    l: wp.vec3,
    albedo: wp.vec3,
    roughness: float,
    metallic: float,
    diffuse_roughness: float = 0.0,
    dielectric_f0: float = DEFAULT_DIELECTRIC_F0,
    alpha_min: float = DEFAULT_ALPHA_MIN,
) -> wp.vec3:
    """Opaque object material: Cook-Torrance GGX specular + EON diffuse, times n.l.

    Arguments: ``n`` the unit shading normal; ``v`` the unit direction toward the viewer
    and ``l`` toward the light (both pointing away from the surface); ``albedo`` the base
    colour (RGB, [0, 1]); ``roughness`` the perceptual GGX roughness of the specular lobe
    [0, 1]; ``metallic`` [0, 1]; ``diffuse_roughness`` the Oren-Nayar sigma [0, 1] of the
    diffuse lobe (`eon_diffuse`; 0 = Lambert); ``dielectric_f0`` the F0 of non-metals;
    ``alpha_min`` the floor on GGX alpha.

    Returns f(v, l) (n.l) as RGB, zero when ``v`` or ``l`` is below the surface.
    F0 = lerp(dielectric_f0, albedo, metallic), Schlick Fresnel. The specular lobe uses
    F(v.h); the diffuse weight is kd = (1 - F(n.v))(1 - metallic). With F(v.h) in kd
    (the common UE4 form) a white non-metal reflects up to 1.7x the incident energy at
    grazing view (roughness <= 0.3, n.v = 0.05), because the specular lobe takes F(n.v)
    but the diffuse keeps ~(1 - F0); with F(n.v) the directional albedo stays <= 1 (to
    0.1 %) for all roughness and angles. The price is that the diffuse weight is not
    reciprocal in (v, l); the microfacet and the diffuse lobes are. The EON lobe has
    directional albedo rho for a white surface at every sigma, so that bound holds for any
    ``diffuse_roughness``.
    alpha = max(roughness^2, alpha_min); the NDF needs no epsilon (see ``ggx_d``), so
    roughness 0.01 keeps its 1 / (pi alpha^2) peak.
    """
    cos_v = wp.dot(n, v)
    cos_l = wp.dot(n, l)
    if cos_v <= 0.0 or cos_l <= 0.0:
        return wp.vec3(0.0)
    alpha = wp.max(roughness * roughness, alpha_min)
    h = wp.normalize(v + l)
    f0 = wp.lerp(wp.vec3(dielectric_f0), albedo, metallic)
    fr = fresnel_schlick(wp.max(wp.dot(v, h), 0.0), f0)
    d = ggx_d(wp.dot(n, h), alpha)
    g = smith_g2_height_correlated(cos_v, cos_l, alpha)
    spec = fr * (d * g / wp.max(4.0 * cos_v * cos_l, SPECULAR_DENOM_MIN))
    kd = (wp.vec3(1.0) - fresnel_schlick(cos_v, f0)) * (1.0 - metallic)
    diffuse = wp.cw_mul(kd, eon_diffuse(n, v, l, albedo, diffuse_roughness))
    return (spec + diffuse) * cos_l


# --------------------------------------------------------------------------------------
# Kernels behind the numpy wrappers
# --------------------------------------------------------------------------------------


@wp.kernel
def _ggx_d_kernel(
    cos_h: wp.array(dtype=float), alpha: wp.array(dtype=float), out: wp.array(dtype=float)
):
    i = wp.tid()
    out[i] = ggx_d(cos_h[i], alpha[i])


@wp.kernel
def _smith_kernel(
    cos_v: wp.array(dtype=float),
    cos_l: wp.array(dtype=float),
    alpha: wp.array(dtype=float),
    lam: wp.array(dtype=float),
    g2: wp.array(dtype=float),
):
    i = wp.tid()
    lam[i] = smith_lambda(cos_v[i], alpha[i])
    g2[i] = smith_g2_height_correlated(cos_v[i], cos_l[i], alpha[i])


@wp.kernel
def _fresnel_dielectric_kernel(
    cos_i: wp.array(dtype=float), eta: wp.array(dtype=float), out: wp.array(dtype=float)
):
    i = wp.tid()
    out[i] = fresnel_dielectric(cos_i[i], eta[i])


@wp.kernel
def _fresnel_schlick_kernel(
    cos_i: wp.array(dtype=float), f0: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)
):
    i = wp.tid()
    out[i] = fresnel_schlick(cos_i[i], f0[i])


@wp.kernel
def _refract_kernel(
    wi: wp.array(dtype=wp.vec3),
    n: wp.array(dtype=wp.vec3),
    eta: wp.array(dtype=float),
    wt: wp.array(dtype=wp.vec3),
    valid: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    t, ok = refract(wi[i], n[i], eta[i])
    wt[i] = t
    valid[i] = wp.where(ok, 1, 0)


@wp.kernel
def _microfacet_specular_kernel(
    n: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    l: wp.array(dtype=wp.vec3),
    alpha: wp.array(dtype=float),
    fresnel: wp.array(dtype=float),
    out: wp.array(dtype=float),
):
    i = wp.tid()
    out[i] = microfacet_specular(n[i], v[i], l[i], alpha[i], fresnel[i])


@wp.kernel
def _dielectric_specular_kernel(
    n: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    l: wp.array(dtype=wp.vec3),
    alpha: wp.array(dtype=float),
    eta: wp.array(dtype=float),
    out: wp.array(dtype=float),
):
    i = wp.tid()
    out[i] = dielectric_specular(n[i], v[i], l[i], alpha[i], eta[i])


@wp.kernel
def _object_brdf_kernel(
    n: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    l: wp.array(dtype=wp.vec3),
    albedo: wp.array(dtype=wp.vec3),
    roughness: wp.array(dtype=float),
    metallic: wp.array(dtype=float),
    diffuse_roughness: wp.array(dtype=float),
    dielectric_f0: float,
    alpha_min: float,
    out: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    out[i] = object_brdf(
        n[i], v[i], l[i], albedo[i], roughness[i], metallic[i], diffuse_roughness[i],
        dielectric_f0, alpha_min
    )


@wp.kernel
def _oren_nayar_kernel(
    n: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    l: wp.array(dtype=wp.vec3),
    albedo: wp.array(dtype=wp.vec3),
    sigma: wp.array(dtype=float),
    fon: wp.array(dtype=float),
    eon: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    fon[i] = fujii_oren_nayar(n[i], v[i], l[i], sigma[i])
    eon[i] = eon_diffuse(n[i], v[i], l[i], albedo[i], sigma[i])


@wp.kernel
def _oren_nayar_albedo_kernel(
    cos_theta: wp.array(dtype=float),
    albedo: wp.array(dtype=wp.vec3),
    sigma: wp.array(dtype=float),
    fon: wp.array(dtype=float),
    mean: wp.array(dtype=float),
    eon: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    fon[i] = fujii_oren_nayar_albedo(cos_theta[i], sigma[i])
    mean[i] = fujii_oren_nayar_mean_albedo(sigma[i])
    eon[i] = eon_diffuse_albedo(cos_theta[i], albedo[i], sigma[i])


@wp.kernel
def _slope_variance_kernel(
    alpha: wp.array(dtype=float), sigma2: wp.array(dtype=float), out: wp.array(dtype=float)
):
    i = wp.tid()
    out[i] = roughness_with_slope_variance(alpha[i], sigma2[i])


@wp.kernel
def _beckmann_kernel(
    cos_v: wp.array(dtype=float),
    cos_l: wp.array(dtype=float),
    alpha: wp.array(dtype=float),
    d: wp.array(dtype=float),
    lam: wp.array(dtype=float),
    g2: wp.array(dtype=float),
):
    i = wp.tid()
    d[i] = beckmann_d(cos_v[i], alpha[i])
    lam[i] = beckmann_lambda(cos_v[i], alpha[i])
    g2[i] = beckmann_g2_height_correlated(cos_v[i], cos_l[i], alpha[i])


@wp.kernel
def _height_masking_kernel(lam: wp.array(dtype=float), h: wp.array(dtype=float),
                           sigma_h: wp.array(dtype=float), out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = smith_height_masking(lam[i], h[i], sigma_h[i])


@wp.kernel
def _beckmann_aniso_kernel(
    w: wp.array(dtype=wp.vec3),
    slope_cov: wp.array(dtype=wp.vec3),
    d: wp.array(dtype=float),
    lam: wp.array(dtype=float),
):
    i = wp.tid()
    d[i] = beckmann_d_aniso(w[i], slope_cov[i])
    lam[i] = beckmann_lambda_aniso(w[i], slope_cov[i])


@wp.kernel
def _beckmann_d_slope_space_kernel(h: wp.array(dtype=wp.vec3), n: wp.array(dtype=wp.vec3),
                                   slope_cov: wp.array(dtype=wp.vec3), d: wp.array(dtype=float)):
    i = wp.tid()
    d[i] = beckmann_d_slope_space(h[i], n[i], slope_cov[i])


@wp.kernel
def _beckmann_specular_kernel(
    n: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    l: wp.array(dtype=wp.vec3),
    slope_cov: wp.array(dtype=wp.vec3),
    fresnel: wp.array(dtype=float),
    eta: wp.array(dtype=float),
    out: wp.array(dtype=float),
):
    i = wp.tid()
    if eta[i] > 0.0:
        out[i] = dielectric_beckmann_specular(n[i], v[i], l[i], slope_cov[i], eta[i])
    else:
        out[i] = beckmann_specular(n[i], v[i], l[i], slope_cov[i], fresnel[i])


# --------------------------------------------------------------------------------------
# numpy wrappers (tests, host-side checks)
# --------------------------------------------------------------------------------------


def ggx_d_np(cos_theta_h, alpha, device="cpu") -> np.ndarray:
    """``ggx_d`` evaluated elementwise on broadcast numpy inputs (float32)."""
    shape, (c, a), _ = _broadcast((cos_theta_h, alpha))
    return _launch(_ggx_d_kernel, shape, [c, a], [(float, 1)], device)[0]


def smith_np(cos_v, cos_l, alpha, device="cpu") -> tuple[np.ndarray, np.ndarray]:
    """(``smith_lambda(cos_v)``, ``smith_g2_height_correlated(cos_v, cos_l)``) elementwise."""
    shape, (cv, cl, a), _ = _broadcast((cos_v, cos_l, alpha))
    lam, g2 = _launch(_smith_kernel, shape, [cv, cl, a], [(float, 1), (float, 1)], device)
    return lam, g2


def fresnel_dielectric_np(cos_theta_i, eta, device="cpu") -> np.ndarray:
    """``fresnel_dielectric`` elementwise on broadcast numpy inputs."""
    shape, (c, e), _ = _broadcast((cos_theta_i, eta))
    return _launch(_fresnel_dielectric_kernel, shape, [c, e], [(float, 1)], device)[0]


def fresnel_schlick_np(cos_theta, f0, device="cpu") -> np.ndarray:
    """``fresnel_schlick`` elementwise; ``f0`` is (..., 3)."""
    shape, (c,), (f,) = _broadcast((cos_theta,), (f0,))
    return _launch(_fresnel_schlick_kernel, shape, [c, f], [(wp.vec3, 3)], device)[0]


def refract_np(wi, n, eta, device="cpu") -> tuple[np.ndarray, np.ndarray]:
    """``refract`` elementwise: returns (wt (..., 3), valid (...) bool)."""
    shape, (e,), (w, nn) = _broadcast((eta,), (wi, n))
    wt, valid = _launch(_refract_kernel, shape, [w, nn, e], [(wp.vec3, 3), (wp.int32, 1)], device)
    return wt, valid.astype(bool)


def microfacet_specular_np(n, v, l, alpha, fresnel=1.0, device="cpu") -> np.ndarray:
    """``microfacet_specular`` elementwise (no cosine factor)."""
    shape, (a, f), (nn, vv, ll) = _broadcast((alpha, fresnel), (n, v, l))
    return _launch(_microfacet_specular_kernel, shape, [nn, vv, ll, a, f], [(float, 1)], device)[0]


def dielectric_specular_np(n, v, l, alpha, eta, device="cpu") -> np.ndarray:
    """``dielectric_specular`` elementwise (no cosine factor)."""
    shape, (a, e), (nn, vv, ll) = _broadcast((alpha, eta), (n, v, l))
    return _launch(_dielectric_specular_kernel, shape, [nn, vv, ll, a, e], [(float, 1)], device)[0]


def object_brdf_np(
    n,
    v,
    l,
    albedo,
    roughness,
    metallic,
    diffuse_roughness=0.0,
    dielectric_f0: float = DEFAULT_DIELECTRIC_F0,
    alpha_min: float = DEFAULT_ALPHA_MIN,
    device="cpu",
) -> np.ndarray:
    """``object_brdf`` elementwise: RGB f (n.l), shape (..., 3)."""
    shape, (r, m, dr), (nn, vv, ll, al) = _broadcast(
        (roughness, metallic, diffuse_roughness), (n, v, l, albedo)
    )
    return _launch(
        _object_brdf_kernel,
        shape,
        [nn, vv, ll, al, r, m, dr, float(dielectric_f0), float(alpha_min)],
        [(wp.vec3, 3)],
        device,
    )[0]


def oren_nayar_np(n, v, l, sigma, albedo=(1.0, 1.0, 1.0), device="cpu"):
    """(``fujii_oren_nayar`` (...), ``eon_diffuse`` (..., 3)) elementwise (no cosine)."""
    shape, (s,), (nn, vv, ll, al) = _broadcast((sigma,), (n, v, l, albedo))
    fon, eon = _launch(_oren_nayar_kernel, shape, [nn, vv, ll, al, s],
                       [(float, 1), (wp.vec3, 3)], device)
    return fon, eon


def oren_nayar_albedo_np(cos_theta, sigma, albedo=(1.0, 1.0, 1.0), device="cpu"):
    """(``fujii_oren_nayar_albedo``, ``fujii_oren_nayar_mean_albedo``,
    ``eon_diffuse_albedo`` (..., 3)) elementwise."""
    shape, (c, s), (al,) = _broadcast((cos_theta, sigma), (albedo,))
    return tuple(_launch(_oren_nayar_albedo_kernel, shape, [c, al, s],
                         [(float, 1), (float, 1), (wp.vec3, 3)], device))


def roughness_with_slope_variance_np(alpha, sigma2, device="cpu") -> np.ndarray:
    """``roughness_with_slope_variance`` elementwise."""
    shape, (a, s), _ = _broadcast((alpha, sigma2))
    return _launch(_slope_variance_kernel, shape, [a, s], [(float, 1)], device)[0]


def beckmann_np(cos_theta, cos_l, alpha, device="cpu") -> tuple[np.ndarray, ...]:
    """(``beckmann_d(cos_theta)``, ``beckmann_lambda(cos_theta)``,
    ``beckmann_g2_height_correlated(cos_theta, cos_l)``) elementwise."""
    shape, (c, cl, a), _ = _broadcast((cos_theta, cos_l, alpha))
    return tuple(_launch(_beckmann_kernel, shape, [c, cl, a], [(float, 1)] * 3, device))


def smith_height_masking_np(lam, h, sigma_h, device="cpu") -> np.ndarray:
    """``smith_height_masking`` elementwise."""
    shape, (a, b, c), _ = _broadcast((lam, h, sigma_h))
    return _launch(_height_masking_kernel, shape, [a, b, c], [(float, 1)], device)[0]


def beckmann_aniso_np(w, slope_cov, device="cpu") -> tuple[np.ndarray, np.ndarray]:
    """(``beckmann_d_aniso(w)``, ``beckmann_lambda_aniso(w)``) elementwise for directions
    ``w`` (..., 3) in the slope frame and covariances (var_xx, var_zz, cov_xz) (..., 3)."""
    shape, _, (ww, cov) = _broadcast((), (w, slope_cov))
    d, lam = _launch(_beckmann_aniso_kernel, shape, [ww, cov], [(float, 1)] * 2, device)
    return d, lam


def beckmann_d_slope_space_np(h, n, slope_cov, device="cpu") -> np.ndarray:
    """``beckmann_d_slope_space(h, n, slope_cov)`` elementwise: world microfacet normals
    ``h`` and unit mean normals ``n`` (..., 3), world slope covariances (..., 3)."""
    shape, _, (hh, nn, cov) = _broadcast((), (h, n, slope_cov))
    return _launch(_beckmann_d_slope_space_kernel, shape, [hh, nn, cov], [(float, 1)],
                   device)[0]


def beckmann_specular_np(n, v, l, slope_cov, fresnel=1.0, eta=None,
                         device="cpu") -> np.ndarray:
    """``beckmann_specular`` (given ``fresnel``) or, with ``eta``,
    ``dielectric_beckmann_specular`` elementwise (no cosine factor)."""
    e = 0.0 if eta is None else eta
    shape, (f, ee), (nn, vv, ll, cov) = _broadcast((fresnel, e), (n, v, l, slope_cov))
    return _launch(_beckmann_specular_kernel, shape, [nn, vv, ll, cov, f, ee], [(float, 1)],
                   device)[0]
