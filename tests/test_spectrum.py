"""Wave spectra against independent references (wavespectra, scipy) and physical laws.

wavespectra (`wavespectra.construct.frequency`) works in Hz with E(f) = 2 pi S(2 pi f)
and uses scipy.constants.g = 9.80665, so these comparisons pass that g to our functions.
It is parameterised by (fp, alpha), not by wind and fetch: we derive fp and alpha from
our wind/fetch laws and compare the spectra built from the same (fp, alpha, gamma, sigma).
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from scipy import constants, special

from oceanwarp import config
from oceanwarp.ocean import spectrum as sp
from oceanwarp.schema import Ocean, Spectrum, Swell

G_WS = constants.g  # wavespectra's gravity
WINDS = (5.0, 10.0, 20.0, 30.0)  # [m/s]
FETCHES = (10.0, 100.0, 1000.0)  # [km]


def ocean(**kw) -> Ocean:
    """An Ocean from nested plain dicts, validated like a config."""
    return config.from_dict({"ocean": kw}).ocean


def wavespectra_frequency():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from wavespectra.construct import frequency
    return frequency


def rel_err(ours, ref, floor=1e-12):
    """Max relative error where the reference holds more than `floor` of its peak."""
    ours, ref = np.asarray(ours), np.asarray(ref)
    m = ref > floor * ref.max()
    assert m.sum() > 10
    return float(np.max(np.abs(ours[m] / ref[m] - 1.0)))


def gauss_theta(n=400):
    """Gauss-Legendre nodes and weights on (-pi, pi], split at +-pi/2 (D jumps there)."""
    x, w = np.polynomial.legendre.leggauss(n)
    nodes, weights = [], []
    for a, b in ((-math.pi, -math.pi / 2), (-math.pi / 2, math.pi / 2), (math.pi / 2, math.pi)):
        nodes.append(0.5 * (b - a) * x + 0.5 * (a + b))
        weights.append(0.5 * (b - a) * w)
    return np.concatenate(nodes), np.concatenate(weights)


# ---------------------------------------------------------------- S(omega) vs wavespectra


@pytest.mark.parametrize("u", WINDS)
@pytest.mark.parametrize("fetch", FETCHES)
def test_jonswap_matches_wavespectra(u, fetch):
    ws = wavespectra_frequency()
    for gamma, sa, sb in ((3.3, 0.07, 0.09), (1.0, 0.07, 0.09), (7.0, 0.05, 0.12)):
        spec = Spectrum(type="jonswap", wind_speed=u, fetch=fetch, gamma=gamma, sigma_a=sa,
                        sigma_b=sb)
        alpha, wp, _ = sp.jonswap_parameters(spec, G_WS)
        fp = wp / (2 * math.pi)
        f = np.geomspace(0.4 * fp, 30 * fp, 600)
        ref = ws.jonswap(f, fp, alpha=alpha, gamma=gamma, sigma_a=sa, sigma_b=sb).values
        ours = 2 * math.pi * sp.frequency_spectrum(2 * math.pi * f, spec, math.inf, G_WS)
        assert rel_err(ours, ref) < 1e-10


@pytest.mark.parametrize("u", WINDS)
def test_pierson_moskowitz_matches_wavespectra(u):
    ws = wavespectra_frequency()
    spec = Spectrum(type="pierson_moskowitz", wind_speed=u)
    fp = sp.peak_frequency(spec, G_WS) / (2 * math.pi)
    # Our peak is 0.877 g / U19.5 with U19.5 = 1.026 U10.
    assert fp * 2 * math.pi == pytest.approx(0.8771 * G_WS / (1.026 * u), rel=1e-4)
    f = np.geomspace(0.4 * fp, 30 * fp, 600)
    ref = ws.pierson_moskowitz(f, fp, alpha=0.0081).values
    ours = 2 * math.pi * sp.frequency_spectrum(2 * math.pi * f, spec, math.inf, G_WS)
    assert rel_err(ours, ref) < 1e-10


@pytest.mark.parametrize("u", WINDS)
@pytest.mark.parametrize("fetch", FETCHES)
def test_tma_matches_wavespectra(u, fetch):
    """wavespectra's TMA uses the same exact Kitaigorodskii factor but Chen and Thomson's
    explicit wavenumber approximation: agreement to 3e-3 as is, and to 1e-10 once the
    factor is moved onto the exact wavenumber."""
    ws = wavespectra_frequency()
    from wavespectra.core.utils import wavenuma

    for depth in (2.0, 10.0, 50.0):
        spec = Spectrum(type="tma", wind_speed=u, fetch=fetch)
        alpha, wp, _ = sp.jonswap_parameters(spec, G_WS)
        fp = wp / (2 * math.pi)
        f = np.geomspace(0.4 * fp, 30 * fp, 400)
        with np.errstate(over="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = ws.tma(f, fp, depth, alpha=alpha, gamma=3.3).values
            k_ws = np.asarray(wavenuma(f, depth))
        ours = 2 * math.pi * sp.frequency_spectrum(2 * math.pi * f, spec, depth, G_WS)
        assert rel_err(ours, ref) < 3e-3
        k = sp.wavenumber(2 * math.pi * f, depth, G_WS)
        moved = ref * sp.kitaigorodskii(k, depth) / sp.kitaigorodskii(k_ws, depth)
        assert rel_err(ours, moved) < 1e-10


def test_tma_depth_factor_limits_and_piecewise_form():
    h = 5.0
    w = np.linspace(0.01, 6.0, 600)
    phi = sp.kitaigorodskii(sp.wavenumber(w, h), h)
    wh = w * math.sqrt(h / 9.81)
    piecewise = np.where(wh <= 1, 0.5 * wh**2, np.where(wh < 2, 1 - 0.5 * (2 - wh) ** 2, 1.0))
    assert np.max(np.abs(phi - piecewise)) < 0.025
    assert sp.kitaigorodskii(1e-6, 1.0) == pytest.approx(0.5e-12, rel=1e-6)  # 0.5 (kh)^2
    assert sp.kitaigorodskii(1e3, 1.0) == 1.0
    assert np.all(sp.kitaigorodskii(np.geomspace(1e-3, 1e4, 50), math.inf) == 1.0)
    # Deep water TMA is JONSWAP.
    spec = Spectrum(type="tma")
    om = np.geomspace(0.2, 20, 50)
    np.testing.assert_array_equal(
        sp.frequency_spectrum(om, spec, math.inf),
        sp.frequency_spectrum(om, Spectrum(type="jonswap"), math.inf))


# --------------------------------------------------------------------------- laws of the spectra


@pytest.mark.parametrize("u", WINDS)
def test_pierson_moskowitz_hs(u):
    o = ocean(spectrum={"type": "pierson_moskowitz", "wind_speed": u})
    hs = 4 * math.sqrt(sp.continuous_m0(o))
    u195 = 1.026 * u  # the PM law holds for the wind at 19.5 m
    assert hs == pytest.approx(0.21 * u195**2 / 9.81, rel=0.01)
    # Quadrature against the closed form m0 = alpha g^2 / (5 wp^4).
    wp = sp.peak_frequency(o.spectrum)
    assert sp.continuous_m0(o) == pytest.approx(0.0081 * 9.81**2 / (5 * wp**4), rel=1e-9)


@pytest.mark.parametrize("gamma", (1.0, 2.0, 3.3, 5.0, 7.0))
@pytest.mark.parametrize(("u", "fetch"), ((10.0, 100.0), (30.0, 1000.0), (5.0, 10.0)))
def test_jonswap_m0_goda(gamma, u, fetch):
    o = ocean(spectrum={"wind_speed": u, "fetch": fetch, "gamma": gamma})
    alpha, wp, _ = sp.jonswap_parameters(o.spectrum)
    approx = alpha * 9.81**2 / (5 * wp**4) / (1 - 0.287 * math.log(gamma))
    assert sp.continuous_m0(o) == pytest.approx(approx, rel=0.05)


def test_dimensionless_fetch_uses_g_f_over_u_squared():
    spec = Spectrum(wind_speed=10.0, fetch=100.0)  # fetch in km
    alpha, wp, x = sp.jonswap_parameters(spec, 9.81)
    assert x == pytest.approx(9.81 * 1e5 / 100.0, rel=1e-14)
    assert alpha == pytest.approx(0.076 * (9.81 * 1e5 / 100) ** -0.22, rel=1e-14)
    assert wp == pytest.approx(22 * (9.81**2 / (10.0 * 1e5)) ** (1 / 3), rel=1e-14)
    assert sp.peak_frequency(spec) == wp
    assert sp.peak_frequency(Spectrum(type="tma", wind_speed=10.0, fetch=100.0)) == wp


@pytest.mark.parametrize("gamma", (1.0, 3.3, 7.0))
@pytest.mark.parametrize("kind", ("jonswap", "pierson_moskowitz", "phillips"))
def test_peak_is_at_omega_p_and_no_nan_below_it(gamma, kind):
    spec = Spectrum(type=kind, wind_speed=12.0, fetch=50.0, gamma=gamma)
    wp = sp.peak_frequency(spec)
    om = wp * np.linspace(0.5, 2.0, 150001)
    s = sp.frequency_spectrum(om, spec)
    step = om[1] - om[0]
    assert abs(om[np.argmax(s)] - wp) <= step
    low = wp * np.geomspace(1e-4, 1.0, 2000)
    s_low = sp.frequency_spectrum(np.concatenate([[0.0, -1.0], low]), spec)
    assert np.all(np.isfinite(s_low)) and np.all(s_low >= 0)
    assert s_low[0] == 0.0 and s_low[1] == 0.0


def test_phillips_omega_form_and_peak():
    u, a = 15.0, 2e-3
    spec = Spectrum(type="phillips", wind_speed=u, phillips_amplitude=a)
    om = np.geomspace(0.1, 30, 300)
    w0 = 9.81 / u
    closed = 2 * math.pi * a * 9.81**2 * om**-5 * np.exp(-((w0 / om) ** 4))
    assert rel_err(sp.frequency_spectrum(om, spec), closed) < 1e-12
    assert sp.peak_frequency(spec) == pytest.approx(0.8**0.25 * w0, rel=1e-14)
    # With the small-wave cut-off the peak is the closed form's root; check numerically.
    cut = Spectrum(type="phillips", wind_speed=u, small_wave_cutoff=3.0)
    wp = sp.peak_frequency(cut)
    om = wp * np.linspace(0.8, 1.2, 40001)
    assert abs(om[np.argmax(sp.frequency_spectrum(om, cut))] - wp) <= om[1] - om[0]


# --------------------------------------------------------------------------- spreading

SPREADINGS = ("cos2", "mitsuyasu", "hasselmann", "donelan_banner")


@pytest.mark.parametrize("against", (1.0, 0.5, 0.0))
@pytest.mark.parametrize("kind", SPREADINGS)
def test_spreading_integrates_to_one(kind, against):
    theta, w = gauss_theta(200)
    for u, fetch, s in ((10.0, 300.0, 10.0), (60.0, 1.0, 0.3), (3.0, 10000.0, 150.0)):
        spec = Spectrum(spreading=kind, against_wind=against, wind_speed=u, fetch=fetch,
                        spread=s)
        wp = sp.peak_frequency(spec)
        om = wp * np.geomspace(0.02, 50, 40)
        d = sp.spreading(theta[:, None], om[None, :], spec, wp)
        assert np.all(d >= 0) and np.all(np.isfinite(d))
        integral = (d * w[:, None]).sum(axis=0)
        np.testing.assert_allclose(integral, 1.0, atol=1e-6)
        behind = (np.abs(theta) > math.pi / 2)[:, None]
        if against == 0.0:
            assert np.all(d[behind[:, 0]] == 0.0)
        if against < 1.0 and kind != "cos2":
            # Relative to the published function, the front gains, the back loses.
            pub = sp.spreading(theta[:, None], om[None, :],
                               spec.model_copy(update={"against_wind": 1.0}), wp)
            front = ~behind[:, 0]
            assert np.all(d[front] >= pub[front] * (1 - 1e-12))


def test_spreading_wraps_theta_and_is_symmetric():
    theta = np.linspace(-math.pi, math.pi, 37)
    for kind in SPREADINGS:
        spec = Spectrum(spreading=kind, against_wind=0.4)
        wp = sp.peak_frequency(spec)
        d = sp.spreading(theta, 1.3 * wp, spec, wp)
        np.testing.assert_allclose(sp.spreading(theta + 4 * math.pi, 1.3 * wp, spec, wp), d,
                                   rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(d, d[::-1], rtol=1e-12, atol=1e-15)
        assert np.argmax(d) == 18  # theta = 0, along the wind


def test_cos2s_against_wavespectra_cartwright():
    """Mitsuyasu cos-2s = Cartwright's cos^2s(theta/2) with dspr = sqrt(2 / (s + 1))."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from wavespectra.construct.direction import cartwright
    dirs = np.arange(0.0, 360.0, 0.25)
    for s in (1.0, 10.0, 40.0):
        ref = cartwright(dirs, 30.0, np.degrees(math.sqrt(2 / (s + 1)))).values  # per degree
        spec = Spectrum(spreading="mitsuyasu", spread=s, wind_direction=30.0)
        ours = sp.spreading(np.radians(dirs - 30.0), 1.0, spec, 1.0) * math.pi / 180
        assert rel_err(ours, ref, floor=1e-10) < 1e-9


