"""Checks of the host-side spectral optics in oceanwarp.render.optics."""

from __future__ import annotations

import numpy as np
import pytest

from oceanwarp.render import optics

LUMA = np.array([0.2126, 0.7152, 0.0722])
DEPTHS = np.linspace(0.0, 50.0, 201)


def test_pope_fry_table_spot_values():
    wl, a = optics.pure_water_absorption()
    assert wl[0] == 380.0 and wl[-1] == 700.0 and np.all(np.diff(wl) == 2.5)
    at = dict(zip(wl, a, strict=True))
    assert at[417.5] == pytest.approx(0.0044, abs=1e-4)  # the minimum
    assert a.min() == at[417.5]
    assert at[450.0] == pytest.approx(0.0092, abs=1e-4)
    assert at[550.0] == pytest.approx(0.0565, abs=1e-4)
    assert at[610.0] == pytest.approx(0.264, abs=1e-3)
    assert np.all(a > 0.0)


def test_transmittance_at_zero_depth_is_one():
    table = optics.water_transmittance_rgb_table([0.0, 0.0])
    np.testing.assert_array_equal(table, np.ones((2, 3)))


def test_transmittance_monotonic_and_red_falls_fastest():
    table = optics.water_transmittance_rgb_table(DEPTHS)
    assert np.all(table >= 0.0) and np.all(table <= 1.0)
    assert np.all(np.diff(table, axis=0) <= 0.0)
    # Strictly decreasing wherever the channel is still inside the gamut and resolvable.
    for c in range(3):
        live = table[1:, c] > 1e-3
        assert np.all(np.diff(table[:, c])[live[:] & (DEPTHS[1:] > 1.0)] < 0.0)
    r, g, b = table[1:].T
    assert np.all(r <= g) and np.all(g <= b)
    # Pure water is blue: at 10 m, red is nearly gone, blue nearly intact.
    t10 = optics.water_transmittance_rgb_table([10.0])[0]
    assert t10[0] < 0.1 < 0.5 < t10[1] < 0.8 < t10[2]


def test_grey_absorber_is_exactly_exponential():
    wl = np.array([380.0, 700.0])
    table = optics.water_transmittance_rgb_table(DEPTHS, absorption=(wl, np.full(2, 0.1)))
    np.testing.assert_allclose(table, np.exp(-0.1 * DEPTHS)[:, None].repeat(3, 1), rtol=1e-9)


def test_table_is_nearly_multiplicative_for_shallow_paths():
    """T(a + b) ~ T(a) T(b): exact for one wavelength, approximate after the RGB projection."""
    a = np.array([0.25, 0.5, 1.0, 2.0])
    b = np.array([0.25, 1.0, 1.0, 3.0])
    ta, tb, tab = (optics.water_transmittance_rgb_table(x) for x in (a, b, a + b))
    # Red spans 0.09-0.6 /m and nears the gamut edge, so it departs first (14 % at 5 m).
    np.testing.assert_allclose(tab[:3], ta[:3] * tb[:3], rtol=0.015)
    np.testing.assert_allclose(tab[:, 1:], ta[:, 1:] * tb[:, 1:], rtol=0.01)
    assert np.all(tab[3:, 0] < ta[3:, 0] * tb[3:, 0])


def test_effective_absorption_coefficients():
    coeffs = optics.effective_absorption_rgb()
    ar, ag, ab = coeffs
    assert ar > ag > ab > 0.0
    assert 0.25 < ar < 0.45 and 0.03 < ag < 0.08 and 0.001 < ab < 0.02
    # T(a + b) = T(a) T(b) for the single-exponential model (what the kernel computes).
    t = lambda d: np.exp(-coeffs * d)  # noqa: E731
    for x, y in [(0.3, 0.7), (1.0, 2.5), (4.0, 6.0)]:
        np.testing.assert_allclose(t(x + y), t(x) * t(y), rtol=1e-12)
    # ... and it reproduces the exact table over the fitted range.
    d = np.linspace(0.0, 10.0, 41)
    exact = optics.water_transmittance_rgb_table(d)
    err = np.abs(np.exp(-np.outer(d, coeffs)) - exact)
    assert err[:, 0].max() < 0.06  # worst where the table's red is gamut-clipped to 0
    assert err[:, 1:].max() < 0.01


def test_blackbody_5778_is_near_white():
    import colour

    rgb = optics.blackbody_rgb(5778.0)
    assert rgb @ LUMA == pytest.approx(1.0, rel=1e-4)
    assert rgb.max() / rgb.min() < 1.25
    xy = colour.XYZ_to_xy(colour.RGB_to_XYZ(rgb, colour.RGB_COLOURSPACES["sRGB"]))
    assert np.linalg.norm(xy - np.array([0.3127, 0.3290])) < 0.02


