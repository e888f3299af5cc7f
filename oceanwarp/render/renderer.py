"""The renderer: an `OceanFrame` and a time in, a linear scene-referred RGB image out.

`Renderer(cfg, device, threads)` allocates everything once; `render(frame, t)` marches
the primary rays (`march`), shades them here and returns H x W x 3 float32 linear
sRGB in the sky model's units (irradiance 1.0 = the extraterrestrial solar
illuminance, see `sky`); `display(linear)` applies exposure and the display transform
(OpenColorIO, or the built-in tonemaps without a config: `colour.Display`).

Shading of a water hit (every coefficient from the config; v toward the eye, l toward
the sun, n the shading normal):

- Shading normal: the exact normal of the *filtered* surface, from a trilinear sample of
  every cascade's `FieldPyramid` with a footprint of ``render.normal_filter`` pixel
  footprints along the view on the sea, t x pixel angle / |d.y| (the long axis of the
  footprint). Waves finer than the footprint are averaged away instead of shimmering.
- Roughness: the slopes the shading normal no longer holds -- those above
  k = min(pi / footprint, grid Nyquist) -- are Gaussian (Cox and Munk 1954): an
  anisotropic Beckmann lobe with the spectrum's own slope covariance above k
  (``frame.unresolved_slope_covariance``: var_xx, var_zz, cov_xz; Bruneton, Neyret and
  Holzschuch 2010) plus ``water.roughness``, a Beckmann alpha of slopes finer than the
  spectrum (per-axis variance alpha^2 / 2). Those ripples ride on the filtered waves,
  whose horizontal displacement crowds them together near crests and spreads them in
  troughs: the lobe's covariance is carried from the grid into the world by the filtered
  sample's Jacobian A = I + grad D, A^-1 Sigma A^-1 (`sampling.world_slope_covariance`;
  the reference integrator's lobe likewise). Far away the sea becomes a stable glossy BRDF.
- Interface: that lobe with height-correlated Smith masking (Beckmann's erf Lambda) and
  exact dielectric Fresnel (``water.ior``); no Lambert term (`lobes`, `brdf`).
- Sun: the lobe's glitter times the sun's irradiance, widened by the sun's finite disk
  (``sun.angular_diameter``: a disk of radius r moves the half vector by up to r / 2,
  per-axis slope variance r^2 / 16): Cox and Munk's E F p(zx, zz) / (4 cos(theta_v)
  cos^4(beta)) (`lobes.glitter`).
- Sky reflection: the sky integrated over the lobe, from tables pre-integrated once per
  renderer (`lobes.reflected_sky`): the directional albedo A(n.v, alpha_v) times the
  lobe-mean sky around the mirror direction about the filtered normal, alpha_v the lobe's
  roughness in the plane of incidence; a mirror direction below the horizon sees the sea
  (the mirrored sky times the flat sea's Fresnel). 1 - A enters the water. Other waves
  block the mirror ray (`_sea_blocking`): those the shading normal holds by Smith's
  height-dependent masking C(h)^Lambda (a trough's rays meet the next crest), those the
  lobe stands for by a per-view table measured on the frame's displaced surface
  (`blocking`); a blocked ray sees the rough sea at its elevation. The rays the lobe's
  own masking takes, and those it reflects below the horizon, meet the next waves: the
  tables also hold the sun's glitter of the whole sea seen from them (`lobes.SeaGlitter`;
  with the sun ahead, the brightest thing a low ray meets), so the tables are built per
  sky, sun and spectrum, on the first frame.
- Body: the optically deep water's upwelling light from its inherent optical properties
  (`optics.water_medium`: pure water, Pope and Fry 1997, and sea water, Morel 1974;
  chlorophyll ``water.chlorophyll`` with Bricaud et al. 1998 absorption, Morel and
  Maritorena 2001 scattering, CDOM ``water.cdom_ratio``). Spectrally on the host: u =
  b_b / (a + b_b), rrs = L_u(0-) / E_d(0-) = 0.0949 u + 0.0794 u^2 (Gordon et al. 1988),
  the light the surface returns 1 / (1 - 1.7 rrs) (Lee et al. 2002), integrated under
  D65 into linear sRGB (`optics.water_body_rrs_spectral_rgb`): that is the body of the
  zenith sun, `WaterMedium.body_rrs` of the RGB-equivalent medium the reference
  integrator transports (its scattering fitted so). Per pixel (1 - F) times
  L_u / n^2 = rrs E_d(0-) / n^2, E_d(0-) = E_sun max(l.y, 0) (1 - F_sun) + E_sky (1 - F_sky),
  F_sun the flat sea's Fresnel for the sun, F_sky its hemispherical albedo, E_sky the
  sky's irradiance on a horizontal surface (integrated once per renderer). Toward a
  refracted view of cosine mu_v each source arriving at cosine mu_i (the refracted sun;
  the sky's irradiance-weighted 0.86) is weighted by (mu_i + 1) / (mu_i + mu_v), single
  scattering's path-length factor, and by `optics.body_gain` (the medium's phase
  functions send back more of low light, fitted to a Monte Carlo of the medium); the sun
  adds single scattering's azimuth structure of the molecular and the Henyey-Greenstein
  particle phase functions (`_body`, `optics.body_azimuth_amplitudes`). Held to the
  independent Monte Carlo (tests/test_water_optics.py, 6 % on the view mean) and to the
  reference integrator (tests/test_fast_vs_reference_body.py, 10 %).
  Artistic, on top and off by default: the Atlas 2019 terms
  [k1 H max(0, l.-v)^p1 (0.5 - 0.5 l.n)^p2 + k2 max(0, v.n)^p3] Css E_sun
  / (1 + Lambda(l)) + k3 Css (max(0, n.l) E_sun + E_sky),
  k1..k3 = ``water.sss_crest``, ``sss_view``, ``sss_ambient`` (0 by default), p1..p3 =
  ``water.sss_crest_power``, ``sss_back_power``, ``sss_view_power``,
  Css = ``water.scatter_color``, H = clamp(height ``water.sss_height_scale``, 0, 1).
- Refraction: where ``ocean.depth`` is finite, the view ray refracted by Snell's law
  reaches the seabed after d metres; T = exp(-(a + b_b) d) (a = ``water.absorption`` or the
  medium's band-effective absorption, b_b its backscattering: forward-scattered light goes
  on, Gordon's quasi-single scattering) blends the deep body toward the seabed (albedo
  ``water.seabed_albedo``, lit by the refracted sun and the sky through the same column).
  Deep water (the default) is the deep body.
- Foam: coverage from ``frame.foam`` (filtered like the normal), a diffuse look with
  albedo ``water.foam_color`` (`brdf.object_brdf`, roughness ``water.foam_roughness``,
  diffuse roughness ``water.foam_diffuse_roughness`` (Oren-Nayar, `brdf.eon_diffuse`),
  under the sun and the sky), mixed over the water by coverage.
- Shadows: with ``water.shadows``, a shadow ray toward the sun against the scene objects
  (penumbra of the sun disk).
- Aerial perspective: the in-scattering and transmittance of the air from the eye to the
  hit, from the sky model's table over (distance, elevation, azimuth from the sun)
  (`environment.AerialPerspective`; ``sky.aerial_perspective``).

Sky pixels show the sky model (`environment`) and the sun disk. A sample whose footprint
(`camera.sample_footprint`) straddles the horizon of the flat sea (d.y = 0) mixes the
sky and the far sea, the mean plane as ``HIT_FAR``, each seen in the middle of its part
of the footprint, by the footprint's exact coverage (`camera.horizon_split_in_pixel`:
the footprint clipped to its pixel, whose box integral it is a part of): not the
march's hit or miss of far crests, which a last-bit change of the build flips. With the
eye inside the march slab a crest that the march hits there is kept (``horizon`` 1).
Objects are shaded with `brdf.object_brdf` under the sun (with shadows between objects)
plus sky and sea ambient.
A camera under the water (`water_view_below`, `water_below_terms`) sees:

- The water's own light along the view ray, t metres from depth z (to the surface, or
  without end): `water_radiance`, L_s(z, w) - exp(-c'' t) L_s(z', w) of the scattered
  light field L_s of the plane-parallel sea (`water_light.solve`: successive orders of
  scattering, the particles' forward peak truncated at an 8-degree cone, their
  Henyey-Greenstein phase function exact beyond it, molecules by Morel 1974), which is
  exact along any ray of a horizontally uniform medium. Its light: the sun and the sky
  refracted by every slope of the sea (Gaussian, the frame's total slope covariance,
  Cox and Munk 1954; Gauss-Hermite rules with Smith's shadowing,
  `water_light.refracted_beams`), solved once per sea and sky (1.6 s on two cores).
- The sun's glow (`water_glow`): the light of the truncated forward peak, after a
  Poisson number n of such scatterings (mean tau / (1 - exp(-tau)), tau = f b_p z /
  mu) spread about the beam by n of the peak's deflections in a row
  (`water_light.peak_table`); what comes straight through from the sun is then
  exp(-c t) (c = a + b).
- The surface from below through the lobe of the unresolved slopes (`surface_below_terms`:
  the lobe's albedo from inside, pre-integrated, exact Fresnel and TIR): Snell's
  window n^2 (1 - F) x the sky refracted out (radiance in water is n^2 that in air),
  the water's light reflected, totally beyond the critical angle asin(1 / n), and the
  sun through the rough BTDF (Walter et al. 2007), all seen through exp(-c'' t).
Held to the reference integrator region by region (tests/test_fast_vs_reference_under.py).

Threads: on the CPU, ``threads`` Python threads each march and shade every T-th row
(interleaved rows balance the costly rows near the horizon; a CPU launch is one serial
loop and releases the GIL). Every pixel is computed by the same code whatever the split,
so the image is bit-identical for any thread count. Display: `display` adds
`DAYLIGHT_EXPOSURE_EV` (a sunny-16 camera) to ``render.exposure``.

Render passes (`passes.PassRenderer`) re-shade the same hits term by term in their own
module, after this module's kernel: a change to the shading maths here must be mirrored
in `passes.water_terms` / `passes.pass_kernel` (tests/test_passes.py checks the sum).
"""

from __future__ import annotations

import functools
import math
import os

import numpy as np
import warp as wp

from oceanwarp.ocean.frame import OceanFrame, vec8
from oceanwarp.ocean.sampling import (
    P_FOAM,
    FieldPyramid,
    heights_at,
    patch_vector,
    sample_level,
    sample_normal,
    world_slope_covariance,
)
from oceanwarp.render import (
    adaptive,
    blocking,
    brdf,
    camera,
    colour,
    lobes,
    march,
    scene,
    sky,
    water_light,
)
from oceanwarp.render.bounds import surface_bounds
from oceanwarp.render.environment import (  # noqa: F401 (re-exported: passes, tests)
    SKY_IRRADIANCE_SAMPLES,
    SKY_TABLE,
    AerialPerspective,
    Environment,
    aerial_apply,
    aerial_lookup,
    below_horizon,
    sky_lookup,
    sky_table_direction,
)
from oceanwarp.render.optics import particle_azimuth_structure
from oceanwarp.schema import Config
from oceanwarp.util import parallel, table_cache, warp_runtime
from oceanwarp.util.trig import acos_poly

CPU_FLAGS = warp_runtime.cpu_flags("-march=native -ffp-contract=fast")
"""CPU compiler flags of the shading kernels: host CPU features with LLVM's default
inlining (Warp's higher thresholds measured about 10 % slower here; see `march`) plus
fused multiply-adds. The device functions of the above-water path that take `ShadeParams`
(1.2 kB) or a table struct are forced inline instead (``@wp.func(inline=True)``): Warp
passes structs by value, and each out-of-line call copied the struct onto the stack;
inlined, the 1080p frame's shading took 6.5 % less time (min of 6 frames, one thread,
three alternating runs: 722-726 against 772-778 thread-ms)."""
wp.set_module_options({"enable_backward": False, "cpu_compiler_flags": CPU_FLAGS})