def test_cos2s_normalisation_and_behind_fraction_against_scipy():
    s = np.geomspace(1e-4, 300, 200)
    q_ref = np.exp((2 * s - 1) * math.log(2) - math.log(math.pi) + 2 * special.gammaln(s + 1)
                   - special.gammaln(2 * s + 1))
    np.testing.assert_allclose(sp.cos2s_normalisation(s), q_ref, rtol=1e-11)
    assert sp.cos2s_normalisation(0.0) == pytest.approx(1 / (2 * math.pi), rel=1e-14)
    np.testing.assert_allclose(sp.cos2s_behind(s),
                               special.betainc(s + 0.5, 0.5, 0.5), rtol=1e-12, atol=1e-15)
    # Large arrays interpolate a table.
    s = np.concatenate([np.geomspace(1e-9, 200, 20000), np.linspace(0, 0.05, 5001)])
    q_ref = np.exp((2 * s - 1) * math.log(2) - math.log(math.pi) + 2 * special.gammaln(s + 1)
                   - special.gammaln(2 * s + 1))
    np.testing.assert_allclose(sp.cos2s_normalisation(s), q_ref, rtol=1e-9)
    np.testing.assert_allclose(sp.cos2s_behind(s), special.betainc(s + 0.5, 0.5, 0.5),
                               rtol=0, atol=1e-10)


