"""The sky and the sun through the rough sea surface: pre-integrated Beckmann lobes.

The sea's slopes finer than the shading normal are Gaussian (Cox and Munk 1954), so the
interface is a Beckmann microfacet lobe with the spectrum's own slope covariance
(`brdf.beckmann_specular`; Bruneton, Neyret, Holzschuch 2010). What it reflects of the
sky is the lobe integral

    L_r(v) = int L_sky(l) D(h) G2(v, l) F(v.h) / (4 n.v) dl,

not one sky sample in the mirror direction. Per sky and spectrum (once per `Renderer`)
two tables are built by Warp kernels, for a mean normal that is up and an isotropic lobe
of Beckmann roughness alpha (per-axis slope variance alpha^2 / 2):

- ``albedo[level, j]``: the directional albedo A(mu, alpha) = int f cos(l) dl with the
  exact dielectric Fresnel and height-correlated Smith masking (Beckmann's erf Lambda),
  what the lobe reflects; 1 - A is what the shading sends into the water (the light
  that masking takes from the reflection hits the next wave and is counted as entering
  it). mu = n.v on a grid uniform in sqrt(mu) (`ALBEDO_MU` entries), alpha on
  `LOBE_LEVELS` levels uniform in sqrt(alpha) up to `ALPHA_MAX`.
- ``sky[level, j, i]``: the lobe-mean sky radiance L_r / A for the reflection direction
  r of texel (elevation j, azimuth i) (`lobe_direction`: uniform in sqrt(r.y), which
  resolves the horizon, where the lobe's masking and the sky change fastest; the view
  v = r mirrored about the up normal),
  the sky weighted by D G2 F over the lobe, including its view-dependent shape: toward
  grazing the lobe leans up and the part reflected below the horizon is masked. Levels
  narrower than `RATIO_ALPHA` store its ratio to the sky's radiance toward r, which the
  shading multiplies back from the sky's own (finer) table: the sky's steep aureole
  interpolated on this coarser grid was 2.5-6 % high, the ratio is smooth; wider lobes
  store the mean itself, smooth where the sky's horizon is not.

Shading (`reflected_sky`): alpha along the view, alpha_v = sqrt(2 u^T Sigma u) with u the
view's azimuth in the slope frame (what masks and widens the lobe in the plane of
incidence; `brdf.slope_variance_along`); then L_r = A(n.v, alpha_v) x sky(r, alpha_v),
r the mirror direction of v about the filtered normal n. This is the split of Karis 2013
with both factors exact for the up normal; a tilted n keeps the exact A of its n.v and
reads the lobe mean around its own mirror direction. A mirror direction below the
horizon sees the sea: its radiance there is taken as the sky it reflects at the mirrored
elevation, F(|r.y|) sky(mirrored r, alpha_v) with the flat mean sea's Fresnel (exact for a
flat sea, and 1 at the horizon, so no seam there; the rough lobe's own albedo
A(|r.y|, alpha_v) instead drew dark streaks where filtered normals dip r just below the
horizon), the far sea's body (dark) left out.

The sun (`glitter`): the anisotropic Beckmann lobe with the sun disk's per-axis slope
variance r_sun^2 / 16 added, times n.l and the sun's irradiance: the glitter radiance
E F p(zx, zz) G2 / (4 cos(theta_v) cos^4(beta)) of Cox and Munk.

The next waves' glitter seen in reflection (`SeaGlitter`): of the facets the eye sees,
D G1(v), a share G1(v) - G2(v, l) of the reflected rays is masked, so in the sea they meet
the next wave. The sky those rays see there is carried by the far sea's blocking table
(`blocking`) and otherwise counted as entering the water (1 - A above); the sun's glitter
of that wave was missing: with the sun ahead it is the brightest thing a low ray meets
(measured by the reference integrator, rays after two or more surface events carry 6-7 %
of the into-sun glint's sun, most of it from rays leaving the first facet at 0-6 deg).
The lobe-mean table therefore also integrates, over the masked share and over the rays
reflected below the horizon, E_sun times the whole sea's glitter (`glitter` of the up
normal with the spectrum's slope covariance) seen from the ray's direction with its
elevation made positive (`sea_glitter_toward`): the wave it meets faces it about as a
sea seen from that elevation does. The table is then per sky, sun and spectrum.

Quadrature of the build: the slope plane of the isotropic Gaussian, stratified midpoints
in (1 - exp(-r^2 / 2 sigma^2), azimuth) (`BUILD_SAMPLES` per axis; `ALBEDO_SAMPLES` for
the albedo); the masked rays' own nodes along and across the plane of incidence
(`sea_nodes`), which reach the lobe's tail, where a steep view's masked rays are.
tests/test_lobe.py holds the tables to brute-force Monte Carlo and to scipy quadrature
of the same BRDF.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from oceanwarp.render import brdf
from oceanwarp.render.environment import sky_lookup
from oceanwarp.util.trig import atan2_poly

wp.set_module_options({"enable_backward": False})

LOBE_ELEVATIONS = 32
"""Elevations of the lobe-mean sky table, uniform in sqrt(r.y) (dense at the horizon)."""
LOBE_AZIMUTHS = 64
"""Azimuths of it, uniform over 360 degrees."""
LOBE_LEVELS = 16
"""Roughness levels of both tables (level 0 is the mirror)."""
ALBEDO_MU = 64
"""Entries in n.v of the albedo table."""
ALPHA_MAX = 1.0
"""Beckmann roughness of the last level [1] (per-axis slope variance 0.5; Cox and Munk's
sea at 25 m/s has about 0.065); rougher lobes read the last level."""
BUILD_SAMPLES = 14
"""Stratified slope samples per axis of each sky-table texel (196 per texel)."""
ALBEDO_SAMPLES = 48
"""... and of each albedo entry (2304)."""
RATIO_ALPHA = wp.constant(0.3)
"""Levels of Beckmann roughness below this hold the lobe mean over the sky's own radiance
(narrow lobes follow the sky's steep aureole), rougher ones the lobe mean itself (smooth
where the sky is not: its horizon) [1]."""
SEA_NODES_IN = 64
"""Slope nodes along the plane of incidence of the masked rays' quadrature (`sea_nodes`)."""
SEA_NODES_ACROSS = 8
"""... and across it."""
SEA_TAIL = 2.0
"""Width of the Gaussian whose quantile midpoints are the nodes along the plane, in the
lobe's sigma: with `SEA_NODES_IN` they reach 4.8 sigma, where steep views' masked rays
are, and are 0.08 sigma apart at the centre, where grazing views' are (32 nodes, 0.16
apart, read a grazing view's term 13-18 % high; tests/test_lobe.py)."""
MASKED_A_MAX = wp.constant(3.0)
"""Smith's a = cot(theta) / alpha of a reflected ray beyond which `_masked_weight` counts it
unmasked (Lambda(a = 3) = 4e-6) without evaluating Lambda."""
SEA_VARIANCE_MIN = 1.0e-4
"""Whole-sea slope variance [1] below which `sea_glitter` is off: such a sea's glitter is
nearly the sun's mirror image, which the build's slope samples cannot resolve, and it
has no waves to mask the reflected rays."""
RADIANCE_MIN = wp.constant(1.0e-12)
"""Sky radiance below which the lobe-mean table holds 1 (a black sky stays black)."""
MU_MIN = wp.constant(1.0e-3)
"""Smallest n.v the tables are built for (the grazing end of the albedo table) [1]."""


