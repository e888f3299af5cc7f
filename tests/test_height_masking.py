"""Smith's height-dependent masking (`brdf.smith_height_masking`), which the shading uses
for the reflected rays that the resolved waves block (`renderer._sea_blocking`):

- its mean over Gaussian heights is Smith's G1 = 1 / (1 + Lambda) (an identity: the
  integral of C^Lambda dC over [0, 1]);
- against brute-force ray casting on a 1-D Gaussian random surface (Gaussian correlation,
  3000 random-phase cosines): from points whose own facet faces the ray, the fraction of
  rays at elevation e that meet no later part of the profile, per height quartile.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from scipy.ndimage import maximum_filter1d

from oceanwarp.render import brdf


def _lambda_1d(tan_e: float, sigma_s: float) -> float:
    """Beckmann's Smith Lambda for a ray at elevation e over slopes of deviation sigma_s
    along it (Walter et al. 2007, eq. 27 with a = tan e / (sqrt 2 sigma_s))."""
    a = tan_e / (math.sqrt(2.0) * sigma_s)
    return 0.5 * (math.exp(-a * a) / (a * math.sqrt(math.pi)) - math.erfc(a))


@pytest.mark.parametrize("lam", [0.05, 0.3, 1.0, 3.0])
def test_mean_over_heights_is_smith_g1(lam):
    sigma = 0.7
    x = np.linspace(-8.0, 8.0, 8001)  # heights in sigmas
    pdf = np.exp(-0.5 * x * x) / math.sqrt(2.0 * math.pi)
    g = brdf.smith_height_masking_np(lam, x * sigma, sigma).astype(np.float64)
    mean = np.trapezoid(g * pdf, x)
    assert mean == pytest.approx(1.0 / (1.0 + lam), abs=2e-4)
    # A crest sees farther than a trough; the rim of a flat sea sees everything.
    assert np.all(np.diff(g) >= -1e-7)
    assert float(brdf.smith_height_masking_np(0.0, -1.0, sigma)) == 1.0
    assert float(brdf.smith_height_masking_np(lam, -1.0, 0.0)) == 1.0


@functools.cache
def _unit_profile(seed: int = 1):
    """(spacing [m], heights of unit slope deviation) of the Gaussian random profile."""
    rng = np.random.default_rng(seed)
    ds = 0.01
    s = np.arange(0.0, 1500.0, ds)
    k = np.abs(rng.normal(0.0, math.sqrt(2.0), 3000))  # Gaussian correlation, length 1 m
    phase = rng.uniform(0.0, 2.0 * math.pi, k.size)
    h = np.zeros_like(s)
    for kk, p in zip(k, phase, strict=True):
        h += np.cos(kk * s + p)
    return ds, h / np.std(np.gradient(h, ds))


def _profile(slope_std: float):
    ds, h = _unit_profile()
    return ds, h * slope_std


@pytest.mark.parametrize("slope_std,elevation", [(0.1, 2.0), (0.1, 5.0), (0.3, 5.0),
                                                 (0.3, 10.0), (0.3, 20.0)])
def test_against_ray_casting_on_a_gaussian_surface(slope_std, elevation):
    ds, h = _profile(slope_std)
    g = np.gradient(h, ds)
    sigma_s, sigma_h = float(np.std(g)), float(np.std(h))
    te = math.tan(math.radians(elevation))
    reach = int(min(60.0 * sigma_h / te, 500.0) / ds)
    start = np.arange(0, h.size - reach - 1, 97)
    start = start[g[start] < te]  # the point's own facet faces the ray (a mirror ray does)
    # The ray from sample j is blocked where h - s tan(e) (s the position) has a larger
    # value within its reach downrange: a running maximum over the window (j, j + reach).
    tilt = h - np.arange(h.size) * ds * te
    ahead = maximum_filter1d(tilt, size=reach, origin=-(reach // 2), mode="nearest")
    free = ahead[start + 1] <= tilt[start]
    lam = _lambda_1d(te, sigma_s)
    pred = brdf.smith_height_masking_np(lam, h[start], sigma_h).astype(np.float64)
    # Smith's uncorrelated-slopes assumption keeps a little too much (measured with this
    # profile: 0.03-0.07 of the rays overall, 0.10-0.19 in the lowest height quartile,
    # the troughs); the upper half within 0.04.
    bias = pred.mean() - free.mean()
    assert 0.0 <= bias <= 0.09
    edges = np.quantile(h[start], [0.0, 0.25, 0.5, 0.75, 1.0])
    for q, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        m = (h[start] >= a) & (h[start] <= b)
        diff = pred[m].mean() - free[m].mean()
        if q >= 2:
            assert abs(diff) <= 0.045, (q, diff)
        else:
            assert -0.02 <= diff <= 0.22, (q, diff)
