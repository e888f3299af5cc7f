"""Analytic daylight: Preetham et al. 1999 sky, sun disk with limb darkening, sun colour.

This is ``sky.model: preetham``; the default physical sky is `atmosphere`, and the
renderer reads either through `environment.Environment`. `SkyParams` carries the sun
disk (direction, disk colour, radius, limb darkening) for both models; its Perez fields
are the Preetham model's alone.

Preetham, Shirley, Smits, "A Practical Analytic Model for Daylight", SIGGRAPH 1999:
the Perez et al. distribution

    F(theta, gamma) = (1 + A exp(B / cos theta)) (1 + C exp(D gamma) + E cos^2 gamma)

for luminance Y and chromaticities x, y, with A..E linear in turbidity T, and the
zenith values Y_z, x_z, y_z from the paper's appendix; Y = Y_z F(theta, gamma) /
F(0, theta_s). theta is the view zenith angle, gamma the view-sun angle, theta_s the
sun zenith angle. The per-configuration numbers are computed on the host in numpy
(``preetham_perez_coefficients``, ``preetham_zenith``) and travel to kernels in
``SkyParams``.

Conventions: Y is up; sun direction = (cos(el) cos(az), sin(el), cos(el) sin(az)), the
azimuth measured from +X toward +Z.

Radiometric units (relative, consistent between sun and sky): 1.0 irradiance is the
extraterrestrial solar illuminance E0 = 128 klx (the sun's normal illuminance above the
atmosphere). ``SkyParams.sun_color`` is the sun's normal irradiance at sea level in
those units (Y ~ 0.75 for a high sun at T = 2.5), and sky radiance is Preetham's
luminance divided by E0 (so per steradian). At T = 2.5 with the sun 20-60 degrees up
the zenith radiance is 0.027-0.064 /sr, the sky's horizontal irradiance 0.15-0.21 and
the sun's 0.17-0.65 (``sky_intensity`` rescales the sky for taste). All RGB is linear
sRGB.

Outside the model's domain: turbidity is accepted in [1.7, 10] (below 1.7 the Perez
luminance goes negative at the zenith). For a sun below the horizon the zenith values
are frozen at sunset and the sky luminance falls by 10x per ``twilight_falloff_deg``
of depression (a twilight stand-in; Preetham has none). Below the horizon the sky
continues as the horizon colour at the same azimuth, darkened toward
``below_horizon_factor`` with depth. The result is finite and non-negative for every
direction and sun elevation.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from oceanwarp.util.elementwise import map_vec3

wp.set_module_options({"enable_backward": False})

SOLAR_ILLUMINANCE_LUX = 128_000.0
"""Extraterrestrial solar illuminance E0 [lx]: the unit of scene irradiance."""

TURBIDITY_RANGE = (1.7, 10.0)
"""Turbidities for which the Preetham fit stays positive and meaningful."""

# Numerical guards: floor on cos(theta) in the Perez horizon term (B < 0 for every
# valid turbidity, so exp(B / cos) -> 0 there) and on the chromaticity y.
_COS_THETA_MIN = wp.constant(1.0e-4)
_CHROMA_Y_MIN = wp.constant(1.0e-4)


@wp.struct
class SkyParams:
    """Everything a kernel needs to shade the sky and the sun (built by SkyModel)."""

    perez_a: wp.vec3  # Perez A for (Y, x, y) [-]
    perez_b: wp.vec3  # Perez B for (Y, x, y) [-]
    perez_c: wp.vec3  # Perez C for (Y, x, y) [-]
    perez_d: wp.vec3  # Perez D for (Y, x, y) [1/rad]
    perez_e: wp.vec3  # Perez E for (Y, x, y) [-]
    zenith_over_perez0: wp.vec3  # (Y_z, x_z, y_z) / F(0, theta_s); Y_z in [kcd/m^2]
    luminance_scale: float  # scene radiance per kcd/m^2 (1000 / E0 x intensity x twilight)
    xyz_to_rgb: wp.mat33  # CIE XYZ -> linear sRGB
    sun_dir: wp.vec3  # unit vector toward the sun
    sun_color: wp.vec3  # sun normal irradiance at sea level incl. horizon cut-off [E0]
    sun_disk_color: wp.vec3  # the same for the whole disk, used to draw it [E0]
    sun_angular_radius: float  # [rad]
    sun_limb_darkening: float  # linear limb-darkening coefficient u [-]
    below_horizon_factor: float  # radiance ratio far below the horizon [-]
    below_horizon_width: float  # dir.y depth over which it darkens [-]


# --------------------------------------------------------------------------------------
# Warp functions
# --------------------------------------------------------------------------------------


@wp.func
def perez(
    cos_theta: float,
    gamma: float,
    cos_gamma: float,
    a: float,
    b: float,
    c: float,
    d: float,
    e: float,
) -> float:
    """Perez et al. sky distribution F(theta, gamma) for one of Y, x, y."""
    return (1.0 + a * wp.exp(b / wp.max(cos_theta, _COS_THETA_MIN))) * (
        1.0 + c * wp.exp(d * gamma) + e * cos_gamma * cos_gamma
    )


@wp.func
def preetham_sky(dir: wp.vec3, sun_dir: wp.vec3, params: SkyParams) -> wp.vec3:
    """Preetham sky radiance (linear sRGB, units of E0 per sr) toward ``dir``, no sun disk.

    ``sun_dir`` sets the view-sun angle; pass ``params.sun_dir`` (the zenith values in
    ``params`` were computed for it). Finite and >= 0 for every direction.
    """
    d = wp.normalize(dir)
    view = d
    darken = 1.0
    if d[1] < 0.0:
        # Below the horizon: the horizon colour at this azimuth, darkened with depth.
        hx = d[0]
        hz = d[2]
        hl = wp.sqrt(hx * hx + hz * hz)
        view = wp.vec3(1.0, 0.0, 0.0)
        if hl > 1.0e-6:
            view = wp.vec3(hx / hl, 0.0, hz / hl)
        f = params.below_horizon_factor
        darken = f + (1.0 - f) * wp.exp(d[1] / wp.max(params.below_horizon_width, 1.0e-6))
    cos_theta = view[1]
    cos_gamma = wp.clamp(wp.dot(view, sun_dir), -1.0, 1.0)
    gamma = wp.acos(cos_gamma)
    pa = params.perez_a
    pb = params.perez_b
    pc = params.perez_c
    pd = params.perez_d
    pe = params.perez_e
    z = params.zenith_over_perez0
    lum = z[0] * perez(cos_theta, gamma, cos_gamma, pa[0], pb[0], pc[0], pd[0], pe[0])
    cx = z[1] * perez(cos_theta, gamma, cos_gamma, pa[1], pb[1], pc[1], pd[1], pe[1])
    cy = z[2] * perez(cos_theta, gamma, cos_gamma, pa[2], pb[2], pc[2], pd[2], pe[2])
    lum = wp.max(lum, 0.0) * params.luminance_scale
    cy = wp.max(cy, _CHROMA_Y_MIN)
    xyz = wp.vec3(cx / cy * lum, lum, (1.0 - cx - cy) / cy * lum)
    rgb = params.xyz_to_rgb * xyz
    return wp.vec3(wp.max(rgb[0], 0.0), wp.max(rgb[1], 0.0), wp.max(rgb[2], 0.0)) * darken


@wp.func
def sun_radiance(
    dir: wp.vec3,
    sun_dir: wp.vec3,
    angular_radius: float,
    color: wp.vec3,
    limb_darkening: float = 0.6,
) -> wp.vec3:
    """Radiance of the solar disk toward ``dir`` (0 outside the disk), linear sRGB.

    ``color`` is the disk's normal irradiance (E0 units); the radiance is normalised so
    that its integral over the disk equals ``color``. Linear limb darkening
    I(mu) / I(1) = 1 - u (1 - mu), mu = sqrt(1 - (r / R)^2) the cosine at the solar
    surface, u = ``limb_darkening`` (about 0.6 in the visible). The disk integral of
    that profile is pi R^2 (1 - u / 3).
    """
    d = wp.normalize(dir)
    angle = wp.atan2(wp.length(wp.cross(d, sun_dir)), wp.dot(d, sun_dir))
    if angle >= angular_radius:
        return wp.vec3(0.0)
    rho = angle / angular_radius
    mu = wp.sqrt(wp.max(1.0 - rho * rho, 0.0))
    profile = 1.0 - limb_darkening * (1.0 - mu)
    s = wp.sin(0.5 * angular_radius)
    solid_angle = 4.0 * wp.pi * s * s  # 2 pi (1 - cos R), without cancellation
    return color * (profile / (solid_angle * (1.0 - limb_darkening / 3.0)))


@wp.func
def sky_radiance(dir: wp.vec3, params: SkyParams) -> wp.vec3:
    """Sky plus sun disk toward ``dir``; the disk is cut off below the horizon."""
    sky = preetham_sky(dir, params.sun_dir, params)
    if dir[1] < 0.0:
        return sky
    sun = sun_radiance(
        dir,
        params.sun_dir,
        params.sun_angular_radius,
        params.sun_disk_color,
        params.sun_limb_darkening,
    )
    return sky + sun


# --------------------------------------------------------------------------------------
# Host-side model (numpy)
# --------------------------------------------------------------------------------------

# Preetham 1999, appendix: Perez coefficients = M @ (T, 1), rows A..E.
_PEREZ_Y = np.array([[0.1787, -1.4630], [-0.3554, 0.4275], [-0.0227, 5.3251],
                     [0.1206, -2.5771], [-0.0670, 0.3703]])  # fmt: skip
_PEREZ_X = np.array([[-0.0193, -0.2592], [-0.0665, 0.0008], [-0.0004, 0.2125],
                     [-0.0641, -0.8989], [-0.0033, 0.0452]])  # fmt: skip
_PEREZ_CHROMA_Y = np.array([[-0.0167, -0.2608], [-0.0950, 0.0092], [-0.0079, 0.2102],
                            [-0.0441, -1.6537], [-0.0109, 0.0529]])  # fmt: skip
# Zenith chromaticity = (T^2, T, 1) @ M @ (theta_s^3, theta_s^2, theta_s, 1).
_ZENITH_X = np.array([[0.00166, -0.00375, 0.00209, 0.0],
                      [-0.02903, 0.06377, -0.03202, 0.00394],
                      [0.11693, -0.21196, 0.06052, 0.25886]])  # fmt: skip
_ZENITH_Y = np.array([[0.00275, -0.00610, 0.00317, 0.0],
                      [-0.04214, 0.08970, -0.04153, 0.00516],
                      [0.15346, -0.26756, 0.06670, 0.26688]])  # fmt: skip


def sun_direction(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Unit vector toward the sun: (cos el cos az, sin el, cos el sin az), Y up."""
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    return np.array([math.cos(el) * math.cos(az), math.sin(el), math.cos(el) * math.sin(az)])