@wp.struct
class LobeTables:
    """The pre-integrated tables the shading reads (built by `build_lobe_tables`)."""

    sky: wp.array3d(dtype=wp.vec3)
    """[level, elevation j, azimuth i] lobe-mean sky radiance for the reflection direction
    `lobe_direction` (over the sky's own radiance there for levels below `RATIO_ALPHA`)."""
    radiance: wp.array2d(dtype=wp.vec3)
    """The sky's own hemi-octahedral radiance table (the environment's)."""
    albedo: wp.array2d(dtype=float)
    """[level, j] directional albedo at mu_j = (j / (ALBEDO_MU - 1))^2."""
    alpha_max: float
    """Beckmann roughness of the last level [1]."""


@wp.struct
class SeaGlitter:
    """The sun's glitter of the whole sea, which rays masked by the lobe meet (module
    docstring; `sea_glitter`)."""

    on: int
    sun_dir: wp.vec3
    """Unit vector toward the sun."""
    sun_irradiance: wp.vec3
    """The sun's normal irradiance at sea level [E0]."""
    slope_cov: wp.vec3
    """Slope covariance (var_xx, var_zz, cov_xz) of the whole sea, the water's own
    roughness included [1]."""
    sun_sigma2: float
    """Per-axis slope variance the sun disk adds (`sun_slope_variance`) [1]."""


# ----------------------------------------------------------------------------- device


@wp.func
def level_alpha(level: int, levels: int, alpha_max: float) -> float:
    """Beckmann roughness of a table level: alpha_max (level / (levels - 1))^2."""
    x = float(level) / float(levels - 1)
    return alpha_max * x * x