DAYLIGHT_EXPOSURE_EV = math.log2(sky.SOLAR_ILLUMINANCE_LUX / (1.2 * 2.0**15))
"""Exposure [EV] that `display` adds to ``render.exposure``: a sunny-16 daylight camera
(EV100 = 15, saturation luminance 1.2 x 2^15 cd/m^2) maps that luminance to 1.0 before
the tonemap. The linear images stay in the sky model's units (1.0 = E0 per sr)."""
VARIANCE_TABLE = 64
"""Entries of the unresolved slope variance table, uniform in log2 k."""
FOAM_MIN = wp.constant(1.0e-3)
"""Foam coverage below which the foam layer is skipped [1]."""
FOG_MIN = wp.constant(1.0e-3)
"""Fog optical depth below which aerial perspective is skipped [1]."""
FACING_MIN = wp.constant(0.02)
"""Smallest n.v of a shading normal: a filtered normal facing away is bent toward v."""
MASKING_A_MAX = wp.constant(2.5)
"""Smith's a = cot(theta) / alpha of a mirror ray beyond which the resolved waves block
none of it (`_sea_blocking`): Lambda(2.5) = 2e-5 [1]."""
MU_MAX2 = wp.constant(0.998)
"""Largest squared sine of a masked ray's elevation, r.y^2 (`_sea_blocking`) [1]."""
BLOCKING_AZIMUTH_DECIMALS = 3
"""The view azimuth is taken to this many decimals of a degree for the blend of the
far sea's blocking tables (`Renderer._update_blocking`): a camera that moves less than
that between frames keeps its table."""
GRAZING_MIN = wp.constant(0.02)
"""Floor on |d.y| in the footprint's elongation on the sea [1]."""
HORIZON_DIP_MIN = wp.constant(1.0e-7)
"""Floor on -d.y of the far sea seen in a footprint that straddles the horizon [1]."""
HORIZON_FAR = wp.constant(1000.0)
"""... and its distance at most this many ``render.max_distance`` (fog has long hidden it)."""
WATER_FAR = wp.constant(1.0e6)
"""Length [m] of a view ray under water that meets nothing (optically infinite)."""
WATER_TABLE_ZENITHS = 65
"""Rows of the in-water light tables (`water_light.solve`, `water_light.peak_table`), uniform in the
light direction's angle from the zenith over [0, pi]."""
WATER_TABLE_AZIMUTHS = 33
"""Columns, uniform in the azimuth from the refracted sun's over [0, pi]."""
FIELD_NODES = wp.constant(water_light.TAU_NODES)
"""Depth nodes per channel of `ShadeParams.water_field`."""
FIELD_INV_LOG_GROWTH = wp.constant(1.0 / math.log(water_light.TAU_GROWTH))
"""The node of optical depth tau: log(1 + tau s) FIELD_INV_LOG_GROWTH, s the channel's
`ShadeParams.water_tau_scale`."""
WINDOW_EDGE_Y = wp.constant(0.01)
"""Elevation (sine) of the sky direction read through facets at the edge of Snell's
window, where the mean facet's refraction grazes or fails [1]."""
"""... and its weights (numpy.polynomial.hermite_e.hermegauss(5), normalised) [1]."""


@wp.struct
class ShadeParams:
    """Everything the shading kernel reads besides the sky, camera and arrays."""

    sun_dir: wp.vec3
    sun_irradiance: wp.vec3
    """Normal irradiance of the sun at sea level [E0]."""
    sun_sigma2: float
    """Per-axis slope variance added to the sun's lobe for its disk [1]."""
    tan_sun_radius: float
    cos_sun_radius: float
    sky_irradiance: wp.vec3
    """Irradiance of the sky on a horizontal surface [E0]."""
    ior: float
    sun_fresnel: float
    """Fresnel reflectance of the flat sea for the sun [1]."""
    seabed_albedo: wp.vec3
    fresnel_albedo: float
    """Cosine-weighted hemispherical mean of the water's Fresnel reflectance [1]."""
    alpha: float
    """Beckmann roughness ``water.roughness`` of the slopes finer than the spectrum holds
    (per-axis slope variance alpha^2 / 2, isotropic) [1]."""
    slope_cov: wp.array(dtype=wp.vec3)
    """(var_xx, var_zz, cov_xz) of the slopes above each k of the variance grid [1]."""
    lobes: lobes.LobeTables
    """The pre-integrated reflection of the sky by the rough surface (`lobes`)."""
    albedo_below: wp.array2d(dtype=float)
    """The rough surface's mean Fresnel over its visible facets seen from inside the water
    (total internal reflection F = 1; `lobes.inside_fresnel_table`), for an eye under
    water; a 2 x 2 placeholder above."""
    blocking: wp.array(dtype=wp.vec3)
    """Far-sea factor of the reflected sky per view elevation: the resolved waves' own
    visible faces and the next crests blocking their reflections (`blocking`) [1]."""
    absorption: wp.vec3
    """[1/m]"""
    attenuation: wp.vec3
    """a + b_b of the water [1/m]: the Beer-Lambert coefficient of the body's light along
    the column (forward-scattered light goes on; Gordon's quasi-single scattering)."""
    body_rrs: wp.vec3
    """L_u(0-) / (n^2 E_d(0-)) of the optically deep body [1/sr] (`optics.WaterMedium.body_rrs`)."""
    body_mu_sun: float
    """Cosine of the refracted sun under water [1]."""
    body_mu_sky: float
    """Irradiance-weighted mean cosine of the refracted sky under water [1]."""
    body_sun_gain: wp.vec3
    """`optics.body_gain` of the refracted sun: the medium's phase functions send back more
    of low light than the zenith sun's ``body_rrs`` [1]."""
    body_sky_gain: wp.vec3
    """... and of the sky's light (at ``body_mu_sky``) [1]."""
    body_sun_w: wp.vec3
    """Propagation direction of the refracted sun under water (down) [1]."""
    body_molecular: wp.vec3
    """b_w / c_2 x 3 k / (4 pi (3 + k)) per channel: the molecular single scattering's phase
    amplitude over its extinction [1/sr] (`optics.body_azimuth_amplitudes`)."""
    body_particle: wp.vec3
    """b_p / (a + b_b) per channel: the particles' scattering over Gordon's (1973) quasi-
    single-scattering extinction [1] (`_body`'s azimuth term)."""
    body_particle_g: wp.vec3
    """Henyey-Greenstein asymmetry of the particles per channel [1]."""
    body_particle_mean: wp.array(dtype=wp.vec3)
    """HG's mean over the azimuth for the refracted sun, per channel, at views up mu_v
    (`optics.azimuth_mean_table`) [1/sr]."""
    water_extinction: wp.vec3
    """c'' = a + b_w + (1 - f) b_p per channel [1/m]: the extinction of the medium with the
    particles' forward peak truncated (`water_light`), that the light field and the view
    ray decay with (`water_radiance`)."""
    water_peak: wp.vec3
    """f b_p: the particles' scattering into their truncated forward peak per channel
    [1/m] (`water_light.peak_split`: `water_glow`)."""
    water_sun_glow1: wp.array2d(dtype=wp.vec3)
    """The refracted sun's light spread by one forward-peak scattering, sum E_b P [E0/sr]
    over the light's direction, P the truncated peak of HG (`water_light.peak_table`)."""
    water_sun_glow3: wp.array2d(dtype=wp.vec3)
    """... by three in a row (`water_glow` interpolates in the mean order)."""
    water_sky_glow1: wp.array2d(dtype=wp.vec3)
    """The refracted sky's light spread by one forward-peak scattering [E0/sr]."""
    water_sky_glow3: wp.array2d(dtype=wp.vec3)
    """... by three."""
    water_mu_sky: float
    """Irradiance-weighted mean cosine under water of this sky's refracted light [1]
    (`water_light.sky_in_water`; 0.86 for a uniform sky, less where the sky is bright low)."""
    water_field: wp.array2d(dtype=float)
    """The scattered light field under water L_s(tau, w) [E0/sr] (`water_light.solve`):
    rows (channel, depth node, zenith), columns the azimuth; each channel on its own
    optical-depth nodes `water_light.tau_grid` (tau = c'' z)."""
    water_tau_scale: wp.vec3
    """(TAU_GROWTH - 1) / (TAU_FIRST x the channel's stretch, `water_light.channel_grid`):
    where optical depths fall on each channel's nodes [1]."""
    water_irradiance: wp.array2d(dtype=float)
    """Downwelling irradiance E_d [E0] per channel (rows) at the same nodes (columns):
    the light a seabed receives (`water_light.downwelling_irradiance`)."""
    scatter: wp.vec3
    k_crest: float
    k_view: float
    k_ambient: float
    crest_power: int
    back_power: int
    view_power: int
    height_scale: float
    height_sigma: float
    """Standard deviation of the sea's height [m]: sqrt(m0) of the spectrum
    (`_sea_blocking`)."""
    foam_color: wp.vec3
    foam_roughness: float
    foam_diffuse_roughness: float
    shadows: int
    aerial: AerialPerspective
    """The air between the eye and what it sees (`environment.aerial_apply`)."""
    depth: float
    """Water depth [m]; < 0 for infinitely deep."""
    normal_filter: float
    side: float
    """+1 camera above the water, -1 below."""
    cascades: int
    patches: wp.vec4
    log2_patches: wp.vec4
    """log2 of each cascade's patch size [log2 m]."""
    grid_n: int
    levels: int
    k_grid: float
    """Largest wavenumber the cascades hold [rad/m]."""
    var_log2k0: float
    var_inv_dlog2k: float
    var_count: int
    max_distance: float
    horizon: int
    """How footprints that straddle the flat world's horizon (d.y = 0) are resolved by
    coverage: 0 not at all (camera under water), 1 where the march missed (camera in
    the slab: a crest may rise above the horizon, and a hit is its silhouette), 2 always
    (camera above the slab: no crest rises above the horizon)."""
    footprint_px: float
    """Side of a pixel sample's square footprint [px] (`camera.sample_footprint`)."""


# ----------------------------------------------------------------------------- device


@wp.func(inline=True)
def sky_view(table: wp.array2d(dtype=wp.vec3), sp_sky: sky.SkyParams, cos_sun: float,
             d: wp.vec3):
    """What a primary ray that leaves the scene sees: the sky and the sun disk."""
    if d[1] < 0.0:
        return below_horizon(table, sp_sky, d)
    color = sky_lookup(table, d)
    if wp.dot(d, sp_sky.sun_dir) > cos_sun:
        color = color + sky.sun_radiance(d, sp_sky.sun_dir, sp_sky.sun_angular_radius,
                                         sp_sky.sun_disk_color, sp_sky.sun_limb_darkening)
    return color


@wp.func(inline=True)
def _slope_cov_above(sh: ShadeParams, k: float):
    """Slope covariance (var_xx, var_zz, cov_xz) [1] of the waves above wavenumber k, plus
    the isotropic ``water.roughness`` part: the Beckmann lobe of the shading (`lobes`)."""
    extra = 0.5 * sh.alpha * sh.alpha
    cov = wp.vec3(extra, extra, 0.0)
    if sh.var_count == 0:
        return cov
    if sh.var_count == 1:
        return cov + sh.slope_cov[0]
    x = (wp.log2(wp.max(k, 1.0e-12)) - sh.var_log2k0) * sh.var_inv_dlog2k
    x = wp.clamp(x, 0.0, float(sh.var_count - 1))
    i = wp.min(int(x), sh.var_count - 2)
    return cov + wp.lerp(sh.slope_cov[i], sh.slope_cov[i + 1], x - float(i))


@wp.func(inline=True)
def _sea_blocking(sh: ShadeParams, cov: wp.vec3, n: wp.vec3, v: wp.vec3, h: float):
    """Factor of the reflected sky for the reflected rays that other waves block, from a
    facet of shading normal ``n`` at height ``h`` [m] whose footprint leaves the slope
    covariance ``cov`` (grid frame, the water's roughness included) to the lobe; u the
    share of the spectrum's slope variance left to the lobe (1 far away, 0 where the
    shading normal holds the waves).

    - The waves the shading normal holds (share 1 - u): the mirror ray r leaves a point at
      height h of a surface of Gaussian heights and of the resolved slope covariance;
      Smith's height-dependent masking G = C(h)^Lambda keeps it (`brdf.
      smith_height_masking`: a trough's rays meet the next crest), Lambda at r's
      elevation widened by the lobe's spread of the reflected rays. A blocked ray sees the
      rough sea at r's elevation mirroring the sky toward r: the directional albedo of the
      whole spectrum's lobe at mu = r.y (as in `blocking`; the sea's dark body left out).
    - The waves the lobe stands for (share u): its own Smith G2 masks them as if heights
      and slopes were uncorrelated; the per-view table measured on the frame's displaced
      surface (`blocking`) corrects that, weighted by u^4 (measured with the term above:
      u^2 then reads 0.94 / 0.92 in the storm's mid sea and the away foreground, u^4
      0.96 / 0.95; tests/test_fast_vs_reference.py)."""
    if sh.var_count == 0:
        return wp.vec3(1.0)
    total = sh.slope_cov[0]
    extra = 0.5 * sh.alpha * sh.alpha
    factor = wp.vec3(1.0)
    if sh.blocking.shape[0] > 0:
        u = (cov[0] + cov[1] - 2.0 * extra) / wp.max(total[0] + total[1], 1.0e-12)
        u = wp.clamp(u, 0.0, 1.0)
        u2 = u * u
        factor = wp.vec3(1.0) + (blocking.blocking_ratio(sh.blocking, v[1]) - wp.vec3(1.0)) * (
            u2 * u2)
    r = brdf.reflect(v, n)
    if r[1] > 0.0 and sh.height_sigma > 0.0:
        resolved = wp.vec3(wp.max(total[0] + extra - cov[0], 0.0),
                           wp.max(total[1] + extra - cov[1], 0.0), total[2] - cov[2])
        s2 = brdf.slope_variance_along(r, resolved)
        # The lobe's slopes (deviation s_l along r) tilt the reflected rays by about 2 s_l
        # about r: the masking is evaluated at the elevation sqrt(r.y^2 + 4 s_l^2). At the
        # mirror elevation alone a far trough's grazing mirror ray under a wide lobe was
        # masked as if all its light left at that grazing angle: dark dashes along the
        # swell's troughs in the far sea of configs/default.yaml.
        mu2 = wp.min(r[1] * r[1] + 4.0 * brdf.slope_variance_along(r, cov), MU_MAX2)
        # Smith's a = cot(theta_r) / sqrt(2 s2); past MASKING_A_MAX nothing is blocked.
        if mu2 < (MASKING_A_MAX * MASKING_A_MAX) * 2.0 * s2 * (1.0 - mu2):
            g = brdf.smith_height_masking(brdf.beckmann_lambda(wp.sqrt(mu2), wp.sqrt(2.0 * s2)),
                                          h, sh.height_sigma)
            whole = wp.sqrt(total[0] + total[1] + 2.0 * extra)
            sea = lobes.rough_albedo(sh.lobes, r[1], whole)
            factor = factor * (g + (1.0 - g) * sea)
    return factor


