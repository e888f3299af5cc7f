"""The surface seen from under water through its unresolved slopes
(`lobes.inside_fresnel_table`, read by `renderer.surface_below_terms`): the mean Fresnel
reflectance from inside over the visible facets of a Beckmann lobe.

Held to an independent numpy Monte Carlo of the same average (Gaussian slopes, each facet
weighted by its projected area toward the eye, Fresnel with total internal reflection
from the s and p amplitudes), and to its limits: the point Fresnel of a flat surface,
F = 1 beyond the critical angle, and smooth in the view (no steps: a 5 x 5 quadrature
of the same average drew five copies of Snell's window's edge).
"""

from __future__ import annotations

import numpy as np
import pytest

from oceanwarp.render import lobes

IOR = 1.333


def _fresnel_inside(cos_i: np.ndarray) -> np.ndarray:
    """Unpolarised Fresnel reflectance for light in water (n = IOR) meeting air."""
    sin2_t = IOR**2 * (1.0 - cos_i**2)
    tir = sin2_t >= 1.0
    cos_t = np.sqrt(np.clip(1.0 - sin2_t, 0.0, 1.0))
    cos_i = np.maximum(cos_i, 1.0e-9)
    rs = (IOR * cos_i - cos_t) / (IOR * cos_i + cos_t)
    rp = (cos_i - IOR * cos_t) / (cos_i + IOR * cos_t)
    return np.where(tir, 1.0, 0.5 * (rs**2 + rp**2))


def _monte_carlo(mu: float, alpha: float, count: int = 400_000) -> float:
    rng = np.random.default_rng(11)
    s = rng.normal(scale=alpha / np.sqrt(2.0), size=(count, 2))
    m = np.stack([-s[:, 0], np.ones(count), -s[:, 1]], axis=-1)
    m /= np.linalg.norm(m, axis=-1, keepdims=True)
    v = np.array([np.sqrt(1.0 - mu * mu), -mu, 0.0])
    vm = -(m @ v)
    w = np.where(vm > 0.0, vm / m[:, 1], 0.0)
    return float(np.sum(w * _fresnel_inside(np.clip(vm, 0.0, 1.0))) / np.sum(w))


@pytest.fixture(scope="module")
def table():
    return lobes.build_albedo_table(IOR, "cpu", inside=True).numpy()


def _mu(j, count):
    return max((j / (count - 1)) ** 2, 1.0e-3)


def _alpha(level, levels):
    return lobes.ALPHA_MAX * (level / (levels - 1)) ** 2


@pytest.mark.parametrize("level", [3, 6, 9])
@pytest.mark.parametrize("j", [20, 35, 45, 52, 60])
def test_matches_an_independent_monte_carlo(table, level, j):
    # 400k-sample numpy estimate; 1.5 % (the table's 48 x 48 stratified samples).
    levels, count = table.shape
    ref = _monte_carlo(_mu(j, count), _alpha(level, levels))
    assert table[level, j] == pytest.approx(ref, rel=0.015, abs=0.002)


def test_flat_level_is_the_point_fresnel_with_total_internal_reflection(table):
    count = table.shape[1]
    mu = np.array([_mu(j, count) for j in range(count)])
    np.testing.assert_allclose(table[0], _fresnel_inside(mu), atol=2e-6)
    critical = np.sqrt(1.0 - 1.0 / IOR**2)
    assert np.all(table[0][mu < critical - 1e-3] == 1.0)


def test_the_critical_angle_step_becomes_a_ramp_with_roughness(table):
    # Falling from grazing to normal view (within 0.01: the roughest levels' grazing end),
    # and the flat surface's step at the critical angle spread over more and more of the
    # table as the lobe widens: the largest change between neighbouring entries falls
    # with the roughness (0.73 flat, measured 0.23 at alpha 0.07, 0.06 at 0.28).
    steps = [float(np.max(np.abs(np.diff(row)))) for row in table]
    for level, row in enumerate(table):
        assert np.all(np.diff(row) <= 0.01), level
    for level in range(2, 9):  # alpha up to 0.36 (the shading's range)
        assert steps[level + 2] < steps[level], (level, steps)
    assert steps[0] > 0.5 and max(steps[9:]) < 0.1