@wp.func
def albedo_mu(j: int, count: int) -> float:
    """n.v of albedo entry j: (j / (count - 1))^2, at least MU_MIN."""
    x = float(j) / float(count - 1)
    return wp.max(x * x, MU_MIN)


@wp.func
def _level_coord(alpha_max: float, alpha: float, levels: int):
    """(lower level, weight of the upper) of ``alpha`` between a table's levels."""
    x = wp.sqrt(wp.clamp(alpha / alpha_max, 0.0, 1.0)) * float(levels - 1)
    i0 = wp.min(int(x), levels - 2)
    return i0, x - float(i0)


@wp.func(inline=True)
def albedo_lookup(albedo: wp.array2d(dtype=float), alpha_max: float, mu: float,
                  alpha: float) -> float:
    """Bilinear read of a directional-albedo table [level, j] (`rough_albedo_table`) at
    cosine ``mu`` and Beckmann roughness ``alpha``."""
    levels = albedo.shape[0]
    m = albedo.shape[1]
    i0, fa = _level_coord(alpha_max, alpha, levels)
    x = wp.sqrt(wp.clamp(mu, 0.0, 1.0)) * float(m - 1)
    j0 = wp.min(int(x), m - 2)
    fm = x - float(j0)
    a0 = wp.lerp(albedo[i0, j0], albedo[i0, j0 + 1], fm)
    a1 = wp.lerp(albedo[i0 + 1, j0], albedo[i0 + 1, j0 + 1], fm)
    return wp.lerp(a0, a1, fa)


@wp.func(inline=True)
def rough_albedo(lt: LobeTables, mu: float, alpha: float) -> float:
    """Directional albedo A(mu, alpha) of the rough water surface (bilinear)."""
    return albedo_lookup(lt.albedo, lt.alpha_max, mu, alpha)


@wp.func
def lobe_direction(j: int, i: int, ne: int, na: int):
    """Reflection direction of the lobe table's texel (elevation j, azimuth i): r.y =
    (j / (ne - 1))^2 (at least MU_MIN), azimuth 2 pi i / na from +X toward +Z."""
    x = float(j) / float(ne - 1)
    mu = wp.max(x * x, MU_MIN)
    phi = 2.0 * wp.pi * float(i) / float(na)
    c = wp.sqrt(1.0 - mu * mu)
    return wp.vec3(c * wp.cos(phi), mu, c * wp.sin(phi))


@wp.func(inline=True)
def _bilinear_level(sky: wp.array3d(dtype=wp.vec3), level: int, x: float, y: float):
    """Bilinear in (elevation x, periodic azimuth y) of one level."""
    ne = sky.shape[1]
    na = sky.shape[2]
    j0 = wp.min(int(x), ne - 2)
    fx = x - float(j0)
    i0 = int(y)  # y in [0, na] (`rough_sky`): wrap without an integer division
    fy = y - float(i0)
    if i0 >= na:
        i0 = i0 - na
    i1 = i0 + 1
    if i1 >= na:
        i1 = 0
    a = wp.lerp(sky[level, j0, i0], sky[level, j0, i1], fy)
    b = wp.lerp(sky[level, j0 + 1, i0], sky[level, j0 + 1, i1], fy)
    return wp.lerp(a, b, fx)


@wp.func(inline=True)
def rough_sky(lt: LobeTables, r: wp.vec3, alpha: float):
    """Lobe-mean sky radiance around the reflection direction ``r`` (y >= 0) for a lobe
    of Beckmann roughness ``alpha`` (trilinear in the table)."""
    levels = lt.sky.shape[0]
    i0, fa = _level_coord(lt.alpha_max, alpha, levels)
    ne = lt.sky.shape[1]
    na = lt.sky.shape[2]
    x = wp.sqrt(wp.clamp(r[1] / wp.max(wp.length(r), 1.0e-20), 0.0, 1.0)) * float(ne - 1)
    phi = atan2_poly(r[2], r[0])
    if phi < 0.0:
        phi = phi + 2.0 * wp.pi
    y = wp.clamp(phi * (float(na) / (2.0 * wp.pi)), 0.0, float(na))
    c0 = _bilinear_level(lt.sky, i0, x, y)
    c1 = _bilinear_level(lt.sky, i0 + 1, x, y)
    ratio0 = level_alpha(i0, levels, lt.alpha_max) < RATIO_ALPHA
    ratio1 = level_alpha(i0 + 1, levels, lt.alpha_max) < RATIO_ALPHA
    if ratio0 or ratio1:  # the smooth levels hold ratios to the sky's own radiance
        own = sky_lookup(lt.radiance, r)
        if ratio0:
            c0 = wp.cw_mul(c0, own)
        if ratio1:
            c1 = wp.cw_mul(c1, own)
    return wp.lerp(c0, c1, fa)