@wp.func(inline=True)
def _filtered_surface(data: wp.array(dtype=vec8), offsets: wp.array(dtype=wp.int32),
                      sh: ShadeParams, x0: float, z0: float, footprint: float):
    """Summed trilinear sample of every cascade at grid point (x0, z0), and the foam.

    `sampling.sample_pyramid`, inlined: one log2 for all cascades (their levels differ by
    log2 of the patch ratios) and a single level where the footprint is below a texel.
    """
    s = vec8()
    clear = wp.float32(1.0)
    lod0 = wp.log2(wp.max(footprint * float(sh.grid_n), 1.0e-12))
    top_level = float(sh.levels - 1)
    for c in range(sh.cascades):
        lod = wp.clamp(lod0 - sh.log2_patches[c], 0.0, top_level)
        l0 = int(lod)
        frac = lod - float(l0)
        sc = vec8()
        for step in range(2):
            w = wp.where(step == 0, 1.0 - frac, frac)
            if step == 0 or frac > 0.0:
                lv = l0 + step
                n = sh.grid_n >> lv
                base = offsets[c * sh.levels + lv]
                sc = sc + sample_level(data, base, n, sh.patches[c], x0, z0) * w
        clear *= 1.0 - wp.clamp(sc[P_FOAM], 0.0, 1.0)
        s = s + sc
    return s, 1.0 - clear


@wp.func
def _ipow(x: float, n: int):
    """x^n for an integer n >= 0, by squaring (x^4 is (x^2)^2, as written out by hand)."""
    r = wp.float32(1.0)
    base = x
    e = n
    while e > 0:
        if e & 1 != 0:
            r = r * base
        e = e >> 1
        if e > 0:
            base = base * base
    return r


@wp.func(inline=True)
def _body(sh: ShadeParams, e_sun: wp.vec3, sun_cos: float, w_up: wp.vec3):
    """Upwelling radiance of the optically deep body just below the surface over n^2 (what
    (1 - F) carries out of the water) toward a refracted view ``w_up`` (the light's
    direction, up; cosine mu_v):
    rrs E_d(0-) / n^2, with E_d(0-) the sun's irradiance ``e_sun`` on the horizontal
    through the flat sea's 1 - F and the sky's through 1 - its hemispherical Fresnel
    albedo; each weighted by the path-length factor (mu_i + 1) / (mu_i + mu_v) of light
    arriving at cosine mu_i (single scattering's 1 / (mu_i + mu_v), 1 at nadir view where
    rrs holds) and by the medium's gain for light arriving at mu_i (`optics.body_gain`);
    that is the mean over the azimuth. The sun's part adds the azimuth structure of single
    scattering in a semi-infinite medium, for both phase functions:
    E_0 [b_w (p_w(psi) - <p_w>_phi) / c_2 + b_p (p_HG(psi) - <p_HG>_phi) / (a + b_b)]
    / (mu_s + mu_v), psi the scattering angle from the refracted sun to w_up, <.>_phi the
    mean over the azimuth (p_w ~ 1 + k cos^2: <cos^2 psi> = mu_s^2 mu_v^2 + (1 - mu_s^2)
    (1 - mu_v^2) / 2; HG's in closed form, `optics.henyey_greenstein_azimuth_mean`),
    a + b_b Gordon's (1973) quasi-single-scattering extinction and c_2 that of p_w's P_2
    structure under the particles' forward scattering (`optics.body_azimuth_amplitudes`).
    HG's lobe is darkest toward the anti-solar point: without its term Chl 1's green was
    11-15 % too bright there (tests/test_fast_vs_reference_body.py)."""
    mv = wp.clamp(w_up[1], 0.0, 1.0)
    f_sun = (sh.body_mu_sun + 1.0) / (sh.body_mu_sun + mv)
    f_sky = (sh.body_mu_sky + 1.0) / (sh.body_mu_sky + mv)
    e_d = wp.cw_mul(e_sun, sh.body_sun_gain) * (
        wp.max(sun_cos, 0.0) * (1.0 - sh.sun_fresnel) * f_sun) + wp.cw_mul(
        sh.sky_irradiance, sh.body_sky_gain) * ((1.0 - sh.fresnel_albedo) * f_sky)
    ms = sh.body_mu_sun
    cos_psi = wp.dot(sh.body_sun_w, w_up)
    mean_cos2 = ms * ms * mv * mv + 0.5 * (1.0 - ms * ms) * (1.0 - mv * mv)
    e_0 = e_sun * (wp.max(sun_cos, 0.0) * (1.0 - sh.sun_fresnel))
    structure = sh.body_molecular * (cos_psi * cos_psi - mean_cos2) + wp.cw_mul(
        sh.body_particle, particle_azimuth_structure(sh.body_particle_g, cos_psi,
                                                     sh.body_particle_mean, mv))
    azimuth = wp.cw_mul(structure, e_0) * (1.0 / (wp.max(ms + mv, 1.0e-3) * sh.ior * sh.ior))
    return wp.cw_mul(sh.body_rrs, e_d) + azimuth


@wp.func
def _deep_color(sh: ShadeParams, sun_cos: float):
    """Radiance of the optically deep body as it leaves the water toward the zenith, per
    1 - F (`_body` at nadir view)."""
    return _body(sh, sh.sun_irradiance, sun_cos, wp.vec3(0.0, 1.0, 0.0))


@wp.func
def _table_coord(sh: ShadeParams, w: wp.vec3):
    """Where the light direction ``w`` falls in the in-water tables' grid: (row, column,
    their fractions), shared by every table of one direction."""
    ne = sh.water_sun_glow1.shape[0]
    na = sh.water_sun_glow1.shape[1]
    sx = sh.body_sun_w[0]
    sz = sh.body_sun_w[2]
    sl = wp.sqrt(sx * sx + sz * sz)
    hl = wp.sqrt(w[0] * w[0] + w[2] * w[2])
    cos_phi = wp.float32(1.0)
    if sl > 1.0e-6 and hl > 1.0e-6:
        cos_phi = wp.clamp((w[0] * sx + w[2] * sz) / (sl * hl), -1.0, 1.0)
    x = acos_poly(w[1]) / wp.pi * float(ne - 1)
    y = acos_poly(cos_phi) / wp.pi * float(na - 1)
    i = wp.min(int(x), ne - 2)
    j = wp.min(int(y), na - 2)
    return wp.vec4(float(i), float(j), x - float(i), y - float(j))


@wp.func
def _table_at(tab: wp.array2d(dtype=wp.vec3), c: wp.vec4):
    """Bilinear value of an in-water table (vec3) at `_table_coord` ``c``."""
    i = int(c[0])
    j = int(c[1])
    fx = c[2]
    fy = c[3]
    return (tab[i, j] * (1.0 - fy) + tab[i, j + 1] * fy) * (1.0 - fx) + (
        tab[i + 1, j] * (1.0 - fy) + tab[i + 1, j + 1] * fy) * fx


@wp.func
def water_radiance(sh: ShadeParams, z: float, w: wp.vec3, t: float):
    """`_water_radiance_at` toward ``w`` (docstring there)."""
    return _water_radiance_at(sh, z, w, t, _table_coord(sh, w))


@wp.func
def _field_channel(sh: ShadeParams, ch: int, tau: float, c: wp.vec4):
    """One channel of `water_field` at optical depth ``tau`` toward `_table_coord` ``c``:
    linear between the depth nodes, bilinear in the angles; 0 below the last node."""
    kf = wp.log(1.0 + tau * sh.water_tau_scale[ch]) * FIELD_INV_LOG_GROWTH
    if kf > float(FIELD_NODES - 1) + 1.0e-3:  # below the last node (a bed's: on it)
        return 0.0
    kf = wp.min(kf, float(FIELD_NODES - 1))
    k = wp.min(int(kf), FIELD_NODES - 2)
    fk = kf - float(k)
    tab = sh.water_field
    ne = tab.shape[0] // (3 * FIELD_NODES)
    i = int(c[0])
    j = int(c[1])
    fx = c[2]
    fy = c[3]
    r = (ch * FIELD_NODES + k) * ne + i
    a = (tab[r, j] * (1.0 - fy) + tab[r, j + 1] * fy) * (1.0 - fx) + (
        tab[r + 1, j] * (1.0 - fy) + tab[r + 1, j + 1] * fy) * fx
    r = r + ne
    b = (tab[r, j] * (1.0 - fy) + tab[r, j + 1] * fy) * (1.0 - fx) + (
        tab[r + 1, j] * (1.0 - fy) + tab[r + 1, j + 1] * fy) * fx
    return a + (b - a) * fk


@wp.func
def _water_radiance_at(sh: ShadeParams, z: float, w: wp.vec3, t: float, c: wp.vec4):
    """Path radiance in the water [E0/sr]: the light scattered toward the eye along t
    metres of a view ray that starts at depth z [m] and sees light travelling along ``w``
    (the reverse of the view direction; t = WATER_FAR for a ray that ends nowhere);
    ``c`` = `_table_coord` of w.

    Exact in the plane-parallel medium of `water_light`: the scattered field L_s obeys
    the transfer equation along the ray, so the ray gathers L_s(z, w) - exp(-c'' t)
    L_s(z + t w.y, w) (the field where the ray ends, seen through the water between)."""
    z_end = wp.max(z + t * w[1], 0.0)
    out = wp.vec3(0.0)
    for ch in range(3):
        ce = sh.water_extinction[ch]
        v = _field_channel(sh, ch, ce * z, c)
        x = ce * t
        if x < 80.0:
            v = v - wp.exp(-x) * _field_channel(sh, ch, ce * z_end, c)
        out[ch] = wp.max(v, 0.0)
    return out


@wp.func
def _glow_weights(peak: float, z: float, mu: float, c: float):
    """(light scattered at least once by the forward peak at depth z, interpolation weight
    of the third order's table) of one channel: the light E exp(-c'' z / mu) (1 - exp(-tau))
    of tau = f b_p z / mu, its mean order n = tau / (1 - exp(-tau)) in [1, 3]."""
    tau = peak * z / mu
    if tau <= 1.0e-6:
        return 0.0, 0.0
    spread = 1.0 - wp.exp(-tau)
    order = tau / wp.max(spread, 1.0e-12)
    return wp.exp(-c * z / mu) * spread, wp.clamp(0.5 * (order - 1.0), 0.0, 1.0)


@wp.func
def _glow_kind(sh: ShadeParams, one: wp.vec3, three: wp.vec3, z: float, mu: float):
    """`water_glow` of one kind of light from its tables' values toward w."""
    out = wp.vec3(0.0)
    for i in range(3):
        e, u = _glow_weights(sh.water_peak[i], z, mu, sh.water_extinction[i])
        out[i] = e * (one[i] + (three[i] - one[i]) * u)
    return out


@wp.func
def water_glow(sh: ShadeParams, z: float, w: wp.vec3, c: wp.vec4):
    """The glow at depth z [m] toward the light direction ``w`` [E0/sr]: the light the
    particles scattered into their forward peak (the truncated share f of b_p,
    `water_light.peak_split`, which the solved medium sends on with the light), spread
    about each direction of the refracted sun and sky: after n such scatterings light is
    spread as n of the peak's deflections in a row (`water_light.peak_phase`); n is
    Poisson of mean tau = f b_p z / mu, the light scattered at least once
    E exp(-c'' z / mu) (1 - exp(-tau)) with mean order n = tau / (1 - exp(-tau)), between
    the tables of orders 1 and 3 (c'' the truncated medium's extinction, mu the sun's
    cosine under water or the sky's mean cosine);
    ``c`` = `_table_coord` of w."""
    mu_s = wp.max(sh.body_mu_sun, 1.0e-3)
    mu_k = wp.max(sh.water_mu_sky, 1.0e-3)
    sun = _glow_kind(sh, _table_at(sh.water_sun_glow1, c), _table_at(sh.water_sun_glow3, c),
                     z, mu_s)
    sky = _glow_kind(sh, _table_at(sh.water_sky_glow1, c), _table_at(sh.water_sky_glow3, c),
                     z, mu_k)
    return sun + sky