def preetham_perez_coefficients(turbidity: float) -> np.ndarray:
    """Perez A..E for (Y, x, y) at ``turbidity``: array (5, 3), rows A..E."""
    t = np.array([turbidity, 1.0])
    return np.stack([_PEREZ_Y @ t, _PEREZ_X @ t, _PEREZ_CHROMA_Y @ t], axis=1)


def preetham_zenith(turbidity: float, sun_zenith_rad: float) -> np.ndarray:
    """(Y_z [kcd/m^2], x_z, y_z) at the zenith (Preetham 1999 appendix)."""
    t = turbidity
    ts = sun_zenith_rad
    chi = (4.0 / 9.0 - t / 120.0) * (math.pi - 2.0 * ts)
    lum = (4.0453 * t - 4.9710) * math.tan(chi) - 0.2155 * t + 2.4192
    tv = np.array([t * t, t, 1.0])
    sv = np.array([ts**3, ts**2, ts, 1.0])
    return np.array([lum, tv @ _ZENITH_X @ sv, tv @ _ZENITH_Y @ sv])


def perez_np(cos_theta, gamma, coeffs) -> np.ndarray:
    """Host Perez F(theta, gamma) for coefficient rows (A..E) of shape (5,) or (5, k)."""
    a, b, c, d, e = coeffs
    cos_theta = np.maximum(cos_theta, 1.0e-4)
    return (1.0 + a * np.exp(b / cos_theta)) * (
        1.0 + c * np.exp(d * gamma) + e * np.cos(gamma) ** 2
    )