def test_hasselmann_exponent():
    spec = Spectrum(spreading="hasselmann", wind_speed=10.0, fetch=100.0)
    wp = sp.peak_frequency(spec)
    assert sp.spreading_exponent(wp, spec, wp) == pytest.approx(6.97, rel=1e-14)
    # As published the fit jumps at the peak: 9.77 just above it.
    assert sp.spreading_exponent(wp * (1 + 1e-12), spec, wp) == pytest.approx(9.77, rel=1e-9)
    assert sp.spreading_exponent(0.5 * wp, spec, wp) == pytest.approx(6.97 * 0.5**4.06)
    mu = -2.33 - 1.45 * (10.0 * wp / 9.81 - 1.17)
    assert sp.spreading_exponent(2 * wp, spec, wp) == pytest.approx(9.77 * 2**mu)
    assert sp.spreading_exponent(0.0, spec, wp) == 0.0
    # Mitsuyasu: the configured s everywhere.
    m = Spectrum(spreading="mitsuyasu", spread=17.0)
    np.testing.assert_array_equal(sp.spreading_exponent([0.1, 1.0, 9.0], m, 1.0), 17.0)


def test_donelan_banner_b_is_continuous():
    for r0 in (0.95, 1.6):
        lo, hi = sp.donelan_banner_b([r0 * (1 - 1e-9), r0])
        assert lo == pytest.approx(hi, rel=2e-3)  # published constants are rounded
    assert sp.donelan_banner_b(0.0) == 0.0
    assert sp.donelan_banner_b(1.0) == pytest.approx(2.28)


