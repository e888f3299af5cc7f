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


def test_water_medium_pure_sea_water_is_the_pure_water_fit():
    m = optics.water_medium(Water(chlorophyll=0.0))
    np.testing.assert_allclose(m.absorption, optics.effective_absorption_rgb(), rtol=1e-12)
    assert m.molecular_fraction == (1.0, 1.0, 1.0)
    # Blue scatters most: b_w ~ lambda^-4.32.
    assert m.scattering[2] > m.scattering[1] > m.scattering[0] > 0.0
    np.testing.assert_allclose(m.backscattering, 0.5 * np.array(m.scattering), rtol=1e-12)


def test_water_medium_with_chlorophyll():
    clear, rich = (optics.water_medium(Water(chlorophyll=c)) for c in (0.05, 5.0))
    # Chlorophyll absorbs blue (and the CDOM with it): blue's absorption rises most.
    assert rich.absorption[2] > 10 * clear.absorption[2]
    assert rich.absorption[0] == pytest.approx(clear.absorption[0], rel=0.05)  # red: water
    assert all(r > 10 * c for r, c in zip(rich.scattering, clear.scattering, strict=True))
    for m in (clear, rich):
        assert all(0.0 < f < 1.0 for f in m.molecular_fraction)
        assert all(0.9 < g < 1.0 for g in m.particle_g)
        for g, r in zip(m.particle_g, m.particle_backscatter_ratio, strict=True):
            assert float(optics.henyey_greenstein_backscatter(g)) == pytest.approx(r)
        assert all(c > a for c, a in zip(m.extinction, m.absorption, strict=True))


def test_absorption_override_is_kept():
    m = optics.water_medium(Water(absorption=(0.5, 0.1, 0.05), chlorophyll=1.0))
    assert m.absorption == (0.5, 0.1, 0.05)


def test_bad_chlorophyll_is_refused():
    with pytest.raises(ValueError, match="chlorophyll"):
        optics.water_medium(SimpleNamespace(chlorophyll=-1.0, absorption=None))