@wp.func
def view_alpha(n: wp.vec3, v: wp.vec3, slope_cov: wp.vec3) -> float:
    """Beckmann roughness of the lobe in the plane of incidence: sqrt(2 u^T Sigma u),
    u the azimuth of ``v`` in the slope frame of ``n``."""
    tx, tz = brdf.slope_frame(n)
    vs = brdf.to_slope_frame(v, n, tx, tz)
    return wp.sqrt(2.0 * wp.max(brdf.slope_variance_along(vs, slope_cov), 0.0))


@wp.func(inline=True)
def reflected_sky(lt: LobeTables, n: wp.vec3, v: wp.vec3, slope_cov: wp.vec3, eta: float):
    """(reflected sky radiance, directional albedo) of the rough surface of mean normal
    ``n`` seen from ``v`` with slope covariance ``slope_cov``, water of relative IOR
    ``eta`` (module docstring)."""
    alpha = view_alpha(n, v, slope_cov)
    nv = wp.dot(n, v)
    albedo = rough_albedo(lt, nv, alpha)
    r = brdf.reflect(v, n)
    env = wp.vec3(0.0)
    if r[1] >= 0.0:
        env = rough_sky(lt, r, alpha)
    else:
        # The mirror direction sees the sea, which reflects the sky at the mirrored
        # elevation: the flat mean sea's Fresnel there (1 at the horizon, so no seam).
        up = wp.vec3(r[0], -r[1], r[2])
        env = rough_sky(lt, up, alpha) * brdf.fresnel_dielectric(-r[1], eta)
    return env * albedo, albedo


@wp.func(inline=True)
def glitter(n: wp.vec3, v: wp.vec3, l: wp.vec3, slope_cov: wp.vec3, sun_sigma2: float,
            eta: float) -> float:
    """The sun's glitter per unit sun irradiance: the anisotropic Beckmann reflection
    f (n.l) with the sun disk's per-axis slope variance ``sun_sigma2`` added, the lobe's
    slopes adding to the filtered normal's in world slope space
    (`brdf.slope_space_beckmann_specular`)."""
    cov = slope_cov + wp.vec3(sun_sigma2, sun_sigma2, 0.0)
    return brdf.slope_space_beckmann_specular(n, v, l, cov, eta) * wp.max(wp.dot(n, l), 0.0)


@wp.func
def _lobe_sample(a: int, b: int, m: int, sigma: float):
    """Stratified midpoint (a, b) of m x m of the isotropic Gaussian slopes of per-axis
    deviation sigma: the unit microfacet normal and its cosine."""
    u1 = (float(a) + 0.5) / float(m)
    u2 = (float(b) + 0.5) / float(m)
    rad = sigma * wp.sqrt(-2.0 * wp.log(1.0 - u1))
    phi = 2.0 * wp.pi * u2
    h = wp.vec3(-rad * wp.cos(phi), 1.0, -rad * wp.sin(phi))
    inv = 1.0 / wp.length(h)
    return h * inv, inv


@wp.func
def _lobe_weight(v: wp.vec3, mu: float, h: wp.vec3, cos_h: float, alpha: float, eta: float):
    """(weight, l) of one slope sample: F G2 (v.h) / (mu cos_h), the slope density being
    the sampling density (D dw_h = p(z) dz / cos_h); 0 where l leaves downward."""
    vh = wp.dot(v, h)
    l = 2.0 * vh * h - v
    if vh <= 0.0 or l[1] <= 0.0:
        return 0.0, l
    g2 = brdf.beckmann_g2_height_correlated(mu, l[1], alpha)
    f = brdf.fresnel_dielectric(vh, eta)
    return f * g2 * vh / (mu * cos_h), l


@wp.func
def _masked_weight(v: wp.vec3, mu: float, lv: float, h: wp.vec3, cos_h: float, alpha: float,
                   eta: float):
    """`_lobe_weight` of the reflected rays that the lobe's masking takes: F (G1(v) -
    G2(v, l)) (v.h) / (mu cos_h), with G2 = 0 for l below the horizon; ``lv`` is
    Lambda(v)."""
    vh = wp.dot(v, h)
    if vh <= 0.0:
        return 0.0, v
    l = 2.0 * vh * h - v
    if l[1] > 0.0 and l[1] > MASKED_A_MAX * alpha * wp.sqrt(1.0 - l[1] * l[1]):
        return 0.0, l  # Smith's a = cot(theta_l) / alpha beyond 3: Lambda(l) < 1e-5
    masked = 1.0 / (1.0 + lv)  # G1(v) - G2(v, l), l below the horizon: all of it
    if l[1] > 0.0:
        ll = brdf.beckmann_lambda(l[1], alpha)
        masked = ll / ((1.0 + lv) * (1.0 + lv + ll))  # without the cancellation
    return brdf.fresnel_dielectric(vh, eta) * masked * vh / (mu * cos_h), l


