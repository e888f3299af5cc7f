"""The water body from inherent optical properties (`optics.water_iops_spectral`,
`optics.water_medium`), checked against published values.

Outside references and the tolerances used:
- Morel (1974): pure sea water scatters b_w(500) = 0.00288 /m (the reference-light-
  transport notes round it to ~0.0029), falling as lambda^-4.32; half backscattered.
- Bricaud et al. (1998): a_p(440) = 0.0520 Chl^0.635 /m (their Table 2 at 440 nm).
- Morel and Maritorena (2001): b_p(550) = 0.416 Chl^0.766 /m.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from oceanwarp.render import optics
from oceanwarp.schema import Water

WL = np.arange(380.0, 701.0, 1.0)


def test_pure_sea_water_scattering_morel_1974():
    a, b, bb = optics.water_iops_spectral(WL, 0.0)
    at = dict(zip(WL, b, strict=True))
    assert at[500.0] == pytest.approx(0.0029, rel=0.02)
    # log-log slope over the visible: -4.32 (Morel 1974), to 0.5 %.
    slope = np.polyfit(np.log(WL), np.log(b), 1)[0]
    assert slope == pytest.approx(-4.32, rel=0.005)
    np.testing.assert_allclose(bb, 0.5 * b, rtol=1e-12)  # symmetric phase function
    # ... and absorption is Pope and Fry's alone.
    wl_pf, a_pf = optics.pure_water_absorption()
    np.testing.assert_allclose(optics.water_iops_spectral(wl_pf, 0.0)[0], a_pf, rtol=1e-12)


@pytest.mark.parametrize("chl", [0.03, 0.3, 3.0])
def test_particles_follow_the_published_laws(chl):
    a, b, bb = optics.water_iops_spectral(np.array([440.0, 550.0]), chl, cdom_ratio=0.0)
    a_w, b_w, _ = optics.water_iops_spectral(np.array([440.0, 550.0]), 0.0)
    assert a[0] - a_w[0] == pytest.approx(0.052019 * chl**0.634965, rel=1e-6)  # Bricaud
    assert b[1] - b_w[1] == pytest.approx(0.416 * chl**0.766, rel=1e-6)  # MM01
    ratio = (bb[1] - 0.5 * b_w[1]) / (b[1] - b_w[1])
    assert ratio == pytest.approx(0.002 + 0.01 * (0.5 - 0.25 * math.log10(chl)), rel=1e-6)


def test_cdom_couples_to_the_particles():
    a0, _, _ = optics.water_iops_spectral(WL, 1.0, cdom_ratio=0.0)
    a2, _, _ = optics.water_iops_spectral(WL, 1.0, cdom_ratio=0.2)
    extra = a2 - a0
    a_p440 = optics.particle_absorption(np.array([440.0]), 1.0)[0]
    assert extra[WL == 440.0][0] == pytest.approx(0.2 * a_p440, rel=1e-9)
    assert np.all(np.diff(extra) < 0.0)  # CDOM absorbs most in the blue


def test_henyey_greenstein_backscatter_matches_quadrature():
    for g in (0.0, 0.5, 0.9, 0.95):
        mu = np.linspace(-1.0, 0.0, 200001)
        p = 0.5 * (1.0 - g * g) / (1.0 + g * g - 2.0 * g * mu) ** 1.5  # over mu, sums to 1
        back = np.trapezoid(p, mu)
        assert float(optics.henyey_greenstein_backscatter(g)) == pytest.approx(back, rel=1e-5)
    g = optics.henyey_greenstein_g(0.01)
    assert float(optics.henyey_greenstein_backscatter(g)) == pytest.approx(0.01, rel=1e-9)


@pytest.mark.parametrize("ratio", [1e-5, 1e-3, 0.005, 0.0183, 0.05, 0.2, 0.45, 0.4999, 0.5])
def test_henyey_greenstein_g_inverts_the_backscatter_like_a_root_finder(ratio):
    """The closed form (a cubic's root) against scipy's brentq on B(g) = r, 1e-8 in g."""
    from scipy.optimize import brentq

    g = optics.henyey_greenstein_g(ratio)
    expected = 0.0 if ratio == 0.5 else brentq(
        lambda x: float(optics.henyey_greenstein_backscatter(x)) - ratio, 0.0, 1.0 - 1e-12,
        xtol=1e-14)
    assert 0.0 <= g < 1.0
    assert g == pytest.approx(expected, abs=1e-8)
    with pytest.raises(ValueError, match="backscatter ratio"):
        optics.henyey_greenstein_g(0.6)


def _band_scattering(m):
    """The channel means of b (`band_average_rgb`) before the equivalent scaling."""
    k = np.asarray(m.scattering_scale)
    return np.divide(m.scattering, k, out=np.full(3, np.nan), where=k > 0.0)


def test_water_medium_pure_sea_water_is_the_pure_water_fit():
    m = optics.water_medium(Water(chlorophyll=0.0))
    np.testing.assert_allclose(m.absorption, optics.effective_absorption_rgb(), rtol=1e-12)
    assert m.molecular_fraction == (1.0, 1.0, 1.0)
    # Blue scatters most in the channel means: b_w ~ lambda^-4.32.
    band = _band_scattering(m)
    assert band[2] > band[1] > band[0] > 0.0
    np.testing.assert_allclose(m.backscattering, 0.5 * np.array(m.scattering), rtol=1e-12)


def test_water_medium_with_chlorophyll():
    clear, rich = (optics.water_medium(Water(chlorophyll=c)) for c in (0.05, 5.0))
    # Chlorophyll absorbs blue (and the CDOM with it): blue's absorption rises most.
    assert rich.absorption[2] > 10 * clear.absorption[2]
    assert rich.absorption[0] == pytest.approx(clear.absorption[0], rel=0.05)  # red: water
    # Particles scatter: G and B (the channels whose body is in the gamut) gain > 10x.
    assert all(rich.scattering[c] > 10 * clear.scattering[c] for c in (1, 2))
    for m in (clear, rich):
        assert all(0.0 < f < 1.0 for f in m.molecular_fraction)
        assert all(0.9 < g < 1.0 for g in m.particle_g)
        for g, r in zip(m.particle_g, m.particle_backscatter_ratio, strict=True):
            assert float(optics.henyey_greenstein_backscatter(g)) == pytest.approx(r)
        assert all(m.extinction[c] > m.absorption[c] for c in (1, 2))


@pytest.mark.parametrize("chl", [0.0, 0.05, 0.3, 1.0, 5.0])
def test_rgb_equivalent_medium_has_the_spectral_body(chl):
    # The medium's own Gordon body (what the fast path renders and the reference's RGB
    # transport reproduces, tests/test_fast_vs_reference_body.py) is the spectrally
    # integrated one to 1e-9, with the phase functions of the channel means kept.
    w = Water(chlorophyll=chl)
    m = optics.water_medium(w)
    spectral = optics.water_body_rrs_spectral_rgb(w)
    np.testing.assert_allclose(m.body_rrs, spectral, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(optics.water_body_rrs_rgb(w), spectral, rtol=1e-9, atol=1e-15)
    # b and b_b scale together: the backscattering ratio is the channel means' one.
    k = np.asarray(m.scattering_scale)
    a, b, bb = optics.water_iops_spectral(WL, chl)
    band_b = optics.band_average_rgb(WL, b, (WL, a))
    band_bb = optics.band_average_rgb(WL, bb, (WL, a))
    np.testing.assert_allclose(m.scattering, k * band_b, rtol=1e-6)
    np.testing.assert_allclose(m.backscattering, k * band_bb, rtol=1e-6)
    if chl >= 0.05:
        # Gordon's rrs of the channel means is 22-28 % too bright for clear water
        # (Jensen: rrs(u) of the means is not the mean of rrs(u)), within 6 % of the
        # spectral body from Chl 0.3 on, and this medium's transport gain (0.80-0.93)
        # asks for more: the scale on G and B stays in [0.8, 1.3] (measured 0.86-1.23).
        assert np.all((k[1:] > 0.8) & (k[1:] < 1.3)), k


def test_gordon_inverse():
    u = np.array([0.0, 1e-4, 0.01, 0.1, 0.5, 0.9])
    np.testing.assert_allclose(optics.gordon_u(optics.gordon_body_rrs(u)), u, rtol=1e-12,
                               atol=1e-15)
    with pytest.raises(ValueError, match="body rrs"):
        optics.gordon_u(np.array([0.3]))  # brighter than a body with no absorption


def test_absorption_override_is_kept_and_the_body_follows_it():
    w = Water(absorption=(0.5, 0.1, 0.05), chlorophyll=1.0)
    m = optics.water_medium(w)
    assert m.absorption == (0.5, 0.1, 0.05)
    # The equivalent scattering is the water's own: the override changes a alone, so
    # the body is Gordon's (with the medium's gain) of (override a, the same b_b), darker
    # where a grew.
    plain = optics.water_medium(Water(chlorophyll=1.0))
    assert m.backscattering == plain.backscattering
    bb = np.array(m.backscattering)
    gain = optics.transport_gain(m.molecular_backscatter_share, 1.0)
    np.testing.assert_allclose(optics.water_body_rrs_rgb(w), gain * optics.gordon_body_rrs(
        bb / (np.array(m.absorption) + bb)), rtol=1e-12)
    # a: green 0.1 > 0.066 /m (darker), blue 0.05 < 0.061 /m (brighter).
    assert m.body_rrs[1] < plain.body_rrs[1] and m.body_rrs[2] > plain.body_rrs[2]


def test_bad_chlorophyll_is_refused():
    with pytest.raises(ValueError, match="chlorophyll"):
        optics.water_medium(SimpleNamespace(chlorophyll=-1.0, absorption=None))


# ----------------------------------------------------------------------------- the body

OC4V6 = (0.3272, -2.9940, 2.7218, -1.2259, -0.5683)
"""NASA OC4 (version 6) band-ratio chlorophyll algorithm, O'Reilly et al. (1998, 2000):
log10 Chl = sum a_i x^i, x = log10(max(Rrs443, Rrs490, Rrs510) / Rrs555), fitted to
in-situ Rrs and Chl of the NOMAD/SeaBASS data (its scatter is about a factor 1.5-2)."""


def _oc4(rrs, wl):
    at = dict(zip(wl, rrs, strict=True))
    x = math.log10(max(at[443.0], at[490.0], at[510.0]) / at[555.0])
    return 10.0 ** sum(a * x**i for i, a in enumerate(OC4V6))


@pytest.mark.parametrize("chl", [0.03, 0.1, 0.3, 1.0, 3.0])
def test_reflectance_spectrum_gives_back_its_chlorophyll_through_oc4(chl):
    # The satellite algorithm, fitted to measured spectra, reads our spectrum's chlorophyll
    # within a factor of 2 (measured: 0.6-0.75 of the true value over 0.03-3 mg/m^3).
    rrs = optics.water_rrs_spectral(WL, chl, above=True)
    assert 0.5 * chl < _oc4(rrs, WL) < 2.0 * chl


def test_clear_water_peaks_in_the_blue_and_chlorophyll_moves_it_to_green():
    wl = np.arange(400.0, 701.0, 1.0)  # Bricaud's range
    peak = {c: wl[optics.water_rrs_spectral(wl, c, above=True).argmax()]
            for c in (0.0, 0.03, 0.1, 1.0, 5.0, 10.0)}
    assert 400.0 <= peak[0.0] <= 440.0 and 400.0 <= peak[0.03] <= 440.0
    assert 400.0 <= peak[0.1] <= 440.0
    assert peak[5.0] > 500.0 and peak[10.0] > 540.0  # chlorophyll-rich water is green
    # Clear water: Rrs(443) of the order seen over the oligotrophic gyres by ocean-colour
    # sensors (a band of 0.006-0.012 /sr for Chl 0.03-0.1, not a cited table: a sanity
    # band on the magnitude); 555 nm stays low.
    for c in (0.03, 0.1):
        rrs = optics.water_rrs_spectral(np.array([443.0, 555.0]), c, above=True)
        assert 0.006 < rrs[0] < 0.012 and rrs[1] < 0.002
    # More chlorophyll: darker in the blue, brighter in the green.
    r = [optics.water_rrs_spectral(np.array([443.0, 555.0]), c) for c in (0.03, 0.3, 3.0)]
    assert r[0][0] > r[1][0] > r[2][0] and r[0][1] < r[1][1] < r[2][1]


def test_body_colour_is_blue_for_clear_water_and_greener_with_chlorophyll():
    clear = optics.water_body_rrs_rgb(Water(chlorophyll=0.05))
    rich = optics.water_body_rrs_rgb(Water(chlorophyll=5.0))
    assert clear[2] > clear[1] > clear[0] >= 0.0
    assert clear[2] > 5.0 * clear[1]
    assert rich[1] / rich[2] > 5.0 * clear[1] / clear[2]
    assert rich[1] > rich[2]  # green


def test_body_reflectance_never_exceeds_what_enters():
    # The brightest possible body, no absorption at all (u = 1): pi L_u / E_d(0-) = the
    # irradiance reflectance, with the returning light of Lee et al. 2002, stays below 1.
    rrs = optics.GORDON_1988_L1 + optics.GORDON_1988_L2
    assert math.pi * rrs / (1.0 - optics.LEE_2002_INTERNAL_REFLECTION * rrs) < 1.0
    for chl in (0.0, 0.05, 1.0, 10.0, 100.0):
        assert math.pi * optics.water_body_rrs_rgb(Water(chlorophyll=chl)).max() < 0.15


# ----------------------------------------------------------------------------- rendered

def _flat_transmission(**water_and_ocean):
    """The transmission pass of a flat sea seen 45 degrees down from 4 m, and its
    renderer (aerial perspective over 6 m is below the renderer's threshold)."""
    from oceanwarp.ocean import sampling
    from oceanwarp.render.passes import PassRenderer
    from oceanwarp.schema import Camera, Config, Ocean, Render

    frame = sampling.analytic_frame([(1e-6, 3, 1, 0.0)], patch_size=48.0, n=64,
                                    choppiness=0.0, foam_threshold=None)
    cfg = Config(camera=Camera(position=(0.0, 4.0, 0.0), look_at=(0.0, 0.0, -4.0), fov=10.0),
                 render=Render(width=8, height=8, passes=["transmission"]),
                 ocean=Ocean(depth=water_and_ocean.pop("depth", math.inf)),
                 water=Water(**water_and_ocean))
    pr = PassRenderer(cfg, threads=1)
    pr.render(frame, 0.0)
    return pr, pr.passes()["transmission"].reshape(-1, 3).astype(np.float64)


def _irradiance(pr):
    mu_sun = float(pr.sky.sun_dir[1])
    sun = np.array(pr.sky.sun_color, dtype=np.float64)
    return sun, mu_sun, np.asarray(pr.sky_irradiance, dtype=np.float64)


def test_rendered_body_is_the_deep_reflectance_and_below_one_minus_fresnel():
    from oceanwarp.render import brdf

    pr, body = _flat_transmission(chlorophyll=0.05)
    sun, mu, sky = _irradiance(pr)
    e_above = sun * mu + sky  # E_d(0+) on the horizontal
    f_view = brdf.fresnel_dielectric_np(np.array([math.sqrt(0.5)]), np.array([1.333]))[0]
    reflectance = math.pi * body / e_above
    assert np.all(reflectance <= 1.0 - f_view)
    # ... and it is the clear body's colour: blue, and rrs E_d(0-) (1 - F) / n^2 within 2 %
    # (F at 45 degrees spans the pixels' 10 degree view).
    rrs = optics.water_body_rrs_rgb(Water(chlorophyll=0.05))
    f_sun = brdf.fresnel_dielectric_np(np.array([mu]), np.array([1.333]))[0]
    from oceanwarp.render.renderer import _fresnel_albedo, _refracted_sky_cosine

    # The path-length factors (mu_i + 1) / (mu_i + mu_v) and gains of `renderer._body`.
    mu_v = math.sqrt(1.0 - 0.5 / 1.333**2)
    mu_s = math.sqrt(1.0 - (1.0 - mu * mu) / 1.333**2)
    mu_k = _refracted_sky_cosine(1.333)
    assert 0.8 < mu_k < 0.9
    medium = optics.water_medium(Water(chlorophyll=0.05))
    g_sun, g_sky = optics.body_gain(medium, mu_s), optics.body_gain(medium, mu_k)
    e_below = (sun * g_sun * mu * (1.0 - f_sun) * (mu_s + 1.0) / (mu_s + mu_v)
               + sky * g_sky * (1.0 - _fresnel_albedo(1.333)) * (mu_k + 1.0) / (mu_k + mu_v))
    # ... plus single scattering's azimuth structure (the sun ahead here: scattering angles
    # nearer 90 degrees than the azimuth's mean), at the central view: E_0 [b_w (p_w(psi) -
    # <p_w>) / c_2 + b_p (p_HG(psi) - <p_HG>) / (a + b_b)] / (mu_s + mu_v), c_2 = a + b_w
    # (1 - 2 k / (5 (3 + k))) + b_p (1 - g^2) the extinction of p_w's P_2 structure
    # (`optics.body_azimuth_amplitudes`), <p_HG> by quadrature here.
    from scipy.integrate import quad

    n = 1.333
    d = np.array([0.0, -1.0, -1.0]) / math.sqrt(2.0)
    w_up = -np.array([d[0] / n, -mu_v, d[2] / n])
    l = np.asarray(pr.sky.sun_dir, dtype=np.float64)
    cos_psi = float(np.dot([-l[0] / n, -mu_s, -l[2] / n], w_up))
    k = optics.MOLECULAR_PHASE_ANISOTROPY
    dp = 3.0 * k / (4.0 * math.pi * (3.0 + k)) * (
        cos_psi**2 - (mu_s**2 * mu_v**2 + 0.5 * (1.0 - mu_s**2) * (1.0 - mu_v**2)))
    a, b = np.array(medium.absorption), np.array(medium.scattering)
    b_w = np.array(medium.molecular_fraction) * b
    b_p, g = b - b_w, np.array(medium.particle_g)
    sin_sv = math.sqrt((1.0 - mu_s**2) * (1.0 - mu_v**2))
    dp_hg = np.array([_hg(gc, cos_psi) - quad(
        lambda phi, gc=gc: _hg(gc, -mu_s * mu_v + sin_sv * math.cos(phi)), 0.0, math.pi)[0]
        / math.pi for gc in g])
    c_2 = a + b_w * (1.0 - 2.0 * k / (5.0 * (3.0 + k))) + b_p * (1.0 - g * g)
    azimuth = sun * mu * (1.0 - f_sun) * (b_w * dp / c_2 + b_p * dp_hg / (
        a + np.array(medium.backscattering))) / (mu_s + mu_v)
    expected = (rrs * e_below + azimuth) * (1.0 - f_view) / n**2
    np.testing.assert_allclose(body.mean(axis=0), expected, rtol=0.02)
    assert np.all(body[:, 2] > body[:, 1]) and np.all(body[:, 1] > body[:, 0])


def test_seabed_blend_limits():
    deep_pr, deep = _flat_transmission(chlorophyll=0.05)
    _, far = _flat_transmission(chlorophyll=0.05, depth=5000.0)
    np.testing.assert_allclose(far, deep, rtol=1e-5, atol=1e-9)  # depth -> inf: the body
    albedo = (0.35, 0.32, 0.25)
    _, bed = _flat_transmission(chlorophyll=0.05, depth=1e-4, seabed_albedo=albedo)
    _, bed2 = _flat_transmission(chlorophyll=0.05, depth=1e-4,
                                 seabed_albedo=tuple(0.5 * a for a in albedo))
    # depth -> 0: the Lambertian bed alone, linear in its albedo (no body left) ...
    np.testing.assert_allclose(bed2, 0.5 * bed, rtol=1e-4)
    # ... lit by what enters the water: albedo E_d(0-) / pi, through 1 - F of the view.
    sun, mu, sky = _irradiance(deep_pr)
    from oceanwarp.render import brdf
    from oceanwarp.render.renderer import _fresnel_albedo

    f_sun = brdf.fresnel_dielectric_np(np.array([mu]), np.array([1.333]))[0]
    f_view = brdf.fresnel_dielectric_np(np.array([math.sqrt(0.5)]), np.array([1.333]))[0]
    e_below = sun * mu * (1.0 - f_sun) + sky * (1.0 - _fresnel_albedo(1.333))
    np.testing.assert_allclose(bed.mean(axis=0), np.array(albedo) * e_below / math.pi
                               * (1.0 - f_view), rtol=0.02)


# ----------------------------------------------------------------------------- Monte Carlo

def _mc_upwelling(a, b, f_mol, g, mu_sun, bins, photons, seed, azimuth_bins=None):
    """An independent Monte Carlo of the semi-infinite medium under a flat surface:
    L_u(0-) / E_d(0-) [1/sr] averaged over upward cosine bins, the sun's beam entering at
    cosine ``mu_sun``. Scattering: the molecular 1 + 0.835 cos^2 phase (by rejection) with
    probability ``f_mol``, else Henyey-Greenstein g; absorption as weight; light reaching
    the surface from below is tallied, then its Fresnel part reflected back down.
    ``azimuth_bins`` [rad] in [0, pi]: also bin by the azimuth from the anti-solar
    direction (0: light going back toward the sun), (cosine bins, azimuth bins)."""
    rng = np.random.default_rng(seed)
    c = a + b
    d = np.tile([math.sqrt(1.0 - mu_sun**2), 0.0, mu_sun], (photons, 1))  # z down
    z = np.zeros(photons)
    w = np.ones(photons)
    phi_bins = np.array([0.0, math.pi]) if azimuth_bins is None else np.asarray(azimuth_bins)
    tally = np.zeros((len(bins) - 1, len(phi_bins) - 1))
    from oceanwarp.render import brdf

    while True:
        k = np.nonzero(w > 0.0)[0]
        if k.size == 0:
            break
        zn = z[k] - np.log(rng.uniform(size=k.size)) / c * d[k, 2]
        up = zn < 0.0
        ku = k[up]
        mu = -d[ku, 2]
        phi = np.abs(np.arctan2(d[ku, 1], -d[ku, 0]))
        tally += np.histogram2d(mu, phi, bins=(bins, phi_bins), weights=w[ku])[0]
        # Leaving water: Fresnel from the inside (total internal reflection past 48.6 deg).
        sin_t = 1.333 * np.sqrt(1.0 - mu**2)
        f = np.where(sin_t >= 1.0, 1.0, brdf.fresnel_dielectric_np(
            np.sqrt(np.clip(1.0 - sin_t**2, 0.0, 1.0)), np.full(mu.size, 1.333)))
        w[ku] *= f
        d[ku, 2] = -d[ku, 2]
        z[ku] = 0.0
        ks = k[~up]
        z[ks] = zn[~up]
        w[ks] *= b / c
        m = ks.size
        mol = rng.uniform(size=m) < f_mol
        cos_t = np.empty(m)
        xi = rng.uniform(size=(~mol).sum())
        s = (1.0 - g * g) / (1.0 - g + 2.0 * g * xi)
        cos_t[~mol] = (1.0 + g * g - s * s) / (2.0 * g)
        todo = np.nonzero(mol)[0]
        while todo.size:
            x = rng.uniform(-1.0, 1.0, todo.size)
            ok = rng.uniform(0.0, 1.835, todo.size) < 1.0 + 0.835 * x * x
            cos_t[todo[ok]] = x[ok]
            todo = todo[~ok]
        dk = d[ks]
        ref = np.where(np.abs(dk[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
        u = np.cross(dk, ref)
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        v = np.cross(dk, u)
        phi = rng.uniform(0.0, 2.0 * math.pi, m)
        sin_s = np.sqrt(np.clip(1.0 - cos_t**2, 0.0, 1.0))
        d[ks] = (dk * cos_t[:, None] + u * (sin_s * np.cos(phi))[:, None]
                 + v * (sin_s * np.sin(phi))[:, None])
        low = (w > 0.0) & (w < 1e-3)  # Russian roulette
        live = rng.uniform(size=photons) < 0.1
        w[low & live] *= 10.0
        w[low & ~live] = 0.0
    # Radiance: the flux per cosine-weighted solid angle, 2 dphi (mu1^2 - mu0^2) / 2.
    sr = np.outer(0.5 * (bins[1:] ** 2 - bins[:-1] ** 2), 2.0 * np.diff(phi_bins))
    out = tally / photons / sr
    return out[:, 0] if azimuth_bins is None else out


@pytest.mark.parametrize("chl", [0.05, 1.0])
@pytest.mark.parametrize("mu_sun", [1.0, 0.75])
def test_fast_body_against_monte_carlo_of_the_same_medium(chl, mu_sun):
    # The fast path's L_u(0-) / E_d(0-) of the RGB-equivalent medium (G and B) toward the
    # refracted views that leave the water (cosine 0.7-1, inside Snell's window) for light
    # arriving at cosine mu_sun under water: `WaterMedium.body_rrs` times the path-length
    # factor and `optics.body_gain`, against the independent Monte Carlo of the same
    # coefficients and phase functions. 150k photons: the MC's own noise is 2-3 % per bin
    # (seed to seed). The mean over the two view bins within 8 % (the fit's residual plus
    # that noise; measured 0.98-1.06), each bin within 12 % (the view dependence is single
    # scattering's path-length factor; measured 0.95-1.10). Gordon's rrs with the factor
    # alone was 1.25x the MC for Chl 1's green under a zenith sun (HG's flat backward lobe).
    bins = np.array([0.7, 0.85, 1.0])
    mu_v = 0.5 * (bins[1:] + bins[:-1])
    m = optics.water_medium(Water(chlorophyll=chl))
    gain = optics.body_gain(m, mu_sun)
    for c in (1, 2):
        mc = _mc_upwelling(m.absorption[c], m.scattering[c], m.molecular_fraction[c],
                           m.particle_g[c], mu_sun, bins, 150_000, seed=7 + c)
        fast = m.body_rrs[c] * gain[c] * (mu_sun + 1.0) / (mu_sun + mu_v)
        assert fast.mean() == pytest.approx(mc.mean(), rel=0.08), (c, fast / mc)
        np.testing.assert_allclose(fast, mc, rtol=0.12)


def test_transport_gain_fit():
    # The fit's shape: high suns send back less than Gordon's rrs with the path-length
    # factor (HG's flat backward lobe), the more the particles backscatter; a low sun more.
    for s in (0.0, 0.5, 1.0):
        assert 0.75 < float(optics.transport_gain(s, 1.0)) < 1.0
        assert float(optics.transport_gain(s, 0.7)) > float(optics.transport_gain(s, 1.0))
    assert float(optics.transport_gain(0.0, 1.0)) < float(optics.transport_gain(1.0, 1.0))
    g0 = optics.body_gain(optics.water_medium(Water(chlorophyll=1.0)), 0.8)
    g1 = optics.body_gain(optics.water_medium(Water(chlorophyll=0.05)), 0.8)
    assert np.all(g0[1:] > g1[1:]) and np.all(g1[1:] > 1.0)


# ----------------------------------------------------------------------------- azimuth

def test_elliptic_e_kernel_matches_scipy():
    # Abramowitz and Stegun 17.3.36 (|error| <= 2e-8) in float32 against scipy's ellipe,
    # over the m the body reaches (<= 0.9) and beyond: within 2e-6 relative.
    from scipy.special import ellipe

    m = np.concatenate([np.linspace(0.0, 0.99, 100), [0.999, 0.9999]])
    np.testing.assert_allclose(optics.elliptic_e_wp(m), ellipe(m), rtol=2e-6)


def _hg(g, cos_psi):
    return (1.0 - g * g) / (4.0 * math.pi * (1.0 + g * g - 2.0 * g * cos_psi) ** 1.5)


@pytest.mark.parametrize("g", [0.0, 0.5, 0.9, 0.967, -0.4])
def test_henyey_greenstein_azimuth_mean_matches_quadrature(g):
    # The closed form (elliptic E) against scipy's quadrature of HG over the relative
    # azimuth, for a beam going down at mu_s scattered up toward mu_v (cos psi = -mu_s mu_v
    # + sin_s sin_v cos phi), cosines across Snell's window and past it: within 1e-5.
    from scipy.integrate import quad

    mu = [(1.0, 0.8), (0.85, 0.85), (0.7, 0.95), (0.66, 0.66), (0.3, 0.5), (0.95, 0.05)]
    mu_s, mu_v = (np.array(x) for x in zip(*mu, strict=True))
    fast = optics.henyey_greenstein_azimuth_mean_wp(g, mu_s, mu_v)
    for i, (s, v) in enumerate(mu):
        sin_sv = math.sqrt((1.0 - s * s) * (1.0 - v * v))
        mean = quad(lambda phi, c=-s * v, d=sin_sv: _hg(g, c + d * math.cos(phi)), 0.0,
                    math.pi, epsabs=0.0, epsrel=1e-10)[0] / math.pi
        assert fast[i] == pytest.approx(mean, rel=1e-5), (s, v)
    # ... and it is the mean of a normalised phase function: over mu_v in [-1, 1] (the
    # whole sphere), 2 pi int <p> dmu_v = 1.
    mu_v = np.linspace(-1.0, 1.0, 20001)
    sphere = 2.0 * math.pi * np.trapezoid(
        optics.henyey_greenstein_azimuth_mean_wp(g, 0.8, -mu_v), mu_v)
    assert sphere == pytest.approx(1.0, rel=1e-3)


@pytest.mark.parametrize("mu_s", [0.66, 0.8, 1.0])
def test_particle_azimuth_structure_table_matches_the_closed_form(mu_s):
    # The renderer reads HG's azimuth mean from a table linear in mu_v
    # (`optics.azimuth_mean_table`); the structure p_HG(psi) - <p_HG>_phi it gives, at
    # random views, against HG and the closed-form mean (itself held to quadrature
    # above): within 5e-4 of the mean (3.3e-4 measured for g 0.9-0.97).
    g = np.array([0.9, 0.95, 0.97])
    mean = optics.azimuth_mean_table(g, mu_s)
    assert mean.shape == (optics.AZIMUTH_MEAN_NODES, 3)
    rng = np.random.default_rng(5)
    mu_v = rng.uniform(0.0, 1.0, 2000)
    cos_psi = rng.uniform(-1.0, 0.1, 2000)
    got = optics.particle_azimuth_structure_wp(g, mean, cos_psi, mu_v)
    for c in range(3):
        exact_mean = optics.henyey_greenstein_azimuth_mean_wp(g[c], mu_s, mu_v)
        want = _hg(g[c], cos_psi) - exact_mean
        err = np.abs(got[:, c] - want) / exact_mean
        assert err.max() < 5e-4, (c, err.max())


@pytest.mark.parametrize("chl", [0.05, pytest.param(1.0, marks=pytest.mark.slow)])
def test_body_azimuth_structure_against_monte_carlo(chl):
    # `renderer._body`'s azimuth structure (single scattering of both phase functions,
    # `optics.body_azimuth_amplitudes`) against the independent Monte Carlo of the same
    # medium, binned by azimuth: the refracted sun 32 degrees from the nadir (sun 45 degrees
    # up), the refracted views 0.8-0.9, the wedges within 45 degrees of the anti-solar
    # direction and of the forward one, each over the bin's azimuthal mean, less 1 (the
    # model's over its own mean, so that the mean's fit does not enter). 1.2 M photons (4
    # seeds); the MC's noise is 0.02-0.05 of the mean (heavy-tailed, seed to seed at 400k).
    # Chl 0.05, where single scattering carries the structure: model - MC within 0.016
    # (G, B; anti-solar +0.11 / +0.09), held to 0.03. Chl 1: the model has the MC's sign and
    # 28-55 % of its size (green -0.058 / +0.079 against -0.106 / +0.153, anti / forward;
    # what multiple scattering adds is not modelled), held to 25-110 %. Without the
    # particles' term (the molecular one with c = a + b, as before) Chl 1 came out the wrong
    # way round (green +0.008 / -0.007). About 20 s for Chl 0.05, 40-60 s for Chl 1 (slow).
    from scipy.integrate import quad

    m = optics.water_medium(Water(chlorophyll=chl))
    mu_s, mu_v = math.sqrt(1.0 - 0.5 / 1.333**2), 0.85
    bins, wedges = np.array([0.8, 0.9]), np.radians([0.0, 45.0, 135.0, 180.0])
    mol, part = optics.body_azimuth_amplitudes(m)
    sin_sv = math.sqrt((1.0 - mu_s**2) * (1.0 - mu_v**2))

    def cos_psi(phi):  # phi from the anti-solar direction
        return -mu_s * mu_v - sin_sv * math.cos(phi)

    def departure(f, lo, hi):  # a function's wedge mean less its azimuthal mean
        return quad(f, lo, hi)[0] / (hi - lo) - quad(f, 0.0, math.pi)[0] / math.pi

    for c in (1, 2):
        mc = sum(_mc_upwelling(m.absorption[c], m.scattering[c], m.molecular_fraction[c],
                               m.particle_g[c], mu_s, bins, 300_000, 20 + s, wedges)[0]
                 for s in range(4))
        mc_mean = np.dot(mc, np.diff(wedges)) / math.pi
        mean = m.body_rrs[c] * optics.body_gain(m, mu_s)[c] * (mu_s + 1.0) / (mu_s + mu_v)
        g = m.particle_g[c]
        for i, (lo, hi) in ((0, wedges[:2]), (2, wedges[2:])):
            dev = (mol[c] * departure(lambda p: cos_psi(p) ** 2, lo, hi)
                   + part[c] * departure(lambda p, g=g: _hg(g, cos_psi(p)), lo, hi))
            model, measured = dev / ((mu_s + mu_v) * mean), mc[i] / mc_mean - 1.0
            if chl < 0.5:
                assert model == pytest.approx(measured, abs=0.03), (c, i, model, measured)
            else:
                assert 0.25 < model / measured < 1.1, (c, i, model, measured)