@wp.func
def water_view_below(sh: ShadeParams, eye_y: float, d: wp.vec3, t: float):
    """(transmittance, path radiance) of the water along a view ray from an eye at height
    ``eye_y`` [m] (< 0 under water) in direction d, t metres long; t < 0: the ray meets
    nothing, and ends at the mean plane y = 0 if it rises (else it never ends)."""
    z = wp.max(-eye_y, 0.0)
    length = t
    if t < 0.0:
        length = WATER_FAR
        if d[1] > 0.0:
            length = z / d[1]
    tr = _transmittance(sh.water_extinction, wp.min(length, WATER_FAR))
    c = _table_coord(sh, -d)
    return tr, _water_radiance_at(sh, z, -d, length, c) + water_glow(sh, z, -d, c)


@wp.func
def surface_below_terms(sh: ShadeParams, sky_table: wp.array2d(dtype=wp.vec3), n: wp.vec3,
                        cov: wp.vec3, v: wp.vec3, z: float):
    """(reflection, transmission of the sky, of the sun) of the surface seen from below
    [E0/sr], ``n`` the filtered normal (up), ``v`` toward the eye (down), z the depth of
    the point [m], through the Beckmann lobe of the unresolved slopes ``cov``: the lobe's
    mean Fresnel from inside over its visible facets F_lobe (exact Fresnel, total internal
    reflection F = 1; pre-integrated in ``sh.albedo_below``, anchored to the point Fresnel
    at alpha = 0) times the water's radiance toward the mirror direction of n
    (`water_radiance`, smooth in direction), and (1 - F_lobe) n^2 times the sky refracted
    out (radiance in water is n^2 that in air) in the mean facet's refracted direction,
    or at the window's edge in the horizon of the view's azimuth, where the facets tilted
    toward the eye still open the window. (A 5 x 5 Gauss-Hermite rule over the slopes,
    the first version, drew five stepped copies of the window's edge.) The sun: the
    rough dielectric BTDF (Walter et al. 2007, eq. 21) of the slope-space lobe widened
    by the sun disk, E_sun (i.h) |o.h| n^2 (1 - F) G2 D / (|o.n| (i.h + n o.h)^2)."""
    # The lobe's mean Fresnel from inside, pre-integrated (`albedo_below`) and anchored
    # to the exact point Fresnel at alpha = 0; the sky through the facets that transmit,
    # read in the mean facet's refracted direction (at the critical angle: the horizon
    # in the view's azimuth, where the tilted facets open the window).
    eta2 = sh.ior * sh.ior
    mu = wp.clamp(-wp.dot(v, n), 0.0, 1.0)
    alpha = wp.sqrt(wp.max(cov[0] + cov[1], 0.0))
    am = sh.lobes.alpha_max
    f_mean = brdf.fresnel_dielectric(-mu, sh.ior) + (
        lobes.albedo_lookup(sh.albedo_below, am, mu, alpha)
        - lobes.albedo_lookup(sh.albedo_below, am, mu, 0.0))
    f_mean = wp.clamp(f_mean, 0.0, 1.0)
    wt, ok = brdf.refract(v, n, sh.ior)
    out_dir = wt
    if not ok or wt[1] <= WINDOW_EDGE_Y:
        hz = wp.vec3(-v[0], 0.0, -v[2])
        hl2 = wp.length(hz)
        out_dir = wp.vec3(0.0, 1.0, 0.0)
        if hl2 > 0.0:
            out_dir = wp.normalize(hz * (1.0 / hl2) + wp.vec3(0.0, WINDOW_EDGE_Y, 0.0))
    trans = sky_lookup(sky_table, out_dir) * ((1.0 - f_mean) * eta2)
    r = brdf.reflect(v, -n)
    far = wp.where(r[1] < 0.0, WATER_FAR, 0.0)
    refl = water_radiance(sh, z, -r, far) * f_mean
    # The sun through the lobe.
    sun = wp.vec3(0.0)
    i = sh.sun_dir
    cos_i = wp.dot(i, n)
    cos_o = -wp.dot(v, n)
    h = -(i + v * sh.ior)
    hl = wp.length(h)
    if cos_i > 0.0 and cos_o > 0.0 and hl > 0.0:
        h = h / hl
        if h[1] < 0.0:
            h = -h
        ih = wp.dot(i, h)
        oh = wp.dot(v, h)
        denom = ih + sh.ior * oh
        if ih > 0.0 and oh < 0.0 and wp.abs(denom) > 1.0e-6:
            cs = cov + wp.vec3(sh.sun_sigma2, sh.sun_sigma2, 0.0)
            dd = brdf.beckmann_d_slope_space(h, n, cs)
            alpha = wp.sqrt(cs[0] + cs[1])
            g2 = brdf.beckmann_g2_height_correlated(cos_i, cos_o, alpha)
            f = brdf.fresnel_dielectric(ih, sh.ior)
            ft = ih * (-oh) * eta2 * (1.0 - f) * g2 * dd / (cos_o * denom * denom)
            sun = sh.sun_irradiance * ft
    return refl, trans, sun


@wp.func
def _face(n: wp.vec3, v: wp.vec3):
    """Bend a shading normal that faces away from ``v`` until n.v = FACING_MIN."""
    c = wp.dot(n, v)
    if c < FACING_MIN:
        return wp.normalize(n + (FACING_MIN - c) * v)
    return n


@wp.func(inline=True)
def _fog(sh: ShadeParams, sky_table: wp.array2d(dtype=wp.vec3), color: wp.vec3, d: wp.vec3,
         t: float):
    """Aerial perspective: ``color`` seen through t metres of air along d, from the sky
    model's table (`environment.aerial_apply`)."""
    return aerial_apply(sh.aerial, color, d, t)


@wp.func
def _transmittance(absorption: wp.vec3, path: float):
    """Beer-Lambert exp(-a d) per channel."""
    return wp.vec3(wp.exp(-absorption[0] * path), wp.exp(-absorption[1] * path),
                   wp.exp(-absorption[2] * path))


@wp.func
def _seabed(sh: ShadeParams, depth: float):
    """Radiance of a Lambertian seabed ``depth`` metres down, lit through the water column
    by the refracted sun and by the sky (entering at ~45 degrees)."""
    # The refracted sun's cosine under water; the flux through a horizontal interface
    # reaches the horizontal bed unchanged, less reflection and absorption.
    mu = wp.sqrt(wp.max(1.0 - (1.0 - sh.sun_dir[1] * sh.sun_dir[1]) / (sh.ior * sh.ior), 0.0))
    sun = wp.cw_mul(sh.sun_irradiance,
                    _transmittance(sh.attenuation, depth / wp.max(mu, 0.05)))
    sun = sun * (wp.max(sh.sun_dir[1], 0.0) * (1.0 - sh.sun_fresnel))
    sky_in = wp.cw_mul(sh.sky_irradiance, _transmittance(sh.attenuation, depth * 1.4142))
    return wp.cw_mul(sh.seabed_albedo, sun + sky_in * (1.0 - sh.fresnel_albedo)) * (1.0 / wp.pi)


@wp.func
def _bed_light(sh: ShadeParams, depth: float):
    """Radiance of the Lambertian seabed ``depth`` metres down seen from under water
    [E0/sr]: albedo / pi times the solved downwelling irradiance there (linear between
    each channel's nodes, the last where the bed lies below the grid)."""
    out = wp.vec3(0.0)
    for ch in range(3):
        kf = wp.log(1.0 + sh.water_extinction[ch] * depth * sh.water_tau_scale[ch]) * (
            FIELD_INV_LOG_GROWTH)
        kf = wp.min(kf, float(FIELD_NODES - 1))
        k = wp.min(int(kf), FIELD_NODES - 2)
        a = sh.water_irradiance[ch, k]
        out[ch] = a + (sh.water_irradiance[ch, k + 1] - a) * (kf - float(k))
    return wp.cw_mul(sh.seabed_albedo, out) * (1.0 / wp.pi)


@wp.func
def water_view_miss(sh: ShadeParams, eye_y: float, d: wp.vec3):
    """What a view ray from an eye under water at height ``eye_y`` [m] sees when it meets
    neither the surface nor an object [E0/sr]: the water's own light along it, and at a
    finite ``ocean.depth`` the seabed where it looks down, through the water between,
    lit by the solved field (`_bed_light`; the field itself is the deep sea's: the bed's
    light scattered back into the water is left out)."""
    if sh.depth > 0.0 and d[1] < 0.0:
        t_bed = (-sh.depth - eye_y) / d[1]
        if t_bed > 0.0:
            tr, path = water_view_below(sh, eye_y, d, t_bed)
            return path + wp.cw_mul(tr, _bed_light(sh, sh.depth))
    _tr, path = water_view_below(sh, eye_y, d, -1.0)
    return path


@wp.func
def foam_radiance(sh: ShadeParams, n: wp.vec3, v: wp.vec3, l: wp.vec3, e: wp.vec3):
    """Radiance of a full foam layer: its diffuse lobe under the sun (irradiance ``e``) and
    the sky (the lobe's directional albedo). Shared by the beauty and the passes."""
    foam_lit = brdf.object_brdf(n, v, l, sh.foam_color, sh.foam_roughness, 0.0,
                                sh.foam_diffuse_roughness)
    foam_sky = brdf.eon_diffuse_albedo(wp.dot(n, v), sh.foam_color,
                                       sh.foam_diffuse_roughness)
    return wp.cw_mul(foam_lit, e) + wp.cw_mul(foam_sky, sh.sky_irradiance) * (1.0 / wp.pi)


@wp.func(inline=True)
def shade_water(sh: ShadeParams, sky_table: wp.array2d(dtype=wp.vec3), data: wp.array(dtype=vec8),
                offsets: wp.array(dtype=wp.int32), table: wp.array(dtype=float),
                objects: wp.array(dtype=scene.ObjectParams), object_count: int,
                p: wp.vec3, x0: float, z0: float, d: wp.vec3, t: float, pixel_angle: float):
    """Radiance toward the eye of the water surface at ``p`` seen from above."""
    v = -d
    footprint = sh.normal_filter * t * pixel_angle / wp.max(wp.abs(d[1]), GRAZING_MIN)
    # The slopes the shading normal no longer holds: a Gaussian (Beckmann) lobe, carried
    # into the world by the filtered waves' displacement (`world_slope_covariance`: the
    # ripples a crest crowds together are steeper). Written out here and in
    # `water_below_terms`: as a shared call it cost the 1080p frame 6 % of its shading.
    s, foam = _filtered_surface(data, offsets, sh, x0, z0, footprint)
    k_cut = sh.k_grid
    if footprint > 0.0:
        k_cut = wp.min(wp.pi / footprint, sh.k_grid)
    grid_cov = _slope_cov_above(sh, k_cut)
    cov = world_slope_covariance(s, grid_cov)
    n = _face(sample_normal(s), v)
    alpha = wp.sqrt(cov[0] + cov[1])  # its isotropic Beckmann roughness

    l = sh.sun_dir
    e_sun = sh.sun_irradiance
    nl = wp.dot(n, l)
    nv = wp.dot(n, v)
    vis = wp.float32(1.0)
    if sh.shadows != 0 and object_count > 0:
        vis = scene.sun_visibility(objects, object_count, p, l, sh.tan_sun_radius, -1)
    e = e_sun * vis

    # Interface: the sun's glitter (lobe widened by the sun disk) and the sky integrated
    # over the lobe (pre-integrated tables); its albedo splits what is reflected from
    # what enters the water.
    spec = lobes.glitter(n, v, l, cov, sh.sun_sigma2, sh.ior) * e
    env, fresnel = lobes.reflected_sky(sh.lobes, n, v, cov, sh.ior)
    env = wp.cw_mul(env, _sea_blocking(sh, grid_cov, n, v, p[1]))

    # Body: the optically deep water's upwelling light from its IOPs, plus the artistic
    # Atlas crest scattering on top (off by default).
    height = wp.clamp(p[1] * sh.height_scale, 0.0, 1.0)
    toward_sun = wp.max(wp.dot(l, d), 0.0)
    back = 0.5 - 0.5 * nl
    crest = _ipow(toward_sun, sh.crest_power) * _ipow(back, sh.back_power)
    lobe = sh.k_crest * height * crest + sh.k_view * _ipow(nv, sh.view_power)
    wt, ok = brdf.refract(v, n, sh.ior)
    w_up = wp.vec3(0.0, 1.0, 0.0)
    if ok:
        w_up = -wt
    body = _body(sh, e, l[1], w_up) + wp.cw_mul(
        sh.scatter, lobe * e / (1.0 + brdf.smith_lambda(nl, alpha))
        + sh.k_ambient * (wp.max(nl, 0.0) * e + sh.sky_irradiance))
    if sh.depth > 0.0:
        # Finite depth: the refracted view ray reaches the seabed after `path`; Beer-Lambert
        # blends the deep colour toward the sunlit and skylit bed behind it.
        if ok and wt[1] < 0.0:
            depth = wp.max(p[1] + sh.depth, 0.0)
            path = depth / wp.max(-wt[1], 1.0e-3)
            bed = _seabed(sh, depth)
            tr = _transmittance(sh.attenuation, path)
            body = wp.cw_mul(body, wp.vec3(1.0) - tr) + wp.cw_mul(bed, tr)

    water = spec + env + body * (1.0 - fresnel)

    # Foam: a diffuse layer over the water.
    if foam > FOAM_MIN:
        foam_lit = foam_radiance(sh, n, v, l, e)
        water = water + (foam_lit - water) * foam
    return water