@wp.func
def sea_glitter_toward(sg: SeaGlitter, l: wp.vec3, eta: float) -> wp.vec3:
    """Radiance [E0/sr] of the sun's glitter of the whole sea toward a ray leaving along
    ``l`` that meets it: the up-normal lobe of the sea's slope covariance seen from the
    ray's origin, the direction -l with its elevation made positive (module docstring)."""
    vl = wp.normalize(wp.vec3(-l[0], wp.max(wp.abs(l[1]), MU_MIN), -l[2]))
    up = wp.vec3(0.0, 1.0, 0.0)
    return sg.sun_irradiance * glitter(up, vl, sg.sun_dir, sg.slope_cov, sg.sun_sigma2, eta)


@wp.kernel
def rough_albedo_table(eta: float, alpha_max: float, samples: int,
                       albedo: wp.array2d(dtype=float)):
    """Fill ``albedo[level, j]`` (module docstring)."""
    level, j = wp.tid()
    levels = albedo.shape[0]
    mu = albedo_mu(j, albedo.shape[1])
    alpha = level_alpha(level, levels, alpha_max)
    if level == 0:
        albedo[level, j] = brdf.fresnel_dielectric(mu, eta)
        return
    v = wp.vec3(wp.sqrt(1.0 - mu * mu), mu, 0.0)
    sigma = alpha * 0.70710678
    acc = wp.float32(0.0)
    for a in range(samples):
        for b in range(samples):
            h, cos_h = _lobe_sample(a, b, samples, sigma)
            w, _l = _lobe_weight(v, mu, h, cos_h, alpha, eta)
            acc += w
    albedo[level, j] = acc / float(samples * samples)


@wp.kernel
def inside_fresnel_table(ior: float, alpha_max: float, samples: int,
                         out: wp.array2d(dtype=float)):
    """Fill ``out[level, j]`` with the mean Fresnel reflectance from inside the water
    (relative IOR ``ior``, total internal reflection F = 1) over the facets of the
    isotropic Beckmann lobe that an eye below sees at n.v = mu_j: samples x samples
    stratified Gaussian slopes, each facet weighted by its projected area toward the eye
    (v.m) / m.y (the visible-normal density over the slope density)."""
    level, j = wp.tid()
    mu = albedo_mu(j, out.shape[1])
    alpha = level_alpha(level, out.shape[0], alpha_max)
    v = wp.vec3(wp.sqrt(1.0 - mu * mu), -mu, 0.0)  # toward the eye, below
    sigma = alpha * 0.70710678
    acc = wp.float32(0.0)
    wsum = wp.float32(0.0)
    m_count = wp.where(level == 0, 1, samples)
    for a in range(m_count):
        for b in range(m_count):
            m, cos_m = _lobe_sample(a, b, m_count, sigma)
            vm = -wp.dot(v, m)
            if vm > 0.0:
                w = vm / cos_m
                acc += w * brdf.fresnel_dielectric(-vm, ior)
                wsum += w
    out[level, j] = acc / wp.max(wsum, 1.0e-20)