def air_mass(elevation_deg: float) -> float:
    """Relative optical air mass, Kasten and Young (1989); the horizon value below 0."""
    el = max(elevation_deg, 0.0)
    z = 90.0 - el
    return 1.0 / (math.cos(math.radians(z)) + 0.50572 * (96.07995 - z) ** -1.6364)


def sun_color_rgb(
    sun_elevation_deg: float, turbidity: float, temperature_k: float = 5778.0
) -> np.ndarray:
    """Sun normal irradiance at sea level, linear sRGB, in E0 units (whole disk).

    Model: a blackbody spectrum at ``temperature_k`` (luminance 1 = E0 above the
    atmosphere, ``optics.blackbody_rgb``) times the spectral transmittance along the
    air mass m (Kasten and Young 1989) of Rayleigh scattering,
    tau_R = 0.008735 lambda^-4.08 (lambda in um, Leckner 1978), and aerosols,
    tau_a = beta lambda^-1.3 with Angstrom beta = 0.04608 T - 0.04586 (the turbidity
    relation of Preetham 1999). Ozone, water vapour and mixed gases are left out
    (a few percent). The product is integrated spectrally -- exp does not commute with
    the RGB projection -- so the low sun reddens correctly. Below the horizon the
    horizon air mass is used; the disk cut-off is ``SkyModel``'s job.
    """
    from oceanwarp.render import optics

    wl_nm, planck = optics.blackbody_spectrum(temperature_k)
    wl_um = wl_nm * 1.0e-3
    m = air_mass(sun_elevation_deg)
    beta = 0.04608 * turbidity - 0.04586
    tau = 0.008735 * wl_um**-4.08 + beta * wl_um**-1.3
    unattenuated_y = optics.spectra_to_xyz(wl_nm, planck, illuminant=None)[1]
    attenuated = optics.spectral_power_to_rgb(wl_nm, planck * np.exp(-tau * m))
    return np.clip(attenuated / unattenuated_y, 0.0, None)


