"""The light field under water (`water_light`): the plane-parallel solve against the
reference integrator's own Monte Carlo, energy conservation, the truncated forward
peak, the light that enters through the sea's slopes, and the renderer's lookup of the
solved field."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oceanwarp.util.warp_runtime import init

init()

import oceanwarp  # noqa: E402
from oceanwarp.render import brdf, optics, reference, water_light  # noqa: E402
from oceanwarp.render.renderer import (  # noqa: E402
    WATER_TABLE_AZIMUTHS,
    WATER_TABLE_ZENITHS,
    Renderer,
    water_view_below_np,
)

UNDER = "configs/ci/underwater.yaml"


def _medium(chl: float) -> tuple[water_light.Medium, object]:
    cfg = oceanwarp.load_config(UNDER, [f"water.chlorophyll={chl}"])
    m = optics.water_medium(cfg.water)
    b = np.asarray(m.scattering)
    f = np.asarray(m.molecular_fraction)
    return water_light.Medium(np.asarray(m.absorption), f * b, (1.0 - f) * b,
                              np.asarray(m.particle_g), float(m.molecular_anisotropy)), cfg


@pytest.mark.parametrize("chl", [0.05, 1.0])
@pytest.mark.parametrize("mu0", [1.0, 0.6])
def test_irradiance_reflectance_matches_the_reference_monte_carlo(chl, mu0):
    """E_u / E_d just below the surface of a semi-infinite medium under a collimated beam
    at cos(nadir) mu0, no interface (ior 1): the solve against the reference integrator's
    photon Monte Carlo with the untruncated Henyey-Greenstein phase function
    (`reference.medium_reflectance`, 400k photons, about 0.5 % noise) within 4 %: the
    truncated peak, which goes on with the light, moves it by up to 1.6 %. (Delta-Eddington's
    truncation read 1.09-1.52 here: its rest back-scatters 1.6x the particles' b_b.)"""
    medium, cfg = _medium(chl)
    d = np.array([[math.sqrt(1.0 - mu0 * mu0), -mu0, 0.0]])
    table = water_light.solve(medium, 1.0, (d, np.ones((1, 3))), -d[0], WATER_TABLE_ZENITHS,
                              WATER_TABLE_AZIMUTHS)
    _down, up = water_light.table_fluxes(table)
    got = up[0] / mu0
    want = reference.medium_reflectance(reference.medium_from_config(cfg), mu0=mu0,
                                        photons=400_000)
    for ch in (1, 2):  # red scatters nothing in this medium
        assert got[ch] == pytest.approx(want[ch], rel=0.04), (ch, got, want)


def test_a_medium_without_absorption_keeps_the_net_flux():
    """Energy: in a medium that only scatters (a = 0, molecules; ior 1, no interface) the
    net downward flux E_d - E_u, the beam's included, is the same at every depth (the
    transfer equation integrated over directions: d(E_d - E_u)/dz = -a E_0 = 0), within
    1 % of the incident flux down to tau = 3; and such a medium, 29 optical depths deep,
    sends most of the light back up (all of it when endless)."""
    b = np.array([0.2, 0.2, 0.2])
    medium = water_light.Medium(np.zeros(3), b, np.zeros(3), np.zeros(3))
    mu0 = 0.8
    d = np.array([[math.sqrt(1.0 - mu0 * mu0), -mu0, 0.0]])
    table = water_light.solve(medium, 1.0, (d, np.ones((1, 3))), -d[0], WATER_TABLE_ZENITHS,
                              WATER_TABLE_AZIMUTHS)
    down, up = water_light.table_fluxes(table)
    tau = water_light.tau_grid()
    net = down[:, 0] - up[:, 0] + mu0 * np.exp(-tau / mu0)
    sel = tau <= 3.0
    assert np.abs(net[sel] - net[0]).max() < 0.01 * mu0, net[sel]
    assert up[0, 0] > 0.85 * mu0


@pytest.mark.parametrize("g", [0.5, 0.9, 0.95, 0.967])
def test_truncated_peak_split_matches_quadrature(g):
    """`peak_split`'s closed form against a quadrature of HG(g) over the sphere: f, the
    part above the cap, within 1e-4; the capped rest and the peak each integrate to one;
    the peak holds no light beyond the cone."""
    f, cap = (float(x[0]) for x in water_light.peak_split([g]))
    mu = np.linspace(-1.0, 1.0, 2_000_001)
    p = (1 - g * g) / (4 * math.pi * (1 + g * g - 2 * g * mu) ** 1.5)

    def integral(v):
        return 2.0 * math.pi * float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(mu)))

    assert f == pytest.approx(integral(np.maximum(p - cap, 0.0)), abs=1e-4)
    assert integral(water_light.residual_phase(mu, g, f, cap)) == pytest.approx(1.0, abs=1e-4)
    if f > 0.0:
        peak = water_light.peak_phase(mu, g, f, cap)
        assert integral(peak) == pytest.approx(1.0, rel=2e-3)
        assert peak[mu < math.cos(math.radians(water_light.CONE_DEG)) - 1e-6].max() == 0.0
        # Three deflections in a row spread it wider, still normalised.
        three = water_light.peak_phase(mu, g, f, cap, order=3)
        assert integral(three) == pytest.approx(1.0, rel=2e-3)
        assert three[mu > math.cos(math.radians(2.0))].mean() < peak[
            mu > math.cos(math.radians(2.0))].mean()