@wp.kernel
def rough_sky_table(sky_table: wp.array2d(dtype=wp.vec3), sg: SeaGlitter,
                    nodes_in: wp.array(dtype=wp.vec2), nodes_across: wp.array(dtype=wp.vec2),
                    nodes_reach: float, eta: float, alpha_max: float, samples: int, level0: int,
                    out: wp.array3d(dtype=wp.vec3)):
    """Fill ``out[level0 + k, j, i]`` with the lobe-mean sky radiance, and the sea's
    glitter that the masked rays see where ``sg.on`` (module docstring)."""
    k, j, i = wp.tid()
    level = level0 + k
    levels = out.shape[0]
    r = lobe_direction(j, i, out.shape[1], out.shape[2])
    if level == 0:
        out[level, j, i] = wp.vec3(1.0)
        return
    alpha = level_alpha(level, levels, alpha_max)
    mu = wp.max(r[1], MU_MIN)
    v = wp.normalize(wp.vec3(-r[0], mu, -r[2]))
    mu = v[1]
    sigma = alpha * 0.70710678
    acc = wp.vec3(0.0)
    wsum = wp.float32(0.0)
    for a in range(samples):
        for b in range(samples):
            h, cos_h = _lobe_sample(a, b, samples, sigma)
            w, l = _lobe_weight(v, mu, h, cos_h, alpha, eta)
            if w > 0.0:
                acc += sky_lookup(sky_table, l) * w
                wsum += w
    # The steepest node tilts a reflection by at most twice its angle: where even that
    # leaves every ray above Smith's reach (`MASKED_A_MAX`), nothing is masked.
    low = wp.float32(1.0)
    if sg.on != 0:
        low = wp.sin(wp.asin(wp.clamp(mu, -1.0, 1.0)) - 2.0 * wp.atan(sigma * nodes_reach))
    if sg.on != 0 and (low <= 0.0 or low <= MASKED_A_MAX * alpha * wp.sqrt(1.0 - low * low)):
        # The masked rays sit where the lobe's slopes tilt the reflection down to the
        # horizon: a band across the plane of incidence, far out in the Gaussian's tail
        # for steep views. Slopes along the plane and across it at the nodes of
        # `sea_nodes` ((z, weight) pairs; the slope density is the sampling density).
        lv = brdf.beckmann_lambda(mu, alpha)
        hx = wp.normalize(wp.vec3(v[0], 0.0, v[2]) + wp.vec3(1.0e-12, 0.0, 0.0))
        hz = wp.vec3(-hx[2], 0.0, hx[0])
        sea = wp.vec3(0.0)
        for a in range(nodes_in.shape[0]):
            for b in range(nodes_across.shape[0]):
                m = wp.vec3(0.0, 1.0, 0.0) - hx * (sigma * nodes_in[a][0]) - hz * (
                    sigma * nodes_across[b][0])
                cos_h = 1.0 / wp.length(m)
                wm, lm = _masked_weight(v, mu, lv, m * cos_h, cos_h, alpha, eta)
                if wm > 0.0:
                    sea += sea_glitter_toward(sg, lm, eta) * (
                        wm * nodes_in[a][1] * nodes_across[b][1])
        acc += sea * float(samples * samples)  # acc is a sum over samples^2 slopes
    own = sky_lookup(sky_table, r)
    mean = own
    if wsum > 0.0:
        mean = acc / wsum
    if alpha < RATIO_ALPHA:
        ratio = wp.vec3(1.0)
        for c in range(3):
            if own[c] > RADIANCE_MIN:
                ratio[c] = mean[c] / own[c]
        mean = ratio
    out[level, j, i] = mean


@wp.kernel
def _reflected_sky_kernel(lt: LobeTables, n: wp.array(dtype=wp.vec3),
                          v: wp.array(dtype=wp.vec3), cov: wp.array(dtype=wp.vec3),
                          eta: float, env: wp.array(dtype=wp.vec3), albedo: wp.array(dtype=float)):
    t = wp.tid()
    e, a = reflected_sky(lt, n[t], v[t], cov[t], eta)
    env[t] = e
    albedo[t] = a


@wp.kernel
def _lookup_kernel(lt: LobeTables, mu: wp.array(dtype=float), alpha: wp.array(dtype=float),
                   r: wp.array(dtype=wp.vec3), albedo: wp.array(dtype=float),
                   sky: wp.array(dtype=wp.vec3)):
    t = wp.tid()
    albedo[t] = rough_albedo(lt, mu[t], alpha[t])
    sky[t] = rough_sky(lt, r[t], alpha[t])


@wp.kernel
def _glitter_kernel(n: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3),
                    l: wp.array(dtype=wp.vec3), cov: wp.array(dtype=wp.vec3),
                    sun_sigma2: float, eta: float, out: wp.array(dtype=float)):
    t = wp.tid()
    out[t] = glitter(n[t], v[t], l[t], cov[t], sun_sigma2, eta)


# ----------------------------------------------------------------------------- host


def build_albedo_table(eta: float, device="cpu", *, levels: int = LOBE_LEVELS,
                       mu_count: int = ALBEDO_MU, alpha_max: float = ALPHA_MAX,
                       samples: int = ALBEDO_SAMPLES, inside: bool = False) -> wp.array:
    """The directional albedo [level, j] of a rough interface of relative IOR ``eta``
    (`rough_albedo_table`; read with `albedo_lookup`), or with ``inside`` the mean
    Fresnel from inside the water of IOR ``eta`` over the visible facets
    (`inside_fresnel_table`: total internal reflection F = 1, no masking)."""
    albedo = wp.empty((levels, mu_count), dtype=float, device=device)
    kernel = inside_fresnel_table if inside else rough_albedo_table
    wp.launch(kernel, dim=(levels, mu_count),
              inputs=[float(eta), float(alpha_max), int(samples), albedo], device=device)
    return albedo


