"""A physical, spectral atmosphere: Rayleigh, Mie and ozone with multiple scattering.

The method is Hillaire 2020 ("A Scalable and Production Ready Sky and Atmosphere
Rendering Technique", EGSR; public code sebh/UnrealEngineSkyAtmosphere), computed on a
spherical planet in ``N_BANDS`` wavelength bands and turned into linear sRGB with
colour-science (`optics.spectra_to_xyz`):

1. transmittance table T(r, mu) to the top of the atmosphere (`transmittance_table`),
   in the (x_mu, x_r) parametrisation of Bruneton 2017 (ebruneton/
   precomputed_atmospheric_scattering, functions.glsl);
2. multiple-scattering table Psi_ms(r, mu_s) (`multiple_scattering_table`): second-order
   light L_2 and transfer f_ms, both with an isotropic phase, from 64 directions around
   the point; the infinite series of orders is L_2 / (1 - f_ms) (Hillaire eq. 5-9);
3. the sky seen from the camera's altitude (`sky_radiance_spectral`): single scattering
   of the sun with the Rayleigh and Cornette-Shanks phase functions, plus Psi_ms, along a
   ray to the top of the atmosphere or to the ground (lit by the sun, albedo
   ``ground_albedo``);
4. aerial perspective (`aerial_perspective_table`): the same in-scattering and the
   transmittance from the eye to every distance along every direction, a 3D table over
   (distance, elevation, azimuth from the sun) read per pixel (`environment`).

Constituents (sea-level coefficients, exponential or tent profiles):

- Rayleigh: cross-section of dry air by Bucholtz 1995 (Appl. Opt. 34, 2765, eq. 8 and
  Table 3 fit) at the US Standard Atmosphere's column of air, 2.153e29 molecules/m^2
  (p0 / (m_air g)), spread over an exponential profile of scale height 8 km (Hillaire,
  Bruneton): the optical depth is then Bucholtz's 0.0973 at 550 nm.
- Mie aerosols: extinction from the meteorological visibility V (``sky.aerosol`` [km])
  by Koschmieder's relation beta_ext(550 nm) = 3.912 / V less the air's own Rayleigh
  extinction, Angstrom exponent ``MIE_ANGSTROM_ALPHA`` = 1.3 (Angstrom 1929), single
  scattering albedo 0.9 (Bruneton's demo), scale height 1.2 km and Cornette-Shanks
  asymmetry g = 0.8 (Hillaire). Aerosol optical depth tau_a = beta(550) x 1.2 km; the
  Linke-type turbidity of Preetham 1999 is T = (tau_R + tau_a) / tau_R at 550 nm.
- Ozone: measured absorption cross-section at 233 K (Serdyuchenko, Gorshelev et al.
  2014, IUP Bremen, 10 nm means from Bruneton's demo.cc) and ``sky.ozone`` Dobson units
  (2.687e20 molecules/m^2 each) in a tent from 10 to 40 km peaking at 25 km (Bruneton).
- The sun: the ASTM G-173 extraterrestrial (ETR) spectrum, 10 nm means (Bruneton's
  demo.cc), scaled so that its photopic illuminance is 1.0 = E0, the renderer's unit
  (`sky.SOLAR_ILLUMINANCE_LUX`): sky radiance comes out in E0 per steradian.

Planet: radius 6360 km, atmosphere top 6460 km (Hillaire). Bands: 16 of 20 nm centred
on 390 ... 690 nm (the range `optics` integrates), enough that a low sun reddens with
the spectrally integrated exp(-tau) rather than an RGB one.
"""

from __future__ import annotations

import functools

import numpy as np
import warp as wp

from oceanwarp.util import table_cache

# Warp's own CPU flags (OCEANWARP_CPU_FLAGS through warp_runtime.init): -march=native
# measured no faster for these tables (0.166 vs 0.152 CPU s per environment).
wp.set_module_options({"enable_backward": False})

N_BANDS = 16
"""Wavelength bands of the spectral computation."""
WAVELENGTHS_NM = 390.0 + 20.0 * np.arange(N_BANDS)
"""Band centres [nm]."""
spectrum = wp.types.vector(length=N_BANDS, dtype=wp.float32)
"""A value per wavelength band."""

BOTTOM_RADIUS_M = 6_360_000.0
"""Planet radius [m] (Hillaire 2020, Bruneton 2017)."""
TOP_RADIUS_M = 6_460_000.0
"""Radius of the top of the atmosphere [m] (Hillaire 2020)."""
RAYLEIGH_SCALE_HEIGHT_M = 8000.0
"""[m] (Hillaire 2020, Bruneton 2017)."""
AIR_COLUMN_PER_M2 = 101_325.0 / (28.9644e-3 / 6.02214076e23 * 9.80665)
"""Molecules of air above 1 m^2 of sea level: p0 / (m_air g) with the US Standard
Atmosphere 1976's p0 = 101325 Pa and molar mass 28.9644 g/mol [1/m^2]."""
MIE_SCALE_HEIGHT_M = 1200.0
"""[m] (Hillaire 2020, Bruneton 2017)."""
MIE_G = 0.8
"""Cornette-Shanks asymmetry of aerosols [1] (Hillaire 2020)."""
MIE_SINGLE_SCATTERING_ALBEDO = 0.9
"""[1] (Bruneton 2017 demo; Hillaire's 3.996 / (3.996 + 4.4) is 0.48, a dusty haze)."""
MIE_ANGSTROM_ALPHA = 1.3
"""Angstrom exponent of aerosol extinction [1] (Angstrom 1929, continental mean)."""
KOSCHMIEDER = 3.912
"""-ln(0.02): visibility V = 3.912 / beta_ext at a 2 % contrast threshold [1]."""
DOBSON_UNIT_PER_M2 = 2.687e20
"""Molecules of ozone per m^2 in one Dobson unit."""
OZONE_TENT_M = (10_000.0, 25_000.0, 40_000.0)
"""Ozone profile: zero at 10 km, peak at 25 km, zero at 40 km (Bruneton 2017) [m]."""

