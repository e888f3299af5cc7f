"""The kernels' polynomial arc functions (`util.trig`) against numpy's float64 ones."""

from __future__ import annotations

import numpy as np

from oceanwarp.util import trig
from oceanwarp.util.warp_runtime import init

init()

TOL = 1.0e-6
"""[rad]: Abramowitz and Stegun's 2e-8 bound plus float32 rounding of values up to pi."""


def test_acos_and_asin_match_numpy_over_the_whole_range():
    x = np.concatenate([np.linspace(-1.0, 1.0, 200001), [-1.0, 0.0, 1.0, 1e-7, -1e-7]])
    acos, asin, _ = trig.arc_np(x, np.zeros_like(x))
    x32 = x.astype(np.float32).astype(np.float64)
    assert np.abs(acos - np.arccos(x32)).max() < TOL
    assert np.abs(asin - np.arcsin(x32)).max() < TOL
    # The ends and the middle exactly where a table edge hangs on them.
    assert acos[-5] == np.float32(np.pi) and acos[-3] == 0.0
    assert asin[-4] == 0.0 and acos[-4] == np.float32(np.pi / 2)
    # Out of range clamps instead of a NaN.
    out, _, _ = trig.arc_np(np.array([1.0000001, -1.0000001]), np.zeros(2))
    assert np.isfinite(out).all()


def test_atan2_matches_numpy_in_every_quadrant():
    rng = np.random.default_rng(11)
    ang = rng.uniform(-np.pi, np.pi, 100000)
    rad = 10.0 ** rng.uniform(-6, 6, ang.size)
    x, y = rad * np.cos(ang), rad * np.sin(ang)
    # Axes and diagonals, where the reflections meet.
    x = np.concatenate([x, [1.0, -1.0, 0.0, 0.0, 1.0, -1.0, 1.0, -1.0]])
    y = np.concatenate([y, [0.0, 0.0, 1.0, -1.0, 1.0, 1.0, -1.0, -1.0]])
    _, _, got = trig.arc_np(x, y)
    want = np.arctan2(y.astype(np.float32).astype(np.float64),
                      x.astype(np.float32).astype(np.float64))
    err = np.abs(got - want)
    err = np.minimum(err, 2.0 * np.pi - err)  # pi and -pi are the same direction
    assert err.max() < TOL
    _, _, origin = trig.arc_np(np.zeros(1), np.zeros(1))
    assert origin[0] == 0.0
