"""`blocking.blocked_fraction` (the far sea's reflected rays blocked by the next crest,
#14) against a brute-force ray cast on a sinusoid h = a sin(2 pi s / lam), where the eye
rays, their first hits, the analytic normals and the reflected rays are all computed
from the continuous surface, independently of the table's running maximum and
downrange horizon on the sampled profile."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oceanwarp.render import blocking

A, LAM = 0.3, 6.0
"""Amplitude [m] and wavelength [m] of the sinusoid (max slope 0.31)."""
TOLERANCE = 0.015
"""Absolute tolerance on the blocked fraction: the profile's 1 cm sampling and the
brute force's 2 mm march and 4000 rays (binomial error about 0.006)."""


def height(s):
    return A * np.sin(2.0 * np.pi * s / LAM)


def slope(s):
    return A * 2.0 * np.pi / LAM * np.cos(2.0 * np.pi * s / LAM)


def reflected_tan(hs, tan_v):
    """Slope of the ray reflected at a point of surface slope ``hs`` seen along a view
    descending at ``tan_v`` (2-D, s downrange, y up)."""
    c = 1.0 / math.sqrt(1.0 + tan_v * tan_v)
    v = np.array([-c, tan_v * c])  # toward the eye
    n = np.stack([-hs, np.ones_like(hs)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    r = 2.0 * (n @ v)[:, None] * n - v
    return np.where(r[:, 0] > 1e-9, r[:, 1] / np.maximum(r[:, 0], 1e-9), np.inf)


def brute_force(tan_v: float, tan_out: float | None = None, rays: int = 4000,
                reach: float = 12.0) -> float:
    """Eye rays y = c - s tan_v, c uniform (equal projected spacing), each marched to its
    first hit on the continuous sinusoid (2 mm steps and bisection), sent on downrange at
    slope ``tan_out`` (None: reflected about the analytic normal) and marched for
    ``reach`` metres."""
    c = np.linspace(0.0, LAM * tan_v, rays, endpoint=False) + A
    s = np.zeros(rays)  # every ray is above the crests at s = 0
    step = 2e-3
    hit = np.zeros(rays, bool)
    while not hit.all():
        nxt = s + step
        now = height(nxt) >= c - nxt * tan_v
        s = np.where(hit, s, np.where(now, s, nxt))
        hit |= now
    lo, hi = s, s + step
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        above = height(mid) >= c - mid * tan_v
        hi = np.where(above, mid, hi)
        lo = np.where(above, lo, mid)
    s_hit = 0.5 * (lo + hi)
    y_hit = height(s_hit)
    tan_r = reflected_tan(slope(s_hit), tan_v) if tan_out is None else np.full(rays, tan_out)
    x = np.arange(1, int(reach / step) + 1) * step
    blocked = np.zeros(rays, bool)
    for chunk in np.array_split(np.arange(rays), 20):
        ray = y_hit[chunk, None] + x[None, :] * tan_r[chunk, None]
        blocked[chunk] = (height(s_hit[chunk, None] + x[None, :]) > ray).any(axis=1)
    return float(blocked.mean())


@pytest.mark.parametrize("deg,out_deg", [(2.0, None), (5.0, None), (1.0, 6.0), (2.0, 10.0),
                                         (4.0, 14.0)])
def test_blocked_fraction_matches_a_ray_cast_on_a_sinusoid(deg, out_deg):
    """Seen at ``deg`` below the horizon, the rays leaving the visible points at
    ``out_deg`` above it (None: the mirror rays, which a single sinusoid blocks rarely:
    its visible faces lean toward the eye) meet the next crest as often as the ray cast
    says."""
    tan_v = math.tan(math.radians(deg))
    tan_out = None if out_deg is None else math.tan(math.radians(out_deg))
    ds = 0.01
    warm = 2.0 * A / tan_v + LAM  # the eye rays' shadowing fully built up
    lo = int(round(warm / ds))
    hi = lo + int(round(4 * LAM / ds))
    steps = int(round(12.0 / ds))
    s = np.arange(hi + steps + 1) * ds
    h = height(s)
    if tan_out is None:
        tan_r = reflected_tan(np.gradient(h, ds), tan_v)
    else:
        tan_r = np.full(s.shape, tan_out)
    got = blocking.blocked_fraction(h[None, :], ds, tan_v, tan_r[None, :], steps, lo, hi)
    want = brute_force(tan_v, tan_out)
    if tan_out is not None:
        assert 0.1 < want < 0.9, want  # the case tests something
    assert got == pytest.approx(want, abs=TOLERANCE)


def test_visible_weights_are_the_projected_height():
    """On a plane tilted toward the eye every sample is visible and weighs the rise of
    h + s tan_v; behind a step the shadowed samples weigh 0."""
    s = np.arange(100) * 0.1
    h = np.where(s < 5.0, 1.0, 0.0)
    w = blocking.visible_weights(s, h, 0.05)
    # The first drop of 1 m hides the next 20 m at slope 0.05: all of the last 5 m.
    assert w[51:].sum() == 0.0
    assert w.sum() == pytest.approx(49 * 0.1 * 0.05)
    assert w[10] == pytest.approx(0.1 * 0.05)


def _view(look_at_x: float):
    """(renderer, its first frame, its camera) of the default config looking toward
    (look_at_x, 2.5, -100) from the default camera."""
    from oceanwarp import config
    from oceanwarp.ocean.source import Ocean
    from oceanwarp.render import camera
    from oceanwarp.render.renderer import Renderer

    cfg = config.load("configs/default.yaml", ["render.width=32", "render.height=18",
                                               "ocean.resolution=32",
                                               f"camera.look_at=[{look_at_x},2.5,-100.0]"])
    r = Renderer(cfg)
    return r, Ocean(cfg).frame(0.0), camera.camera_params(cfg.camera, r.width, r.height, 0.0)


def test_the_table_blends_the_whole_degrees_and_forgets_the_last_view():
    # The factor moves smoothly as a camera pans (the two whole-degree tables around the
    # view azimuth, blended), and a frame depends only on its own view: a renderer that
    # saw another view first gives the same table as a fresh one (a farm task or
    # --resume starting mid-pan).
    r, frame, cam = _view(0.4)
    r._update_blocking(frame, cam)
    table = r._blocking.numpy()
    from oceanwarp.render.renderer import BLOCKING_AZIMUTH_DECIMALS

    azimuth = round(math.degrees(math.atan2(cam.forward[2], cam.forward[0])),
                    BLOCKING_AZIMUTH_DECIMALS)
    lo, w = math.floor(azimuth), azimuth - math.floor(azimuth)
    assert 0.1 < w < 0.9
    rows = frame.unresolved_slope_covariance
    a, b = r._blocking_at(rows, lo), r._blocking_at(rows, lo + 1)
    assert np.abs(a - b).max() > 1e-4  # the degrees differ, so the blend is not trivial
    np.testing.assert_allclose(table, (1.0 - w) * a + w * b, rtol=0, atol=1e-6)

    other, frame2, cam2 = _view(5.3)
    other._update_blocking(frame2, cam2)
    other._update_blocking(frame2, cam)  # now the first view
    np.testing.assert_array_equal(other._blocking.numpy(), table)