TRANSMITTANCE_SIZE = (256, 64)
"""(mu, r) texels of the transmittance table (Hillaire 2020)."""
MULTIPLE_SCATTERING_SIZE = 32
"""(mu_s, r) texels per side of the multiple-scattering table (Hillaire 2020)."""
TRANSMITTANCE_STEPS = 64
MULTIPLE_SCATTERING_STEPS = 20
SKY_STEPS = 30
"""Ray-march steps of the tables and of a sky ray (quadratic spacing for the sky)."""

# ASTM G-173 extraterrestrial spectral irradiance, W m^-2 nm^-1, 10 nm means from 360 nm
# (Bruneton 2017, demo.cc).
_SOLAR_ASTM_G173 = np.array([
    1.11776, 1.14259, 1.01249, 1.14716, 1.72765, 1.73054, 1.6887, 1.61253,
    1.91198, 2.03474, 2.02042, 2.02212, 1.93377, 1.95809, 1.91686, 1.8298,
    1.8685, 1.8931, 1.85149, 1.8504, 1.8341, 1.8345, 1.8147, 1.78158, 1.7533,
    1.6965, 1.68194, 1.64654, 1.6048, 1.52143, 1.55622, 1.5113, 1.474, 1.4482,
    1.41018, 1.36775, 1.34188, 1.31429, 1.28303, 1.26758, 1.2367, 1.2082,
    1.18737, 1.14683, 1.12362, 1.1058, 1.07124, 1.04992])  # fmt: skip
# Ozone absorption cross-section at 233 K, m^2, 10 nm means from 360 nm (Serdyuchenko et
# al. 2014, IUP Bremen o3spectra2011; Bruneton 2017, demo.cc).
_OZONE_CROSS_SECTION = np.array([
    1.18e-27, 2.182e-28, 2.818e-28, 6.636e-28, 1.527e-27, 2.763e-27, 5.52e-27,
    8.451e-27, 1.582e-26, 2.316e-26, 3.669e-26, 4.924e-26, 7.752e-26, 9.016e-26,
    1.48e-25, 1.602e-25, 2.139e-25, 2.755e-25, 3.091e-25, 3.5e-25, 4.266e-25,
    4.672e-25, 4.398e-25, 4.701e-25, 5.019e-25, 4.305e-25, 3.74e-25, 3.215e-25,
    2.662e-25, 2.238e-25, 1.852e-25, 1.473e-25, 1.209e-25, 9.423e-26, 7.455e-26,
    6.566e-26, 5.105e-26, 4.15e-26, 4.228e-26, 3.237e-26, 2.451e-26, 2.801e-26,
    2.534e-26, 1.624e-26, 1.465e-26, 2.078e-26, 1.383e-26, 7.105e-27])  # fmt: skip
_TABLE_WAVELENGTHS_NM = 365.0 + 10.0 * np.arange(_SOLAR_ASTM_G173.size)  # bin centres


@wp.struct
class AtmosphereParams:
    """The atmosphere's constituents per band (`Atmosphere` builds it)."""

    bottom_radius: float  # [m]
    top_radius: float  # [m]
    rayleigh_scattering: spectrum  # at sea level [1/m]
    rayleigh_scale_height: float  # [m]
    mie_scattering: spectrum  # at sea level [1/m]
    mie_extinction: spectrum  # at sea level [1/m]
    mie_scale_height: float  # [m]
    mie_g: float  # [1]
    ozone_absorption: spectrum  # at the tent's peak [1/m]
    ozone_bottom: float  # [m]
    ozone_peak: float  # [m]
    ozone_top: float  # [m]
    ground_albedo: float  # [1]
    solar_irradiance: spectrum  # above the atmosphere [E0 per band weight]
    sun_angular_radius: float  # [rad]


# ----------------------------------------------------------------------------- device


@wp.func
def spectrum_exp(x: spectrum):
    """exp per band."""
    out = spectrum()
    for k in range(wp.static(N_BANDS)):
        out[k] = wp.exp(x[k])
    return out


@wp.func
def segment_gain(ext: spectrum, step_tr: spectrum, dt: float):
    """int_0^dt exp(-ext s) ds = (1 - exp(-ext dt)) / ext per band (dt where ext = 0),
    given step_tr = exp(-ext dt): what a constant source along a march step adds."""
    gain = spectrum()
    for k in range(wp.static(N_BANDS)):
        if ext[k] > 0.0:
            gain[k] = (1.0 - step_tr[k]) / ext[k]
        else:
            gain[k] = dt
    return gain