def _disk_visible_fraction(elevation_deg: float, radius_deg: float) -> float:
    """Fraction of the solar disk's area above the geometric horizon."""
    h = min(max(elevation_deg / radius_deg, -1.0), 1.0)
    return (math.acos(-h) + h * math.sqrt(1.0 - h * h)) / math.pi


class SkyModel:
    """Host-side constructor of ``SkyParams`` from physical sky parameters."""

    @staticmethod
    def from_params(
        turbidity: float,
        sun_elevation_deg: float,
        sun_azimuth_deg: float,
        *,
        sun_angular_radius_deg: float = 0.2666,
        sun_temperature_k: float = 5778.0,
        sun_limb_darkening: float = 0.6,
        sun_intensity: float = 1.0,
        sky_intensity: float = 1.0,
        twilight_falloff_deg: float = 3.0,
        below_horizon_factor: float = 0.3,
        below_horizon_width: float = 0.1,
    ) -> SkyParams:
        """Build the Warp struct for a Preetham sky and its sun.

        turbidity: atmospheric turbidity T [-], in ``TURBIDITY_RANGE`` (2 = very clear,
            3 = clear, 6 = hazy, 10 = thin fog).
        sun_elevation_deg / sun_azimuth_deg: sun position [deg], azimuth from +X to +Z.
        sun_angular_radius_deg: apparent solar radius [deg] (0.2666 for the real sun;
            larger values soften glints).
        sun_temperature_k: blackbody temperature of the sun's spectrum [K].
        sun_limb_darkening: linear limb-darkening coefficient u in [0, 1].
        sun_intensity, sky_intensity: artistic multipliers on sun and sky [-].
        twilight_falloff_deg: sun depression [deg] per 10x drop of sky luminance.
        below_horizon_factor: radiance ratio far below the horizon [-].
        below_horizon_width: dir.y depth over which the darkening happens [-].
        """
        lo, hi = TURBIDITY_RANGE
        if not lo <= turbidity <= hi:
            raise ValueError(f"turbidity must be in [{lo}, {hi}], got {turbidity}")
        if not -90.0 <= sun_elevation_deg <= 90.0:
            raise ValueError(f"sun_elevation_deg must be in [-90, 90], got {sun_elevation_deg}")
        if not 0.0 < sun_angular_radius_deg < 45.0:
            raise ValueError("sun_angular_radius_deg must be in (0, 45)")
        if not 0.0 <= sun_limb_darkening <= 1.0:
            raise ValueError("sun_limb_darkening must be in [0, 1]")
        if twilight_falloff_deg <= 0.0 or below_horizon_width <= 0.0:
            raise ValueError("twilight_falloff_deg and below_horizon_width must be > 0")
        if sun_intensity < 0.0 or sky_intensity < 0.0 or not 0.0 <= below_horizon_factor <= 1.0:
            raise ValueError("intensities must be >= 0 and below_horizon_factor in [0, 1]")

        from oceanwarp.render import optics

        sun_dir = sun_direction(sun_elevation_deg, sun_azimuth_deg)
        coeffs = preetham_perez_coefficients(turbidity)
        theta_s = math.radians(90.0 - max(sun_elevation_deg, 0.0))
        zenith = preetham_zenith(turbidity, theta_s)
        perez0 = perez_np(1.0, theta_s, coeffs)
        twilight = 10.0 ** (min(sun_elevation_deg, 0.0) / twilight_falloff_deg)

        disk = sun_intensity * sun_color_rgb(sun_elevation_deg, turbidity, sun_temperature_k)
        visible = _disk_visible_fraction(sun_elevation_deg, sun_angular_radius_deg)

        p = SkyParams()
        p.perez_a, p.perez_b, p.perez_c, p.perez_d, p.perez_e = (wp.vec3(*row) for row in coeffs)
        p.zenith_over_perez0 = wp.vec3(*(zenith / perez0))
        p.luminance_scale = 1000.0 / SOLAR_ILLUMINANCE_LUX * sky_intensity * twilight
        p.xyz_to_rgb = wp.mat33(*optics.xyz_to_linear_srgb_matrix().reshape(-1))
        p.sun_dir = wp.vec3(*sun_dir)
        p.sun_color = wp.vec3(*(disk * visible))
        p.sun_disk_color = wp.vec3(*(disk if visible > 0.0 else np.zeros(3)))
        p.sun_angular_radius = math.radians(sun_angular_radius_deg)
        p.sun_limb_darkening = sun_limb_darkening
        p.below_horizon_factor = below_horizon_factor
        p.below_horizon_width = below_horizon_width
        return p