def test_smith_shadowing_against_the_kernel_and_smiths_identity():
    """`smith_shadowing` as 1 / (1 + Lambda) of `brdf.beckmann_aniso_np` (the renderer's
    kernel) within 1e-5, and Smith's identity: the facets facing light 3 degrees up intercept, with
    G1, l.y of its flux per horizontal area (a 48 x 48 Gauss-Hermite rule of the slopes,
    within 1 %), where without G1 they take 1 + Lambda times that."""
    cov = np.array([0.02, 0.012, 0.003])
    for elev in (3.0, 10.0, 30.0):
        for az in (0.0, 70.0):
            e, a = math.radians(elev), math.radians(az)
            l = np.array([math.cos(e) * math.cos(a), math.sin(e), math.cos(e) * math.sin(a)])
            _d, lam = brdf.beckmann_aniso_np(l, cov)
            assert water_light.smith_shadowing(l, cov) == pytest.approx(
                1.0 / (1.0 + float(lam)), abs=1e-5)
    l = np.array([math.cos(math.radians(3.0)), math.sin(math.radians(3.0)), 0.0])
    x, w = np.polynomial.hermite_e.hermegauss(48)
    w = w / w.sum()
    sx = math.sqrt(cov[0]) * x[:, None] + 0.0 * x[None, :]
    lz = cov[2] / math.sqrt(cov[0])
    sz = lz * x[:, None] + math.sqrt(cov[1] - lz * lz) * x[None, :]
    m = np.stack([-sx, np.ones_like(sx), -sz], -1)
    m /= np.linalg.norm(m, axis=-1, keepdims=True)
    lit = np.sum(np.outer(w, w) * np.maximum(m @ l, 0.0) / m[..., 1])
    g1 = float(water_light.smith_shadowing(l, cov))
    assert lit * g1 == pytest.approx(l[1], rel=0.01)
    assert lit > 1.3 * l[1]


def test_merged_beams_keep_their_flux():
    """`merge_beams`: the flux through the horizontal of every channel is kept, and each
    merged beam points within its cell of the beams it stands for."""
    rng = np.random.default_rng(4)
    d = rng.normal(size=(5000, 3))
    d[:, 1] = -np.abs(d[:, 1]) - 0.05
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    e = rng.uniform(0.0, 1.0, (5000, 3))
    md, me = water_light.merge_beams(d, e, 2.0)
    assert len(md) < len(d)
    before = (e * -d[:, 1:2]).sum(axis=0)
    after = (me * -md[:, 1:2]).sum(axis=0)
    np.testing.assert_allclose(after, before, rtol=1e-9)
    assert np.allclose(np.linalg.norm(md, axis=1), 1.0)


def test_the_sky_enters_outside_snells_cone_only_through_slopes():
    """`sky_in_water`: through a flat sea every beam is inside the cone of half angle
    asin(1 / n) about the nadir; through the default sea's slopes some light enters
    outside it (the low sky through facets tilted toward it), and the flux in is within
    10 % of the flat sea's."""
    cfg = oceanwarp.load_config(UNDER, [])
    r = Renderer(cfg)
    n = float(cfg.water.ior)
    flat = water_light.sky_in_water(r.env.radiance_np, n)
    rough = water_light.sky_in_water(r.env.radiance_np, n, np.array([0.018, 0.019, 0.0]))
    edge = math.cos(math.asin(1.0 / n))
    assert (-flat[0][:, 1] >= edge - 1e-9).all()
    outside = -rough[0][:, 1] < edge - 0.01
    share = float((rough[1][outside, 1] * -rough[0][outside, 1]).sum()
                  / (rough[1][:, 1] * -rough[0][:, 1]).sum())
    assert 0.01 < share < 0.5
    flux = [float((e[:, 1] * -d[:, 1]).sum()) for d, e in (flat, rough)]
    assert flux[1] == pytest.approx(flux[0], rel=0.10)