@wp.func
def spectrum_div(a: spectrum, b: spectrum):
    """a / b per band, 0 where b is 0."""
    out = spectrum()
    for k in range(wp.static(N_BANDS)):
        if b[k] > 0.0:
            out[k] = a[k] / b[k]
    return out


@wp.func
def ray_sphere_exit(r: float, mu: float, radius: float):
    """Distance along a ray from radius r with cosine mu to where it leaves the sphere of
    ``radius`` (r <= radius) [m]."""
    disc = r * r * (mu * mu - 1.0) + radius * radius
    return wp.max(-r * mu + wp.sqrt(wp.max(disc, 0.0)), 0.0)


@wp.func
def ray_hits_ground(r: float, mu: float, bottom: float):
    """Whether a ray from radius r with cosine mu meets the planet."""
    return mu < 0.0 and r * r * (mu * mu - 1.0) + bottom * bottom >= 0.0


@wp.func
def ray_ground_distance(r: float, mu: float, bottom: float):
    """Distance to the planet along a ray that meets it [m]."""
    disc = r * r * (mu * mu - 1.0) + bottom * bottom
    return wp.max(-r * mu - wp.sqrt(wp.max(disc, 0.0)), 0.0)


@wp.func
def ozone_density(atm: AtmosphereParams, h: float):
    """Tent profile of ozone, 1 at its peak [1]."""
    if h < atm.ozone_peak:
        return wp.max((h - atm.ozone_bottom) / (atm.ozone_peak - atm.ozone_bottom), 0.0)
    return wp.max((atm.ozone_top - h) / (atm.ozone_top - atm.ozone_peak), 0.0)


@wp.func
def scattering_at(atm: AtmosphereParams, h: float):
    """(Rayleigh scattering, Mie scattering, extinction) at altitude h [1/m]."""
    hc = wp.max(h, 0.0)
    rd = wp.exp(-hc / atm.rayleigh_scale_height)
    md = wp.exp(-hc / atm.mie_scale_height)
    ray = atm.rayleigh_scattering * rd
    mie = atm.mie_scattering * md
    ext = ray + atm.mie_extinction * md + atm.ozone_absorption * ozone_density(atm, hc)
    return ray, mie, ext


@wp.func
def rayleigh_phase(cos_theta: float):
    """3 / (16 pi) (1 + cos^2) [1/sr]."""
    return 3.0 / (16.0 * wp.pi) * (1.0 + cos_theta * cos_theta)


@wp.func
def cornette_shanks_phase(cos_theta: float, g: float):
    """Cornette and Shanks 1992: 3 (1 - g^2) (1 + cos^2) / (8 pi (2 + g^2)
    (1 + g^2 - 2 g cos)^1.5) [1/sr]."""
    k = 3.0 / (8.0 * wp.pi) * (1.0 - g * g) / (2.0 + g * g)
    denom = 1.0 + g * g - 2.0 * g * cos_theta
    return k * (1.0 + cos_theta * cos_theta) / (denom * wp.sqrt(denom))


@wp.func
def transmittance_uv_to_r_mu(atm: AtmosphereParams, x_mu: float, x_r: float):
    """Bruneton 2017's inverse mapping: table coordinates in [0, 1]^2 -> (r, mu)."""
    big_h = wp.sqrt(atm.top_radius * atm.top_radius - atm.bottom_radius * atm.bottom_radius)
    rho = big_h * x_r
    r = wp.sqrt(rho * rho + atm.bottom_radius * atm.bottom_radius)
    d_min = atm.top_radius - r
    d_max = rho + big_h
    d = d_min + x_mu * (d_max - d_min)
    mu = wp.float32(1.0)
    if d > 0.0:
        mu = wp.clamp((big_h * big_h - rho * rho - d * d) / (2.0 * r * d), -1.0, 1.0)
    return r, mu


@wp.func
def transmittance_r_mu_to_uv(atm: AtmosphereParams, r: float, mu: float):
    """Bruneton 2017's mapping (r, mu) -> table coordinates in [0, 1]^2."""
    big_h = wp.sqrt(atm.top_radius * atm.top_radius - atm.bottom_radius * atm.bottom_radius)
    rho = wp.sqrt(wp.max(r * r - atm.bottom_radius * atm.bottom_radius, 0.0))
    d = ray_sphere_exit(r, mu, atm.top_radius)
    d_min = atm.top_radius - r
    d_max = rho + big_h
    x_mu = wp.clamp((d - d_min) / wp.max(d_max - d_min, 1.0e-3), 0.0, 1.0)
    return x_mu, wp.clamp(rho / big_h, 0.0, 1.0)


@wp.func
def optical_depth_to_top(atm: AtmosphereParams, r: float, mu: float, steps: int):
    """Optical depth from radius r along mu to the top of the atmosphere: the midpoint
    rule in s with t = L s^2 (dt = 2 L s ds), dense where the air is, near the start."""
    length = ray_sphere_exit(r, mu, atm.top_radius)
    ds = 1.0 / float(steps)
    tau = spectrum()
    for i in range(steps):
        s = (float(i) + 0.5) * ds
        t = length * s * s
        ri = wp.sqrt(r * r + t * t + 2.0 * r * mu * t)
        _ray, _mie, ext = scattering_at(atm, ri - atm.bottom_radius)
        tau = tau + ext * (2.0 * length * s * ds)
    return tau