# --------------------------------------------------------------------------------------
# numpy wrappers (tests, host-side checks)
# --------------------------------------------------------------------------------------


@wp.kernel
def _preetham_sky_kernel(
    dirs: wp.array(dtype=wp.vec3), params: SkyParams, out: wp.array(dtype=wp.vec3)
):
    i = wp.tid()
    out[i] = preetham_sky(dirs[i], params.sun_dir, params)


@wp.kernel
def _sky_radiance_kernel(
    dirs: wp.array(dtype=wp.vec3), params: SkyParams, out: wp.array(dtype=wp.vec3)
):
    i = wp.tid()
    out[i] = sky_radiance(dirs[i], params)


@wp.kernel
def _sun_radiance_kernel(
    dirs: wp.array(dtype=wp.vec3),
    sun_dir: wp.vec3,
    radius: float,
    color: wp.vec3,
    limb: float,
    out: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    out[i] = sun_radiance(dirs[i], sun_dir, radius, color, limb)


def preetham_sky_np(dirs, params: SkyParams, device="cpu") -> np.ndarray:
    """``preetham_sky`` (no sun disk) for an array of directions (..., 3)."""
    return map_vec3(_preetham_sky_kernel, dirs, [params], device, "dirs")


def sky_radiance_np(dirs, params: SkyParams, device="cpu") -> np.ndarray:
    """``sky_radiance`` (sky + sun disk) for an array of directions (..., 3)."""
    return map_vec3(_sky_radiance_kernel, dirs, [params], device, "dirs")


def sun_radiance_np(
    dirs, sun_dir, angular_radius, color, limb_darkening=0.6, device="cpu"
) -> np.ndarray:
    """``sun_radiance`` for an array of directions (..., 3)."""
    extra = [
        wp.vec3(*np.asarray(sun_dir, dtype=np.float32)),
        float(angular_radius),
        wp.vec3(*np.asarray(color, dtype=np.float32)),
        float(limb_darkening),
    ]
    return map_vec3(_sun_radiance_kernel, dirs, extra, device, "dirs")
