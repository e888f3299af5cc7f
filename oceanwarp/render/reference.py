"""The reference integrator: an unbiased Monte Carlo path tracer of the same sea and sky.

``render.integrator: reference`` (or `render_reference` from Python) renders the frame
the fast path renders -- the same `OceanFrame`, camera, `environment.Environment` and
scene objects, in the same units (radiance in E0 per steradian, linear sRGB) -- by
tracing paths, so that every approximation of `renderer` can be held to it.

Per path (one per pixel sample; ``render.reference_samples`` of them per pixel):

- **Camera.** A ray through a uniformly jittered point of the pixel: a box filter of
  one pixel, every sample weighing the same (``render.samples`` and ``render.filter``
  are the fast path's; the reference's pixel is the exact box integral).
- **Geometry.** The displaced surface of *all* cascades exactly as the grid resolves it
  (bilinear texels, the choppy displacement inverted by Newton steps on the sample's own
  Jacobian, `march.inversion_step`), traced by `trace_ocean`: a conservative march whose
  step f / (-side d.y + S |d_xz|) cannot pass the surface where its world slope is below
  the frame's bound S (`slope_bound`: the sum over cascades of each one's largest texel
  slope, at most ``SLOPE_CAP``), never shorter than ``STEP_PIXELS`` pixel footprints
  (t x pixel angle), then Illinois false position to 0.2 mm. The same tracer serves
  primary rays, reflected rays (inter-reflection between waves), rays in the water and
  shadow rays toward the sun. The shading normal is the exact normal of the finest
  level (`sampling.sample_normal` of the summed bilinear sample, no footprint filter).
  A ray in the air still over the sea at ``render.max_distance`` meets the mean plane
  y = 0 beyond it, as the march's ``HIT_FAR`` (its normal the grid's at that point).
  Scene objects are sphere-traced (`scene.trace_objects`), the seabed is the plane
  y = -``ocean.depth``.
- **Interface.** The waves finer than the grid, ``frame.unresolved_slope_covariance``
  (per-axis slope covariance of the spectrum above the grid's Nyquist wavenumber; the
  isotropic half of ``unresolved_slope_variance`` where a frame has no covariance), are
  microfacets with a Gaussian slope distribution: an anisotropic Beckmann lobe around
  the resolved normal (Cox and Munk 1954; Bruneton, Neyret and Holzschuch 2010), its
  covariance carried from the grid into the world by the resolved waves' displacement
  at the hit (`sampling.world_slope_covariance`, as the fast path's lobe), with
  Beckmann's exact Smith Lambda (erf form) in height-correlated G2: D and Lambda are
  `brdf.beckmann_d_aniso` / `brdf.beckmann_lambda_aniso` in `brdf.slope_frame`. ``water.roughness``
  is a Beckmann alpha added as slope variance alpha^2 / 2 per axis (as the fast path). The
  microfacet normal is sampled from D(m) (m.n) (Gaussian slopes, Box-Muller), exact
  dielectric Fresnel F (``water.ior``) weights reflection and refraction, picked at
  random with probability max(F, ``REFLECT_MIN``) for reflection,
  the BSDF is pbrt-v4's rough dielectric (`interface_eval`; radiance crossing into a
  medium of relative index eta' is divided by eta'^2). A lobe with a slope variance
  below ``SMOOTH_VARIANCE`` is a perfect mirror / refractor.
- **Sun and sky.** Rays that leave see the sky table (`Environment.table`, sun
  excluded) and the sun disk (``sun.angular_diameter``, limb darkening of
  `sky.sun_radiance`, cut at the horizon). At every non-delta vertex in the air the sun
  is sampled uniformly over its disk (next-event estimation with a shadow ray against
  waves and objects) and combined with the BSDF sample that hits the disk by multiple
  importance sampling (Veach 1997, power heuristic). The sky is reached by BSDF
  sampling only (it is smooth).
- **Water.** Below the interface a homogeneous medium (`optics.water_medium`:
  absorption of pure water and chlorophyll, scattering of sea water and particles;
  molecular phase function 1 + 0.835 cos^2 (Morel 1974) mixed with a Henyey-Greenstein
  particle lobe per channel). Distances are sampled from one channel's extinction picked
  at random and weighted by the mean over channels (one-sample spectral MIS); new
  directions from one channel's phase function, weighted by the mean pdf. Paths leave
  through the rough interface (refracted out or totally internally reflected), or meet
  the Lambertian seabed (``water.seabed_albedo``) at finite ``ocean.depth``. A share
  (`AUREOLE_SHARE`) of the directions after scattering is drawn instead from a narrow
  lobe about the refracted sun, where the light the particles scatter forward out of
  the sun's beams comes from, and weighted by the mixture's pdf (`scatter_sample`).
- **The sun under water.** At every vertex below the interface (volume scattering,
  seabed, objects) a direction toward the surface is sampled from the lobe of the sun
  refracted by the Beckmann microfacets of a level sea (the sun disk sampled, a
  microfacet normal from D(m) (m.y), Snell), traced to the real surface, and the rough
  BTDF toward the sun evaluated there with a shadow ray (`lobe_sun`). Three strategies
  reach the same paths -- this lobe, the vertex's own sampling followed by the sun's
  next-event estimation at the surface, and the vertex's sampling followed by the
  interface's -- and are weighted by the power heuristic of their joint pdfs over
  (direction at the vertex, direction toward the sun). Behind a delta interface the sun
  is reached by sampling alone.
- **Foam** (``frame.foam`` of all cascades as a probability) is an opaque diffuse layer
  seen from above (`brdf.object_brdf` with ``water.foam_color``,
  ``water.foam_roughness``); from below the interface is bare. **Objects** use
  `brdf.object_brdf`, both sampled by the cosine and lit by the sun's next-event
  estimation (through the interface under water).
- **Camera under water.** The same transport from inside: the primary ray starts in the
  medium and sees the surface from below (Snell's window, total internal reflection).
- Russian roulette after ``RR_AFTER`` events (survival = the largest throughput channel,
  between ``RR_MIN`` and ``RR_MAX``; unbiased); a path is cut after
  ``render.reference_bounces`` events (default 256), the only bias besides the far plane
  and the march's sub-footprint tolerance: measured on a flat sea's body (Chl 1,
  forward-peaked particles, the most events), 16 events lost 15-20 % of it, 64 and 1024
  differ by < 1e-5. Aerial perspective (``sky.fog_density``, the physical sky's haze) is
  not in the reference: compare with it off.

Random numbers are hashes (`hashing.lowbias32`) of (``render.reference_seed``, pixel,
sample, dimension), so an image depends on the seed and the sample count only, not on
the thread split or the launch order; sums are float64 per pixel. One Warp thread per
pixel runs a chunk of its samples (`reference_kernel`); the kernels have no CPU-only
constructs and run on CUDA unchanged.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from oceanwarp.ocean.frame import OceanFrame, vec8
from oceanwarp.ocean.sampling import (
    heights_at,
    patch_vector,
    sample_foam,
    sample_normal,
    sample_ocean,
    world_slope_covariance,
)
from oceanwarp.render import brdf, camera, scene, sky
from oceanwarp.render.bounds import surface_bounds, world_gradient
from oceanwarp.render.environment import sky_lookup
from oceanwarp.render.march import inversion_step
from oceanwarp.render.renderer import Renderer
from oceanwarp.schema import Config
from oceanwarp.util import parallel, warp_runtime
from oceanwarp.util.hashing import lowbias32

CPU_FLAGS = warp_runtime.cpu_flags("-march=native -ffp-contract=fast")
wp.set_module_options({"enable_backward": False, "cpu_compiler_flags": CPU_FLAGS})

STEP_PIXELS = 0.5
"""Smallest march step of `trace_ocean` in pixel footprints (t x pixel angle) [1]; a crest
thinner than that may be stepped through (the march's FOOTPRINT_STEP)."""
MIN_STEP = wp.constant(1.0e-3)
"""Smallest march step near the eye [m]."""
MAX_STEPS = 4096
"""March steps of one ray before it is given the far plane (air) or lost (water) [1]."""
REFINE_STEPS = wp.constant(32)
"""Illinois false-position steps after a crossing is bracketed [1]."""
REFINE_TOLERANCE = wp.constant(2.0e-4)
"""Bracket width [m] (plus 1e-6 t) at which the refinement stops."""
SLOPE_CAP = 4.0
"""Cap on the slope bound S of the march [1] (near folds the world slope is unbounded)."""
SLOPE_MARGIN = 1.25
"""Factor on the sum of the cascades' largest texel slopes (bilinear slopes between
texels can exceed the texels') [1]."""
COLD_NEWTON = wp.constant(4)
"""Newton steps of the first displacement inversion of a ray (no warm start) [1]."""
WARM_NEWTON = wp.constant(2)
"""... and of every later one, warm-started from the previous displacement [1]."""
AUREOLE_SHARE = 0.125
"""Default share of the directions a scattering vertex draws from `AUREOLE_G`'s lobe
about the refracted sun instead of the phase function (`scatter_sample`) [1]. Measured
on the six views of tests/test_fast_vs_reference_under.py at 64 paths over 8 seeds, the
spread of the regions' means fell from 0.02-0.16 to 0.01-0.08 of their values at 0.125
(with `RR_MIN`); 0.25 did better in high sun but worse in low sun, 0.5 worse in all."""
AUREOLE_G = wp.constant(0.9)
"""Henyey-Greenstein asymmetry of that lobe [1]: about 6 degrees wide, as the refracted
sun's forward-scattered glow blurred by the waves."""
REFLECT_MIN = wp.constant(0.5)
"""Least probability of sampling the reflection at the interface [1]: reflection is chosen
with probability max(F, REFLECT_MIN) and weighted by F over it (refraction by
(1 - F) / (1 - P)), unbiased like choosing by F itself, but the sky's reflection (F of a
few per cent off the glint) is no longer a rare event: its relative noise per sample falls
from sqrt((1 - F) / F), about 5, to at most 1."""
SMOOTH_VARIANCE = 1.0e-8
"""Slope variance of the lobe below which the interface is a perfect mirror [1]."""
RAY_OFFSET = wp.constant(1.0e-3)
"""Offset of a new ray's origin from its vertex along the normal [m] (plus 2e-6 |p|)."""
RR_AFTER = wp.constant(3)
"""Scattering events before Russian roulette starts [1]."""
RR_MAX = wp.constant(0.95)
"""Largest survival probability of Russian roulette [1]."""
RR_MIN = wp.constant(0.25)
"""Least survival probability of Russian roulette [1]. Without a floor a path whose
throughput had fallen to 1e-3 survived once in a thousand with its weight raised a
thousandfold, and under water its later vertices still meet the particles' forward peak
toward the sun (62 /sr for g = 0.95): on the level view from 3 m down (Chl 1, sun 60
degrees) the brightest 1 % of the pixels held 21-24 % of the image at 64 paths, 4 % with
the floor, at the same cost (measured with roulette off: 3.7 % and 3-7 times the time)."""
DIMS = 32
"""Random dimensions per path vertex [1]."""
SAMPLE_CHUNK = 4
"""Samples per pixel of one launch (between launches Ctrl-C is taken) [1]."""

MISS = wp.constant(0)
HIT = wp.constant(1)
FAR = wp.constant(2)

EV_NONE = wp.constant(0)
EV_SURFACE = wp.constant(1)
EV_FAR = wp.constant(2)
EV_OBJECT = wp.constant(3)
EV_SEABED = wp.constant(4)
EV_SCATTER = wp.constant(5)

_DIM_KEY = wp.constant(wp.uint32(0x9E3779B1))
_PIXEL_KEY = wp.constant(wp.uint32(0x85EBCA77))
_SAMPLE_KEY = wp.constant(wp.uint32(0xC2B2AE3D))
_CAMERA_DIMS = wp.constant(1 << 20)


@wp.struct
class RefParams:
    """Everything the reference kernels read besides the camera, the sky table and arrays."""

    patches: wp.vec4
    cascades: int
    h_min: float
    h_max: float
    """Slab of the surface of all cascades [m]."""
    slope_bound: float
    """Bound S on the world slope of the surface used by the march [1]."""
    max_distance: float
    step_rel: float
    """Smallest step / t [1]."""
    max_steps: int
    depth: float
    """Water depth [m]; < 0 for deep water."""
    ior: float
    slope_cov: wp.vec3
    """Microfacet slope covariance (var_xx, var_zz, cov_xz) [1]."""
    smooth: int
    sun_on: int
    sun_dir: wp.vec3
    sun_disk: wp.vec3
    """Normal irradiance of the whole sun disk [E0]."""
    sun_radius: float
    sun_cap: float
    """1 - cos(sun radius) = 2 sin^2(r / 2), without cancellation [1]."""
    sun_limb: float
    sun_water: wp.vec3
    """The refracted sun's direction in the water toward the surface (a level sea) [1]."""
    aureole_share: float
    """Share of a scattering vertex's directions drawn about ``sun_water`` (`AUREOLE_SHARE`)."""
    absorption: wp.vec3
    scattering: wp.vec3
    extinction: wp.vec3
    molecular_fraction: wp.vec3
    particle_g: wp.vec3
    molecular_k: float
    """The 0.835 of the molecular phase function 1 + k cos^2 [1]."""
    seabed_albedo: wp.vec3
    foam_color: wp.vec3
    foam_roughness: float
    bounces: int
    seed: int
    side: float
    """+1 eye above the water, -1 below."""


# ----------------------------------------------------------------------------- random


@wp.func
def path_key(seed: int, pixel: int, sample: int) -> wp.uint32:
    """The key of one path: a hash of (seed, pixel index, sample index)."""
    h = lowbias32(wp.uint32(seed) ^ _SAMPLE_KEY)
    h = lowbias32(h ^ (wp.uint32(pixel) * _PIXEL_KEY))
    return lowbias32(h ^ (wp.uint32(sample) * _DIM_KEY + wp.uint32(0x68E31DA4)))


@wp.func
def rand01(key: wp.uint32, dim: int) -> float:
    """Uniform in [0, 1) for dimension ``dim`` of the path ``key`` (counter-based)."""
    h = lowbias32(key ^ lowbias32(wp.uint32(dim) * _DIM_KEY + wp.uint32(0x7F4A7C15)))
    return float(h >> wp.uint32(8)) * (1.0 / 16777216.0)


# ----------------------------------------------------------------------------- frames


@wp.func
def tangent_frame(n: wp.vec3):
    """Tangents (t1, t2) of unit normal n: t1 is world +X projected on the tangent plane
    (or +Z where n is near X), t2 = t1 x n (world +Z for n = +Y)."""
    a = wp.vec3(1.0, 0.0, 0.0)
    if wp.abs(n[0]) > 0.9:
        a = wp.vec3(0.0, 0.0, -1.0)
    t1 = wp.normalize(a - wp.dot(a, n) * n)
    t2 = wp.cross(t1, n)
    return t1, t2


@wp.func
def cone_direction(axis: wp.vec3, cos_t: float, sin_t: float, phi: float):
    t1, t2 = tangent_frame(axis)
    return wp.normalize(axis * cos_t + (t1 * wp.cos(phi) + t2 * wp.sin(phi)) * sin_t)


@wp.func
def power_heuristic(a: float, b: float, c: float) -> float:
    """a^2 / (a^2 + b^2 + c^2) (Veach 1997, power heuristic with beta = 2)."""
    a2 = a * a
    den = a2 + b * b + c * c
    if den <= 0.0:
        return 0.0
    return a2 / den


@wp.func
def max3(v: wp.vec3) -> float:
    return wp.max(v[0], wp.max(v[1], v[2]))


@wp.func
def mean3(v: wp.vec3) -> float:
    return (v[0] + v[1] + v[2]) * (1.0 / 3.0)


@wp.func
def exp3(v: wp.vec3, t: float) -> wp.vec3:
    """exp(-v t) per channel."""
    return wp.vec3(wp.exp(-v[0] * t), wp.exp(-v[1] * t), wp.exp(-v[2] * t))


# ----------------------------------------------------------------------------- Beckmann


@wp.func
def beckmann_d(n: wp.vec3, t1: wp.vec3, t2: wp.vec3, cov: wp.vec3, m: wp.vec3) -> float:
    """`brdf.beckmann_d_aniso` of the world microfacet normal m about n ((t1, t2) its
    `brdf.slope_frame`): D(m) = p(slopes) / cos^4, int D(m) (m.n) dm = 1."""
    return brdf.beckmann_d_aniso(brdf.to_slope_frame(m, n, t1, t2), cov)


@wp.func
def beckmann_lambda(n: wp.vec3, t1: wp.vec3, t2: wp.vec3, cov: wp.vec3, w: wp.vec3) -> float:
    """`brdf.beckmann_lambda_aniso` (exact erf form, the slope variance along w's azimuth)
    of world direction w, either side of n."""
    return brdf.beckmann_lambda_aniso(brdf.to_slope_frame(w, n, t1, t2), cov)


@wp.func
def beckmann_sample(n: wp.vec3, t1: wp.vec3, t2: wp.vec3, cov: wp.vec3, u1: float, u2: float):
    """A microfacet normal with density D(m) (m.n): Gaussian slopes by Box-Muller through
    the Cholesky factor of the covariance."""
    r = wp.sqrt(-wp.log(wp.max(1.0 - u1, 1.0e-30)))
    phi = 2.0 * wp.pi * u2
    g1 = r * wp.cos(phi) * 1.4142135623730951  # unit-variance Gaussians
    g2 = r * wp.sin(phi) * 1.4142135623730951
    l11 = wp.sqrt(wp.max(cov[0], 0.0))
    l21 = wp.where(l11 > 0.0, cov[2] / wp.max(l11, 1.0e-30), 0.0)
    l22 = wp.sqrt(wp.max(cov[1] - l21 * l21, 0.0))
    sx = l11 * g1
    sz = l21 * g1 + l22 * g2
    return wp.normalize(n - sx * t1 - sz * t2)


# ----------------------------------------------------------------------------- interface


@wp.func
def reflect_probability(f: float) -> float:
    """Probability of sampling the reflection for Fresnel reflectance f (`REFLECT_MIN`)."""
    return wp.where(f >= 1.0, 1.0, wp.max(f, REFLECT_MIN))


@wp.func
def interface_eval(n: wp.vec3, cov: wp.vec3, ior: float, wo: wp.vec3, wi: wp.vec3):
    """Rough dielectric BSDF f(wo, wi) (radiance transport, wo toward the eye) and the pdf
    of `interface_sample` choosing wi: (f, pdf). pbrt-v4 ``DielectricBxDF`` with the
    Beckmann lobe of ``cov`` around the macro normal n (up, the air side); no cosine."""
    t1, t2 = brdf.slope_frame(n)
    cos_o = wp.dot(n, wo)
    cos_i = wp.dot(n, wi)
    if cos_o == 0.0 or cos_i == 0.0:
        return 0.0, 0.0
    reflect = cos_o * cos_i > 0.0
    etap = wp.float32(1.0)
    if not reflect:
        etap = wp.where(cos_o > 0.0, ior, 1.0 / ior)
    wm = wi * etap + wo
    if wp.length_sq(wm) <= 1.0e-20:
        return 0.0, 0.0
    wm = wp.normalize(wm)
    if wp.dot(wm, n) < 0.0:
        wm = -wm
    dim = wp.dot(wm, wi)
    dom = wp.dot(wm, wo)
    if dim * cos_i < 0.0 or dom * cos_o < 0.0:
        return 0.0, 0.0
    f = brdf.fresnel_dielectric(dom, ior)
    d = beckmann_d(n, t1, t2, cov, wm)
    g = 1.0 / (1.0 + beckmann_lambda(n, t1, t2, cov, wo) + beckmann_lambda(n, t1, t2, cov, wi))
    pm = d * wp.dot(wm, n)
    pr = reflect_probability(f)
    if reflect:
        value = d * g * f / (4.0 * wp.abs(cos_i * cos_o))
        pdf = pm / (4.0 * wp.abs(dom)) * pr
        return value, pdf
    s = dim + dom / etap
    s2 = s * s
    if s2 <= 0.0:
        return 0.0, 0.0
    value = (1.0 - f) * d * g * wp.abs(dim * dom / (s2 * cos_i * cos_o)) / (etap * etap)
    pdf = pm * wp.abs(dim) / s2 * (1.0 - pr)
    return value, pdf


@wp.func
def interface_sample(n: wp.vec3, cov: wp.vec3, ior: float, smooth: int, wo: wp.vec3,
                     u1: float, u2: float, u3: float):
    """Sample wi for wo: (wi, weight = f |cos wi| / pdf, pdf (0 for a delta lobe),
    transmitted, ok). The microfacet normal from D(m) (m.n), reflection with probability
    F(wo.m); a sample on the wrong side of n is lost (ok False), as masking says."""
    t1, t2 = brdf.slope_frame(n)
    cos_o = wp.dot(n, wo)
    wm = n
    if smooth == 0:
        wm = beckmann_sample(n, t1, t2, cov, u1, u2)
    dom = wp.dot(wo, wm)
    fail = wp.vec3(0.0)
    if dom * cos_o <= 0.0:
        return fail, 0.0, 0.0, False, False
    f = brdf.fresnel_dielectric(dom, ior)
    pr = reflect_probability(f)
    cos_m = wp.dot(wm, n)
    if u3 < pr:
        wi = brdf.reflect(wo, wm)
        if wp.dot(wi, n) * cos_o <= 0.0:
            return fail, 0.0, 0.0, False, False
        if smooth != 0:
            return wi, f / pr, 0.0, False, True
        g = 1.0 / (1.0 + beckmann_lambda(n, t1, t2, cov, wo)
                   + beckmann_lambda(n, t1, t2, cov, wi))
        d = beckmann_d(n, t1, t2, cov, wm)
        weight = g * wp.abs(dom) / (wp.abs(cos_o) * cos_m) * (f / pr)
        return wi, weight, pr * d * cos_m / (4.0 * wp.abs(dom)), False, True
    wi, ok = brdf.refract(wo, wm, ior)
    if not ok or wp.dot(wi, n) * cos_o >= 0.0:
        return fail, 0.0, 0.0, False, False
    etap = wp.where(cos_o > 0.0, ior, 1.0 / ior)
    q = (1.0 - f) / (1.0 - pr)
    if smooth != 0:
        return wi, q / (etap * etap), 0.0, True, True
    g = 1.0 / (1.0 + beckmann_lambda(n, t1, t2, cov, wo) + beckmann_lambda(n, t1, t2, cov, wi))
    d = beckmann_d(n, t1, t2, cov, wm)
    weight = g * wp.abs(dom) / (wp.abs(cos_o) * cos_m) / (etap * etap) * q
    dim = wp.dot(wi, wm)
    s = dim + dom / etap
    pdf = (1.0 - pr) * d * cos_m * wp.abs(dim) / wp.max(s * s, 1.0e-30)
    return wi, weight, pdf, True, True


# ----------------------------------------------------------------------------- sun


@wp.func
def sun_sample(rp: RefParams, u1: float, u2: float):
    """A direction uniform over the sun disk: (l, L_sun(l) / pdf, pdf [1/sr])."""
    h = u1 * rp.sun_cap
    cos_t = 1.0 - h
    sin_t = wp.sqrt(wp.max(h * (2.0 - h), 0.0))
    l = cone_direction(rp.sun_dir, cos_t, sin_t, 2.0 * wp.pi * u2)
    omega = 2.0 * wp.pi * rp.sun_cap
    radiance = sun_radiance_at(rp, l)
    return l, radiance * omega, 1.0 / omega


@wp.func
def sun_radiance_at(rp: RefParams, d: wp.vec3) -> wp.vec3:
    """The sun disk's radiance toward d (0 off the disk and below the horizon)."""
    if rp.sun_on == 0 or d[1] <= 0.0:
        return wp.vec3(0.0)
    return sky.sun_radiance(d, rp.sun_dir, rp.sun_radius, rp.sun_disk, rp.sun_limb)


@wp.func
def in_sun(rp: RefParams, d: wp.vec3) -> bool:
    return rp.sun_on != 0 and d[1] > 0.0 and wp.dot(d, rp.sun_dir) > 1.0 - rp.sun_cap


# ----------------------------------------------------------------------------- medium


@wp.func
def hg(mu: float, g: float) -> float:
    """Henyey-Greenstein phase function [1/sr] of the cosine mu of the scattering angle."""
    d = 1.0 + g * g - 2.0 * g * mu
    return (1.0 - g * g) / (4.0 * wp.pi * d * wp.sqrt(wp.max(d, 1.0e-12)))


@wp.func
def phase_rgb(rp: RefParams, mu: float) -> wp.vec3:
    """Phase function per channel [1/sr]: molecular 3 (1 + k mu^2) / (4 pi (3 + k)) (Morel
    1974) for ``molecular_fraction`` of the scattering, Henyey-Greenstein for the rest."""
    k = rp.molecular_k
    pm = 3.0 * (1.0 + k * mu * mu) / (4.0 * wp.pi * (3.0 + k))
    out = wp.vec3(0.0)
    for c in range(3):
        f = rp.molecular_fraction[c]
        out[c] = f * pm + (1.0 - f) * hg(mu, rp.particle_g[c])
    return out


@wp.func
def cbrt(x: float) -> float:
    return wp.sign(x) * wp.pow(wp.abs(x), 1.0 / 3.0)


@wp.func
def molecular_mu(k: float, u: float) -> float:
    """Inverse CDF of p(mu) ~ 1 + k mu^2: the real root of mu^3 + (3/k) mu + q = 0
    (Cardano), q = (3/k)(1 + k/3)(1 - 2u); uniform mu for k = 0."""
    if k < 1.0e-6:
        return 2.0 * u - 1.0
    p = 3.0 / k
    q = p * (1.0 + k / 3.0) * (1.0 - 2.0 * u)
    disc = wp.sqrt(q * q * 0.25 + p * p * p / 27.0)
    return wp.clamp(cbrt(-0.5 * q + disc) + cbrt(-0.5 * q - disc), -1.0, 1.0)


@wp.func
def hg_mu(g: float, u: float) -> float:
    """Inverse CDF of Henyey-Greenstein:
    mu = (1 + g^2 - ((1 - g^2) / (1 - g + 2 g u))^2) / (2 g)."""
    if wp.abs(g) < 1.0e-4:
        return 2.0 * u - 1.0
    s = (1.0 - g * g) / (1.0 - g + 2.0 * g * u)
    return wp.clamp((1.0 + g * g - s * s) / (2.0 * g), -1.0, 1.0)


@wp.func
def phase_direction(rp: RefParams, d: wp.vec3, u_channel: float, u_part: float, u_mu: float,
                    u_phi: float) -> wp.vec3:
    """A new propagation direction after scattering a ray travelling along d, from one
    channel's phase function (picked by u_channel): density mean3(`phase_rgb`)."""
    c = wp.min(int(u_channel * 3.0), 2)
    mu = wp.float32(0.0)
    if u_part < rp.molecular_fraction[c]:
        mu = molecular_mu(rp.molecular_k, u_mu)
    else:
        mu = hg_mu(rp.particle_g[c], u_mu)
    sin_t = wp.sqrt(wp.max(1.0 - mu * mu, 0.0))
    return cone_direction(d, mu, sin_t, 2.0 * wp.pi * u_phi)


@wp.func
def phase_sample(rp: RefParams, d: wp.vec3, u_channel: float, u_part: float, u_mu: float,
                 u_phi: float):
    """`phase_direction` weighted by the mean pdf of the three channels: (w, pdf,
    phase / pdf per channel)."""
    w = phase_direction(rp, d, u_channel, u_part, u_mu, u_phi)
    p = phase_rgb(rp, wp.dot(w, d))
    pdf = mean3(p)
    return w, pdf, p / wp.max(pdf, 1.0e-30)


@wp.func
def aureole_share(rp: RefParams) -> float:
    """``rp.aureole_share`` where there is a sun, else 0."""
    return wp.where(rp.sun_on != 0, rp.aureole_share, 0.0)


@wp.func
def scatter_pdf(rp: RefParams, phase: wp.vec3, w: wp.vec3) -> float:
    """Density [1/sr] of `scatter_sample` choosing w, ``phase`` the `phase_rgb` of w's
    scattering angle: the mixture of the mean phase function and the aureole's lobe
    about ``sun_water``."""
    q = aureole_share(rp)
    return (1.0 - q) * mean3(phase) + q * hg(wp.dot(w, rp.sun_water), AUREOLE_G)


@wp.func
def scatter_sample(rp: RefParams, d: wp.vec3, u_pick: float, u_channel: float,
                   u_part: float, u_mu: float, u_phi: float):
    """The next direction after a ray along d scattered: with probability
    `aureole_share`, from a Henyey-Greenstein lobe (`AUREOLE_G`) about the refracted sun
    (where the light scattered just below the sun's beams comes from: at 64 paths the
    glow of the sun's forward-scattered light, reached by the phase function alone, made
    single pixels 100-300 times the image's median), else `phase_sample`. Returns (w,
    the mixture's pdf, phase / pdf per channel)."""
    w = wp.vec3(0.0)
    if u_pick < aureole_share(rp):
        mu = hg_mu(AUREOLE_G, u_mu)
        w = cone_direction(rp.sun_water, mu, wp.sqrt(wp.max(1.0 - mu * mu, 0.0)),
                           2.0 * wp.pi * u_phi)
    else:
        w = phase_direction(rp, d, u_channel, u_part, u_mu, u_phi)
    p = phase_rgb(rp, wp.dot(w, d))
    pdf = scatter_pdf(rp, p, w)
    return w, pdf, p / wp.max(pdf, 1.0e-30)


@wp.func
def free_flight(rp: RefParams, u_channel: float, u: float) -> float:
    """A collision distance [m] from one channel's extinction (picked by u_channel)."""
    c = wp.min(int(u_channel * 3.0), 2)
    s = rp.extinction[c]
    if s <= 0.0:
        return 1.0e30
    return -wp.log(wp.max(1.0 - u, 1.0e-30)) / s


# ----------------------------------------------------------------------------- geometry


@wp.func
def ocean_height(fields: wp.array3d(dtype=vec8), rp: RefParams, x: float, z: float,
                 wx: float, wz: float, steps: int):
    """Height of the surface of all cascades above world (x, z), from the displacement
    guess (wx, wz) (grid point = world - displacement): Newton steps of the inversion on
    each sample's Jacobian (`march.inversion_step`). Returns (H, new displacement)."""
    gx = x - wx
    gz = z - wz
    h = wp.float32(0.0)
    for _i in range(steps):
        s = sample_ocean(fields, rp.patches, rp.cascades, gx, gz)
        h, _dgx, _dgz, ngx, ngz, _hx, _hz = inversion_step(s, x, z, gx, gz)
        gx = ngx
        gz = ngz
    return h, x - gx, z - gz


@wp.func
def surface_sample(fields: wp.array3d(dtype=vec8), rp: RefParams, x: float, z: float,
                   wx: float, wz: float):
    """The summed sample of the surface point above world (x, z) and its grid point."""
    _h, nwx, nwz = ocean_height(fields, rp, x, z, wx, wz, WARM_NEWTON)
    gx = x - nwx
    gz = z - nwz
    return sample_ocean(fields, rp.patches, rp.cascades, gx, gz), gx, gz


@wp.func
def step_floor(rp: RefParams, t: float) -> float:
    return wp.max(MIN_STEP, rp.step_rel * t)


@wp.func
def trace_ocean(fields: wp.array3d(dtype=vec8), rp: RefParams, o: wp.vec3, d: wp.vec3,
                side: float, t0: float, t_max: float, wx0: float, wz0: float):
    """First crossing of the ray o + t d (t in [t0, t_max]) with the surface, for a ray on
    ``side`` (+1 above, -1 below): (MISS | HIT | FAR, t, displacement at the hit).

    FAR: a ray in the air still over the sea at t_max meets the mean plane y = 0 (t is
    where, at least t_max)."""
    dy = d[1]
    lxz = wp.sqrt(wp.max(1.0 - dy * dy, 0.0))
    t_in = t0
    t_out = t_max
    if wp.abs(dy) > 1.0e-12:
        ta = (rp.h_max - o[1]) / dy
        tb = (rp.h_min - o[1]) / dy
        t_in = wp.max(t0, wp.min(ta, tb))
        t_out = wp.min(t_max, wp.max(ta, tb))
    elif o[1] > rp.h_max or o[1] < rp.h_min:
        t_out = t0 - 1.0
    far = side > 0.0 and dy < 0.0
    t_far = wp.max(t_max, wp.where(dy < 0.0, -o[1] / wp.min(dy, -1.0e-12), t_max))
    if t_in > t_out:
        if far and t_in >= t_max:
            return FAR, t_far, 0.0, 0.0
        return MISS, t_max, 0.0, 0.0
    t = t_in
    p = o + t * d
    h, wx, wz = ocean_height(fields, rp, p[0], p[2], wx0, wz0, COLD_NEWTON)
    f = side * (p[1] - h)
    # A ray leaving a vertex may start a hair inside: it must get out before it can hit.
    guard = int(0)  # noqa: UP018 (a dynamic variable for Warp)
    while f <= 0.0 and guard < 8:
        t = t + step_floor(rp, t)
        p = o + t * d
        h, wx, wz = ocean_height(fields, rp, p[0], p[2], wx, wz, WARM_NEWTON)
        f = side * (p[1] - h)
        guard += 1
    if f <= 0.0:
        return HIT, t, wx, wz
    rate = -side * dy + rp.slope_bound * lxz
    steps = int(0)  # noqa: UP018
    while rate > 1.0e-6 and steps < rp.max_steps and t < t_out:
        tn = wp.min(t + wp.max(f / rate, step_floor(rp, t)), t_out)
        pn = o + tn * d
        hn, wxn, wzn = ocean_height(fields, rp, pn[0], pn[2], wx, wz, WARM_NEWTON)
        fn = side * (pn[1] - hn)
        if fn <= 0.0:
            # Illinois false position on [t, tn]: f(a) > 0 >= f(b).
            a = t
            fa = f
            b = tn
            fb = fn
            bx = wxn
            bz = wzn
            last = int(0)  # noqa: UP018
            for _i in range(REFINE_STEPS):
                if b - a < REFINE_TOLERANCE + 1.0e-6 * b:
                    break
                tm = b - fb * (b - a) / (fb - fa)
                lo = a + 0.01 * (b - a)
                hi = b - 0.01 * (b - a)
                tm = wp.clamp(tm, lo, hi)
                pm = o + tm * d
                hm, mx, mz = ocean_height(fields, rp, pm[0], pm[2], bx, bz, WARM_NEWTON)
                fm = side * (pm[1] - hm)
                if fm <= 0.0:
                    b = tm
                    fb = fm
                    bx = mx
                    bz = mz
                    if last == -1:
                        fa = fa * 0.5
                    last = -1
                else:
                    a = tm
                    fa = fm
                    if last == 1:
                        fb = fb * 0.5
                    last = 1
            return HIT, 0.5 * (a + b), bx, bz
        t = tn
        f = fn
        wx = wxn
        wz = wzn
        steps += 1
    if far and (t >= t_max or steps >= rp.max_steps):
        return FAR, wp.max(t_far, t), 0.0, 0.0
    return MISS, t_max, 0.0, 0.0


@wp.func
def offset_point(p: wp.vec3, n: wp.vec3, toward: float) -> wp.vec3:
    """p moved off its surface along n (toward > 0) or -n."""
    e = RAY_OFFSET + 2.0e-6 * wp.length(p)
    return p + n * (e * wp.sign(toward))


@wp.func
def air_visible(fields: wp.array3d(dtype=vec8), rp: RefParams,
                objects: wp.array(dtype=scene.ObjectParams), object_count: int, p: wp.vec3,
                l: wp.vec3, wx: float, wz: float) -> bool:
    """Whether the ray from p (in the air) toward l reaches the sky: no object, no wave."""
    if object_count > 0:
        _to, oid = scene.trace_objects(objects, object_count, p, l, rp.max_distance)
        if oid >= 0:
            return False
    status, _t, _x, _z = trace_ocean(fields, rp, p, l, 1.0, 0.0, rp.max_distance, wx, wz)
    return status == MISS


@wp.func
def lobe_pdf(rp: RefParams, w: wp.vec3, l: wp.vec3) -> float:
    """Density [1/sr] of `lobe_sun` choosing the upward direction w in the water for the
    sun direction l: the Beckmann D(m) (m.y) of a level sea of the interface's lobe, m the
    generalised half vector of l (air) and -w (water), times the refraction Jacobian
    eta^2 |wt.m| / (l.m + eta wt.m)^2 (Walter et al. 2007)."""
    if rp.smooth != 0:
        return 0.0
    wt = -w
    m = l + rp.ior * wt
    if wp.length_sq(m) <= 1.0e-20:
        return 0.0
    m = wp.normalize(m)
    if m[1] < 0.0:
        m = -m
    lm = wp.dot(l, m)
    tm = wp.dot(wt, m)
    if lm <= 0.0 or tm >= 0.0:
        return 0.0
    up = wp.vec3(0.0, 1.0, 0.0)
    t1, t2 = brdf.slope_frame(up)
    s = lm + rp.ior * tm
    return beckmann_d(up, t1, t2, rp.slope_cov, m) * m[1] * rp.ior * rp.ior * wp.abs(tm) / (
        s * s)


@wp.func
def lobe_sample(rp: RefParams, u1: float, u2: float, u3: float, u4: float):
    """A sun direction l on the disk and an upward direction w in the water from the lobe
    of the sun refracted by a level sea's microfacets: (l, L_sun / p_sun, p_sun, w,
    p_lobe(w | l), ok)."""
    l, sun_w, p_sun = sun_sample(rp, u1, u2)
    up = wp.vec3(0.0, 1.0, 0.0)
    t1, t2 = brdf.slope_frame(up)
    m = beckmann_sample(up, t1, t2, rp.slope_cov, u3, u4)
    bad = wp.vec3(0.0)
    if wp.dot(l, m) <= 0.0:
        return l, sun_w, p_sun, bad, 0.0, False
    wt, ok = brdf.refract(l, m, rp.ior)
    if not ok or wt[1] >= 0.0:
        return l, sun_w, p_sun, bad, 0.0, False
    w = -wt
    return l, sun_w, p_sun, w, lobe_pdf(rp, w, l), True


@wp.func
def sun_through_surface(fields: wp.array3d(dtype=vec8), rp: RefParams,
                        objects: wp.array(dtype=scene.ObjectParams), object_count: int,
                        x: wp.vec3, w: wp.vec3, l: wp.vec3, t_limit: float):
    """The sun seen from x under water along w through the surface it meets: (f_t |n.l|
    x visibility, transmittance distance, pdf of the interface sampling l there, ok)."""
    if object_count > 0:
        _to, oid = scene.trace_objects(objects, object_count, x, w, t_limit)
        if oid >= 0:
            return 0.0, 0.0, 0.0, False
    status, t, wx, wz = trace_ocean(fields, rp, x, w, -1.0, 0.0, t_limit, 0.0, 0.0)
    if status != HIT:
        return 0.0, 0.0, 0.0, False
    p = x + t * w
    s, _gx, _gz = surface_sample(fields, rp, p[0], p[2], wx, wz)
    n = sample_normal(s)
    f, pdf_b = interface_eval(n, world_slope_covariance(s, rp.slope_cov), rp.ior, -w, l)
    cos_l = wp.dot(n, l)
    if f <= 0.0 or cos_l <= 0.0:
        return 0.0, t, pdf_b, False
    if not air_visible(fields, rp, objects, object_count, offset_point(p, n, 1.0), l, wx, wz):
        return 0.0, t, pdf_b, False
    return f * cos_l, t, pdf_b, True


@wp.func
def cosine_sample(n: wp.vec3, u1: float, u2: float):
    """Cosine-weighted direction about n: (w, pdf = cos / pi)."""
    r = wp.sqrt(u1)
    phi = 2.0 * wp.pi * u2
    t1, t2 = tangent_frame(n)
    c = wp.sqrt(wp.max(1.0 - u1, 0.0))
    w = wp.normalize(n * c + t1 * (r * wp.cos(phi)) + t2 * (r * wp.sin(phi)))
    return w, c / wp.pi


# ----------------------------------------------------------------------------- paths


@wp.func
def trace_path(cam: camera.CameraParams, rp: RefParams, sky_table: wp.array2d(dtype=wp.vec3),
               fields: wp.array3d(dtype=vec8), foam: wp.array3d(dtype=float),
               objects: wp.array(dtype=scene.ObjectParams), object_count: int, col: int,
               row: int, sample: int) -> wp.vec3:
    """Radiance of one path through pixel (col, row) (module docstring)."""
    key = path_key(rp.seed, row * cam.width + col, sample)
    px = float(col) + rand01(key, _CAMERA_DIMS)
    py = float(row) + rand01(key, _CAMERA_DIMS + 1)
    d = camera.primary_ray(cam, px, py)
    o = cam.origin
    in_water = rp.side < 0.0
    beta = wp.vec3(1.0)
    radiance = wp.vec3(0.0)
    wx = wp.float32(0.0)
    wz = wp.float32(0.0)
    # MIS state of the direction d: whether its vertex did the sun's next-event estimation
    # (0: camera or delta), the pdf of the BSDF choosing d there, the pdf with which the
    # vertex before that chose the ray into it (1 if it has no lobe strategy) and the
    # lobe's pdf of that ray for the sun direction d (`lobe_pdf`).
    nee = int(0)  # noqa: UP018
    pdf_b = wp.float32(0.0)
    pdf_p = wp.float32(1.0)
    pdf_l = wp.float32(0.0)
    # The pdf of the last underwater vertex choosing d, if it has a lobe strategy (else 0).
    arrive_p = wp.float32(0.0)
    for bounce in range(rp.bounces):
        base = bounce * DIMS
        event = EV_NONE
        t = rp.max_distance
        oid = int(-1)  # noqa: UP018
        if object_count > 0:
            t, oid = scene.trace_objects(objects, object_count, o, d, rp.max_distance)
            if oid >= 0:
                event = EV_OBJECT
        t_free = wp.float32(1.0e30)
        if in_water:
            t_free = free_flight(rp, rand01(key, base), rand01(key, base + 1))
            if rp.depth > 0.0 and d[1] < 0.0:
                t_bed = (-rp.depth - o[1]) / d[1]
                if t_bed < t:
                    t = wp.max(t_bed, 0.0)
                    event = EV_SEABED
                    oid = -1
            if t_free < t:
                t = t_free
                event = EV_SCATTER
                oid = -1
        side = wp.where(in_water, -1.0, 1.0)
        status, ts, swx, swz = trace_ocean(fields, rp, o, d, side, 0.0, t, wx, wz)
        if status == HIT and ts <= t:
            t = ts
            event = EV_SURFACE
        elif status == FAR and event == EV_NONE:
            t = ts
            event = EV_FAR
        if in_water:
            tr = exp3(rp.extinction, wp.min(t, 1.0e6))
            if event == EV_SCATTER:
                beta = wp.cw_mul(beta, wp.cw_mul(rp.scattering, tr)) / wp.max(
                    mean3(wp.cw_mul(rp.extinction, tr)), 1.0e-30)
                if max3(beta) <= 0.0:
                    break
            else:
                beta = wp.cw_mul(beta, tr) / wp.max(mean3(tr), 1.0e-30)
        if event == EV_NONE:
            if not in_water:
                color = sky_lookup(sky_table, d)
                if in_sun(rp, d):
                    sun = sun_radiance_at(rp, d)
                    weight = wp.float32(1.0)
                    if nee != 0:
                        p_s = 1.0 / (2.0 * wp.pi * rp.sun_cap)
                        weight = power_heuristic(pdf_p * pdf_b, pdf_p * p_s, p_s * pdf_l)
                    color = color + sun * weight
                radiance = radiance + wp.cw_mul(beta, color)
            break
        p = o + t * d
        v = -d
        if event == EV_SCATTER:
            # The sun through the interface along the refracted-sun lobe (MIS with the
            # phase function and the surface's strategies).
            if rp.smooth == 0 and rp.sun_on != 0:
                l, sun_w, p_s, w, p_lobe, ok = lobe_sample(
                    rp, rand01(key, base + 9), rand01(key, base + 10), rand01(key, base + 11),
                    rand01(key, base + 12))
                if ok and p_lobe > 0.0:
                    ph = phase_rgb(rp, wp.dot(w, d))
                    ft, t_s, p_bs, vis = sun_through_surface(fields, rp, objects, object_count,
                                                             p, w, l, rp.max_distance)
                    if vis:
                        p_w = scatter_pdf(rp, ph, w)
                        weight = power_heuristic(p_s * p_lobe, p_w * p_s, p_w * p_bs)
                        contrib = wp.cw_mul(wp.cw_mul(ph, exp3(rp.extinction, t_s)), sun_w) * (
                            ft * weight / p_lobe)
                        radiance = radiance + wp.cw_mul(beta, contrib)
            w, p_ph, ph_w = scatter_sample(rp, d, rand01(key, base + 17),
                                           rand01(key, base + 13), rand01(key, base + 14),
                                           rand01(key, base + 15), rand01(key, base + 16))
            beta = wp.cw_mul(beta, ph_w)
            o = p
            d = w
            arrive_p = p_ph
            nee = 0
            wx = 0.0
            wz = 0.0
        elif event == EV_SURFACE or event == EV_FAR:
            s = vec8()
            gx = p[0]
            gz = p[2]
            if event == EV_SURFACE:
                s, gx, gz = surface_sample(fields, rp, p[0], p[2], swx, swz)
            else:
                s = sample_ocean(fields, rp.patches, rp.cascades, gx, gz)
                p = wp.vec3(p[0], 0.0, p[2])
            n = sample_normal(s)
            cov = world_slope_covariance(s, rp.slope_cov)
            cover = wp.float32(0.0)
            if not in_water:
                cover = sample_foam(foam, rp.patches, rp.cascades, gx, gz)
            if not in_water and rand01(key, base + 2) < cover:
                # Foam: an opaque diffuse layer.
                if rp.sun_on != 0 and wp.dot(n, v) > 0.0:
                    l, sun_w, p_s = sun_sample(rp, rand01(key, base + 3), rand01(key, base + 4))
                    fc = brdf.object_brdf(n, v, l, rp.foam_color, rp.foam_roughness, 0.0)
                    if max3(fc) > 0.0:
                        q = offset_point(p, n, 1.0)
                        if event == EV_FAR:
                            q = wp.vec3(p[0], rp.h_max + 1.0e-3, p[2])
                        if air_visible(fields, rp, objects, object_count, q, l, p[0] - gx,
                                       p[2] - gz):
                            weight = power_heuristic(p_s, wp.dot(n, l) / wp.pi, 0.0)
                            radiance = radiance + wp.cw_mul(beta, wp.cw_mul(fc, sun_w)) * weight
                w, pw = cosine_sample(n, rand01(key, base + 5), rand01(key, base + 6))
                fc = brdf.object_brdf(n, v, w, rp.foam_color, rp.foam_roughness, 0.0)
                if max3(fc) <= 0.0 or pw <= 0.0:
                    break
                beta = wp.cw_mul(beta, fc) / pw
                nee = 1
                pdf_b = pw
                pdf_p = 1.0
                pdf_l = 0.0
                o = offset_point(p, n, 1.0)
                if event == EV_FAR:
                    o = wp.vec3(p[0], rp.h_max + 1.0e-3, p[2])
                d = w
            else:
                # The rough interface, seen from above or below.
                if rp.smooth == 0 and rp.sun_on != 0:
                    l, sun_w, p_s = sun_sample(rp, rand01(key, base + 3), rand01(key, base + 4))
                    f, p_bs = interface_eval(n, cov, rp.ior, v, l)
                    cos_l = wp.dot(n, l)
                    if f > 0.0 and cos_l > 0.0:
                        q = offset_point(p, n, 1.0)
                        if event == EV_FAR:
                            q = wp.vec3(p[0], rp.h_max + 1.0e-3, p[2])
                        if air_visible(fields, rp, objects, object_count, q, l, p[0] - gx,
                                       p[2] - gz):
                            weight = wp.float32(1.0)
                            if in_water and arrive_p > 0.0:
                                weight = power_heuristic(arrive_p * p_s, arrive_p * p_bs,
                                                         p_s * lobe_pdf(rp, d, l))
                            else:
                                weight = power_heuristic(p_s, p_bs, 0.0)
                            radiance = radiance + wp.cw_mul(beta, sun_w) * (f * cos_l * weight)
                wi, wgt, pdf_i, transmitted, ok = interface_sample(
                    n, cov, rp.ior, rp.smooth, v, rand01(key, base + 5),
                    rand01(key, base + 6), rand01(key, base + 7))
                if not ok:
                    break
                beta = beta * wgt
                nee = wp.where(rp.smooth == 0, 1, 0)
                pdf_b = pdf_i
                pdf_p = 1.0
                pdf_l = 0.0
                if in_water and arrive_p > 0.0:
                    pdf_p = arrive_p
                    pdf_l = lobe_pdf(rp, d, wi)
                if transmitted:
                    in_water = not in_water
                new_side = wp.where(in_water, -1.0, 1.0)
                o = offset_point(p, n, new_side)
                if event == EV_FAR:
                    o = wp.vec3(p[0], wp.where(in_water, rp.h_min - 1.0e-3,
                                               rp.h_max + 1.0e-3), p[2])
                d = wi
                wx = p[0] - gx
                wz = p[2] - gz
            arrive_p = 0.0
        else:
            # Objects and the seabed: diffuse-sampled, the sun by next-event estimation
            # (directly in the air, through the interface's lobe in the water).
            n = wp.vec3(0.0, 1.0, 0.0)
            albedo = rp.seabed_albedo
            rough = wp.float32(1.0)
            metal = wp.float32(0.0)
            if event == EV_OBJECT:
                obj = objects[oid]
                n = scene.object_normal(obj, p)
                albedo = obj.albedo
                rough = obj.roughness
                metal = obj.metallic
            if wp.dot(n, v) <= 0.0:
                break
            q = offset_point(p, n, 1.0)
            if rp.sun_on != 0:
                if not in_water:
                    l, sun_w, p_s = sun_sample(rp, rand01(key, base + 3), rand01(key, base + 4))
                    fo = brdf.object_brdf(n, v, l, albedo, rough, metal)
                    if max3(fo) > 0.0 and air_visible(fields, rp, objects, object_count, q,
                                                      l, 0.0, 0.0):
                        weight = power_heuristic(p_s, wp.max(wp.dot(n, l), 0.0) / wp.pi, 0.0)
                        radiance = radiance + wp.cw_mul(beta, wp.cw_mul(fo, sun_w)) * weight
                elif rp.smooth == 0:
                    l, sun_w, p_s, w, p_lobe, ok = lobe_sample(
                        rp, rand01(key, base + 9), rand01(key, base + 10),
                        rand01(key, base + 11), rand01(key, base + 12))
                    if ok and p_lobe > 0.0:
                        fo = brdf.object_brdf(n, v, w, albedo, rough, metal)
                        if event == EV_SEABED:
                            fo = albedo * (wp.max(wp.dot(n, w), 0.0) / wp.pi)
                        if max3(fo) > 0.0:
                            ft, t_s, p_bs, vis = sun_through_surface(
                                fields, rp, objects, object_count, q, w, l, rp.max_distance)
                            if vis:
                                p_c = wp.max(wp.dot(n, w), 0.0) / wp.pi
                                weight = power_heuristic(p_s * p_lobe, p_c * p_s, p_c * p_bs)
                                contrib = wp.cw_mul(wp.cw_mul(fo, exp3(rp.extinction, t_s)),
                                                    sun_w) * (ft * weight / p_lobe)
                                radiance = radiance + wp.cw_mul(beta, contrib)
            w, pw = cosine_sample(n, rand01(key, base + 5), rand01(key, base + 6))
            fo = brdf.object_brdf(n, v, w, albedo, rough, metal)
            if event == EV_SEABED:
                fo = albedo * (wp.max(wp.dot(n, w), 0.0) / wp.pi)
            if max3(fo) <= 0.0 or pw <= 0.0:
                break
            beta = wp.cw_mul(beta, fo) / pw
            nee = wp.where(in_water, 0, 1)
            pdf_b = pw
            pdf_p = 1.0
            pdf_l = 0.0
            arrive_p = wp.where(in_water, pw, 0.0)
            o = q
            d = w
            wx = 0.0
            wz = 0.0
        if bounce >= RR_AFTER:
            survive = wp.clamp(max3(beta), RR_MIN, RR_MAX)
            if rand01(key, base + 8) >= survive:
                break
            beta = beta / survive
    return radiance


@wp.kernel
def reference_kernel(cam: camera.CameraParams, rp: RefParams,
                     sky_table: wp.array2d(dtype=wp.vec3), fields: wp.array3d(dtype=vec8),
                     foam: wp.array3d(dtype=float),
                     objects: wp.array(dtype=scene.ObjectParams), object_count: int,
                     row0: int, row_step: int, s0: int, s1: int,
                     accum: wp.array2d(dtype=wp.vec3d)):
    """Samples s0 .. s1 - 1 of every pixel of rows row0 + i row_step, added to ``accum``."""
    i, col = wp.tid()
    row = row0 + i * row_step
    acc = accum[row, col]
    for s in range(s0, s1):
        c = trace_path(cam, rp, sky_table, fields, foam, objects, object_count, col, row, s)
        # A non-finite sample (never expected) is dropped rather than poisoning the pixel.
        if wp.isfinite(c):
            acc = acc + wp.vec3d(wp.float64(c[0]), wp.float64(c[1]), wp.float64(c[2]))
    accum[row, col] = acc


@wp.kernel
def mean_kernel(accum: wp.array2d(dtype=wp.vec3d), inv: wp.float64,
                out: wp.array2d(dtype=wp.vec3)):
    row, col = wp.tid()
    a = accum[row, col] * inv
    out[row, col] = wp.vec3(float(a[0]), float(a[1]), float(a[2]))


@wp.kernel
def _slope_extremes(fields: wp.array3d(dtype=vec8), out: wp.array(dtype=float)):
    c, j, i = wp.tid()
    wp.atomic_max(out, c, wp.length(world_gradient(fields[c, j, i])))


@wp.kernel
def _interface_eval_kernel(n: wp.array(dtype=wp.vec3), cov: wp.vec3, ior: float,
                           wo: wp.array(dtype=wp.vec3), wi: wp.array(dtype=wp.vec3),
                           f: wp.array(dtype=float), pdf: wp.array(dtype=float)):
    i = wp.tid()
    value, p = interface_eval(n[i], cov, ior, wo[i], wi[i])
    f[i] = value
    pdf[i] = p


@wp.kernel
def _interface_sample_kernel(n: wp.array(dtype=wp.vec3), cov: wp.vec3, ior: float,
                             smooth: int, wo: wp.array(dtype=wp.vec3),
                             u: wp.array(dtype=wp.vec3), wi: wp.array(dtype=wp.vec3),
                             weight: wp.array(dtype=float), pdf: wp.array(dtype=float),
                             kind: wp.array(dtype=wp.int32)):
    i = wp.tid()
    r = u[i]
    d, w, p, transmitted, ok = interface_sample(n[i], cov, ior, smooth, wo[i], r[0], r[1], r[2])
    wi[i] = d
    weight[i] = w
    pdf[i] = p
    kind[i] = wp.where(ok, wp.where(transmitted, 2, 1), 0)


@wp.kernel
def _medium_reflectance_kernel(rp: RefParams, mu0: float, max_events: int,
                               out: wp.array(dtype=wp.vec3)):
    """One photon into the semi-infinite medium below y = 0 (no interface), entering at
    mu0 = cos(nadir angle); what it carries back up through y = 0 is tallied."""
    i = wp.tid()
    key = path_key(rp.seed, i, 0)
    d = wp.vec3(wp.sqrt(wp.max(1.0 - mu0 * mu0, 0.0)), -mu0, 0.0)
    y = wp.float32(0.0)
    beta = wp.vec3(1.0)
    tally = wp.vec3(0.0)
    for event in range(max_events):
        base = event * DIMS
        t = free_flight(rp, rand01(key, base), rand01(key, base + 1))
        if d[1] > 0.0 and y + t * d[1] >= 0.0:
            t_out = -y / d[1]
            tr = exp3(rp.extinction, t_out)
            tally = wp.cw_mul(beta, tr) / wp.max(mean3(tr), 1.0e-30)
            break
        tr = exp3(rp.extinction, t)
        beta = wp.cw_mul(beta, wp.cw_mul(rp.scattering, tr)) / wp.max(
            mean3(wp.cw_mul(rp.extinction, tr)), 1.0e-30)
        y = y + t * d[1]
        w, _pdf, ph_w = phase_sample(rp, d, rand01(key, base + 13), rand01(key, base + 14),
                                     rand01(key, base + 15), rand01(key, base + 16))
        beta = wp.cw_mul(beta, ph_w)
        d = w
        if event >= RR_AFTER:
            survive = wp.min(max3(beta), RR_MAX)
            if rand01(key, base + 8) >= survive:
                break
            beta = beta / survive
    out[i] = tally


def _vec3_array(a, device) -> wp.array:
    return wp.array(np.ascontiguousarray(np.asarray(a, dtype=np.float32).reshape(-1, 3)),
                    dtype=wp.vec3, device=device)


def interface_eval_np(n, cov, ior: float, wo, wi, device="cpu") -> tuple[np.ndarray, np.ndarray]:
    """`interface_eval` for arrays (N, 3) of normals and directions: (f, pdf), each (N,)."""
    n, wo, wi = (np.broadcast_to(np.asarray(x, dtype=np.float32), np.broadcast_shapes(
        np.shape(n), np.shape(wo), np.shape(wi))) for x in (n, wo, wi))
    count = n.shape[0]
    f = wp.empty(count, dtype=float, device=device)
    pdf = wp.empty(count, dtype=float, device=device)
    wp.launch(_interface_eval_kernel, dim=count,
              inputs=[_vec3_array(n, device), wp.vec3(*np.asarray(cov, np.float32)),
                      float(ior), _vec3_array(wo, device), _vec3_array(wi, device), f, pdf],
              device=device)
    return f.numpy(), pdf.numpy()


def interface_sample_np(n, cov, ior: float, wo, u, smooth: bool = False, device="cpu"):
    """`interface_sample` for arrays: n, wo (N, 3) or (3,), u (N, 3) uniforms; returns
    (wi (N, 3), weight (N,), pdf (N,), kind (N,): 0 lost, 1 reflected, 2 transmitted)."""
    u = np.asarray(u, dtype=np.float32).reshape(-1, 3)
    count = u.shape[0]
    n = np.broadcast_to(np.asarray(n, dtype=np.float32), (count, 3))
    wo = np.broadcast_to(np.asarray(wo, dtype=np.float32), (count, 3))
    wi = wp.empty(count, dtype=wp.vec3, device=device)
    weight = wp.empty(count, dtype=float, device=device)
    pdf = wp.empty(count, dtype=float, device=device)
    kind = wp.empty(count, dtype=wp.int32, device=device)
    wp.launch(_interface_sample_kernel, dim=count,
              inputs=[_vec3_array(n, device), wp.vec3(*np.asarray(cov, np.float32)),
                      float(ior), int(bool(smooth)), _vec3_array(wo, device),
                      _vec3_array(u, device), wi, weight, pdf, kind], device=device)
    return wi.numpy(), weight.numpy(), pdf.numpy(), kind.numpy()


def medium_params(medium: MediumRGB, seed: int = 0) -> RefParams:
    """A `RefParams` holding only ``medium`` (for the medium's own kernels and tests)."""
    rp = RefParams()
    a = np.asarray(medium.absorption, dtype=np.float64)
    b = np.asarray(medium.scattering, dtype=np.float64)
    rp.absorption = wp.vec3(*a.astype(np.float32))
    rp.scattering = wp.vec3(*b.astype(np.float32))
    rp.extinction = wp.vec3(*(a + b).astype(np.float32))
    rp.molecular_fraction = wp.vec3(*np.asarray(medium.molecular_fraction, np.float32))
    rp.particle_g = wp.vec3(*np.asarray(medium.particle_g, np.float32))
    rp.molecular_k = float(medium.molecular_anisotropy)
    rp.seed = int(seed)
    return rp


def medium_reflectance(medium: MediumRGB, mu0: float = 1.0, photons: int = 200_000,
                       seed: int = 0, max_events: int = 4096, device="cpu") -> np.ndarray:
    """Irradiance reflectance R = E_u / E_d of a semi-infinite ``medium`` (no interface)
    for a collimated beam entering at cos(nadir angle) ``mu0``, by the integrator's own
    free-flight and phase sampling (RGB)."""
    out = wp.zeros(int(photons), dtype=wp.vec3, device=device)
    wp.launch(_medium_reflectance_kernel, dim=int(photons),
              inputs=[medium_params(medium, seed), float(mu0), int(max_events), out],
              device=device)
    return out.numpy().astype(np.float64).mean(axis=0)


# ----------------------------------------------------------------------------- host


@dataclass(frozen=True)
class MediumRGB:
    """The water as the reference sees it, per linear-sRGB channel."""

    absorption: tuple[float, float, float]
    """a [1/m]"""
    scattering: tuple[float, float, float]
    """b [1/m]"""
    molecular_fraction: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Share of b with the molecular phase function [1]; the rest is Henyey-Greenstein."""
    particle_g: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Henyey-Greenstein asymmetry of the particles [1]."""
    molecular_anisotropy: float = 0.835
    """k of the molecular phase function 1 + k cos^2 (Morel 1974) [1]."""


MOREL_SCATTERING_500 = 0.00288
"""Pure sea water scattering at 500 nm [1/m] (Morel 1974); fallback only."""
MOREL_EXPONENT = 4.32
"""b ~ lambda^-4.32 (Morel 1974); fallback only."""
FALLBACK_WAVELENGTHS_NM = (600.0, 550.0, 460.0)
"""Representative wavelengths of R, G, B for the fallback medium [nm]."""


def medium_from_config(cfg: Config) -> MediumRGB:
    """The medium of ``cfg.water``: `optics.water_medium` (absorption of pure water and
    chlorophyll, scattering of sea water and particles, their phase functions), or, where
    that is not available, the pure-water absorption fit and Morel's (1974) pure sea water
    scattering at representative wavelengths."""
    from oceanwarp.render import optics

    fn = getattr(optics, "water_medium", None)
    if fn is not None:
        m = fn(cfg.water)
        return MediumRGB(tuple(m.absorption), tuple(m.scattering), tuple(m.molecular_fraction),
                         tuple(m.particle_g), float(m.molecular_anisotropy))
    if cfg.water.absorption is not None:
        a = tuple(float(x) for x in cfg.water.absorption)
    else:
        a = tuple(float(x) for x in optics.effective_absorption_rgb())
    b = tuple(MOREL_SCATTERING_500 * (wl / 500.0) ** -MOREL_EXPONENT
              for wl in FALLBACK_WAVELENGTHS_NM)
    return MediumRGB(a, b)


def microfacet_covariance(frame: OceanFrame, roughness: float) -> np.ndarray:
    """(var_xx, var_zz, cov_xz) of the microfacet slopes [1]: the spectrum's slopes above
    the grid's Nyquist wavenumber k = pi N / (smallest patch) (the frame's covariance
    table, else half its total variance on each axis) plus ``water.roughness``, a Beckmann
    alpha (slope variance alpha^2 / 2 per axis, as the fast path's `lobes`)."""
    k = math.pi * frame.fields.shape[1] / min(frame.patch_sizes)
    cov = np.zeros(3)
    rows = [r for r in getattr(frame, "unresolved_slope_covariance", ()) or () if r[0] > 0]
    if rows:
        ks = np.log([r[0] for r in rows])
        for j in range(3):
            cov[j] = np.interp(math.log(k), ks, [r[1 + j] for r in rows])
    else:
        pairs = [p for p in frame.unresolved_slope_variance or () if p[0] > 0]
        if pairs:
            total = np.interp(math.log(k), np.log([p[0] for p in pairs]), [p[1] for p in pairs])
            cov[0] = cov[1] = 0.5 * total
    alpha = float(roughness)
    cov[0] += 0.5 * alpha * alpha
    cov[1] += 0.5 * alpha * alpha
    cov[0] = max(cov[0], 0.0)
    cov[1] = max(cov[1], 0.0)
    # Keep the covariance positive definite.
    lim = 0.999 * math.sqrt(cov[0] * cov[1])
    cov[2] = min(max(cov[2], -lim), lim)
    return cov


def refracted_sun(sun_dir, ior: float) -> np.ndarray:
    """Unit direction in the water toward the sun refracted by a level sea (up) [1]:
    (l_x / n, sqrt(1 - (1 - l_y^2) / n^2), l_z / n), Snell's law."""
    l = np.asarray(sun_dir, dtype=np.float64)
    mu = math.sqrt(max(1.0 - (1.0 - float(l[1]) ** 2) / ior**2, 0.0))
    out = np.array([l[0] / ior, mu, l[2] / ior])
    return (out / np.linalg.norm(out)).astype(np.float32)


def slope_bound(frame: OceanFrame) -> float:
    """The march's bound S on the surface's world slope (`SLOPE_MARGIN` times the sum over
    cascades of each one's largest texel slope, at most `SLOPE_CAP`)."""
    c = frame.fields.shape[0]
    out = wp.zeros(c, dtype=float, device=frame.device)
    n = frame.fields.shape[1]
    wp.launch(_slope_extremes, dim=(c, n, n), inputs=[frame.fields, out], device=frame.device)
    return float(min(SLOPE_MARGIN * float(out.numpy().sum()), SLOPE_CAP))


class ReferenceRenderer(Renderer):
    """The reference integrator behind the `Renderer` interface (``render``, ``display``,
    ``display_metadata``): the same sky, objects and display, path-traced beauty.

    Args beyond `Renderer`'s: ``samples`` (default ``render.reference_samples``),
    ``bounces`` (``render.reference_bounces``), ``seed`` (``render.reference_seed``),
    ``medium`` (a `MediumRGB`; default `medium_from_config`), ``aureole_share`` (of
    `scatter_sample`; default `AUREOLE_SHARE`: it changes the noise, not the mean).
    """

    def __init__(self, cfg: Config, device: str = "cpu", threads: int | None = None,
                 samples: int | None = None, bounces: int | None = None,
                 seed: int | None = None, medium: MediumRGB | None = None,
                 aureole_share: float = AUREOLE_SHARE):
        super().__init__(cfg, device=device, threads=threads)
        if not 0.0 <= aureole_share < 1.0:
            raise ValueError(f"aureole_share must be in [0, 1), got {aureole_share}")
        self.aureole_share = float(aureole_share)
        r = cfg.render
        self.samples = int(samples if samples is not None else r.reference_samples)
        self.bounces = int(bounces if bounces is not None else r.reference_bounces)
        self.seed = int(seed if seed is not None else r.reference_seed)
        if self.samples < 1 or self.bounces < 1:
            raise ValueError("samples and bounces must be >= 1")
        self.medium = medium if medium is not None else medium_from_config(cfg)
        self._ref_accum = wp.zeros((self.height, self.width), dtype=wp.vec3d,
                                   device=self.device)

    def reference_params(self, frame: OceanFrame, t: float) -> tuple:
        """(CameraParams, RefParams) of ``frame`` at time ``t``."""
        if frame.fields.device != self.device:
            raise ValueError(f"frame lives on {frame.fields.device}, renderer on {self.device}")
        cfg = self.cfg
        self.objects.update(frame)
        cam = camera.camera_params(cfg.camera, self.width, self.height, t)
        c = frame.fields.shape[0]
        bounds = surface_bounds(frame)
        lo, hi = bounds.slab(c)
        rp = RefParams()
        rp.patches = patch_vector(frame)
        rp.cascades = int(c)
        rp.h_min = float(lo)
        rp.h_max = float(hi)
        rp.slope_bound = slope_bound(frame)
        rp.max_distance = float(cfg.render.max_distance)
        rp.step_rel = float(STEP_PIXELS * cam.pixel_angle)
        rp.max_steps = MAX_STEPS
        depth = cfg.ocean.depth
        rp.depth = float(depth) if math.isfinite(depth) else -1.0
        w = cfg.water
        rp.ior = float(w.ior)
        cov = microfacet_covariance(frame, w.roughness)
        rp.slope_cov = wp.vec3(*cov.astype(np.float32))
        rp.smooth = int(cov[0] + cov[1] < SMOOTH_VARIANCE)
        env = self.env
        sp = env.params
        rp.sun_dir = sp.sun_dir
        rp.sun_disk = sp.sun_disk_color
        rp.sun_radius = float(sp.sun_angular_radius)
        rp.sun_cap = 2.0 * math.sin(0.5 * float(sp.sun_angular_radius)) ** 2
        rp.sun_limb = float(sp.sun_limb_darkening)
        rp.sun_water = wp.vec3(*refracted_sun(np.array([sp.sun_dir[k] for k in range(3)]),
                                              float(w.ior)))
        rp.aureole_share = self.aureole_share
        disk = np.array([sp.sun_disk_color[k] for k in range(3)])
        rp.sun_on = int(bool(np.any(disk > 0.0)))
        mp = medium_params(self.medium)
        rp.absorption = mp.absorption
        rp.scattering = mp.scattering
        rp.extinction = mp.extinction
        rp.molecular_fraction = mp.molecular_fraction
        rp.particle_g = mp.particle_g
        rp.molecular_k = mp.molecular_k
        rp.seabed_albedo = wp.vec3(*w.seabed_albedo)
        rp.foam_color = wp.vec3(*w.foam_color)
        rp.foam_roughness = float(w.foam_roughness)
        rp.bounces = self.bounces
        rp.seed = self.seed
        origin = np.array([cam.origin[0], cam.origin[1], cam.origin[2]], dtype=np.float64)
        if lo <= origin[1] <= hi:
            h_eye = float(heights_at(frame, origin[0:1], origin[2:3], iterations=8)[0])
            rp.side = 1.0 if origin[1] >= h_eye else -1.0
        else:
            rp.side = 1.0 if origin[1] > hi else -1.0
        return cam, rp

    def _reference_band(self, cam, rp, frame, row0: int, rows: int, row_step: int) -> None:
        objs = self.objects
        for s0 in range(0, self.samples, SAMPLE_CHUNK):
            s1 = min(s0 + SAMPLE_CHUNK, self.samples)
            wp.launch(reference_kernel, dim=(rows, self.width),
                      inputs=[cam, rp, self.env.table, frame.fields, frame.foam, objs.array,
                              objs.count, row0, row_step, s0, s1, self._ref_accum],
                      device=self.device)

    def render_device(self, frame: OceanFrame, t: float) -> wp.array:
        """The path-traced image on the renderer's device (H x W vec3)."""
        cam, rp = self.reference_params(frame, t)
        for kernel in (reference_kernel, mean_kernel):
            wp.load_module(kernel.module, device=self.device)
        self._ref_accum.zero_()
        parallel.run_all([functools.partial(self._reference_band, cam, rp, frame, *band)
                          for band in self._bands], "reference render", inline=False)
        wp.launch(mean_kernel, dim=(self.height, self.width),
                  inputs=[self._ref_accum, wp.float64(1.0 / self.samples), self._out],
                  device=self.device)
        return self._out


def render_reference(cfg: Config, frame: OceanFrame, t: float = 0.0, spp: int | None = None,
                     seed: int | None = None, device: str = "cpu", *,
                     medium: MediumRGB | None = None, bounces: int | None = None,
                     threads: int | None = None,
                     aureole_share: float = AUREOLE_SHARE) -> np.ndarray:
    """The reference image (H x W x 3 float32, linear, E0/sr) of ``frame`` at time ``t``
    [s] with ``spp`` paths per pixel (default ``render.reference_samples``) and random
    ``seed`` (default ``render.reference_seed``)."""
    r = ReferenceRenderer(cfg, device=device, threads=threads, samples=spp, bounces=bounces,
                          seed=seed, medium=medium, aureole_share=aureole_share)
    return r.render(frame, t)


__all__ = ["MediumRGB", "RefParams", "ReferenceRenderer", "interface_eval", "interface_eval_np",
           "interface_sample", "interface_sample_np", "medium_from_config", "medium_params",
           "medium_reflectance", "microfacet_covariance", "reference_kernel",
           "render_reference"]