def test_the_renderer_reads_the_solved_field():
    """`renderer.water_radiance` is the solved field: an endless view ray from a depth node
    gathers L_s(z, w) (green channel, on the table's directions, looking down where the
    peak's glow holds nothing); one that ends after t at another node's depth gathers
    L_s(z, w) - exp(-c'' t) L_s(z', w), both within 1e-4 relative (float32)."""
    from oceanwarp.ocean.simulate import OceanSimulation

    cfg = oceanwarp.load_config(UNDER, ["render.width=16", "render.height=9"])
    frame = OceanSimulation(cfg).frame(0.0)
    r = Renderer(cfg)
    r.render(frame, 0.0)
    table = r._water_sun(frame)[0]
    ce = float(r._water_column[1][1])
    tau = water_light.tau_grid()
    w = water_light.table_directions(r.env.sun_dir, WATER_TABLE_ZENITHS,
                                     WATER_TABLE_AZIMUTHS).reshape(WATER_TABLE_ZENITHS,
                                                                   WATER_TABLE_AZIMUTHS, 3)
    rows = [8, 16, 24]  # light going up 22.5-67.5 degrees from the zenith
    k, k2 = 20, 26
    z, z2 = tau[k] / ce, tau[k2] / ce
    d = -w[rows].reshape(-1, 3)
    _tr, path = water_view_below_np(r, frame, -z, d, -1.0)
    want = table[k][rows].reshape(-1, 3)[:, 1]
    np.testing.assert_allclose(path[:, 1], want, rtol=1e-4)
    t = (z2 - z) / -d[:, 1]  # down to the deeper node
    _tr, path = water_view_below_np(r, frame, -z, d, t)
    want2 = want - np.exp(-ce * t) * table[k2][rows].reshape(-1, 3)[:, 1]
    np.testing.assert_allclose(path[:, 1], want2, rtol=1e-4, atol=1e-7 * want.max())


def test_the_solved_field_is_kept_between_renderers(tmp_path, monkeypatch):
    """The solve is kept in the table cache (`table_cache`, "water-light"): a second
    renderer of the same config reads it back instead of solving, and renders the same
    frame bit for bit."""
    import warp as wp

    from oceanwarp.ocean.simulate import OceanSimulation
    from oceanwarp.util import table_cache

    cfg = oceanwarp.load_config(UNDER, ["render.width=16", "render.height=9"])
    frame = OceanSimulation(cfg).frame(0.0)
    Renderer(cfg).render(frame, 0.0)  # its kernels loaded from the usual cache first
    monkeypatch.setattr(wp.config, "kernel_cache_dir", str(tmp_path))
    calls = []
    solve = water_light.solve

    def spy(*a, **k):
        calls.append(1)
        return solve(*a, **k)

    monkeypatch.setattr(water_light, "solve", spy)
    first = Renderer(cfg).render(frame, 0.0)
    second = Renderer(cfg).render(frame, 0.0)
    assert len(calls) == 1
    assert list((tmp_path / table_cache.FOLDER).glob("water-light-*.npz"))
    np.testing.assert_array_equal(first, second)


BED_CASES = {
    # name: (ocean.depth [m], chlorophyll [mg/m^3], seabed albedo)
    "clear_6m": (6.0, 0.05, 0.3),
    "chl1_6m": (6.0, 1.0, 0.3),
    "clear_12m_bright": (12.0, 0.05, 0.5),
}


@pytest.mark.parametrize("name", sorted(BED_CASES))
def test_the_seabed_seen_from_under_water_agrees_with_the_reference(name):
    """A seabed seen from 3 m down, looking 27 degrees down (96 x 54, 4 samples; the
    region of rays 11.5 degrees or more down, all of which reach the bed): the fast path's
    mean luminance against the reference integrator's (64 paths, seed 3) within 15 %.
    The solve carries the bed (`water_light.solve`'s ``depth``: each order's downwelling
    light returned by the Lambertian bed as the next order's), and the view ray sees the
    bed through the water, lit by the solved downwelling irradiance. Measured 0.88 /
    0.91 / 1.00 (clear 6 m / Chl 1 6 m / clear 12 m, albedo 0.5; 0.86 / 0.91 / 0.99
    against 128 paths, seed 7). With the deep sea's field (no bed in the solve) it read
    0.78 / 0.59 / 0.76 (128 paths), and before this the view showed no bed at all."""
    from oceanwarp.ocean.simulate import OceanSimulation
    from oceanwarp.render import camera

    depth, chl, albedo = BED_CASES[name]
    over = ["render.width=96", "render.height=54", "sky.aerial_perspective=false",
            "ocean.foam.coverage=0.0", "render.samples=4", "camera.position=[0.0, -3.0, 0.0]",
            "camera.look_at=[0.0, -8.0, -10.0]", "camera.fov=60.0", f"ocean.depth={depth}",
            f"water.chlorophyll={chl}", f"water.seabed_albedo=[{albedo}, {albedo}, {albedo}]"]
    cfg = oceanwarp.load_config(UNDER, over)
    frame = OceanSimulation(cfg).frame(0.0)
    fast = Renderer(cfg).render(frame, 0.0).astype(np.float64)
    ref = reference.render_reference(cfg, frame, 0.0, spp=64, seed=3).astype(np.float64)
    d, _ = camera.ray_directions(cfg.camera, cfg.render.model_copy(update={"samples": 1}))
    bed = d[..., 1] < -0.2
    lum = np.array([0.2126, 0.7152, 0.0722])
    ratio = float(fast[bed].mean(axis=0) @ lum) / float(ref[bed].mean(axis=0) @ lum)
    assert ratio == pytest.approx(1.0, abs=0.15), ratio