@wp.func(inline=False)
def water_below_terms(sh: ShadeParams, sky_table: wp.array2d(dtype=wp.vec3),
                      data: wp.array(dtype=vec8), offsets: wp.array(dtype=wp.int32),
                      x0: float, z0: float, d: wp.vec3, t: float, pixel_angle: float,
                      eye_y: float):
    """The surface seen from below (camera under water at height ``eye_y``), before the
    water between: (reflection, transmission, foam coverage, the filtered normal toward
    the eye) of `surface_below_terms`, the unresolved slopes above the footprint's cut
    as in `shade_water`. Shared by the beauty and the passes, and never inlined: both
    then run the same compiled function, so the passes sum to the beauty within float
    rounding (inlined into the larger beauty kernel, fused multiply-adds were formed
    differently there: 2.4e-4 apart in a few pixels at Snell's window's edge, where
    Fresnel is steep)."""
    v = -d
    footprint = sh.normal_filter * t * pixel_angle / wp.sqrt(wp.max(wp.abs(d[1]), GRAZING_MIN))
    s, foam = _filtered_surface(data, offsets, sh, x0, z0, footprint)
    n = _face(-sample_normal(s), v)  # toward the eye, down into the water
    k_cut = sh.k_grid
    if footprint > 0.0:
        k_cut = wp.min(wp.pi / footprint, sh.k_grid)
    cov = world_slope_covariance(s, _slope_cov_above(sh, k_cut))
    z = wp.max(-(eye_y + t * d[1]), 0.0)
    refl, trans, sun = surface_below_terms(sh, sky_table, -n, cov, v, z)
    # The light that the particles' forward peak scatters on the way is the glow
    # (`water_glow`): what comes straight through is exp(-(c'' + f b_p) t) = exp(-c t).
    trans = wp.cw_mul(trans + sun, _transmittance(sh.water_peak, t))
    return refl, trans, foam, n


@wp.func
def shade_water_below(sh: ShadeParams, sky_table: wp.array2d(dtype=wp.vec3),
                      sp_sky: sky.SkyParams, data: wp.array(dtype=vec8),
                      offsets: wp.array(dtype=wp.int32), x0: float, z0: float, d: wp.vec3,
                      t: float, pixel_angle: float, eye_y: float):
    """Radiance of the surface seen from below (camera under water), before extinction."""
    refl, trans, _foam, _n = water_below_terms(sh, sky_table, data, offsets, x0, z0, d, t,
                                               pixel_angle, eye_y)
    return refl + trans


@wp.func
def shade_object(sh: ShadeParams, sky_table: wp.array2d(dtype=wp.vec3),
                 objects: wp.array(dtype=scene.ObjectParams), object_count: int, oid: int,
                 p: wp.vec3, d: wp.vec3):
    """Radiance of a scene object's surface at ``p``."""
    obj = objects[oid]
    n = scene.object_normal(obj, p)
    v = -d
    l = sh.sun_dir
    vis = scene.sun_visibility(objects, object_count, p + n * 1.0e-3, l, sh.tan_sun_radius,
                               oid)
    direct = wp.cw_mul(brdf.object_brdf(n, v, l, obj.albedo, obj.roughness, obj.metallic,
                                        obj.diffuse_roughness), sh.sun_irradiance) * vis
    # Ambient: the sky above, the sea below (the deep colour plus the sky it reflects,
    # with water's hemispherical Fresnel albedo), blended by the normal's elevation.
    deep = _deep_color(sh, sh.sun_dir[1])
    sky_mean = sh.sky_irradiance * (1.0 / wp.pi)
    sea = deep * (1.0 - sh.fresnel_albedo) + sky_mean * sh.fresnel_albedo
    up = 0.5 + 0.5 * n[1]
    ambient_in = sky_mean * up + sea * (1.0 - up)
    # The diffuse lobe under this near-uniform light reflects its directional albedo.
    rho = brdf.eon_diffuse_albedo(wp.dot(n, v), obj.albedo, obj.diffuse_roughness)
    diffuse = wp.cw_mul(rho, ambient_in) * (1.0 - obj.metallic)
    f0 = wp.lerp(wp.vec3(brdf.DEFAULT_DIELECTRIC_F0), obj.albedo, obj.metallic)
    r = brdf.reflect(v, n)
    env = deep
    if r[1] > 0.0:
        env = sky_lookup(sky_table, r)
    spec = wp.cw_mul(brdf.fresnel_schlick(wp.max(wp.dot(n, v), 0.0), f0), env) * (
        1.0 - obj.roughness)
    return direct + diffuse + spec


@wp.func
def horizon_far_sea(sh: ShadeParams, o: wp.vec3, d: wp.vec3):
    """The far sea toward ``d`` (just below the horizon) as the mean plane y = 0, like the
    march's ``HIT_FAR`` (its grid point is the point's x, z): (t, the point)."""
    t = wp.min(o[1] / wp.max(-d[1], HORIZON_DIP_MIN), HORIZON_FAR * sh.max_distance)
    p = o + t * d
    return t, p


@wp.func(inline=True)
def shade_pixel(
    cam: camera.CameraParams,
    sp: camera.SampleParams,
    sh: ShadeParams,
    sp_sky: sky.SkyParams,
    sky_table: wp.array2d(dtype=wp.vec3),
    data: wp.array(dtype=vec8),
    offsets: wp.array(dtype=wp.int32),
    table: wp.array(dtype=float),
    objects: wp.array(dtype=scene.ObjectParams),
    object_count: int,
    hits: wp.array2d(dtype=wp.vec4),
    object_hits: wp.array2d(dtype=wp.vec2),
    sky_rows: wp.array(dtype=wp.int32),
    row: int,
    col: int,
    sample: int,
    accum: wp.array2d(dtype=wp.vec4),
    out: wp.array2d(dtype=wp.vec3),
    lanes: int,
):
    """One sample of pixel (col, row), shaded and accumulated: `shade_kernel`'s work per
    pixel (inlined into its loop over a thread's pixels)."""
    px, py, w = camera.pixel_sample(sp, col, row, sample)
    d = camera.primary_ray(cam, px, py)
    o = cam.origin
    hit = wp.vec4(-1.0, 0.0, 0.0, float(march.HIT_NONE))
    if sky_rows[row] == 0:  # the march skipped the rows that only see the sky
        hit = hits[row, col]
    t = hit[0]
    status = int(hit[3])
    color = wp.vec3(0.0)
    oh = wp.vec2(t, -1.0)
    if object_count > 0:  # the march writes object hits only where there are objects
        oh = object_hits[row, col]
    oid = int(oh[1])
    solid = True
    # A footprint that straddles the horizon: sea and sky by its coverage, each seen
    # in the middle of its part, instead of the march's hit or miss of far crests.
    cover = wp.float32(0.0)
    sea_at = wp.vec2(px, py)
    sky_at = wp.vec2(px, py)
    if sh.horizon != 0:
        cover, sea_at, sky_at = camera.horizon_split_in_pixel(cam, sp, col, row, px, py,
                                                              sh.footprint_px)
    # The water seen from above is shaded at one place in the code (one inlined copy of
    # `shade_water`): at the march's hit, or at the far sea of a footprint that straddles
    # the horizon, (p_w, its grid point, d_w, t_w).
    above = False
    split = False
    p_w = o + t * d
    gx = hit[1]
    gz = hit[2]
    d_w = d
    t_w = t
    up = wp.vec3(0.0)
    if oid >= 0 and (status == march.HIT_NONE or oh[0] < t):
        t = oh[0]
        color = shade_object(sh, sky_table, objects, object_count, oid, o + t * d, d)
    elif cover > 0.0 and cover < 1.0 and (sh.horizon == 2 or status != march.HIT_SURFACE):
        solid = False
        split = True
        above = True
        d_w = camera.primary_ray(cam, sea_at[0], sea_at[1])
        t_w, p_w = horizon_far_sea(sh, o, d_w)
        gx = p_w[0]
        gz = p_w[2]
        up = sky_view(sky_table, sp_sky, sh.cos_sun_radius,
                      camera.primary_ray(cam, sky_at[0], sky_at[1]))
    elif status == march.HIT_NONE:
        solid = False
        if sh.side > 0.0:
            color = sky_view(sky_table, sp_sky, sh.cos_sun_radius, d)
        else:
            color = water_view_miss(sh, o[1], d)
    elif sh.side > 0.0:
        above = True
    else:
        color = shade_water_below(sh, sky_table, sp_sky, data, offsets, hit[1], hit[2], d, t,
                                  cam.pixel_angle, o[1])
    if above:
        color = shade_water(sh, sky_table, data, offsets, table, objects, object_count, p_w,
                            gx, gz, d_w, t_w, cam.pixel_angle)
    if split:
        sea = _fog(sh, sky_table, color, d_w, t_w)
        color = sea * cover + up * (1.0 - cover)
    if solid:
        if sh.side > 0.0:
            color = _fog(sh, sky_table, color, d, t)
        else:
            # Under water: the water's extinction and path radiance along the view ray.
            tr, path = water_view_below(sh, o[1], d, t)
            color = wp.cw_mul(color, tr) + path

    if sp.samples == 1:
        # One sample sits at the pixel centre with weight 1: no accumulation (saves the
        # memory traffic of ``accum``).
        out[row, col] = color
    else:
        acc = wp.vec4(color[0] * w, color[1] * w, color[2] * w, w)
        if sample > 0:
            acc = acc + accum[row, col]
        elif lanes > 0:
            # Adaptive refinement: the pixel's centre sample (weight 1, in ``out``) is
            # one of its samples.
            centre = out[row, col]
            acc = acc + wp.vec4(centre[0], centre[1], centre[2], 1.0)
        accum[row, col] = acc
        if sample == sp.samples - 1:
            inv = 1.0 / wp.max(acc[3], 1.0e-30)
            out[row, col] = wp.vec3(acc[0] * inv, acc[1] * inv, acc[2] * inv)


@wp.kernel
def shade_kernel(
    cam: camera.CameraParams,
    sp: camera.SampleParams,
    sh: ShadeParams,
    sp_sky: sky.SkyParams,
    sky_table: wp.array2d(dtype=wp.vec3),
    data: wp.array(dtype=vec8),
    offsets: wp.array(dtype=wp.int32),
    table: wp.array(dtype=float),
    objects: wp.array(dtype=scene.ObjectParams),
    object_count: int,
    hits: wp.array2d(dtype=wp.vec4),
    object_hits: wp.array2d(dtype=wp.vec2),
    sky_rows: wp.array(dtype=wp.int32),
    row0: int,
    row_step: int,
    sample: int,
    accum: wp.array2d(dtype=wp.vec4),
    out: wp.array2d(dtype=wp.vec3),
    group_list: wp.array(dtype=wp.int32),
    lanes: int,
    span: int,
):
    """Shade one sample of every pixel of rows row0 + i row_step and accumulate it.

    ``accum[row, col]`` holds (sum w L, sum w); the last sample writes the weighted mean
    into ``out``. Each thread shades ``span`` adjacent pixels of a row in turn
    (`shade_pixel`; the launch is (rows, ceil(width / span))): on the CPU a Warp thread's
    own cost -- unravelling its index by integer divisions, copying the arguments -- is
    then paid once per ``span`` pixels instead of per pixel; on CUDA one pixel per
    thread. With ``lanes`` > 0 the launch is (entries, lanes / span) over the groups of
    ``group_list`` (row * groups + group, `march.launch_march`'s list) instead of rows,
    adaptive sampling's refinement: the sum starts from the centre sample in ``out``.
    """
    i, j = wp.tid()
    row = row0 + i * row_step
    col0 = j * span
    if lanes > 0:
        e = group_list[i]
        groups = (cam.width + lanes - 1) // lanes
        row = e // groups
        col0 = (e % groups) * lanes + col0
    for col in range(col0, wp.min(col0 + span, cam.width)):
        shade_pixel(cam, sp, sh, sp_sky, sky_table, data, offsets, table, objects,
                    object_count, hits, object_hits, sky_rows, row, col, sample, accum, out,
                    lanes)


# ----------------------------------------------------------------------------- host


def _variance_table(pairs, count: int = VARIANCE_TABLE):
    """Resample (k, sigma^2 above k) pairs onto a uniform log2 k grid: (table, k0, dlog2k)."""
    if not pairs:
        return np.zeros(1, np.float32), 0.0, 1.0, 0
    k = np.array([p[0] for p in pairs], dtype=np.float64)
    v = np.array([p[1] for p in pairs], dtype=np.float64)
    keep = k > 0
    k, v = k[keep], v[keep]
    if k.size == 0:
        return np.zeros(1, np.float32), 0.0, 1.0, 0
    if k.size == 1:
        return np.array([v[0]], np.float32), float(np.log2(k[0])), 1.0, 1
    lk = np.log2(k)
    grid = np.linspace(lk[0], lk[-1], count)
    table = np.interp(grid, lk, v).astype(np.float32)
    return table, float(lk[0]), float(grid[1] - grid[0]), count


