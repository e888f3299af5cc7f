"""The horizon is resolved by coverage: a pixel that straddles it mixes the far sea and
the sky by the fraction of its footprint below it, so a float-level change of the camera
moves it by a float-level amount (no flip between a far crest hit and a miss)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oceanwarp.util.warp_runtime import init

wp = init()

from oceanwarp.ocean import sampling  # noqa: E402
from oceanwarp.render import camera, march  # noqa: E402
from oceanwarp.render.passes import LIGHT_PASSES, PassRenderer  # noqa: E402
from oceanwarp.render.renderer import Renderer  # noqa: E402
from oceanwarp.schema import Camera, Config, Render  # noqa: E402

WAVES = [(0.35, 3, 1, 0.2), (0.12, -5, 7, 1.1), (0.05, 11, -6, 2.0)]
PITCH = math.degrees(math.atan2(-1.0, 100.0))  # the sunset case's camera
W, H, FOV = 96, 54, 50.0


def sea():
    return sampling.analytic_frame(WAVES, patch_size=48.0, n=128, choppiness=1.0,
                                   foam_threshold=0.95)


def config(pitch_rad: float, roll: float = 0.0, eye: float = 4.0, **render) -> Config:
    cam = Camera(position=(0.0, eye, 0.0), yaw=-90.0, pitch=PITCH + math.degrees(pitch_rad),
                 roll=roll, fov=FOV)
    # The Preetham sky: under the physical one (haze or not) the far sea mirrors a horizon
    # sky as bright as itself, so the sea/sky contrast these tests need to see the
    # coverage split move drops below their thresholds (#15).
    return Config(camera=cam, render=Render(width=W, height=H, **render),
                  sun={"elevation": 4.0, "azimuth": -90.0}, sky={"model": "preetham"})


def straddling(cfg: Config) -> np.ndarray:
    """Pixels whose square crosses the horizon (d.y = 0), from the rays of their corners."""
    cp = camera.camera_params(cfg.camera, W, H)
    f, r, u = (np.array([v[0], v[1], v[2]], dtype=np.float64) for v in (cp.forward, cp.right,
                                                                           cp.up))
    tan = float(cp.tan_half_fov)
    cols, rows = np.meshgrid(np.arange(W + 1.0), np.arange(H + 1.0))
    sx = (2.0 * cols / W - 1.0) * tan * W / H
    sy = (1.0 - 2.0 * rows / H) * tan
    y = f[1] + sx * r[1] + sy * u[1]
    corners = np.stack([y[:-1, :-1], y[:-1, 1:], y[1:, :-1], y[1:, 1:]])
    return (corners.min(axis=0) < 0.0) & (corners.max(axis=0) > 0.0)


@pytest.mark.parametrize("roll", [0.0, 7.0])
def test_a_tiny_pitch_moves_horizon_pixels_by_their_slope_not_by_a_jump(roll):
    frame = sea()
    delta = 1.0e-6  # [rad]
    imgs = [Renderer(config(k * delta, roll)).render(frame, 0.0).astype(np.float64)
            for k in range(4)]
    big = Renderer(config(100.0 * delta, roll)).render(frame, 0.0).astype(np.float64)
    band = straddling(config(0.0, roll)) & straddling(config(100.0 * delta, roll))
    assert band.sum() >= W // 2
    cp = camera.camera_params(config(0.0, roll).camera, W, H)
    np.testing.assert_array_equal(camera.horizon_pixels(cp), straddling(config(0.0, roll)))
    slope = (big - imgs[0])[band] / 100.0  # per delta, from a step 100x longer
    # The horizon pixels do move with the pitch: the sea/sky split is the coverage, so
    # about (sea - sky) x (the horizon's shift in pixels): sky comes in as pitch rises.
    shift = delta / (2.0 * math.tan(math.radians(FOV / 2.0)) / H)  # [px]
    assert np.median(np.abs(slope).max(axis=1)) > 0.01 * shift
    for a, b in zip(imgs[:-1], imgs[1:], strict=True):
        step = (b - a)[band]
        # A float-level step: what the slope says, within float rounding of the shading.
        np.testing.assert_allclose(step, slope, rtol=0.25, atol=2e-6 * max(1.0, a.max()))


def test_an_eye_in_the_slab_keeps_crest_hits_and_resolves_the_misses():
    # Eye 0.45 m up among 0.52 m crests: a crest may rise above the horizon, so a hit in
    # a straddling pixel is a crest's silhouette (kept); the rays that pass every crest
    # (to the far plane beyond max_distance) get the coverage.
    frame = sea()
    delta = 1.0e-6

    def run(pitch):
        r = Renderer(config(pitch, eye=0.45, max_distance=30.0))
        img = r.render(frame, 0.0).astype(np.float64)
        return img, r.hits()[..., 3] != march.HIT_SURFACE

    a, miss0 = run(0.0)
    b, miss1 = run(delta)
    big, miss2 = run(100.0 * delta)
    band = straddling(config(0.0)) & straddling(config(100.0 * delta))
    assert (band & ~miss0).any()  # some crests stand in the horizon's pixels
    keep = band & miss0 & miss1 & miss2
    assert keep.sum() >= 10
    np.testing.assert_allclose((b - a)[keep], (big - a)[keep] / 100.0, rtol=0.25,
                               atol=2e-6 * max(1.0, a.max()))
    # The misses move with the pitch as their coverage does (not as the far sea alone).
    assert np.median(np.abs(big - a)[keep].max(axis=-1)) > 5e-5


def test_coverage_is_the_area_of_the_pixel_below_the_horizon():
    # The straddling row of a level camera is the mix of the sky above and the sea
    # below by the fraction of the pixel below the horizon.
    frame = sea()
    cfg = config(0.0)
    img = Renderer(cfg).render(frame, 0.0)
    band = straddling(cfg)
    rows = np.nonzero(band.any(axis=1))[0]
    assert len(rows) == 1 and band[rows[0]].all()
    row = rows[0]
    cp = camera.camera_params(cfg.camera, W, H)
    # Where the horizon is in the row: the centre ray's elevation over the pixel angle.
    d, _ = camera.ray_directions(cfg.camera, cfg.render)
    f = np.array([cp.forward[0], cp.forward[1], cp.forward[2]])
    u = np.array([cp.up[0], cp.up[1], cp.up[2]])
    s = (f[1] + (1.0 - 2.0 * (row + 0.5) / H) * float(cp.tan_half_fov) * u[1]) / (
        float(cp.pixel_angle) * u[1])
    cover = 0.5 - s  # s: the centre's height above the horizon [px]
    assert 0.0 < cover < 1.0
    # The pixel is the mix of the row above (sky) and below (sea) near the horizon.
    above, below = img[row - 1].astype(np.float64), img[row + 1].astype(np.float64)
    mix = (img[row] - above) / (below - above)
    assert np.all(np.isfinite(mix))
    assert np.median(mix[..., 2]) == pytest.approx(cover, abs=0.2)



@pytest.mark.parametrize("render", [{"samples": 4}, {"samples": 16}])
def test_sample_footprints_keep_to_their_pixel(render):
    # The horizon 0.1 px above a row's top edge: that row lies wholly below it, so none
    # of its samples' footprints (1 / sqrt(samples) px squares around R2 points anywhere
    # in the pixel) may take in the sky above; the row above holds the pixel's own sea,
    # 0.1 of it (the box filter's integral). Unclipped footprints reached a quarter pixel
    # out: the row below read up to 5 % sky and the far sea 1.13x the reference (#14).
    frame = sea()
    base = config(0.0)
    cp = camera.camera_params(base.camera, W, H)
    pixel = float(cp.pixel_angle)
    rows = np.nonzero(straddling(base).any(axis=1))[0]
    d, _ = camera.ray_directions(base.camera, base.render.model_copy(update={"samples": 1}))
    # The centre ray's elevation over the pixel angle: the centre's height above the
    # horizon [px]; pitch the camera so the straddling row holds 0.1 px of sea.
    s = math.asin(float(d[rows[0], W // 2, 1])) / pixel
    cfg = config((0.4 - s) * pixel, passes=list(LIGHT_PASSES), **render)
    band = straddling(cfg)
    row = int(np.nonzero(band.any(axis=1))[0][0])
    d, _ = camera.ray_directions(cfg.camera, cfg.render.model_copy(update={"samples": 1}))
    assert 0.5 - math.asin(float(d[row, W // 2, 1])) / pixel == pytest.approx(0.1, abs=0.01)
    pr = PassRenderer(cfg)
    pr.render(frame, 0.0)
    passes = pr.passes()
    sky_pass, refl = (passes[n].astype(np.float64).sum(axis=-1) for n in ("sky", "reflection"))
    assert not band[row + 1].any()
    assert sky_pass[row + 1].max() == 0.0
    # The straddling row: on average sky 0.9 of the sky just above (which barely changes
    # over a pixel there); per pixel the clipped footprints of its few samples do not
    # tile it exactly (0.85-0.98 measured at 4 samples).
    assert float(np.mean(sky_pass[row] / sky_pass[row - 1])) == pytest.approx(0.9, abs=0.02)
    assert refl[row].mean() > 0.0

def test_box_coverage_is_exact_and_continuous():
    @wp.kernel
    def cov(u: wp.array(dtype=float), a: float, b: float, out: wp.array(dtype=float)):
        i = wp.tid()
        out[i] = camera.box_coverage(u[i], a, b)

    rng = np.random.default_rng(3)
    for a, b in [(1.0, 0.0), (0.8, 0.6), (0.5, 0.5), (0.3, 0.9)]:
        u = np.linspace(-1.0, 1.0, 2001, dtype=np.float32)
        out = wp.empty(u.size, dtype=float)
        wp.launch(cov, dim=u.size, inputs=[wp.array(u), a, b, out])
        c = out.numpy()
        # Monte Carlo area of the rectangle [-a/2, a/2] x [-b/2, b/2] below x + y < u.
        p = rng.uniform(-0.5, 0.5, (200_000, 2)) * (a, b)
        ref = np.array([(p.sum(axis=1) < x).mean() for x in u[::100]])
        np.testing.assert_allclose(c[::100], ref, atol=4e-3)
        assert np.all(np.diff(c) >= 0.0) and np.abs(np.diff(c)).max() < 2e-3  # no jump


@pytest.mark.parametrize("render", [{}, {"samples": 4}, {"samples": 3, "filter": "gaussian",
                                                         "filter_width": 0.6}])
def test_horizon_passes_sum_to_the_beauty(render):
    frame = sea()
    cfg = config(0.0, 5.0, passes=list(LIGHT_PASSES) + ["depth"], **render)
    beauty = Renderer(cfg).render(frame, 0.0)
    pr = PassRenderer(cfg)
    np.testing.assert_array_equal(pr.render(frame, 0.0), beauty)
    passes = pr.passes()
    total = sum(passes[n].astype(np.float64) for n in LIGHT_PASSES)
    band = straddling(cfg)
    np.testing.assert_allclose(total, beauty, rtol=2e-6, atol=1e-9)
    # The straddling pixels hold both sky and sea light.
    assert (passes["sky"][band].sum(axis=-1) > 0).mean() > 0.9
    assert (passes["reflection"][band].sum(axis=-1) > 0).mean() > 0.9
