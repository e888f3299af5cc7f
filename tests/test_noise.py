"""The noise wave source (`ocean.model: noise`): finite, tiling, drifting, seeded."""

import numpy as np
import pytest

from oceanwarp import config
from oceanwarp.ocean.frame import F_DX, F_DXX, F_DXZ, F_DZ, F_DZZ, F_H, F_HX, F_HZ
from oceanwarp.ocean.noise import NoiseOcean
from oceanwarp.ocean.simulate import make_ocean


def make_cfg(seed=1, resolution=64, **noise):
    return config.from_dict({"seed": seed, "ocean": {
        "model": "noise", "resolution": resolution, "patch_size": 200.0, "cascades": 1,
        "noise": noise}})


def test_frame_is_finite_and_fills_the_contract():
    ocean = make_ocean(make_cfg())
    assert isinstance(ocean, NoiseOcean)
    frame = ocean.frame(3.0)
    F = frame.fields.numpy()
    assert F.shape == (1, 64, 64, 8) and frame.patch_sizes == (200.0,)
    assert np.all(np.isfinite(F))
    assert 0.2 < F[0, :, :, F_H].std() < 2.0  # ~ the first layer's 0.8 m
    for slot in (F_DX, F_DZ, F_DXX, F_DZZ, F_DXZ):
        assert np.all(F[..., slot] == 0)
    assert np.all(frame.foam.numpy() == 0)
    assert np.abs(F[..., F_HX]).max() > 0 and np.abs(F[..., F_HZ]).max() > 0


def test_grid_is_the_surface_sampled_at_texels():
    ocean = NoiseOcean(make_cfg(resolution=32))
    F = ocean.frame(1.5).fields.numpy()[0]
    x = np.arange(32) * 200.0 / 32
    s = ocean.sample(x[None, :], x[:, None], 1.5)
    np.testing.assert_allclose(F[..., F_H], s[..., 0], atol=1e-6)
    np.testing.assert_allclose(F[..., F_HX], s[..., 1], atol=1e-6)


def test_tiles_over_the_patch():
    ocean = NoiseOcean(make_cfg(octaves=6, sine_layers=3))
    rng = np.random.default_rng(1)
    x, z = rng.uniform(-300, 300, 500), rng.uniform(-300, 300, 500)
    a = ocean.sample(x, z, 7.0)
    for dx, dz in ((200.0, 0.0), (0.0, -200.0), (400.0, 600.0)):
        np.testing.assert_allclose(ocean.sample(x + dx, z + dz, 7.0), a, atol=2e-5)
    # and it is not trivially periodic on a shorter length
    assert np.abs(ocean.sample(x + 100.0, z, 7.0)[..., 0] - a[..., 0]).max() > 0.1


def test_slopes_are_the_gradient_of_the_height():
    ocean = NoiseOcean(make_cfg(octaves=5, sine_layers=2))
    rng = np.random.default_rng(2)
    x, z = rng.uniform(0, 200, 300), rng.uniform(0, 200, 300)
    e = 1e-3
    s = ocean.sample(x, z, 2.0).astype(np.float64)
    ddx = (ocean.sample(x + e, z, 2.0)[..., 0] - ocean.sample(x - e, z, 2.0)[..., 0]) / (2 * e)
    ddz = (ocean.sample(x, z + e, 2.0)[..., 0] - ocean.sample(x, z - e, 2.0)[..., 0]) / (2 * e)
    np.testing.assert_allclose(ddx, s[..., 1], atol=0.01)
    np.testing.assert_allclose(ddz, s[..., 2], atol=0.01)


def test_drifts_over_time():
    # one plain noise layer: the pattern translates with its drift velocity
    ocean = NoiseOcean(make_cfg(octaves=1, sine_layers=0, speed=2.0))
    vx, vz = ocean.layers_host[0]["velocity"]
    assert np.hypot(vx, vz) == pytest.approx(2.0)
    rng = np.random.default_rng(3)
    x, z = rng.uniform(0, 200, 200), rng.uniform(0, 200, 200)
    h0 = ocean.sample(x, z, 0.0)[..., 0]
    t = 4.0
    np.testing.assert_allclose(ocean.sample(x + vx * t, z + vz * t, t)[..., 0], h0, atol=1e-5)
    assert np.abs(ocean.sample(x, z, t)[..., 0] - h0).max() > 0.05
    # the full ocean changes over time, each layer in its own direction
    full = NoiseOcean(make_cfg())
    a, b = full.frame(0.0).fields.numpy().copy(), full.frame(2.0).fields.numpy()
    assert np.abs(a - b).max() > 0.05
    directions = [np.arctan2(p["velocity"][1], p["velocity"][0]) for p in full.layers_host]
    assert len(set(np.round(directions, 6))) == len(directions)


def test_deterministic_per_seed():
    a = NoiseOcean(make_cfg(seed=5)).frame(1.0).fields.numpy().copy()
    b = NoiseOcean(make_cfg(seed=5), threads=1).frame(1.0).fields.numpy().copy()
    c = NoiseOcean(make_cfg(seed=6)).frame(1.0).fields.numpy()
    assert np.array_equal(a, b)
    assert np.abs(a - c).max() > 0.1


def test_sine_layers_make_it_wave_like():
    """A single sine layer is a travelling wave: one dominant spectral peak."""
    ocean = NoiseOcean(make_cfg(octaves=1, sine_layers=1, resolution=128))
    h = ocean.frame(0.0).fields.numpy()[0, :, :, F_H]
    power = np.abs(np.fft.fft2(h)) ** 2
    m, q = (round(k * 200.0 / (2 * np.pi)) for k in ocean.layers_host[0]["wavevector"])
    assert power[q % 128, m % 128] == power.max()