def sea_nodes(along: int = SEA_NODES_IN, across: int = SEA_NODES_ACROSS):
    """Quadrature of a standard normal slope for the masked rays (`rough_sky_table`):
    ``along`` quantile midpoints (k + 1/2) / n of the normal of deviation `SEA_TAIL`,
    weighted by the density ratio phi(z) / phi(z / SEA_TAIL), and ``across`` quantile
    midpoints of the standard normal, of equal weight; each an (n, 2) float32 array of
    (z, weight), the weights summing to 1."""
    from statistics import NormalDist

    q = NormalDist()
    z = SEA_TAIL * np.array([q.inv_cdf((k + 0.5) / along) for k in range(along)])
    w = np.exp(-0.5 * z * z * (1.0 - 1.0 / SEA_TAIL**2))  # phi(z) / phi(z / SEA_TAIL)
    zq = np.array([q.inv_cdf((k + 0.5) / across) for k in range(across)])
    return (np.stack([z, w / w.sum()], axis=-1).astype(np.float32),
            np.stack([zq, np.full(across, 1.0 / across)], axis=-1).astype(np.float32))


def sea_glitter(sun_dir, sun_irradiance, slope_cov, sun_sigma2: float) -> SeaGlitter:
    """The `SeaGlitter` of a sun (unit direction, normal irradiance [E0]) over a sea of
    slope covariance (var_xx, var_zz, cov_xz) [1], the sun disk adding ``sun_sigma2``."""
    sg = SeaGlitter()
    sg.on = int(float(slope_cov[0]) + float(slope_cov[1]) >= SEA_VARIANCE_MIN)
    sg.sun_dir = wp.vec3(*(float(x) for x in sun_dir))
    sg.sun_irradiance = wp.vec3(*(float(x) for x in sun_irradiance))
    sg.slope_cov = wp.vec3(*(float(x) for x in slope_cov))
    sg.sun_sigma2 = float(sun_sigma2)
    return sg


def _sea_key(sg: SeaGlitter | None) -> tuple:
    """Plain values of a `SeaGlitter` for the tables' key (None: off)."""
    if sg is None or sg.on == 0:
        return ()
    return tuple(float(x) for x in (*sg.sun_dir, *sg.sun_irradiance, *sg.slope_cov,
                                    sg.sun_sigma2))


def build_lobe_tables(sky_table: wp.array, eta: float, device="cpu", *,
                      elevations: int = LOBE_ELEVATIONS, azimuths: int = LOBE_AZIMUTHS,
                      levels: int = LOBE_LEVELS,
                      mu_count: int = ALBEDO_MU, alpha_max: float = ALPHA_MAX,
                      samples: int = BUILD_SAMPLES, albedo_samples: int = ALBEDO_SAMPLES,
                      threads: int = 1, sky_digest: str | None = None,
                      sea: SeaGlitter | None = None) -> LobeTables:
    """The `LobeTables` of the hemi-octahedral sky radiance table ``sky_table`` (no sun
    disk; `environment.Environment.table`) for water of relative IOR ``eta``, with the
    sea's glitter that masked rays see where ``sea`` is given (`sea_glitter`). On the
    CPU the levels are split over ``threads`` launches run concurrently (the tables do
    not depend on it). ``sky_digest``: `table_cache.array_digest` of ``sky_table``, where
    the caller has it already."""
    from oceanwarp.util import parallel, table_cache

    device = wp.get_device(device)
    lt = LobeTables()
    lt.alpha_max = float(alpha_max)
    lt.radiance = sky_table
    glints = sea if sea is not None else SeaGlitter()  # on = 0: the sky alone

    def compute() -> dict[str, np.ndarray]:
        along, across = sea_nodes()
        reach = float(math.hypot(np.abs(along[:, 0]).max(), np.abs(across[:, 0]).max()))
        nodes_in, nodes_across = (wp.array(x, dtype=wp.vec2, device=device)
                                  for x in (along, across))
        albedo = build_albedo_table(eta, device, levels=levels, mu_count=mu_count,
                                    alpha_max=alpha_max, samples=albedo_samples)
        sky = wp.empty((levels, elevations, azimuths), dtype=wp.vec3, device=device)
        parts = 1 if device.is_cuda else max(1, min(int(threads), levels))
        bounds = np.linspace(0, levels, parts + 1).round().astype(int)

        def part(lo: int, hi: int) -> None:
            if hi > lo:
                wp.launch(rough_sky_table, dim=(hi - lo, elevations, azimuths),
                          inputs=[sky_table, glints, nodes_in, nodes_across, reach, float(eta),
                                  float(alpha_max), int(samples), lo, sky], device=device)

        parallel.run_all([lambda lo=int(a), hi=int(b): part(lo, hi)
                          for a, b in zip(bounds[:-1], bounds[1:], strict=True)], "lobes")
        return {"albedo": albedo.numpy(), "sky": sky.numpy()}

    # Kept between processes (`table_cache`; 0.9 s of a CPU start-up otherwise): keyed
    # by the sky table's own values and the sea's glitter, so any sky, sun or spectrum
    # that changes them computes anew.
    key = (sky_digest or table_cache.array_digest(sky_table), _sea_key(sea), float(eta),
           elevations, azimuths, levels, mu_count, float(alpha_max), int(samples),
           int(albedo_samples), table_cache.package_digest(), table_cache.device_key(device))
    tables = table_cache.kept("lobes", key, compute)
    lt.albedo = wp.array(tables["albedo"], dtype=float, device=device)
    lt.sky = wp.array(tables["sky"], dtype=wp.vec3, device=device)
    return lt