def _covariance_table(frame: OceanFrame, count: int) -> np.ndarray:
    """(var_xx, var_zz, cov_xz) above k on `_variance_table`'s grid of
    ``frame.unresolved_slope_variance`` (count entries): from
    ``frame.unresolved_slope_covariance`` where the frame has it on the same k, else the
    total variance split evenly between the axes (isotropic)."""
    pairs = frame.unresolved_slope_variance
    if count == 0:
        return np.zeros((1, 3), np.float32)
    rows = frame.unresolved_slope_covariance
    if rows and len(rows) == len(pairs):
        cols = [_variance_table([(r[0], r[1 + j]) for r in rows], count)[0] for j in range(3)]
        return np.stack(cols, axis=-1).astype(np.float32)
    half = 0.5 * _variance_table(pairs, count)[0]
    return np.stack([half, half, np.zeros_like(half)], axis=-1).astype(np.float32)


@functools.lru_cache(maxsize=16)
def _refracted_sky_cosine(ior: float, samples: int = 1024) -> float:
    """Mean cosine under water of a uniform sky's transmitted irradiance (0.86 for water):
    int mu_w (1 - F(mu)) mu dmu / int (1 - F(mu)) mu dmu, mu_w = sqrt(1 - (1 - mu^2) / n^2)."""
    mu = (np.arange(samples) + 0.5) / samples
    t = (1.0 - brdf.fresnel_dielectric_np(mu, np.full_like(mu, ior))) * mu
    mu_w = np.sqrt(1.0 - (1.0 - mu**2) / ior**2)
    return float(np.sum(mu_w * t) / np.sum(t))