@wp.func
def lookup_2d(table: wp.array2d(dtype=spectrum), x: float, y: float):
    """Bilinear read of a node-centred table at (x, y) in [0, 1]^2 (x along columns)."""
    h = table.shape[0]
    w = table.shape[1]
    fx = wp.clamp(x, 0.0, 1.0) * float(w - 1)
    fy = wp.clamp(y, 0.0, 1.0) * float(h - 1)
    i0 = wp.min(int(fx), w - 2)
    j0 = wp.min(int(fy), h - 2)
    ax = fx - float(i0)
    ay = fy - float(j0)
    top = table[j0, i0] * (1.0 - ax) + table[j0, i0 + 1] * ax
    bottom = table[j0 + 1, i0] * (1.0 - ax) + table[j0 + 1, i0 + 1] * ax
    return top * (1.0 - ay) + bottom * ay


@wp.func
def sun_transmittance(atm: AtmosphereParams, tlut: wp.array2d(dtype=spectrum), r: float,
                      mu_s: float):
    """Transmittance toward the sun from radius r, the sun's cosine mu_s there, with the
    fraction of the sun's disk above the planet's horizon (linear across the disk)."""
    x_mu, x_r = transmittance_r_mu_to_uv(atm, r, mu_s)
    s = atm.bottom_radius / wp.max(r, atm.bottom_radius)
    sin_h = wp.sqrt(wp.max(1.0 - s * s, 0.0))  # -cos of the horizon's zenith angle
    # Elevation of the sun above the horizon (small angles), in disk radii.
    above = (wp.asin(wp.clamp(mu_s, -1.0, 1.0)) + wp.asin(sin_h)) / atm.sun_angular_radius
    visible = wp.clamp(0.5 + 0.5 * above, 0.0, 1.0)
    return lookup_2d(tlut, x_mu, x_r) * visible


@wp.func
def multiple_scattering_lookup(atm: AtmosphereParams, mslut: wp.array2d(dtype=spectrum),
                               r: float, mu_s: float):
    """Psi_ms at radius r for the sun's cosine mu_s (per unit solar irradiance)."""
    h = (r - atm.bottom_radius) / (atm.top_radius - atm.bottom_radius)
    return lookup_2d(mslut, 0.5 + 0.5 * mu_s, h)


@wp.func
def integrate_scattering(atm: AtmosphereParams, tlut: wp.array2d(dtype=spectrum),
                         mslut: wp.array2d(dtype=spectrum), r0: float, d: wp.vec3,
                         sun: wp.vec3, t0: float, t1: float, steps: int, quadratic: int,
                         t_in: spectrum):
    """In-scattered radiance (per unit solar irradiance) and transmittance from t0 to t1
    along direction d from the point (0, r0, 0), planet centre at the origin; ``t_in``
    is the transmittance from the eye to t0. Energy-conserving step integration
    (Hillaire 2020, eq. 11)."""
    origin = wp.vec3(0.0, r0, 0.0)
    cos_vs = wp.dot(d, sun)
    phase_r = rayleigh_phase(cos_vs)
    phase_m = cornette_shanks_phase(cos_vs, atm.mie_g)
    lum = spectrum()
    tr = t_in
    t_prev = t0
    for i in range(steps):
        s = (float(i) + 1.0) / float(steps)
        if quadratic != 0:
            s = s * s
        t = t0 + (t1 - t0) * s
        dt = t - t_prev
        tm = 0.5 * (t + t_prev)
        t_prev = t
        p = origin + d * tm
        r = wp.length(p)
        up = p / r
        mu_s = wp.dot(up, sun)
        ray, mie, ext = scattering_at(atm, r - atm.bottom_radius)
        t_sun = sun_transmittance(atm, tlut, r, mu_s)
        psi = multiple_scattering_lookup(atm, mslut, r, mu_s)
        source = wp.cw_mul(t_sun, ray * phase_r + mie * phase_m) + wp.cw_mul(psi, ray + mie)
        step_tr = spectrum_exp(ext * (-dt))
        gain = segment_gain(ext, step_tr, dt)
        lum = lum + wp.cw_mul(tr, wp.cw_mul(source, gain))
        tr = wp.cw_mul(tr, step_tr)
    return lum, tr


@wp.func
def sky_radiance_spectral(atm: AtmosphereParams, tlut: wp.array2d(dtype=spectrum),
                          mslut: wp.array2d(dtype=spectrum), altitude: float, d: wp.vec3,
                          sun: wp.vec3):
    """Sky radiance toward d seen from ``altitude`` [m], per unit solar irradiance: the
    path to the top of the atmosphere, or to the sunlit ground (its albedo) below."""
    r0 = atm.bottom_radius + wp.max(altitude, 0.0)
    mu = d[1]
    ground = ray_hits_ground(r0, mu, atm.bottom_radius)
    t1 = wp.float32(0.0)
    if ground:
        t1 = ray_ground_distance(r0, mu, atm.bottom_radius)
    else:
        t1 = ray_sphere_exit(r0, mu, atm.top_radius)
    one = spectrum()
    for k in range(wp.static(N_BANDS)):
        one[k] = 1.0
    lum, tr = integrate_scattering(atm, tlut, mslut, r0, d, sun, 0.0, t1, wp.static(SKY_STEPS),
                                   1, one)
    if ground:
        p = wp.vec3(0.0, r0, 0.0) + d * t1
        up = wp.normalize(p)
        mu_s = wp.dot(up, sun)
        t_sun = sun_transmittance(atm, tlut, atm.bottom_radius, mu_s)
        lum = lum + wp.cw_mul(tr, t_sun) * (atm.ground_albedo / wp.pi * wp.max(mu_s, 0.0))
    return lum