def test_blackbody_2000_is_orange_and_ordering_with_temperature():
    r, g, b = optics.blackbody_rgb(2000.0)
    assert r > g > b >= 0.0
    temps = (2000.0, 3500.0, 5778.0, 9000.0)
    ratios = [optics.blackbody_rgb(t)[2] / optics.blackbody_rgb(t)[0] for t in temps]
    assert np.all(np.diff(ratios) > 0.0)
    with pytest.raises(ValueError):
        optics.blackbody_rgb(0.0)


def _colour_reference(wavelengths, values, illuminant):
    """colour-science's own integration of ``values`` (n, k) on the module's grid."""
    import colour

    shape = colour.SpectralShape(*optics.SPECTRAL_RANGE_NM, optics.SPECTRAL_STEP_NM)
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(shape)
    grid = cmfs.wavelengths
    resampled = np.stack([np.interp(grid, wavelengths, values[:, j])
                          for j in range(values.shape[1])], axis=1)
    msds = colour.MultiSpectralDistributions(resampled, grid)
    if illuminant is None:
        return np.asarray(colour.msds_to_XYZ(msds, cmfs, method="Integration", k=1.0))
    d65 = colour.SDS_ILLUMINANTS[illuminant].copy().align(shape)
    return np.asarray(colour.msds_to_XYZ(msds, cmfs, d65, method="Integration")) / 100.0


@pytest.mark.parametrize("illuminant", [None, "D65"])
def test_kept_colour_tables_integrate_as_colour_science_does(illuminant):
    """`spectra_to_xyz` through the kept per-wavelength weights equals colour-science's
    msds_to_XYZ of the same spectra (random ones, another sampling) to 1e-12 relative,
    and `xyz_to_linear_srgb` its XYZ_to_RGB."""
    import colour

    rng = np.random.default_rng(3)
    wl = np.linspace(360.0, 760.0, 97)
    values = rng.random((wl.size, 5))
    got = optics.spectra_to_xyz(wl, values, illuminant=illuminant)
    ref = _colour_reference(wl, values, illuminant).reshape(-1, 3)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    xyz = rng.random((4, 3))
    np.testing.assert_allclose(
        optics.xyz_to_linear_srgb(xyz),
        colour.XYZ_to_RGB(xyz, colour.RGB_COLOURSPACES["sRGB"], apply_cctf_encoding=False),
        rtol=1e-13, atol=1e-15)
    w, v = optics.blackbody_spectrum(5000.0)
    sd = colour.sd_blackbody(5000.0, colour.SpectralShape(*optics.SPECTRAL_RANGE_NM,
                                                          optics.SPECTRAL_STEP_NM))
    np.testing.assert_allclose(v, sd.values, rtol=1e-12)
    np.testing.assert_array_equal(w, sd.wavelengths)


def test_colour_tables_are_kept_between_processes_and_survive_a_bad_file(tmp_path):
    """A fresh process with the tables in its kernel cache renders its colours without
    importing colour-science (2-2.5 s of every start-up); a truncated file is computed
    again and replaced; an unwritable cache only means computing them each time."""
    import os
    import subprocess
    import sys

    probe = ("import sys; from oceanwarp.render import optics; "
             "xyz = optics.spectra_to_xyz(*optics.pure_water_absorption(), 'D65'); "
             "optics.blackbody_spectrum(5778.0); "
             "print('colour' in sys.modules, repr(xyz.tolist()))")
    env = dict(os.environ, OCEANWARP_KERNEL_CACHE=str(tmp_path / "cache"))

    def run():
        out = subprocess.run([sys.executable, "-c", probe], env=env, check=True,
                             capture_output=True, text=True).stdout.split(None, 1)
        return out[0] == "True", out[1]

    imported, first = run()
    assert imported  # the first process computes them with colour-science
    files = sorted((tmp_path / "cache").rglob("oceanwarp-tables/*.npz"))  # (Warp's version/)
    assert [f.name.split("-")[0] for f in files] == ["blackbody", "colour"]
    imported, again = run()
    assert not imported and again == first
    colour_file = files[1]
    colour_file.write_bytes(colour_file.read_bytes()[:100])  # truncated
    imported, mended = run()
    assert imported and mended == first
    assert not run()[0]  # replaced by a whole file
    assert not list(colour_file.parent.glob("*.tmp*"))
    blocked = tmp_path / "ro" / colour_file.parent.relative_to(tmp_path / "cache")
    blocked.parent.mkdir(parents=True)
    blocked.write_text("a file where the tables' folder would be")
    env["OCEANWARP_KERNEL_CACHE"] = str(tmp_path / "ro")
    imported, ro = run()
    assert imported and ro == first
