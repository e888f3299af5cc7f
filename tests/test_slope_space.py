"""The glint's lobe about a tilted facet (`brdf.beckmann_d_slope_space`): unresolved
Gaussian slopes that add to the resolved facet's slopes in world slope space.

Held to: its normalisation over the facet (numerical quadrature over the hemisphere),
the bivariate normal of scipy for the total slopes, and the untilted anisotropic
Beckmann NDF it must reduce to.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from oceanwarp.render import brdf

COVS = [(0.02, 0.02, 0.0), (0.03, 0.012, 0.004), (0.08, 0.05, -0.01)]
TILTS = [(0.0, 0.0), (0.25, 0.1), (-0.35, 0.3)]
"""Facet slopes (s_x, s_z) [1]: flat, tilted, steep (tilt 27 degrees)."""


def _normal(sx: float, sz: float) -> np.ndarray:
    n = np.array([-sx, 1.0, -sz])
    return n / np.linalg.norm(n)


def _hemisphere(count: int):
    """Midpoint quadrature of the upper hemisphere: directions and solid angles."""
    mu = (np.arange(count) + 0.5) / count  # cos(theta) uniform: dw = dmu dphi
    phi = (np.arange(2 * count) + 0.5) / (2 * count) * 2.0 * np.pi
    m, p = np.meshgrid(mu, phi, indexing="ij")
    s = np.sqrt(1.0 - m * m)
    h = np.stack([s * np.cos(p), m, s * np.sin(p)], axis=-1).reshape(-1, 3)
    return h, (1.0 / count) * (np.pi / count)


@pytest.mark.parametrize("cov", COVS)
@pytest.mark.parametrize("tilt", TILTS)
def test_ndf_is_normalised_over_the_facet(cov, tilt):
    # int D(h) (h.n) dw_h = 1 over the hemisphere, by quadrature (0.5 %: the grid; the
    # Gaussian's mass beyond the vertical is below 1e-6 for these slopes).
    n = _normal(*tilt)
    h, dw = _hemisphere(1500)
    d = brdf.beckmann_d_slope_space_np(h, n, cov).astype(np.float64)
    total = float(np.sum(d * np.maximum(h @ n, 0.0)) * dw)
    assert total == pytest.approx(1.0, rel=5e-3)


@pytest.mark.parametrize("cov", COVS)
@pytest.mark.parametrize("tilt", TILTS[1:])
def test_total_slopes_are_the_sum_of_resolved_and_unresolved(cov, tilt):
    # D cos^4(theta_h) / n.y is the density of the total slope s_h: scipy's bivariate
    # normal of s_h - s_n with the lobe's covariance (1e-4 relative, float32).
    rng = np.random.default_rng(4)
    s = rng.normal(scale=0.3, size=(200, 2)) + np.asarray(tilt)
    h = np.stack([-s[:, 0], np.ones(len(s)), -s[:, 1]], axis=-1)
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    n = _normal(*tilt)
    d = brdf.beckmann_d_slope_space_np(h, n, cov).astype(np.float64)
    sigma = np.array([[cov[0], cov[2]], [cov[2], cov[1]]])
    pdf = stats.multivariate_normal(mean=tilt, cov=sigma).pdf(s)
    np.testing.assert_allclose(d * h[:, 1] ** 4 / n[1], pdf, rtol=1e-4, atol=1e-6 * pdf.max())


@pytest.mark.parametrize("cov", COVS)
def test_reduces_to_the_anisotropic_beckmann_ndf_on_a_flat_facet(cov):
    rng = np.random.default_rng(5)
    h = rng.normal(size=(100, 3))
    h[:, 1] = np.abs(h[:, 1]) + 0.5
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    flat, _ = brdf.beckmann_aniso_np(h, cov)
    tilted = brdf.beckmann_d_slope_space_np(h, (0.0, 1.0, 0.0), cov)
    np.testing.assert_allclose(tilted, flat, rtol=1e-5)


def test_a_tilted_facet_differs_from_the_rotated_lobe_in_its_tails():
    # The composition matters: rotating the lobe into a 20-degree facet's frame (angles
    # add) puts more of it at large total slopes than slope-space addition does.
    n = _normal(0.364, 0.0)  # 20 degrees
    cov = (0.04, 0.04, 0.0)
    h, dw = _hemisphere(1200)
    d_sum = brdf.beckmann_d_slope_space_np(h, n, cov).astype(np.float64)
    tx = np.cross([0.0, 0.0, 1.0], n)
    tx /= np.linalg.norm(tx)
    tz = np.cross(tx, n)
    local = np.stack([h @ tx, h @ n, h @ tz], axis=-1)
    d_rot, _ = brdf.beckmann_aniso_np(local, cov)
    slope = np.hypot(h[:, 0], h[:, 2]) / h[:, 1]
    w = np.maximum(h @ n, 0.0) * dw
    tail = slope > 0.364 + 2.5 * 0.2
    assert float(np.sum(d_rot * w * tail)) > 1.2 * float(np.sum(d_sum * w * tail))