@wp.kernel
def transmittance_table(atm: AtmosphereParams, steps: int, out: wp.array2d(dtype=spectrum)):
    """T(r, mu) to the top of the atmosphere on Bruneton's (x_mu, x_r) grid nodes."""
    j, i = wp.tid()
    x_mu = float(i) / float(out.shape[1] - 1)
    x_r = float(j) / float(out.shape[0] - 1)
    r, mu = transmittance_uv_to_r_mu(atm, x_mu, x_r)
    out[j, i] = spectrum_exp(-optical_depth_to_top(atm, r, mu, steps))


@wp.kernel
def multiple_scattering_table(atm: AtmosphereParams, tlut: wp.array2d(dtype=spectrum),
                              directions: int, steps: int, out: wp.array2d(dtype=spectrum),
                              transfer: wp.array2d(dtype=spectrum)):
    """Psi_ms(r, mu_s) = L_2 / (1 - f_ms) per unit solar irradiance (Hillaire 2020, 5.5):
    from ``directions``^2 directions over the sphere (stratified in cos theta and phi),
    the second-order radiance L_2 (single scattering with an isotropic phase, and the
    sunlit ground) and the transfer f_ms (the fraction of isotropically scattered light
    that scatters once more back into the point); ``transfer`` keeps f_ms."""
    j, i = wp.tid()
    mu_s = 2.0 * float(i) / float(out.shape[1] - 1) - 1.0
    h = float(j) / float(out.shape[0] - 1) * (atm.top_radius - atm.bottom_radius)
    r0 = atm.bottom_radius + wp.max(h, 1.0)
    sun = wp.vec3(wp.sqrt(wp.max(1.0 - mu_s * mu_s, 0.0)), mu_s, 0.0)
    iso = 1.0 / (4.0 * wp.pi)
    l2 = spectrum()
    fms = spectrum()
    n = directions
    weight = 1.0 / float(n * n)  # uniform sphere: each direction 4 pi / n^2, times p_u
    for a in range(n):
        cos_t = 1.0 - 2.0 * (float(a) + 0.5) / float(n)
        sin_t = wp.sqrt(wp.max(1.0 - cos_t * cos_t, 0.0))
        for b in range(n):
            phi = 2.0 * wp.pi * (float(b) + 0.5) / float(n)
            d = wp.vec3(sin_t * wp.cos(phi), cos_t, sin_t * wp.sin(phi))
            ground = ray_hits_ground(r0, cos_t, atm.bottom_radius)
            t1 = wp.float32(0.0)
            if ground:
                t1 = ray_ground_distance(r0, cos_t, atm.bottom_radius)
            else:
                t1 = ray_sphere_exit(r0, cos_t, atm.top_radius)
            dt = t1 / float(steps)
            tr = spectrum()
            for k in range(wp.static(N_BANDS)):
                tr[k] = 1.0
            lum = spectrum()
            f = spectrum()
            origin = wp.vec3(0.0, r0, 0.0)
            for s in range(steps):
                p = origin + d * ((float(s) + 0.5) * dt)
                r = wp.length(p)
                ms_s = wp.dot(p / r, sun)
                ray, mie, ext = scattering_at(atm, r - atm.bottom_radius)
                sca = ray + mie
                step_tr = spectrum_exp(ext * (-dt))
                gain = segment_gain(ext, step_tr, dt)
                t_sun = sun_transmittance(atm, tlut, r, ms_s)
                lum = lum + wp.cw_mul(tr, wp.cw_mul(wp.cw_mul(t_sun, sca) * iso, gain))
                f = f + wp.cw_mul(tr, wp.cw_mul(sca, gain))
                tr = wp.cw_mul(tr, step_tr)
            if ground:
                p = origin + d * t1
                g_mu = wp.dot(wp.normalize(p), sun)
                t_sun = sun_transmittance(atm, tlut, atm.bottom_radius, g_mu)
                lum = lum + wp.cw_mul(tr, t_sun) * (atm.ground_albedo / wp.pi
                                                    * wp.max(g_mu, 0.0))
            l2 = l2 + lum * weight
            fms = fms + f * (weight * iso * 4.0 * wp.pi)
    psi = spectrum()
    for k in range(wp.static(N_BANDS)):
        psi[k] = l2[k] / (1.0 - wp.min(fms[k], 0.999))
    out[j, i] = psi
    transfer[j, i] = fms


@wp.kernel
def sky_radiance_directions(atm: AtmosphereParams, tlut: wp.array2d(dtype=spectrum),
                            mslut: wp.array2d(dtype=spectrum), altitude: float, sun: wp.vec3,
                            dirs: wp.array(dtype=wp.vec3), out: wp.array(dtype=spectrum)):
    """Spectral sky radiance (per unit solar irradiance) toward each of ``dirs``."""
    i = wp.tid()
    out[i] = wp.cw_mul(sky_radiance_spectral(atm, tlut, mslut, altitude,
                                             wp.normalize(dirs[i]), sun),
                       atm.solar_irradiance)


