"""The physical atmosphere (render/atmosphere.py) against outside numbers: Bucholtz 1995's
Rayleigh optical depth, transmittance against an independent quadrature of the density
profiles, a blue high-sun zenith, the CIE standard clear sky, energy bounds of the
multiple scattering, twilight and the reddening of a low sun."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oceanwarp.util.warp_runtime import init

init()

from oceanwarp.render import atmosphere as A  # noqa: E402
from oceanwarp.render import sky  # noqa: E402

ZENITH = np.array([[0.0, 1.0, 0.0]])


@pytest.fixture(scope="module")
def atm():
    return A.Atmosphere(visibility_km=30.0, ozone_du=300.0, ground_albedo=0.08)


def luminance(spectra):
    return np.asarray(spectra) @ A.band_to_xyz()[:, 1]


def direction(el_deg, az_deg):
    el, az = np.radians(el_deg), np.radians(az_deg)
    return np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.sin(el),
                                        np.cos(el) * np.sin(az)), -1)


def test_rayleigh_optical_depth_at_sea_level_is_bucholtz_1995():
    # Bucholtz 1995, Table 5 (US Standard Atmosphere 1962): 0.0973 at 550 nm; 0.3643 at
    # 400 nm and 0.0436 at 670 nm (lambda^-4 within his fit). 1 % on all three.
    tau = A.rayleigh_optical_depth(np.array([400.0, 550.0, 670.0]))
    np.testing.assert_allclose(tau, [0.3643, 0.0973, 0.0436], rtol=0.015)


def test_transmittance_table_matches_a_quadrature_of_the_density(atm):
    from scipy.integrate import quad

    p = atm.params
    ray = np.array(p.rayleigh_scattering, dtype=np.float64)
    mie = np.array(p.mie_extinction, dtype=np.float64)
    oz = np.array(p.ozone_absorption, dtype=np.float64)
    lo, peak, hi = A.OZONE_TENT_M
    big_r, top = A.BOTTOM_RADIUS_M, A.TOP_RADIUS_M

    def tent(h):
        return max((h - lo) / (peak - lo), 0.0) if h < peak else max((hi - h) / (hi - peak), 0.0)

    for alt, el in [(0.0, 90.0), (0.0, 30.0), (0.0, 5.0), (2000.0, 10.0), (10000.0, 60.0)]:
        r = big_r + alt
        mu = math.sin(math.radians(el))
        length = -r * mu + math.sqrt(r * r * (mu * mu - 1) + top * top)

        def height(t, r=r, mu=mu):
            return math.sqrt(r * r + t * t + 2 * r * mu * t) - big_r

        tau_r = quad(lambda t: math.exp(-height(t) / A.RAYLEIGH_SCALE_HEIGHT_M), 0, length,
                     limit=200)[0]
        tau_m = quad(lambda t: math.exp(-height(t) / A.MIE_SCALE_HEIGHT_M), 0, length,
                     limit=200)[0]
        tau_o = quad(lambda t: tent(height(t)), 0, length, limit=200, points=None)[0]
        expected = np.exp(-(ray * tau_r + mie * tau_m + oz * tau_o))
        got = atm.sun_transmittance_spectral(sky.sun_direction(el, 0.0), alt)
        # The table's 64-step quadrature and bilinear read: 1 % of the optical depth.
        np.testing.assert_allclose(-np.log(got), -np.log(expected), rtol=0.01, atol=2e-4,
                                   err_msg=f"altitude {alt} m, elevation {el} deg")


def test_high_sun_zenith_is_blue_in_the_measured_range(atm):
    # Clear-sky zenith chromaticities (fits to measured skies: Preetham 1999 appendix,
    # x_z 0.24-0.26, y_z 0.24-0.26 for turbidity 2-3 and the sun 30-60 deg up) lie on the
    # blue side of D65 (0.3127, 0.3290). Allowed: x, y in [0.22, 0.29].
    import colour

    for el in (40.0, 60.0):
        xyz = atm.sky_spectral(ZENITH, sky.sun_direction(el, 0.0), 0.0) @ A.band_to_xyz()
        x, y = colour.XYZ_to_xy(xyz[0])
        assert 0.22 <= x <= 0.29 and 0.22 <= y <= 0.29, (el, x, y)
        rgb = atm.sky_rgb(ZENITH, sky.sun_direction(el, 0.0), 0.0)[0]
        assert rgb[2] > rgb[1] > rgb[0] > 0.0


def cie_clear_sky(view_zenith, sun_zenith, chi):
    """CIE S 011 / ISO 15469 type 12 (clear, low turbidity): L / L_zenith."""
    a, b, c, d, e = -1.0, -0.32, 10.0, -3.0, 0.45

    def phi(z):
        return 1.0 + a * np.exp(b / np.cos(z))

    def f(x):
        return 1.0 + c * (np.exp(d * x) - math.exp(d * math.pi / 2)) + e * np.cos(x) ** 2

    return f(chi) * phi(view_zenith) / (f(sun_zenith) * phi(0.0))


@pytest.mark.parametrize("sun_el", [10.0, 20.0, 30.0, 45.0, 60.0])
def test_relative_luminance_follows_the_cie_clear_sky(atm, sun_el):
    # Away from the sun (>= 30 deg from it, 5-75 deg up) the physical sky's L / L_zenith
    # is the CIE clear sky's within 35 %: measured clear skies scatter that much around
    # type 12 (it is a sanity band). Near the sun the aerosols' forward peak (Cornette-
    # Shanks g = 0.8) makes the aureole brighter than CIE's exp(-3 chi) term -- as the
    # issue's single-scattering column shows -- so there it must only not be darker.
    el, az = np.meshgrid([5.0, 10.0, 20.0, 30.0, 45.0, 60.0, 75.0],
                         [0.0, 30.0, 60.0, 90.0, 135.0, 180.0], indexing="ij")
    dirs = direction(el, az).reshape(-1, 3)
    s = sky.sun_direction(sun_el, 0.0)
    lum = luminance(atm.sky_spectral(dirs, s, 0.0))
    lz = luminance(atm.sky_spectral(ZENITH, s, 0.0))[0]
    chi = np.arccos(np.clip(dirs @ s, -1.0, 1.0))
    ref = cie_clear_sky(np.radians(90.0 - el.reshape(-1)), math.radians(90.0 - sun_el), chi)
    ratio = lum / lz / ref
    far = chi >= math.radians(30.0)
    assert far.sum() > 20
    assert np.all(np.abs(ratio[far] - 1.0) <= 0.35), np.round(ratio[far], 2)
    assert np.all(ratio[~far] >= 0.85), np.round(ratio[~far], 2)


def test_multiple_scattering_transfer_conserves_energy(atm):
    fms = atm.transfer.numpy()
    psi = atm.multiple_scattering.numpy()
    assert np.isfinite(psi).all() and (psi >= 0).all()
    # f_ms is the fraction of isotropically scattered light scattered once more into
    # the point: a fraction, below 1, or the series L_2 / (1 - f_ms) would not converge.
    assert (fms >= 0).all() and fms.max() < 1.0


def test_ground_flux_balance_of_a_scattering_only_atmosphere():
    # No aerosols, no ozone, black ground, sun at the zenith: what is not transmitted
    # directly is scattered; Rayleigh scattering is symmetric fore and aft, so about
    # half of it reaches the ground as skylight (multiple scattering shifts it a little).
    atm = A.Atmosphere(visibility_km=A.max_visibility_km() * 0.9999, ozone_du=0.0,
                       ground_albedo=0.0)
    s = np.array([0.0, 1.0, 0.0])
    direct = atm.sun_transmittance_spectral(s, 0.0)
    m = 48
    mu = (np.arange(m) + 0.5) / m
    phi = (np.arange(m) + 0.5) / m * 2 * math.pi
    mg, pg = np.meshgrid(mu, phi, indexing="ij")
    sn = np.sqrt(1 - mg**2)
    dirs = np.stack([sn * np.cos(pg), mg, sn * np.sin(pg)], -1).reshape(-1, 3)
    rad = atm.sky_spectral(dirs, s, 0.0) / A.solar_spectrum()
    diffuse = (rad.reshape(m, m, -1) * mg[..., None]).sum((0, 1)) / m * (2 * math.pi / m)
    assert np.all(direct + diffuse <= 1.0)
    share = diffuse / (1.0 - direct)
    assert np.all((share > 0.4) & (share < 0.6)), np.round(share, 3)


def test_twilight_is_finite_and_falls_with_the_sun(atm):
    zen = [luminance(atm.sky_spectral(ZENITH, sky.sun_direction(el, 0.0), 0.0))[0]
           for el in (2.0, 0.0, -2.0, -4.0, -6.0)]
    assert np.all(np.isfinite(zen)) and zen[-1] > 0.0
    assert np.all(np.diff(zen) < 0.0), zen
    # At the end of civil twilight the zenith is about 1000x darker than at sunset.
    assert 1e-4 < zen[-1] / zen[1] < 3e-2


def test_a_low_sun_reddens(atm):
    rb = []
    for el in (60.0, 30.0, 10.0, 3.0):
        e = atm.sun_irradiance_rgb(sky.sun_direction(el, 0.0), 0.0)
        rb.append(e[0] / max(e[2], 1e-12))
    assert np.all(np.diff(rb) > 0.0), rb
    # A high sun's direct normal illuminance on a clear day: 80-110 klx (0.63-0.86 E0).
    e60 = atm.sun_irradiance_rgb(sky.sun_direction(60.0, 0.0), 0.0)
    assert 0.63 < e60 @ [0.2126, 0.7152, 0.0722] < 0.86


def test_solar_spectrum_is_scaled_to_e0():
    assert luminance(A.solar_spectrum()) == pytest.approx(1.0, rel=1e-9)
    assert A.turbidity_of_visibility(30.0) == pytest.approx(2.47, abs=0.05)


@pytest.mark.parametrize("module", ["atmosphere", "environment"])
def test_kernels_compile_for_cuda(module, tmp_path):
    """The sky's kernels build for CUDA (sm_90 PTX through NVRTC, no GPU needed): no
    CPU-only construct in them (about 5 s here)."""
    import warp as wp

    from oceanwarp.render import environment

    kernel = {"atmosphere": A.transmittance_table,
              "environment": environment.preetham_sky_table}[module]
    try:
        paths = wp.compile_aot_module(kernel.module, arch=90, module_dir=tmp_path,
                                      use_ptx=True)
    except RuntimeError as e:
        if "nvrtc" in str(e).lower():
            pytest.skip(f"this Warp cannot compile CUDA here: {e}")
        raise
    assert paths and all(p.stat().st_size > 50_000 for p in paths)