@wp.kernel
def _water_view_below_kernel(sh: ShadeParams, eye_y: wp.array(dtype=float),
                             d: wp.array(dtype=wp.vec3), t: wp.array(dtype=float),
                             tr: wp.array(dtype=wp.vec3), path: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    a, b = water_view_below(sh, eye_y[i], d[i], t[i])
    tr[i] = a
    path[i] = b


def water_view_below_np(renderer: Renderer, frame: OceanFrame, eye_y, d, t,
                        ) -> tuple[np.ndarray, np.ndarray]:
    """`water_view_below` elementwise on ``renderer``'s device with its water and sky for
    ``frame`` (tests): (transmittance, path radiance [E0/sr]), each (..., 3); ``eye_y``
    [m], unit directions ``d`` (..., 3) and lengths ``t`` [m] (< 0: the ray meets
    nothing) broadcast together."""
    eye_y, t = (np.asarray(x, dtype=np.float32) for x in (eye_y, t))
    d = np.asarray(d, dtype=np.float32)
    shape = np.broadcast_shapes(eye_y.shape, t.shape, d.shape[:-1])
    eye_y, t = (np.broadcast_to(x, shape).ravel() for x in (eye_y, t))
    d = np.broadcast_to(d, (*shape, 3)).reshape(-1, 3)
    count = int(np.prod(shape))
    device = renderer.device
    if count == 0:
        return np.zeros((*shape, 3)), np.zeros((*shape, 3))
    _cam, _mp, sh = renderer._prepare(frame, 0.0)
    tr = wp.empty(count, dtype=wp.vec3, device=device)
    path = wp.empty(count, dtype=wp.vec3, device=device)
    wp.launch(_water_view_below_kernel, dim=count,
              inputs=[sh, wp.array(eye_y, dtype=float, device=device),
                      wp.array(d, dtype=wp.vec3, device=device),
                      wp.array(t, dtype=float, device=device), tr, path], device=device)
    return tr.numpy().reshape(*shape, 3), path.numpy().reshape(*shape, 3)


def _height_sigma(ocean) -> float:
    """Standard deviation of the sea's height [m], sqrt(m0) of its spectrum (0 for the
    models that do not render one)."""
    if ocean.model.value != "fft":
        return 0.0
    from oceanwarp.ocean import spectrum

    return math.sqrt(max(spectrum.continuous_m0(ocean), 0.0))


@functools.lru_cache(maxsize=16)
def _fresnel_albedo(ior: float, samples: int = 1024) -> float:
    """2 int_0^1 F(mu) mu dmu of the exact dielectric Fresnel (0.066 for water)."""
    mu = (np.arange(samples) + 0.5) / samples
    f = brdf.fresnel_dielectric_np(mu, np.full_like(mu, ior))
    return float(2.0 * np.sum(f * mu) / samples)


def _sky_irradiance(params: sky.SkyParams, device) -> np.ndarray:
    """Irradiance of the Preetham sky (no sun disk) on a horizontal surface [E0]
    (kept for scripts; the renderer reads `Environment.sky_irradiance`)."""
    from oceanwarp.render.environment import hemisphere_irradiance

    return hemisphere_irradiance(lambda dirs: sky.preetham_sky_np(dirs, params, device=device))


class Renderer:
    """Renders `OceanFrame`s of one config into linear RGB images.

    Args:
        cfg: the configuration (camera, sun, sky, water, scene, render).
        device: Warp device, e.g. "cpu" or "cuda:0".
        threads: Python threads marching and shading row bands on the CPU; None means
            ``os.cpu_count()``. Ignored on CUDA. The image does not depend on it.
    """

    def __init__(self, cfg: Config, device: str = "cpu", threads: int | None = None):
        from oceanwarp.util.warp_runtime import init

        init()
        self.cfg = cfg
        self.device = wp.get_device(device)
        r = cfg.render
        self.width, self.height = int(r.width), int(r.height)
        if threads is None:
            threads = os.cpu_count() or 1
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads must be a positive integer or None, got {threads!r}")
        self.threads = 1 if self.device.is_cuda else min(int(threads), self.height)
        # Thread i takes rows i, i + T, i + 2 T, ...: interleaved rows balance the work
        # (the rows near the horizon cost several times the others).
        step = self.threads
        self._bands = [(i, (self.height - i + step - 1) // step, step)
                       for i in range(self.threads)]
        self.lanes = march.lanes_for(self.device)

        shape = (self.height, self.width)
        self._hits = wp.empty(shape, dtype=wp.vec4, device=self.device)
        self._object_hits = wp.empty(shape, dtype=wp.vec2, device=self.device)
        self._steps = wp.empty(shape, dtype=wp.int32, device=self.device)
        beam_shape = ((self.height, (self.width + self.lanes - 1) // self.lanes)
                      if self.lanes > 1 else (1, 1))  # one ray per thread: no beams
        self._beams = wp.empty(beam_shape, dtype=march.BeamVec, device=self.device)
        self._sky_rows = wp.zeros(self.height, dtype=wp.int32, device=self.device)
        self._sky_rows_host = np.zeros(self.height, dtype=bool)
        self._sky_rows_key = None
        self._sky_rows_up = self._sky_rows_host
        self._accum = wp.empty(shape, dtype=wp.vec4, device=self.device)
        self._out = wp.empty(shape, dtype=wp.vec3, device=self.device)
        # Page-locked host copy of the image on a GPU: one DMA per frame instead of a
        # slow pageable copy (measured 50 ms -> see README for 1080p on an H200).
        self._host = (wp.empty(shape, dtype=wp.vec3, device="cpu", pinned=True)
                      if self.device.is_cuda else None)

        self.sample_params = camera.sample_params(r)
        self.objects = scene.SceneObjects(cfg.scene.objects, device=self.device)
        # The sky and the sun, whatever the model, through one interface.
        self.env = Environment.from_config(cfg, self.device)
        self.sky = self.env.params  # aliases for code that reads them
        self.sky_table = self.env.table
        self.sky_irradiance = self.env.sky_irradiance
        self._pyramid: FieldPyramid | None = None
        self._variance_key = None
        self._variance = None
        self._slope_cov = None
        self._height_sigma = _height_sigma(cfg.ocean)
        self._blocking = wp.zeros(0, dtype=wp.vec3, device=self.device)
        self._blocking_key = None
        self._blocking_tables: dict = {}  # whole degree of azimuth -> table (`_blocking_at`)
        self._blocking_variance = None  # the spectrum those tables belong to
        # The sky through the rough surface, pre-integrated once per sky and spectrum
        # (`lobes`; built by `_prepare` once the frame's slope covariance is known).
        self._lobe_digest = table_cache.array_digest(self.sky_table)  # the tables' input
        self.lobes: lobes.LobeTables | None = None
        self._loaded: set = set()
        # Adaptive sampling (`adaptive`): every pixel's centre first, then the full
        # pattern for the lane groups near an edge of that image.
        self.adaptive = bool(r.adaptive) and int(r.samples) > 1
        self._no_list = wp.zeros(1, dtype=wp.int32, device=self.device)
        groups = (self.width + self.lanes - 1) // self.lanes
        self._refined_host = np.ones((self.height, groups), dtype=np.int32)
        if self.adaptive:
            self._centre_params = camera.sample_params(r.model_copy(update={"samples": 1}))
            self._tone = wp.empty(shape, dtype=float, device=self.device)
            self._flags = wp.empty(shape, dtype=wp.int32, device=self.device)
            self._refined = wp.empty((self.height, groups), dtype=wp.int32,
                                     device=self.device)
            # One thread (always on CUDA): the list is built where the flags are, in the
            # order `split_groups` would give that one thread.
            self._device_list = (adaptive.DeviceGroupList((self.height, groups), self.device)
                                 if self.threads == 1 else None)

    # -- per frame -----------------------------------------------------------------

    @functools.cached_property
    def _optics(self):
        """(flat-sea Fresnel reflectance of the sun, absorption [1/m], a + b_b [1/m], the
        body's rrs / n^2 [1/sr], the refracted sun's and sky's cosines and body gains):
        fixed per config (`optics.water_medium`)."""
        from oceanwarp.render import optics

        w = self.cfg.water
        sun_mu = max(math.sin(math.radians(self.cfg.sun.elevation)), 0.0)
        sun_fresnel = float(brdf.fresnel_dielectric_np(np.array([sun_mu]),
                                                       np.array([float(w.ior)]))[0])
        medium = optics.water_medium(w)
        absorption = np.asarray(medium.absorption, dtype=np.float64)
        attenuation = absorption + np.asarray(medium.backscattering, dtype=np.float64)
        body_rrs = medium.body_rrs / float(w.ior) ** 2  # the reference's medium too
        mu_sun_w = math.sqrt(max(1.0 - (1.0 - sun_mu**2) / float(w.ior) ** 2, 0.0))
        mu_sky_w = _refracted_sky_cosine(float(w.ior))
        # The refracted sun's propagation direction, and the amplitudes of `_body`'s
        # azimuth term (molecular, Morel 1974; particles, Henyey-Greenstein).
        l = np.asarray(self.env.sun_dir, dtype=np.float64)
        sun_w = np.array([-l[0] / float(w.ior), -mu_sun_w, -l[2] / float(w.ior)])
        molecular, particle = optics.body_azimuth_amplitudes(medium)
        return (sun_fresnel, absorption, attenuation, body_rrs, mu_sun_w, mu_sky_w,
                optics.body_gain(medium, mu_sun_w), optics.body_gain(medium, mu_sky_w),
                sun_w, molecular, particle, np.asarray(medium.particle_g, dtype=np.float64))

    @functools.cached_property
    def _particle_mean(self):
        """`ShadeParams.body_particle_mean` on the device (fixed per config)."""
        from oceanwarp.render import optics

        (_f, _a, _att, _rrs, mu_sun_w, _mu_sky, _gain_sun, _gain_sky, _w, _mol, _part,
         g) = self._optics
        mean = optics.azimuth_mean_table(g, mu_sun_w)
        return wp.array(mean.astype(np.float32), dtype=wp.vec3, device=self.device)

    @functools.cached_property
    def _no_water_table(self):
        """A 2 x 2 zero table for the in-water light's slots when the eye is above water."""
        return wp.zeros((2, 2), dtype=wp.vec3, device=self.device)

    @functools.cached_property
    def _water_column(self):
        """(the water as `water_light` solves it, its extinction c'' [1/m], the particles'
        scattering into their truncated forward peak f b_p [1/m])."""
        from oceanwarp.render import optics

        w = self.cfg.water
        m = optics.water_medium(w)
        b = np.asarray(m.scattering, dtype=np.float64)
        f = np.asarray(m.molecular_fraction, dtype=np.float64)
        medium = water_light.Medium(np.asarray(m.absorption, dtype=np.float64), f * b,
                                    (1.0 - f) * b, np.asarray(m.particle_g, dtype=np.float64),
                                    float(m.molecular_anisotropy))
        return medium, medium.scaled()[0], medium.peak() * medium.particles

    def _water_sun(self, frame: OceanFrame):
        """(the light field `water_light.solve` of the sun and the sky, the glow tables of
        orders 1 and 3 of the sun and of the sky, the irradiance-weighted mean cosine of
        the sky's light under water, the downwelling irradiance (TAU_NODES, 3)) for the
        sea's total slope covariance (the frame's at
        its smallest k, plus ``water.roughness``), cached on it: the sun and the sky
        refracted by every slope of the sea (`water_light.sun_in_water`, `sky_in_water`)."""
        rows = [r for r in frame.unresolved_slope_covariance or () if r[0] > 0]
        if rows:
            cov = np.array(min(rows)[1:], dtype=np.float64)
        else:
            pairs = [p for p in frame.unresolved_slope_variance or () if p[0] > 0]
            half = 0.5 * min(pairs)[1] if pairs else 0.0
            cov = np.array([half, half, 0.0])
        alpha = float(self.cfg.water.roughness)
        cov = cov + np.array([0.5 * alpha * alpha, 0.5 * alpha * alpha, 0.0])
        key = tuple(float(x) for x in cov)
        cached = getattr(self, "_water_sun_cache", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        medium = self._water_column[0]
        ior = float(self.cfg.water.ior)
        sun_dir = np.asarray(self.env.sun_dir, dtype=np.float64)
        sun = np.asarray(self.sky.sun_color, dtype=np.float64)
        bed = float(self.cfg.ocean.depth)  # the seabed the field is solved over (inf: none)

        def compute() -> dict[str, np.ndarray]:
            dirs, e_b = water_light.merge_beams(
                *water_light.sun_in_water(sun_dir, sun, ior, cov), water_light.SUN_CELL_DEG)
            sky_dirs, sky_light = water_light.sky_in_water(self.env.radiance_np, ior, cov)
            beams = (np.concatenate([dirs, sky_dirs]), np.concatenate([e_b, sky_light]))
            field = water_light.solve(medium, ior, beams, sun_dir, WATER_TABLE_ZENITHS,
                                      WATER_TABLE_AZIMUTHS, bed, self.cfg.water.seabed_albedo)
            out = {"field": field,
                   "irradiance": water_light.downwelling_irradiance(field, beams, medium, bed)}
            for kind, d, e in (("sun", dirs, e_b), ("sky", sky_dirs, sky_light)):
                for order in (1, 3):
                    out[f"{kind}_glow{order}"] = water_light.peak_table(
                        d, e, medium.g, order, sun_dir, WATER_TABLE_ZENITHS, WATER_TABLE_AZIMUTHS)
            # The sky's light under water arrives at its own mean cosine (a low sun's bright
            # horizon comes in near the critical angle): the path length of its glow.
            flux = (sky_light @ np.array([0.2126, 0.7152, 0.0722])) * -sky_dirs[:, 1]
            out["mu_sky"] = np.array(np.sum(flux * -sky_dirs[:, 1]) / max(np.sum(flux), 1e-30))
            return out

        # Kept between processes (`table_cache`): 1.6 s of an under-water start-up otherwise.
        stored = (repr(self.cfg.water.model_dump(mode="json")), tuple(sun_dir), tuple(sun),
                  key, bed, self._lobe_digest, table_cache.package_digest(),
                  table_cache.device_key(self.device))
        t = table_cache.kept("water-light", stored, compute)
        out = (t["field"], [t["sun_glow1"], t["sun_glow3"]], [t["sky_glow1"], t["sky_glow3"]],
               float(t["mu_sky"]), t["irradiance"])
        self._water_sun_cache = (key, out)
        return out

    @functools.cached_property
    def _inside_fresnel(self):
        """`ShadeParams.albedo_below` of an eye under water, built on first use."""
        return lobes.build_albedo_table(float(self.cfg.water.ior), self.device, inside=True)

    @functools.cached_property
    def _no_inside_fresnel(self):
        """A 2 x 2 zero table for `ShadeParams.albedo_below` when the eye is above water."""
        return wp.zeros((2, 2), dtype=float, device=self.device)

    def _water_tables(self, frame: OceanFrame):
        """The device tables of `water_radiance` and `water_glow` (the light field; sun and
        sky glow of orders 1 and 3), uploaded once per sea (`_water_sun`'s key)."""
        field, sun_glow, sky_glow, _mu_k, irradiance = self._water_sun(frame)
        cached = getattr(self, "_water_tables_cache", None)
        if cached is not None and cached[0] is field:
            return cached[1]
        rows = np.ascontiguousarray(np.moveaxis(field, -1, 0).reshape(-1, field.shape[2]))
        arrays = (wp.array(rows.astype(np.float32), dtype=float, device=self.device),
                  wp.array(np.ascontiguousarray(irradiance.T.astype(np.float32)), dtype=float,
                           device=self.device),
                  *(wp.array(x.astype(np.float32), dtype=wp.vec3, device=self.device)
                    for x in (*sun_glow, *sky_glow)))
        self._water_tables_cache = (field, arrays)
        return arrays

    @functools.cached_property
    def _no_water_field(self):
        """A placeholder `ShadeParams.water_field` when the eye is above water."""
        return wp.zeros((2, 2), dtype=float, device=self.device)

    def _shade_params(self, frame: OceanFrame, side: float, table_info) -> ShadeParams:
        cfg = self.cfg
        w = cfg.water
        sh = ShadeParams()
        sh.sun_dir = self.sky.sun_dir
        sh.sun_irradiance = self.sky.sun_color
        r_sun = math.radians(0.5 * cfg.sun.angular_diameter)
        sh.sun_sigma2 = lobes.sun_slope_variance(r_sun)
        sh.tan_sun_radius = math.tan(r_sun)
        sh.cos_sun_radius = math.cos(r_sun)
        sh.sky_irradiance = wp.vec3(*self.env.sky_irradiance.astype(np.float32))
        sh.ior = float(w.ior)
        sh.fresnel_albedo = _fresnel_albedo(float(w.ior))
        (sh.sun_fresnel, absorption, attenuation, body_rrs, sh.body_mu_sun,
         sh.body_mu_sky, sun_gain, sky_gain, sun_w, molecular, particle, g) = self._optics
        sh.body_sun_w = wp.vec3(*sun_w.astype(np.float32))
        sh.body_molecular = wp.vec3(*molecular.astype(np.float32))
        sh.body_particle = wp.vec3(*particle.astype(np.float32))
        sh.body_particle_g = wp.vec3(*g.astype(np.float32))
        sh.body_particle_mean = self._particle_mean
        if side < 0.0:  # the in-water light's tables (a second on the host) when needed
            _medium, ce, peak = self._water_column
            sh.water_mu_sky = self._water_sun(frame)[3]
            sh.water_extinction = wp.vec3(*ce.astype(np.float32))
            sh.water_peak = wp.vec3(*peak.astype(np.float32))
            stretch = water_light.channel_grid(ce, float(cfg.ocean.depth))
            sh.water_tau_scale = wp.vec3(*((water_light.TAU_GROWTH - 1.0) / (
                water_light.TAU_FIRST * stretch)).astype(np.float32))
            tables = self._water_tables(frame)
        else:
            tables = (self._no_water_field, self._no_water_field, *(self._no_water_table,) * 4)
        (sh.water_field, sh.water_irradiance, sh.water_sun_glow1, sh.water_sun_glow3,
         sh.water_sky_glow1, sh.water_sky_glow3) = tables
        sh.body_sun_gain = wp.vec3(*np.asarray(sun_gain, dtype=np.float32))
        sh.body_sky_gain = wp.vec3(*np.asarray(sky_gain, dtype=np.float32))
        sh.seabed_albedo = wp.vec3(*w.seabed_albedo)
        sh.alpha = float(w.roughness)
        sh.slope_cov = self._slope_cov
        sh.lobes = self.lobes
        sh.albedo_below = self._inside_fresnel if side < 0.0 else self._no_inside_fresnel
        sh.blocking = self._blocking
        sh.absorption = wp.vec3(*absorption.astype(np.float32))
        sh.attenuation = wp.vec3(*attenuation.astype(np.float32))
        sh.body_rrs = wp.vec3(*body_rrs.astype(np.float32))
        sh.scatter = wp.vec3(*w.scatter_color)
        sh.k_crest = float(w.sss_crest)
        sh.k_view = float(w.sss_view)
        sh.k_ambient = float(w.sss_ambient)
        sh.crest_power = int(w.sss_crest_power)
        sh.back_power = int(w.sss_back_power)
        sh.view_power = int(w.sss_view_power)
        sh.height_scale = float(w.sss_height_scale)
        sh.height_sigma = self._height_sigma
        sh.foam_color = wp.vec3(*w.foam_color)
        sh.foam_roughness = float(w.foam_roughness)
        sh.foam_diffuse_roughness = float(w.foam_diffuse_roughness)
        sh.shadows = int(bool(w.shadows))
        sh.aerial = self.env.aerial
        depth = cfg.ocean.depth
        sh.depth = float(depth) if math.isfinite(depth) else -1.0
        sh.normal_filter = float(cfg.render.normal_filter)
        sh.side = float(side)
        c, n = frame.fields.shape[0], frame.fields.shape[1]
        sh.cascades = int(c)
        sh.patches = patch_vector(frame)
        sh.log2_patches = wp.vec4(*[math.log2(x) for x in sh.patches])
        sh.grid_n = int(n)
        sh.levels = self._pyramid.levels
        sh.k_grid = math.pi * n / min(frame.patch_sizes)
        _table, k0, dlk, count = table_info
        sh.var_log2k0 = k0
        sh.var_inv_dlog2k = 1.0 / dlk
        sh.var_count = count
        sh.max_distance = float(cfg.render.max_distance)
        sh.horizon = 0
        sh.footprint_px = camera.sample_footprint(cfg.render)
        return sh

    def _update_spectrum(self, frame: OceanFrame) -> None:
        """The tables of the frame's spectrum, where it is not the last one's: the slope
        variance and covariance left to the lobe per wavenumber, and the lobe tables."""
        key = tuple(frame.unresolved_slope_variance)
        if key == self._variance_key:
            return
        table, k0, dlk, count = _variance_table(key)
        self._variance = (wp.array(table, dtype=float, device=self.device), k0, dlk, count)
        self._variance_key = key
        cov = _covariance_table(frame, count)
        self._slope_cov = wp.array(cov, dtype=wp.vec3, device=self.device)
        self.lobes = self._lobe_tables(cov[0])

    def _lobe_tables(self, total) -> lobes.LobeTables:
        """The `lobes` tables of this sky for a sea whose whole slope covariance is
        ``total`` (var_xx, var_zz, cov_xz) [1] (the water's roughness added here): the
        sky through the lobe, and the sea's glitter that its masked rays meet."""
        extra = 0.5 * float(self.cfg.water.roughness) ** 2
        r_sun = math.radians(0.5 * self.cfg.sun.angular_diameter)
        sea = lobes.sea_glitter(self.sky.sun_dir, self.sky.sun_color,
                                (float(total[0]) + extra, float(total[1]) + extra,
                                 float(total[2])), lobes.sun_slope_variance(r_sun))
        return lobes.build_lobe_tables(self.sky_table, float(self.cfg.water.ior), self.device,
                                       threads=self.threads, sky_digest=self._lobe_digest,
                                       sea=sea)

    def _prepare(self, frame: OceanFrame, t: float):
        if frame.fields.device != self.device:
            raise ValueError(f"frame lives on {frame.fields.device}, renderer on {self.device}")
        c, n = frame.fields.shape[0], frame.fields.shape[1]
        if self._pyramid is None or (self._pyramid.cascades, self._pyramid.n) != (c, n):
            self._pyramid = FieldPyramid(c, n, self.device)
        self._pyramid.update(frame)
        self._update_spectrum(frame)
        self.objects.update(frame)

        cam = camera.camera_params(self.cfg.camera, self.width, self.height, t)
        self._update_blocking(frame, cam)
        r = self.cfg.render
        march_count = min(int(r.march_cascades), c)
        origin = np.array([cam.origin[0], cam.origin[1], cam.origin[2]], dtype=np.float64)
        bounds = surface_bounds(frame, self._pyramid)
        lo, hi = bounds.slab(march_count)
        if lo <= origin[1] <= hi:
            # Inside the slab of the march surface: which side of it is the eye on? (A
            # query, and on a GPU a wait for it; outside the slab the answer is known.)
            h_eye = float(heights_at(frame, origin[0:1], origin[2:3],
                                     iterations=max(int(r.displacement_iterations), 1),
                                     cascades=march_count)[0])
            side = 1.0 if origin[1] >= h_eye else -1.0
        else:
            side = 1.0 if origin[1] > hi else -1.0
        mp = march.march_params(frame, r, bounds, side, cam.pixel_angle)
        sh = self._shade_params(frame, side, self._variance)
        sh.horizon = 0 if side < 0.0 else (2 if origin[1] > mp.h_max else 1)
        # Rows whose every ray points up from above the march slab, with no objects to
        # hit, see only the sky: the march skips them and shading reads no hits there.
        sky_rows = np.zeros(self.height, dtype=bool)
        if side > 0.0 and self.objects.count == 0 and origin[1] > mp.h_max:
            key = tuple(float(x) for v in (cam.forward, cam.right, cam.up) for x in v) + (
                float(cam.tan_half_fov), float(cam.aspect))
            if key != self._sky_rows_key:
                self._sky_rows_key = key
                self._sky_rows_up = camera.rows_looking_up(cam, self.sample_params)
            sky_rows = self._sky_rows_up
        if not np.array_equal(sky_rows, self._sky_rows_host):
            self._sky_rows.assign(sky_rows.astype(np.int32))
            self._sky_rows_host = sky_rows
        return cam, mp, sh

    def _update_blocking(self, frame: OceanFrame, cam) -> None:
        """The far sea's reflected-sky factor (`blocking`) for the view azimuth: the
        tables measured along the two whole degrees around it, blended linearly, so the
        factor moves smoothly as a camera pans and a frame depends only on its own view,
        never on the renderer's history (a farm task, a worker process or --resume may
        start anywhere in a shot). Each whole-degree table is measured on the config's
        ocean at t = 0 (the surface's statistics are stationary) and kept between
        processes (`table_cache`; 0.4 s of a CPU start-up otherwise)."""
        rows = frame.unresolved_slope_covariance
        if not rows or math.hypot(cam.forward[0], cam.forward[2]) < 1e-6:
            return
        self._update_spectrum(frame)  # the tables are measured through its lobe tables
        # Rounded first, so that a view along a whole degree (up to the last bits of its
        # direction) reads that degree's table alone.
        azimuth = round(math.degrees(math.atan2(cam.forward[2], cam.forward[0])),
                        BLOCKING_AZIMUTH_DECIMALS)
        variance = tuple(frame.unresolved_slope_variance)
        key = (variance, azimuth)
        if key == self._blocking_key:
            return
        if variance != self._blocking_variance:  # another spectrum: none of them holds
            self._blocking_tables, self._blocking_variance = {}, variance
        lo = math.floor(azimuth)
        w = round(azimuth - lo, BLOCKING_AZIMUTH_DECIMALS)
        table = sum((weight * self._blocking_at(rows, degree)
                     for degree, weight in ((lo, 1.0 - w), (lo + 1, w)) if weight > 0.0),
                    np.zeros((blocking.BLOCK_ENTRIES, 3)))
        self._blocking = wp.array(table.astype(np.float32), dtype=wp.vec3, device=self.device)
        self._blocking_key = key

    def _blocking_at(self, rows, degree: int) -> np.ndarray:
        """The blocking table along the whole view azimuth ``degree`` [deg] (see
        `_update_blocking`), kept in this renderer and between processes."""
        if degree in self._blocking_tables:
            return self._blocking_tables[degree]
        a = math.radians(degree)
        f = np.array([math.cos(a), 0.0, math.sin(a)])
        extra = 0.5 * float(self.cfg.water.roughness) ** 2
        add = np.array([extra, extra, 0.0])
        fine = np.asarray(rows[-1][1:], np.float64) + add
        total = np.asarray(rows[0][1:], np.float64) + add
        ior = float(self.cfg.water.ior)

        def compute() -> dict[str, np.ndarray]:
            # Measured on the config's own ocean at t = 0, not on the frame at hand: the
            # table must not depend on which frame a renderer happens to render first.
            from oceanwarp.ocean.source import Ocean

            canonical = Ocean(self.cfg, device=str(self.device), threads=self.threads
                              ).frame(0.0, history=False)
            return {"table": blocking.build_blocking_table(canonical, self.lobes, ior, f, fine,
                                                           total, device=self.device)}

        # What the canonical ocean is made of (`make_ocean` reads the seed and `ocean`).
        stored = (repr(self.cfg.ocean.model_dump(mode="json")), int(self.cfg.seed),
                  (degree + 180) % 360 - 180, fine, total, ior, self._lobe_digest,
                  table_cache.package_digest(), table_cache.device_key(self.device))
        table = table_cache.kept("blocking", stored, compute)["table"].astype(np.float64)
        self._blocking_tables[degree] = table
        return table

    def _band(self, cam, mp, sh, fields, row0: int, rows: int, row_step: int,
              sp=None) -> None:
        """Every sample of ``sp`` (default the config's pattern) of rows row0 + i row_step."""
        dev = self.device
        objs = self.objects
        sp = self.sample_params if sp is None else sp
        for s in range(sp.samples):
            march.launch_march(cam, sp, mp, fields, objs.array, objs.count,
                                  self._hits, self._object_hits, self._steps, row0, rows, s,
                                  device=dev, lanes=self.lanes, row_step=row_step,
                                  sky_rows=self._sky_rows, beams=self._beams)
            wp.launch(shade_kernel, dim=(rows, (self.width + self.lanes - 1) // self.lanes),
                      inputs=[cam, sp, sh, self.sky, self.sky_table,
                              self._pyramid.data,
                              self._pyramid.offsets, self._variance[0], objs.array,
                              objs.count, self._hits, self._object_hits, self._sky_rows,
                              row0, row_step, s, self._accum, self._out, self._no_list, 0,
                              self.lanes],
                      device=dev)
            self._shade_passes(cam, sp, sh, fields, s, (row0, rows, row_step), None)

    def _centre_band(self, cam, mp, sh, fields, row0: int, rows: int, row_step: int) -> None:
        """Adaptive sampling's first pass over a band: the pixel centres (the 1-spp
        image) and their tonemapped luminance (`adaptive`)."""
        self._band(cam, mp, sh, fields, row0, rows, row_step, sp=self._centre_params)
        adaptive.tonemapped_luminance_rows(self._out, 2.0**self.display_exposure_ev,
                                           self._tone, row0, rows, row_step,
                                           device=self.device)

    def _contrast_band(self, row0: int, rows: int, row_step: int) -> None:
        adaptive.neighbour_laplacian_rows(self._tone, self._object_hits, self.objects.count,
                                          float(self.cfg.render.adaptive_threshold),
                                          self._flags, row0, rows, row_step,
                                          device=self.device)

    def _groups_band(self, row0: int, rows: int, row_step: int) -> None:
        adaptive.flagged_groups_rows(self._flags, self.lanes, self._refined, row0, rows,
                                     row_step, device=self.device)

    def _refine(self, cam, mp, sh, fields, groups: wp.array) -> None:
        """Every sample of the config's pattern for the lane groups ``groups`` (entries
        row * groups + group): the same arithmetic per group as `_band`'s."""
        dev = self.device
        objs = self.objects
        sp = self.sample_params
        for s in range(sp.samples):
            march.launch_march(cam, sp, mp, fields, objs.array, objs.count,
                               self._hits, self._object_hits, self._steps, 0, 0, s,
                               device=dev, lanes=self.lanes, sky_rows=self._sky_rows,
                               beams=self._beams, group_list=groups)
            wp.launch(shade_kernel, dim=(groups.shape[0], 1),
                      inputs=[cam, sp, sh, self.sky, self.sky_table, self._pyramid.data,
                              self._pyramid.offsets, self._variance[0], objs.array,
                              objs.count, self._hits, self._object_hits, self._sky_rows,
                              0, 1, s, self._accum, self._out, groups, self.lanes,
                              self.lanes],
                      device=dev)
            self._shade_passes(cam, sp, sh, fields, s, None, groups)

    def _shade_passes(self, cam, sp, sh, fields, sample: int, rows, groups) -> None:
        """After each sample's shading of a band (``rows`` = (row0, rows, row_step)) or of
        a list of lane groups (``groups``): nothing here; `passes.PassRenderer` shades its
        render passes from the same hits (the beauty's kernel is untouched)."""

    def _extra_kernels(self) -> list:
        """Kernels a subclass launches besides the march and shading (loaded up front)."""
        return []

    def _load_kernels(self, cascades: int) -> None:
        """Compile/load the march and shading modules once, before any thread launches
        them (first launches racing from several threads would each compile)."""
        key = (self.lanes, cascades)
        if key not in self._loaded:
            kernels = [march.march_kernel(self.lanes, cascades), shade_kernel]
            if self.lanes > 1:
                kernels.append(march.beam_kernel(self.lanes, cascades))
            if self.adaptive:
                kernels += [march.march_kernel(self.lanes, cascades, True),
                            adaptive.neighbour_laplacian_kernel]
                if self.lanes > 1:
                    kernels.append(march.beam_kernel(self.lanes, cascades, True))
            kernels += self._extra_kernels()
            for kernel in kernels:
                wp.load_module(kernel.module, device=self.device)
            self._loaded.add(key)

    def render(self, frame: OceanFrame, t: float) -> np.ndarray:
        """Linear scene-referred RGB (H x W x 3 float32) of ``frame`` at time ``t`` [s]."""
        out = self.render_device(frame, t)
        if self._host is not None:
            wp.copy(self._host, out)
            wp.synchronize_device(self.device)
            out = self._host
        image = out.numpy()
        return np.array(image, dtype=np.float32, copy=True).reshape(self.height, self.width, 3)

    def render_device(self, frame: OceanFrame, t: float) -> wp.array:
        """The same image left on the renderer's device (H x W vec3, reused next frame)."""
        cam, mp, sh = self._prepare(frame, t)
        self._load_kernels(int(mp.cascades))
        fields = frame.fields
        if not self.adaptive:
            # This thread only waits, so Ctrl-C is taken at once while the bands run.
            parallel.run_all([functools.partial(self._band, cam, mp, sh, fields, *band)
                              for band in self._bands], "render", inline=False)
            return self._out
        # Adaptive (`adaptive`): the centres, each seen over its whole pixel (the
        # horizon's coverage too); then, once every band is done (the flags read the
        # neighbours' rows), the flags, the groups to refine and their samples.
        footprint = sh.footprint_px
        sh.footprint_px = camera.sample_footprint(self.cfg.render.model_copy(
            update={"samples": 1}))
        parallel.run_all([functools.partial(self._centre_band, cam, mp, sh, fields, *band)
                          for band in self._bands], "render", inline=False)
        sh.footprint_px = footprint
        parallel.run_all([functools.partial(self._contrast_band, *band)
                          for band in self._bands], "render", inline=False)
        parallel.run_all([functools.partial(self._groups_band, *band)
                          for band in self._bands], "render", inline=False)
        self._refined_host = None  # read back by `sample_counts` when asked for
        if self._device_list is not None:
            groups = self._device_list(self._refined)
            lists = [groups] if groups.shape[0] > 0 else []
        else:
            entries = adaptive.group_list(self._refined_groups())
            parts = adaptive.split_groups(entries, self.threads, march.BEAMS)
            lists = [wp.array(p, dtype=wp.int32, device=self.device) for p in parts]
        parallel.run_all([functools.partial(self._refine, cam, mp, sh, fields, groups)
                          for groups in lists], "render", inline=False)
        return self._out

    def sample_counts(self) -> np.ndarray:
        """Samples per pixel of the last frame (H x W float32): without adaptive sampling
        ``render.samples``; with it 1 (the centre), or the centre and ``render.samples``
        more where it refined the pixel."""
        if not self.adaptive:
            return np.full((self.height, self.width), float(self.sample_params.samples),
                           dtype=np.float32)
        return adaptive.sample_counts(self._refined_groups(), self.lanes, self.width,
                                      self.sample_params.samples + 1)

    def _refined_groups(self) -> np.ndarray:
        """The last frame's refined lane groups (height x groups, 0 / 1) on the host."""
        if self._refined_host is None:
            self._refined_host = np.array(self._refined.numpy(), copy=True)
        return self._refined_host

    def refined_fraction(self) -> float:
        """Fraction of the last frame's pixels that adaptive sampling refined (1 without
        it)."""
        return float(np.mean(self.sample_counts() > 1.0)) if self.adaptive else 1.0

    def march_steps(self) -> np.ndarray:
        """(march, refinement, beam) steps per pixel of the last sample rendered (stats)."""
        s = np.array(self._steps.numpy(), copy=True)
        s[self._sky_rows_host] = 0
        return np.stack([s & 0xFFFF, (s >> 16) & 0xFF, s >> 24], axis=-1)

    def hits(self) -> np.ndarray:
        """(t, x0, z0, status) per pixel of the last sample rendered (`march`)."""
        h = np.array(self._hits.numpy(), copy=True)
        h[self._sky_rows_host] = (-1.0, 0.0, 0.0, float(march.HIT_NONE))
        return h

    def object_hits(self) -> np.ndarray:
        """(t, object index or -1) per pixel of the last sample rendered."""
        if self.objects.count == 0:
            none = np.empty((self.height, self.width, 2), dtype=np.float32)
            none[..., 0] = self.cfg.render.max_distance
            none[..., 1] = -1.0
            return none
        return np.array(self._object_hits.numpy(), copy=True)

    @property
    def display_exposure_ev(self) -> float:
        """Exposure applied before the display transform [EV]: ``render.exposure`` over
        `DAYLIGHT_EXPOSURE_EV`."""
        return self.cfg.render.exposure + DAYLIGHT_EXPOSURE_EV

    @functools.cached_property
    def display_transform(self) -> colour.Display:
        """The display transform of ``render.ocio`` / ``render.tonemap`` (`colour`)."""
        return colour.Display.from_config(self.cfg.render, self.device, self.threads)

    def display(self, linear: np.ndarray) -> np.ndarray:
        """Display-referred RGB in [0, 1]: exposure (`display_exposure_ev`), then the
        OCIO display transform of ``render.ocio`` (or, without an OCIO config, the
        built-in tonemap and sRGB encoding), see `colour.Display`."""
        return self.display_transform.apply(linear, self.display_exposure_ev)

    def display_metadata(self) -> dict:
        """What frame files carry about `display` (`colour.display_metadata`)."""
        return colour.display_metadata(self.display_transform, self.display_exposure_ev)


__all__ = ["Renderer", "ShadeParams", "shade_kernel"]
