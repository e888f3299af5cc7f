"""Ripples carried by a choppy wave (`sampling.world_slope_covariance`): the slope
covariance of waves finer than a sample, from the grid into the world through the
sample's Jacobian A = I + grad D, A^-1 cov A^-1.

Held to finite differences of the displaced surface itself, in world coordinates
(the displacement inverted by Newton's method), on the crest, flank and trough of a
choppy long wave carrying random ripples; and the floor where the surface folds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from oceanwarp.ocean.sampling import JACOBIAN_MIN, world_slope_covariance_np

LONG_K = 2.0 * math.pi / 20.0
"""The long wave: 20 m, travelling at 30 degrees from x [rad/m]."""
LONG_U = np.array([math.cos(math.radians(30.0)), math.sin(math.radians(30.0))])
LONG_A = 0.9
"""Its amplitude [m], with choppiness 1: det A = 1 -/+ a k = 0.72 / 1.28 at crest / trough."""


def _ripples(seed: int = 2, count: int = 48):
    """Random ripples (amplitude, wavevector, phase): 0.2-0.6 m, every direction."""
    rng = np.random.default_rng(seed)
    k = 2.0 * math.pi / rng.uniform(0.2, 0.6, count)
    ang = rng.uniform(0.0, 2.0 * math.pi, count)
    kv = np.stack([k * np.cos(ang), k * np.sin(ang)], axis=-1)
    amp = 0.004 * rng.uniform(0.5, 1.0, count)
    return amp, kv, rng.uniform(0.0, 2.0 * math.pi, count)


def _ripple_height(x0: np.ndarray, ripples) -> np.ndarray:
    amp, kv, ph = ripples
    return np.sum(amp * np.cos(x0 @ kv.T + ph), axis=-1)


def _ripple_grid_slopes(x0: np.ndarray, ripples) -> np.ndarray:
    amp, kv, ph = ripples
    s = -amp * np.sin(x0 @ kv.T + ph)
    return s @ kv


def _displace(x0: np.ndarray) -> np.ndarray:
    """World position x0 + D(x0) of the long wave (Gerstner: D = -a u sin(k u.x0))."""
    return x0 - LONG_A * np.sin(LONG_K * (x0 @ LONG_U))[..., None] * LONG_U


def _undisplace(x: np.ndarray, guess: np.ndarray) -> np.ndarray:
    """The grid point under world point x: Newton on x0 + D(x0) = x."""
    x0 = guess.copy()
    for _ in range(30):
        r = _displace(x0) - x
        c = np.cos(LONG_K * (x0 @ LONG_U))
        # J = I - a k cos u u^T; its inverse by Sherman-Morrison
        f = LONG_A * LONG_K * c
        ur = r @ LONG_U
        x0 = x0 - (r + (f / (1.0 - f) * ur)[..., None] * LONG_U)
    return x0


@pytest.mark.parametrize("phase", [0.0, 0.5 * math.pi, math.pi, 0.3])
def test_ripple_slopes_in_the_world_are_the_jacobian_mapped_grid_slopes(phase):
    # Points along one line of constant long-wave phase (crest 0, flank pi/2, trough
    # pi): there A is the same everywhere and the ripples' phases vary. Their slopes in
    # the world are measured by central differences of the ripple height at the grid
    # points under world points 1e-5 m apart; the covariance of those against the
    # formula applied to the same points' grid covariance (1e-4 relative: the differences).
    ripples = _ripples()
    perp = np.array([-LONG_U[1], LONG_U[0]])
    s = np.linspace(0.0, 3000.0, 20000)
    x0 = (phase / LONG_K) * LONG_U + s[:, None] * perp
    x = _displace(x0)
    eps = 1.0e-5
    world = np.empty_like(x)
    for axis in range(2):
        e = np.zeros(2)
        e[axis] = eps
        hp = _ripple_height(_undisplace(x + e, x0), ripples)
        hm = _ripple_height(_undisplace(x - e, x0), ripples)
        world[:, axis] = (hp - hm) / (2.0 * eps)
    grid = _ripple_grid_slopes(x0, ripples)

    def cov(v):
        m = v.T @ v / len(v)
        return np.array([m[0, 0], m[1, 1], m[0, 1]])

    f = LONG_A * LONG_K * math.cos(phase)  # grad D = -a k cos(phase) u u^T
    grad = -f * np.array([LONG_U[0] ** 2, LONG_U[1] ** 2, LONG_U[0] * LONG_U[1]])
    got = world_slope_covariance_np(grad, cov(grid)).astype(np.float64)
    want = cov(world)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4 * want[:2].max())
    # and the physics: crowded together on the crest the ripples are steeper
    total = want[0] + want[1]
    grid_total = cov(grid)[0] + cov(grid)[1]
    if math.cos(phase) > 0.1:
        assert total > 1.05 * grid_total
    elif math.cos(phase) < -0.1:
        assert total < 0.95 * grid_total


def test_isotropic_ripples_under_a_one_axis_squeeze():
    # A = diag(0.5, 1): slopes along x double (variance x4), along z unchanged.
    got = world_slope_covariance_np([-0.5, 0.0, 0.0], [0.01, 0.01, 0.0])
    np.testing.assert_allclose(got, [0.04, 0.01, 0.0], rtol=1e-6)


def test_a_folding_surface_is_floored_without_touching_its_resolved_axis():
    # det A = 0.01 (x squeezed to 0.01): A + delta I with det JACOBIAN_MIN is inverted;
    # the z slopes (A_zz = 1, nearly unchanged by delta) keep nearly their variance.
    got = world_slope_covariance_np([-0.99, 0.0, 0.0], [0.01, 0.01, 0.0]).astype(np.float64)
    tr = 1.01
    delta = 0.5 * (math.sqrt(tr * tr - 4.0 * (0.01 - JACOBIAN_MIN)) - tr)
    want_x = 0.01 / (0.01 + delta) ** 2
    want_z = 0.01 / (1.0 + delta) ** 2
    np.testing.assert_allclose(got, [want_x, want_z, 0.0], rtol=1e-5, atol=1e-9)
    assert (0.01 + delta) * (1.0 + delta) == pytest.approx(JACOBIAN_MIN, rel=1e-9)
    assert got[1] > 0.9 * 0.01