# --------------------------------------------------------------------------- dispersion


def test_dispersion_limits():
    k = np.geomspace(1e-4, 1e3, 50)
    np.testing.assert_allclose(sp.dispersion(k), np.sqrt(9.81 * k), rtol=1e-15)
    np.testing.assert_allclose(sp.dispersion(k, 1e6), np.sqrt(9.81 * k), rtol=1e-15)
    h = 0.5
    ks = np.geomspace(1e-7, 1e-4, 20) / h  # k h << 1
    np.testing.assert_allclose(sp.dispersion(ks, h), math.sqrt(9.81 * h) * ks, rtol=1e-8)
    np.testing.assert_allclose(sp.dispersion_derivative(ks, h), math.sqrt(9.81 * h), rtol=1e-7)
    assert sp.dispersion_derivative(0.0, h) == pytest.approx(math.sqrt(9.81 * h), rel=1e-15)
    sigma = 7.28e-5
    np.testing.assert_allclose(sp.dispersion(k, surface_tension=sigma),
                               np.sqrt(9.81 * k + sigma * k**3), rtol=1e-15)
    np.testing.assert_allclose(sp.dispersion(k, 2.0, surface_tension=sigma),
                               np.sqrt((9.81 * k + sigma * k**3) * np.tanh(2.0 * k)), rtol=1e-15)
    with np.errstate(all="raise"):  # k h = 1e4: no overflow
        w = sp.dispersion(1e4, 1.0)
        cg = sp.dispersion_derivative(1e4, 1.0)
        cg_cap = sp.dispersion_derivative(1e5, 0.1, surface_tension=sigma)
    assert w == pytest.approx(math.sqrt(9.81e4), rel=1e-15)
    assert cg == pytest.approx(0.5 * math.sqrt(9.81 / 1e4), rel=1e-15)
    assert np.isfinite(cg_cap)
    assert sp.dispersion(0.0) == 0.0 and sp.dispersion(0.0, 3.0) == 0.0