def _vec(a) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float32).reshape(-1, 3))


def reflected_sky_np(lt: LobeTables, n, v, slope_cov, eta: float, device="cpu"):
    """`reflected_sky` elementwise: (env (..., 3), albedo (...)) for broadcast inputs."""
    n, v, c = np.broadcast_arrays(*(np.asarray(x, dtype=np.float32) for x in (n, v, slope_cov)))
    shape = n.shape[:-1]
    count = int(np.prod(shape))
    env = wp.empty(count, dtype=wp.vec3, device=device)
    alb = wp.empty(count, dtype=float, device=device)
    args = [wp.array(_vec(x), dtype=wp.vec3, device=device) for x in (n, v, c)]
    if count:
        wp.launch(_reflected_sky_kernel, dim=count, inputs=[lt, *args, float(eta), env, alb],
                  device=device)
    return env.numpy().reshape(*shape, 3), alb.numpy().reshape(shape)


def lookup_np(lt: LobeTables, mu, alpha, r, device="cpu"):
    """(`rough_albedo`(mu, alpha), `rough_sky`(r, alpha)) elementwise."""
    mu, alpha = np.broadcast_arrays(np.asarray(mu, np.float32), np.asarray(alpha, np.float32))
    shape = mu.shape
    r = np.broadcast_to(np.asarray(r, np.float32), (*shape, 3))
    count = int(np.prod(shape))
    alb = wp.empty(count, dtype=float, device=device)
    sky = wp.empty(count, dtype=wp.vec3, device=device)
    if count:
        wp.launch(_lookup_kernel, dim=count,
                  inputs=[lt, wp.array(mu.reshape(-1).copy(), dtype=float, device=device),
                          wp.array(alpha.reshape(-1).copy(), dtype=float, device=device),
                          wp.array(_vec(r), dtype=wp.vec3, device=device), alb, sky],
                  device=device)
    return alb.numpy().reshape(shape), sky.numpy().reshape(*shape, 3)


def glitter_np(n, v, l, slope_cov, sun_sigma2: float, eta: float, device="cpu") -> np.ndarray:
    """`glitter` elementwise (per unit sun irradiance)."""
    n, v, l, c = np.broadcast_arrays(*(np.asarray(x, dtype=np.float32)
                                       for x in (n, v, l, slope_cov)))
    shape = n.shape[:-1]
    count = int(np.prod(shape))
    out = wp.empty(count, dtype=float, device=device)
    if count:
        wp.launch(_glitter_kernel, dim=count,
                  inputs=[*(wp.array(_vec(x), dtype=wp.vec3, device=device)
                            for x in (n, v, l, c)), float(sun_sigma2), float(eta), out],
                  device=device)
    return out.numpy().reshape(shape)


def sun_slope_variance(angular_radius: float) -> float:
    """Per-axis slope variance that the sun disk of angular radius [rad] adds to the
    lobe: tan(r)^2 / 16 (a uniform disk has per-axis variance r^2 / 4 in direction; the
    half vector, hence the facet slope, moves half as far)."""
    return math.tan(angular_radius) ** 2 / 16.0


__all__ = ["ALPHA_MAX", "LOBE_AZIMUTHS", "LOBE_ELEVATIONS", "LOBE_LEVELS", "LobeTables",
           "SeaGlitter", "albedo_lookup", "build_albedo_table", "build_lobe_tables", "glitter",
           "glitter_np", "lobe_direction", "lookup_np", "reflected_sky", "reflected_sky_np",
           "rough_albedo", "rough_sky", "sea_glitter", "sea_glitter_toward",
           "sun_slope_variance", "view_alpha"]