@wp.kernel
def sun_transmittance_directions(atm: AtmosphereParams, tlut: wp.array2d(dtype=spectrum),
                                 altitude: float, sun: wp.vec3, out: wp.array(dtype=spectrum)):
    """Transmittance toward the sun from ``altitude`` (one thread)."""
    r0 = atm.bottom_radius + wp.max(altitude, 0.0)
    out[0] = sun_transmittance(atm, tlut, r0, sun[1])


@wp.func
def aerial_distance(u: float, half: float):
    """Distance of the aerial-perspective slice coordinate u in [0, 1): t = half u / (1 - u)."""
    return half * u / (1.0 - u)


@wp.kernel
def aerial_perspective_table(atm: AtmosphereParams, tlut: wp.array2d(dtype=spectrum),
                             mslut: wp.array2d(dtype=spectrum), altitude: float,
                             sun_elevation: float, half: float, u_max: float, substeps: int,
                             inscatter: wp.array3d(dtype=spectrum),
                             transmittance: wp.array3d(dtype=spectrum)):
    """In-scattered radiance (times the solar spectrum) and transmittance from the eye
    at ``altitude`` to the distance of every slice along each direction (elevation
    index j, azimuth-from-the-sun index k); the ground is the flat sea, so altitudes
    below it count as sea level. Slice 0 is the eye (0 and 1)."""
    j, k = wp.tid()
    slices = inscatter.shape[0]
    ne = inscatter.shape[1]
    na = inscatter.shape[2]
    # Elevation: e = sign(x) x^2 (pi / 2) for x in [-1, 1] (dense near the horizon).
    x = 2.0 * float(j) / float(ne - 1) - 1.0
    el = wp.sign(x) * x * x * (0.5 * wp.pi)
    az = wp.pi * float(k) / float(na - 1)
    d = wp.vec3(wp.cos(el) * wp.cos(az), wp.sin(el), wp.cos(el) * wp.sin(az))
    sun = wp.vec3(wp.cos(sun_elevation), wp.sin(sun_elevation), 0.0)
    r0 = atm.bottom_radius + wp.max(altitude, 0.0)
    lum = spectrum()
    tr = spectrum()
    for b in range(wp.static(N_BANDS)):
        tr[b] = 1.0
    inscatter[0, j, k] = lum
    transmittance[0, j, k] = tr
    t_prev = wp.float32(0.0)
    for s in range(1, slices):
        t = aerial_distance(u_max * float(s) / float(slices - 1), half)
        seg, tr_new = integrate_scattering(atm, tlut, mslut, r0, d, sun, t_prev, t, substeps, 0,
                                           tr)
        lum = lum + seg
        tr = tr_new
        inscatter[s, j, k] = wp.cw_mul(lum, atm.solar_irradiance)
        transmittance[s, j, k] = tr
        t_prev = t


# ----------------------------------------------------------------------------- host


def bucholtz_rayleigh_cross_section(wavelength_nm) -> np.ndarray:
    """Rayleigh scattering cross-section of dry air per molecule [m^2]: Bucholtz 1995,
    Appl. Opt. 34(15) 2765, eq. 8 fit sigma = A lambda^-(B + C lambda + D / lambda) cm^2
    (lambda in um) with Table 3's coefficients for 0.2-0.5 um and above 0.5 um."""
    lam = np.asarray(wavelength_nm, dtype=np.float64) * 1.0e-3
    short = lam < 0.5
    a = np.where(short, 3.01577e-28, 4.01061e-28)
    b = np.where(short, 3.55212, 3.99668)
    c = np.where(short, 1.35579, 1.10298e-3)
    d = np.where(short, 0.11563, 2.71393e-2)
    return a * lam ** -(b + c * lam + d / lam) * 1.0e-4


def rayleigh_scattering_sea_level(wavelength_nm) -> np.ndarray:
    """Rayleigh scattering coefficient at sea level [1/m] of the exponential profile
    that holds the standard column of air (`AIR_COLUMN_PER_M2`)."""
    density = AIR_COLUMN_PER_M2 / RAYLEIGH_SCALE_HEIGHT_M
    return bucholtz_rayleigh_cross_section(wavelength_nm) * density


def rayleigh_optical_depth(wavelength_nm) -> np.ndarray:
    """Vertical Rayleigh optical depth from sea level [1] (0.0973 at 550 nm)."""
    return bucholtz_rayleigh_cross_section(wavelength_nm) * AIR_COLUMN_PER_M2


def aerosol_extinction_550(visibility_km: float) -> float:
    """Sea-level aerosol extinction at 550 nm [1/m] of a visibility [km] (Koschmieder)."""
    total = KOSCHMIEDER / (visibility_km * 1000.0)
    return max(total - float(rayleigh_scattering_sea_level(550.0)), 0.0)


def max_visibility_km() -> float:
    """The visibility of air without aerosols (Rayleigh extinction alone) [km]."""
    return KOSCHMIEDER / float(rayleigh_scattering_sea_level(550.0)) / 1000.0