@pytest.mark.parametrize("depth", (math.inf, 0.1, 6.0, 1000.0))
@pytest.mark.parametrize("sigma", (0.0, 7.28e-5))
def test_group_velocity_is_the_derivative_and_wavenumber_inverts(depth, sigma):
    k = np.geomspace(1e-4, 1e4, 300)
    e = 1e-6 * k
    num = (sp.dispersion(k + e, depth, 9.81, sigma) - sp.dispersion(k - e, depth, 9.81, sigma)) / (
        2 * e)
    np.testing.assert_allclose(sp.dispersion_derivative(k, depth, 9.81, sigma), num, rtol=1e-8)
    w = sp.dispersion(k, depth, 9.81, sigma)
    np.testing.assert_allclose(sp.wavenumber(w, depth, 9.81, sigma), k, rtol=1e-13)
    assert sp.wavenumber(0.0, depth, 9.81, sigma) == 0.0


# --------------------------------------------------------------------------- Psi(k)


def _grid(n, size):
    axis = 2 * math.pi * (np.arange(1, n) - n // 2) / size
    return axis[None, :], axis[:, None], 2 * math.pi / size


@pytest.mark.parametrize("case", [
    {},
    {"spectrum": {"type": "pierson_moskowitz", "spreading": "mitsuyasu"}},
    {"spectrum": {"type": "tma"}, "depth": 8.0},
    {"spectrum": {"type": "phillips", "against_wind": 0.2}},
    {"spectrum": {"spreading": "donelan_banner", "against_wind": 0.3}},
    {"spectrum": {"spreading": "cos2", "swell": {"enabled": True, "height": 1.5}}},
    {"capillary": True, "amplitude_scale": 1.7},
], ids=["jonswap", "pm", "tma", "phillips", "donelan", "swell", "capillary"])
def test_discrete_m0_approximates_continuous_m0(case):
    spec = {"wind_speed": 10.0, "fetch": 100.0, **case.get("spectrum", {})}
    o = ocean(**{**case, "spectrum": spec})
    cm0 = sp.continuous_m0(o)
    assert cm0 > 0
    # 1200 m holds 20 peak wavelengths (60 m); N = 512 reaches 13 x the peak wavenumber.
    assert sp.discrete_m0(o, 512, 1200.0) == pytest.approx(cm0, rel=0.02)
    # The same sum, written out, over the wavenumber_spectrum grid.
    kx, kz, dk = _grid(256, 1500.0)
    psi = sp.wavenumber_spectrum(kx, kz, o)
    assert psi.sum() * dk * dk == pytest.approx(sp.discrete_m0(o, 256, 1500.0), rel=1e-12)


def test_psi_is_s_d_cg_over_k_and_zero_at_origin():
    o = ocean(depth=12.0, spectrum={"type": "tma", "wind_direction": 40.0,
                                    "spreading": "donelan_banner"})
    kx = np.array([0.0, 0.05, -0.03, 0.2, 1.0])
    kz = np.array([0.0, 0.02, 0.08, -0.1, 1.0])
    psi = sp.wavenumber_spectrum(kx, kz, o)
    assert psi[0] == 0.0
    k = np.hypot(kx[1:], kz[1:])
    w = sp.dispersion(k, 12.0)
    wp = sp.peak_frequency(o.spectrum)
    d = sp.spreading(np.arctan2(kz[1:], kx[1:]) - math.radians(40.0), w, o.spectrum, wp)
    expect = sp.frequency_spectrum(w, o.spectrum, 12.0) * d * sp.dispersion_derivative(k, 12.0) / k
    np.testing.assert_allclose(psi[1:], expect, rtol=1e-12)


def test_phillips_psi_is_tessendorf():
    o = ocean(spectrum={"type": "phillips", "wind_speed": 8.0, "wind_direction": -30.0,
                        "small_wave_cutoff": 0.2, "phillips_amplitude": 3e-3})
    kx, kz, _ = _grid(64, 200.0)
    k = np.hypot(kx, kz)
    lw = 8.0**2 / 9.81
    wind = np.array([math.cos(math.radians(-30)), math.sin(math.radians(-30))])
    with np.errstate(divide="ignore", invalid="ignore"):
        cos = (kx * wind[0] + kz * wind[1]) / k
        ref = 3e-3 * np.exp(-1 / (k * lw) ** 2) / k**4 * cos**2 * np.exp(-(k**2) * 0.2**2)
    ref = np.where(k > 0, ref, 0.0)
    np.testing.assert_allclose(sp.wavenumber_spectrum(kx, kz, o), ref, rtol=1e-10, atol=0)


def test_direction_of_travel_follows_the_wind():
    o = ocean(spectrum={"wind_direction": 30.0, "against_wind": 0.0})
    kx, kz, _ = _grid(256, 1000.0)
    psi = sp.wavenumber_spectrum(kx, kz, o)
    k = np.hypot(kx, kz) + 0 * kz
    mean = math.degrees(math.atan2((psi * kz / np.where(k > 0, k, 1)).sum(),
                                   (psi * kx / np.where(k > 0, k, 1)).sum()))
    assert mean == pytest.approx(30.0, abs=0.5)
    upwind = (kx * math.cos(math.radians(30)) + kz * math.sin(math.radians(30))) < 0
    assert np.all(psi[np.broadcast_to(upwind, psi.shape)] == 0.0)


def test_amplitude_scale_scales_variance():
    a, b = ocean(), ocean(amplitude_scale=2.5)
    assert sp.continuous_m0(b) == pytest.approx(6.25 * sp.continuous_m0(a), rel=1e-12)
    kx, kz, _ = _grid(32, 300.0)
    np.testing.assert_allclose(sp.wavenumber_spectrum(kx, kz, b),
                               6.25 * sp.wavenumber_spectrum(kx, kz, a), rtol=1e-12)


@pytest.mark.parametrize("kind", ("jonswap", "pierson_moskowitz", "tma", "phillips"))
def test_no_wind_gives_zeros(kind):
    o = ocean(depth=5.0, spectrum={"type": kind, "wind_speed": 0.0})
    kx, kz, _ = _grid(64, 100.0)
    with np.errstate(divide="raise", over="raise", invalid="raise"):
        psi = sp.wavenumber_spectrum(kx, kz, o)
        s = sp.frequency_spectrum(np.linspace(0, 10, 11), o.spectrum, 5.0)
        state = sp.sea_state(o)
    assert psi.shape == (63, 63) and np.all(psi == 0.0)
    assert np.all(s == 0.0)
    assert sp.continuous_m0(o) == 0.0 and sp.discrete_m0(o, 64, 100.0) == 0.0
    assert np.all(sp.slope_variance_above(o, [0.1, 1.0]) == 0.0)
    assert state["hs"] == 0.0 and state["peak_period"] is None and state["warnings"] == []
    json.dumps(state, allow_nan=False)


def test_swell_alone_has_its_height_and_direction():
    o = ocean(depth=30.0, spectrum={"wind_speed": 0.0, "swell": {
        "enabled": True, "height": 2.0, "period": 10.0, "direction": -45.0, "spread": 24.0}})
    assert 4 * math.sqrt(sp.continuous_m0(o)) == pytest.approx(2.0, rel=1e-6)
    # 2000 m holds 16 swell wavelengths (127 m at 30 m depth).
    assert 4 * math.sqrt(sp.discrete_m0(o, 512, 2000.0)) == pytest.approx(2.0, rel=0.02)
    om = np.geomspace(0.05, 20, 20001)
    s = sp.swell_frequency_spectrum(om, o.spectrum.swell, 30.0)
    assert om[np.argmax(s)] == pytest.approx(2 * math.pi / 10.0, rel=0.01)
    theta, w = gauss_theta(200)
    d = sp.swell_spectrum(0.7, theta[:, None] - math.pi / 4, o.spectrum.swell, 30.0)
    assert (d[:, 0] * w).sum() == pytest.approx(
        float(sp.swell_frequency_spectrum(0.7, o.spectrum.swell, 30.0)), rel=1e-10)
    kx, kz, _ = _grid(128, 2000.0)
    psi = sp.wavenumber_spectrum(kx, kz, o)
    iz, ix = np.unravel_index(np.argmax(psi), psi.shape)
    assert math.degrees(math.atan2(kz[iz, 0], kx[0, ix])) == pytest.approx(-45.0, abs=6.0)
    off = Swell(enabled=False, height=2.0)
    assert np.all(sp.swell_frequency_spectrum(om, off) == 0.0)


# --------------------------------------------------------------------------- cascades


@pytest.mark.parametrize("n", (16, 64, 256, 4096))
@pytest.mark.parametrize("cascades", (1, 2, 3, 4))
@pytest.mark.parametrize("ratio", (1.6, 4.0, 7.3, 64.0))
def test_cascade_bands_tile_without_overlap_or_gap(n, cascades, ratio):
    o = ocean(resolution=n, cascades=cascades, cascade_ratio=ratio, patch_size=400.0)
    bands = sp.cascade_bands(o)
    assert len(bands) == cascades
    assert bands[0][1] == 0.0
    for i, (size, lo, hi) in enumerate(bands):
        assert size == pytest.approx(400.0 / ratio**i, rel=1e-14)
        assert lo < hi
        dk = 2 * math.pi / size
        if i + 1 < cascades:
            assert bands[i + 1][1] == hi  # shared boundary: no gap, no overlap
            assert hi <= (n / 2 - 1) * dk * (1 + 1e-12)  # inside cascade i's grid
    size, lo, hi = bands[-1]
    assert hi == pytest.approx(math.pi * n / size, rel=1e-14)


def test_default_cascade_boundaries_follow_the_rule():
    o = ocean()  # N = 256, 400 m, ratio 7.3
    bands = sp.cascade_bands(o)
    dk0 = 2 * math.pi / 400.0
    assert bands[0][2] == pytest.approx((256 / 4 + 0.5) * dk0, rel=1e-14)
    assert bands[1][2] == pytest.approx(7.3 * bands[0][2], rel=1e-12)


# --------------------------------------------------------------------------- slope variance


def test_slope_variance_above_matches_grid_sum():
    o = ocean(spectrum={"wind_speed": 10.0, "fetch": 100.0})
    k0, k1 = 1.0, 20.0
    v = sp.slope_variance_above(o, [k0, 5.0, k1, 50.0], k_max=k1)
    assert v[0] > v[1] > v[2] == 0.0 and v[3] == 0.0
    kx, kz, dk = _grid(512, 60.0)  # Nyquist 26.8 rad/m > k1
    k = np.hypot(kx, kz)
    psi = sp.wavenumber_spectrum(kx, kz, o)
    grid = (np.where((k > k0) & (k < k1), k * k * psi, 0.0)).sum() * dk * dk
    assert v[0] == pytest.approx(grid, rel=0.02)
    # Default upper end: the gravity-capillary crossover sqrt(g / sigma).
    k_c = math.sqrt(9.81 / 7.28e-5)
    assert sp.slope_variance_above(o, k_c * 1.001) == 0.0
    total = float(sp.slope_variance_above(o, 1e-6))
    assert 0.01 < total < 0.1  # Cox and Munk: about 0.003 + 5.12e-3 U = 0.054 at 10 m/s


# --------------------------------------------------------------------------- extremes, sea state


@pytest.mark.parametrize("case", [
    {"spectrum": {"wind_speed": 60.0, "fetch": 1.0}},
    {"spectrum": {"wind_speed": 60.0, "fetch": 10000.0, "spreading": "donelan_banner"}},
    {"spectrum": {"wind_speed": 0.5, "fetch": 20000.0, "type": "tma"}, "depth": 0.1},
    {"spectrum": {"wind_speed": 60.0, "type": "tma", "against_wind": 0.0}, "depth": 0.1},
    {"spectrum": {"wind_speed": 0.01, "type": "pierson_moskowitz"}, "capillary": True},
    {"spectrum": {"wind_speed": 60.0, "type": "phillips", "small_wave_cutoff": 10.0}},
    {"spectrum": {"wind_speed": 2.0, "swell": {"enabled": True, "period": 30.0,
                                                "spread": 200.0, "gamma": 10.0}},
     "depth": 0.1},
], ids=["u60-f1", "u60-f10000", "calm-shallow", "u60-shallow", "tiny-wind", "phillips-cut",
        "long-swell-shallow"])
def test_extremes_are_finite(case):
    o = ocean(resolution=64, **case)
    with np.errstate(divide="raise", over="raise", invalid="raise"):
        kx, kz, _ = _grid(64, 500.0)
        psi = sp.wavenumber_spectrum(kx, kz, o)
        m0 = sp.continuous_m0(o)
        state = sp.sea_state(o)
        slopes = sp.slope_variance_above(o, [1e-3, 1.0, 100.0])
    assert np.all(np.isfinite(psi)) and np.all(psi >= 0)
    assert math.isfinite(m0) and m0 > 0
    assert np.all(np.isfinite(slopes))
    json.dumps(state, allow_nan=False)
    assert state["hs"] == pytest.approx(4 * math.sqrt(m0))


def test_sea_state_contents():
    o = ocean()
    state = sp.sea_state(o)
    json.dumps(state, allow_nan=False)
    assert state["hs"] == pytest.approx(4 * math.sqrt(sp.continuous_m0(o)), rel=1e-12)
    wp = sp.peak_frequency(o.spectrum)
    assert state["peak_frequency"] == pytest.approx(wp, rel=1e-6)
    assert state["peak_wavelength"] == pytest.approx(2 * math.pi * 9.81 / wp**2, rel=1e-6)
    bands = sp.cascade_bands(o)
    resolved = sum(sp.discrete_m0(o, 256, s, (lo, hi)) for s, lo, hi in bands)
    assert state["resolved_fraction"] == pytest.approx(resolved / state["m0"], rel=1e-12)
    assert state["resolved_hs"] == pytest.approx(4 * math.sqrt(resolved), rel=1e-12)
    assert 0.9 < state["resolved_fraction"] < 1.1
    assert [c["patch_size"] for c in state["cascades"]] == [b[0] for b in bands]
    assert state["warnings"] == []
    # Finite depth: the peak wavelength follows the finite-depth dispersion.
    shallow = ocean(depth=5.0, spectrum={"type": "tma", "wind_speed": 12.0, "fetch": 40.0})
    st = sp.sea_state(shallow)
    assert st["peak_wavelength"] == pytest.approx(
        2 * math.pi / sp.wavenumber(st["peak_frequency"], 5.0), rel=1e-12)
    assert st["peak_wavelength"] < 2 * math.pi * 9.81 / st["peak_frequency"] ** 2


def test_sea_state_warnings():
    small = sp.sea_state(ocean(patch_size=20.0, spectrum={"wind_speed": 20.0}))
    assert any("patch_size" in w for w in small["warnings"])
    coarse = sp.sea_state(ocean(resolution=16, cascades=1, patch_size=5000.0))
    assert any("under-resolves" in w for w in coarse["warnings"])
    assert not any("under-resolves" in w for w in small["warnings"])
    ratio = sp.sea_state(ocean(resolution=16, cascade_ratio=7.3))
    assert any("fundamental" in w for w in ratio["warnings"])


def test_fetch_growth_stops_at_full_development():
    """Past full development a longer fetch gives the same sea, not ever larger waves."""
    def hs(fetch_km, wind=10.0):
        o = Ocean.model_validate({"spectrum": {"type": "jonswap", "wind_speed": wind,
                                               "fetch": fetch_km}})
        return 4 * math.sqrt(sp.continuous_m0(o))

    x_cap_km = sp.FULLY_DEVELOPED_FETCH * 10.0**2 / 9.81 / 1000.0  # ~174 km at 10 m/s
    assert hs(50) < hs(120) < hs(x_cap_km)  # fetch-limited growth
    assert hs(x_cap_km * 1.5) == pytest.approx(hs(x_cap_km), rel=1e-9)
    assert hs(10000) == pytest.approx(hs(x_cap_km), rel=1e-9)
    # the capped peak is Pierson-Moskowitz's
    o = Ocean.model_validate({"spectrum": {"type": "jonswap", "fetch": 5000}})
    pm = Ocean.model_validate({"spectrum": {"type": "pierson_moskowitz"}})
    assert sp.peak_frequency(o.spectrum) == pytest.approx(
        sp.peak_frequency(pm.spectrum), rel=1e-9)