def aerosol_optical_depth_550(visibility_km: float) -> float:
    """Vertical aerosol optical depth at 550 nm [1]."""
    return aerosol_extinction_550(visibility_km) * MIE_SCALE_HEIGHT_M


def turbidity_of_visibility(visibility_km: float) -> float:
    """Linke-type turbidity (tau_R + tau_a) / tau_R at 550 nm (Preetham 1999's T)."""
    tau_r = float(rayleigh_optical_depth(550.0))
    return (tau_r + aerosol_optical_depth_550(visibility_km)) / tau_r


def _band_average(table_nm: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Mean of a 10 nm table over each 20 nm band."""
    fine = np.arange(380.0, 700.0, 1.0) + 0.5
    v = np.interp(fine, table_nm, values)
    return v.reshape(N_BANDS, 20).mean(axis=1)


@functools.lru_cache(maxsize=1)
def band_to_xyz() -> np.ndarray:
    """(N_BANDS, 3): XYZ of a unit value in each band (piecewise linear between band
    centres, CIE 1931 observer, colour-science): xyz = spectrum @ band_to_xyz()."""
    from oceanwarp.render import optics

    return optics.spectra_to_xyz(WAVELENGTHS_NM, np.eye(N_BANDS), illuminant=None)


@functools.lru_cache(maxsize=1)
def band_to_rgb() -> np.ndarray:
    """(N_BANDS, 3): linear sRGB of a unit value in each band: rgb = spectrum @ it."""
    from oceanwarp.render import optics

    return band_to_xyz() @ optics.xyz_to_linear_srgb_matrix().T


@functools.lru_cache(maxsize=1)
def solar_spectrum() -> np.ndarray:
    """Extraterrestrial solar irradiance per band, scaled so its luminance Y is 1 (E0)."""
    e = _band_average(_TABLE_WAVELENGTHS_NM, _SOLAR_ASTM_G173)
    return e / float(e @ band_to_xyz()[:, 1])


def spectrum_to_rgb(values: np.ndarray) -> np.ndarray:
    """(..., N_BANDS) spectra -> (..., 3) linear sRGB."""
    return np.asarray(values, dtype=np.float64) @ band_to_rgb()


def transmittance_to_rgb(tr: np.ndarray) -> np.ndarray:
    """(..., N_BANDS) transmittances -> (..., 3) per-channel transmittance of sunlight:
    rgb(T x sun) / rgb(sun), in [0, 1]."""
    sun = solar_spectrum()
    white = sun @ band_to_rgb()
    return np.clip((np.asarray(tr, dtype=np.float64) * sun) @ band_to_rgb() / white, 0.0, 1.0)


@functools.lru_cache(maxsize=8)
def cached(visibility_km: float, ozone_du: float, ground_albedo: float,
           sun_angular_radius: float, device: str) -> Atmosphere:
    """One `Atmosphere` per set of constituents and device: its transmittance and
    multiple-scattering tables do not depend on the sun, so a new sun position only
    costs its sky and aerial-perspective tables."""
    return Atmosphere(visibility_km, ozone_du, ground_albedo, sun_angular_radius, device)


class Atmosphere:
    """The atmosphere's tables for one set of constituents on one device.

    visibility_km: meteorological visibility (aerosol load) [km].
    ozone_du: ozone column [Dobson units].
    ground_albedo: albedo of the ground below the sky [1].
    sun_angular_radius: [rad], for the disk's setting below the horizon.
    """

    def __init__(self, visibility_km: float = 30.0, ozone_du: float = 300.0,
                 ground_albedo: float = 0.08, sun_angular_radius: float = 0.004625,
                 device="cpu"):
        if not 0.0 < visibility_km:
            raise ValueError(f"visibility_km must be > 0, got {visibility_km}")
        self.device = wp.get_device(device)
        self.visibility_km = float(visibility_km)
        self.ozone_du = float(ozone_du)
        self.params = self._params(visibility_km, ozone_du, ground_albedo, sun_angular_radius)
        # The tables depend only on the constituents (and this code and build): kept
        # between processes (`table_cache`), 0.3 s of a CPU start-up otherwise.
        key = (table_cache.struct_key(self.params), TRANSMITTANCE_SIZE, TRANSMITTANCE_STEPS,
               MULTIPLE_SCATTERING_SIZE, MULTIPLE_SCATTERING_STEPS,
               table_cache.package_digest(), table_cache.device_key(self.device))
        tables = table_cache.kept("atmosphere", key, self._compute_tables)
        self.transmittance, self.multiple_scattering, self.transfer = (
            wp.array(tables[k], dtype=spectrum, device=self.device)
            for k in ("transmittance", "multiple_scattering", "transfer"))

    def _compute_tables(self) -> dict[str, np.ndarray]:
        """The transmittance, multiple-scattering and transfer tables, on this device."""
        transmittance = wp.empty(TRANSMITTANCE_SIZE[::-1], dtype=spectrum, device=self.device)
        wp.launch(transmittance_table, dim=transmittance.shape,
                  inputs=[self.params, TRANSMITTANCE_STEPS, transmittance],
                  device=self.device)
        m = MULTIPLE_SCATTERING_SIZE
        multiple = wp.empty((m, m), dtype=spectrum, device=self.device)
        transfer = wp.empty((m, m), dtype=spectrum, device=self.device)
        wp.launch(multiple_scattering_table, dim=(m, m),
                  inputs=[self.params, transmittance, 8, MULTIPLE_SCATTERING_STEPS,
                          multiple, transfer], device=self.device)
        return {"transmittance": transmittance.numpy(), "multiple_scattering": multiple.numpy(),
                "transfer": transfer.numpy()}

    @staticmethod
    def _params(visibility_km, ozone_du, ground_albedo, sun_angular_radius):
        wl = WAVELENGTHS_NM
        p = AtmosphereParams()
        p.bottom_radius = BOTTOM_RADIUS_M
        p.top_radius = TOP_RADIUS_M
        p.rayleigh_scattering = spectrum(*rayleigh_scattering_sea_level(wl))
        p.rayleigh_scale_height = RAYLEIGH_SCALE_HEIGHT_M
        mie_ext = aerosol_extinction_550(visibility_km) * (wl / 550.0) ** -MIE_ANGSTROM_ALPHA
        p.mie_extinction = spectrum(*mie_ext)
        p.mie_scattering = spectrum(*(mie_ext * MIE_SINGLE_SCATTERING_ALBEDO))
        p.mie_scale_height = MIE_SCALE_HEIGHT_M
        p.mie_g = MIE_G
        lo, peak, hi = OZONE_TENT_M
        peak_density = ozone_du * DOBSON_UNIT_PER_M2 / (0.5 * (hi - lo))  # tent area
        sigma_o3 = _band_average(_TABLE_WAVELENGTHS_NM, _OZONE_CROSS_SECTION)
        p.ozone_absorption = spectrum(*(sigma_o3 * peak_density))
        p.ozone_bottom, p.ozone_peak, p.ozone_top = lo, peak, hi
        p.ground_albedo = float(ground_albedo)
        p.solar_irradiance = spectrum(*solar_spectrum())
        p.sun_angular_radius = float(sun_angular_radius)
        return p

    # -- queries ---------------------------------------------------------------------

    def sky_spectral(self, dirs: np.ndarray, sun_dir, altitude_m: float) -> np.ndarray:
        """(N, N_BANDS) spectral sky radiance [E0/sr per band weight] toward ``dirs``."""
        d = np.ascontiguousarray(np.asarray(dirs, dtype=np.float32).reshape(-1, 3))
        out = wp.empty(d.shape[0], dtype=spectrum, device=self.device)
        if d.shape[0]:
            wp.launch(sky_radiance_directions, dim=d.shape[0],
                      inputs=[self.params, self.transmittance, self.multiple_scattering,
                              float(altitude_m), wp.vec3(*np.asarray(sun_dir, np.float32)),
                              wp.array(d, dtype=wp.vec3, device=self.device), out],
                      device=self.device)
        return out.numpy().astype(np.float64)

    def sky_rgb(self, dirs: np.ndarray, sun_dir, altitude_m: float) -> np.ndarray:
        """(N, 3) linear-sRGB sky radiance [E0/sr], no sun disk, >= 0."""
        return np.clip(spectrum_to_rgb(self.sky_spectral(dirs, sun_dir, altitude_m)), 0.0, None)

    def sun_transmittance_spectral(self, sun_dir, altitude_m: float) -> np.ndarray:
        """(N_BANDS,) transmittance toward the sun's centre (times its visible fraction)."""
        out = wp.empty(1, dtype=spectrum, device=self.device)
        wp.launch(sun_transmittance_directions, dim=1,
                  inputs=[self.params, self.transmittance, float(altitude_m),
                          wp.vec3(*np.asarray(sun_dir, np.float32)), out], device=self.device)
        return out.numpy()[0].astype(np.float64)

    def sun_irradiance_rgb(self, sun_dir, altitude_m: float) -> np.ndarray:
        """Normal irradiance of the sun at ``altitude_m`` [E0], linear sRGB, >= 0."""
        tr = self.sun_transmittance_spectral(sun_dir, altitude_m)
        return np.clip(spectrum_to_rgb(tr * solar_spectrum()), 0.0, None)

    def aerial_perspective(self, altitude_m: float, sun_elevation_rad: float,
                           slices: int, elevations: int, azimuths: int, half_m: float,
                           max_m: float, substeps: int = 4):
        """(in-scattered RGB [E0/sr], transmittance RGB), each (slices, elevations,
        azimuths, 3), over slice distances t = half u / (1 - u), u uniform up to the one
        of ``max_m``."""
        shape = (slices, elevations, azimuths)
        ins = wp.empty(shape, dtype=spectrum, device=self.device)
        trs = wp.empty(shape, dtype=spectrum, device=self.device)
        u_max = max_m / (max_m + half_m)
        wp.launch(aerial_perspective_table, dim=(elevations, azimuths),
                  inputs=[self.params, self.transmittance, self.multiple_scattering,
                          float(altitude_m), float(sun_elevation_rad), float(half_m),
                          float(u_max), int(substeps), ins, trs], device=self.device)
        rgb = np.clip(spectrum_to_rgb(ins.numpy()), 0.0, None)
        return rgb, transmittance_to_rgb(trs.numpy())


__all__ = ["Atmosphere", "AtmosphereParams", "N_BANDS", "WAVELENGTHS_NM",
           "rayleigh_optical_depth", "solar_spectrum", "turbidity_of_visibility"]
