"""Host-side spectral optics: pure-water absorption, blackbody colour, spectral -> RGB.

Everything here runs once per configuration on the host (numpy + colour-science) and
hands small tables or coefficients to the kernels. colour-science takes seconds to
import, so it is imported inside the functions and results are cached.

Colour conventions: CIE 1931 2 degree observer, illuminant D65, linear sRGB primaries
(``colour.RGB_COLOURSPACES['sRGB']``, no transfer function) -- the renderer's working
space. Spectra are integrated on a 1 nm grid over ``SPECTRAL_RANGE_NM``, the range of
the Pope and Fry measurements; normalisations use the same range, so truncating the
observer at 700 nm (which holds 0.1 % of its Y weight) cancels out.
"""

from __future__ import annotations

import functools

import numpy as np

# Pope, R. M. and Fry, E. S. (1997), "Absorption spectrum (380-700 nm) of pure water.
# II. Integrating cavity measurements", Applied Optics 36(33), 8710-8723, Table 3.
# Wavelength [nm] every 2.5 nm, absorption coefficient a [1/m].
_POPE_FRY_1997 = np.array(
    [
        # 380 - 417.5 nm
        0.01137, 0.01044, 0.00941, 0.00917, 0.00851, 0.00829, 0.00813, 0.00775,
        0.00663, 0.00579, 0.00530, 0.00503, 0.00473, 0.00452, 0.00444, 0.00442,
        # 420 - 457.5 nm
        0.00454, 0.00474, 0.00478, 0.00482, 0.00495, 0.00504, 0.00530, 0.00580,
        0.00635, 0.00696, 0.00751, 0.00830, 0.00922, 0.00969, 0.00962, 0.00957,
        # 460 - 497.5 nm
        0.00979, 0.01005, 0.01011, 0.01020, 0.01060, 0.01090, 0.01140, 0.01210,
        0.01270, 0.01310, 0.01360, 0.01440, 0.01500, 0.01620, 0.01730, 0.01910,
        # 500 - 537.5 nm
        0.02040, 0.02280, 0.02560, 0.02800, 0.03250, 0.03720, 0.03960, 0.03990,
        0.04090, 0.04160, 0.04170, 0.04280, 0.04340, 0.04470, 0.04520, 0.04660,
        # 540 - 577.5 nm
        0.04740, 0.04890, 0.05110, 0.05370, 0.05650, 0.05930, 0.05960, 0.06060,
        0.06190, 0.06400, 0.06420, 0.06720, 0.06950, 0.07330, 0.07720, 0.08360,
        # 580 - 617.5 nm
        0.08960, 0.09890, 0.11000, 0.12200, 0.13510, 0.15160, 0.16720, 0.19250,
        0.22240, 0.24700, 0.25770, 0.26290, 0.26440, 0.26650, 0.26780, 0.27070,
        # 620 - 657.5 nm
        0.27550, 0.28100, 0.28340, 0.29040, 0.29160, 0.29950, 0.30120, 0.30770,
        0.31080, 0.32200, 0.32500, 0.33500, 0.34000, 0.35800, 0.37100, 0.39300,
        # 660 - 700 nm
        0.41000, 0.42400, 0.42900, 0.43600, 0.43900, 0.44800, 0.44800, 0.46100,
        0.46500, 0.47800, 0.48600, 0.50200, 0.51600, 0.53800, 0.55900, 0.59200,
        0.62400,
    ]
)  # fmt: skip
_POPE_FRY_WAVELENGTHS_NM = np.linspace(380.0, 700.0, _POPE_FRY_1997.size)

SPECTRAL_RANGE_NM = (380.0, 700.0)
"""Wavelength range [nm] of every spectral integral in this module."""

SPECTRAL_STEP_NM = 1.0
"""Integration step [nm]; tabulated data is linearly interpolated onto it."""

DEFAULT_FIT_DEPTHS_M = tuple(np.linspace(0.0, 10.0, 41))
"""Depths [m] over which ``effective_absorption_rgb`` fits exp(-a d) to the exact table."""

_CMFS_NAME = "CIE 1931 2 Degree Standard Observer"


def pure_water_absorption() -> tuple[np.ndarray, np.ndarray]:
    """Pope and Fry (1997) pure-water absorption: (wavelengths [nm], a [1/m]), 2.5 nm steps."""
    return _POPE_FRY_WAVELENGTHS_NM.copy(), _POPE_FRY_1997.copy()


def _import_colour():
    try:
        import colour
    except ImportError as exc:  # pragma: no cover - colour-science is a hard dependency
        raise ImportError(
            "oceanwarp.render.optics needs colour-science: pip install colour-science"
        ) from exc
    return colour


@functools.lru_cache(maxsize=1)
def _observer():
    """(wavelengths, CMFs (n, 3), D65 SPD (n,)) on the integration grid."""
    colour = _import_colour()
    shape = colour.SpectralShape(*SPECTRAL_RANGE_NM, SPECTRAL_STEP_NM)
    cmfs = colour.MSDS_CMFS[_CMFS_NAME].copy().align(shape)
    d65 = colour.SDS_ILLUMINANTS["D65"].copy().align(shape)
    return cmfs.wavelengths.copy(), cmfs.values.copy(), d65.values.copy()


def xyz_to_linear_srgb(xyz: np.ndarray) -> np.ndarray:
    """CIE XYZ (D65 white) -> linear sRGB, through colour-science, no transfer function."""
    colour = _import_colour()
    return np.asarray(
        colour.XYZ_to_RGB(
            np.asarray(xyz, dtype=np.float64),
            colour.RGB_COLOURSPACES["sRGB"],
            apply_cctf_encoding=False,
        )
    )


def xyz_to_linear_srgb_matrix() -> np.ndarray:
    """The 3x3 matrix M with rgb = M @ xyz for linear sRGB (colour-science's sRGB space)."""
    colour = _import_colour()
    return np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB, dtype=np.float64)


def spectra_to_xyz(
    wavelengths_nm: np.ndarray, values: np.ndarray, illuminant: str | None = "D65"
) -> np.ndarray:
    """Integrate spectra against the CIE 1931 observer with colour-science.

    ``values`` is (n_wavelengths,) or (n_wavelengths, n_spectra), sampled at
    ``wavelengths_nm`` and linearly interpolated onto the integration grid.
    ``illuminant="D65"``: the spectra are reflectances/transmittances lit by D65 and the
    result is normalised so that a perfect white (all ones) has Y = 1.
    ``illuminant=None``: the spectra are emissions (relative spectral power); the
    absolute scale is arbitrary, normalise the result yourself.
    Returns XYZ with shape (3,) or (n_spectra, 3).
    """
    colour = _import_colour()
    grid, _, _ = _observer()
    values = np.asarray(values, dtype=np.float64)
    single = values.ndim == 1
    table = values[:, None] if single else values
    resampled = np.stack(
        [np.interp(grid, wavelengths_nm, table[:, j]) for j in range(table.shape[1])], axis=1
    )
    shape = colour.SpectralShape(*SPECTRAL_RANGE_NM, SPECTRAL_STEP_NM)
    cmfs = colour.MSDS_CMFS[_CMFS_NAME].copy().align(shape)
    msds = colour.MultiSpectralDistributions(resampled, grid)
    if illuminant is None:
        xyz = colour.msds_to_XYZ(msds, cmfs, method="Integration", k=1.0)
    else:
        sd_illuminant = colour.SDS_ILLUMINANTS[illuminant].copy().align(shape)
        xyz = colour.msds_to_XYZ(msds, cmfs, sd_illuminant, method="Integration") / 100.0
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    return xyz[0] if single else xyz


@functools.lru_cache(maxsize=32)
def _transmittance_table(depths: tuple[float, ...], absorption: tuple | None) -> np.ndarray:
    if absorption is None:
        wavelengths, a = _POPE_FRY_WAVELENGTHS_NM, _POPE_FRY_1997
    else:
        wavelengths, a = (np.asarray(x, dtype=np.float64) for x in absorption)
    d = np.asarray(depths, dtype=np.float64)
    spectra = np.exp(-np.outer(a, np.concatenate([[0.0], d])))
    rgb = xyz_to_linear_srgb(spectra_to_xyz(wavelengths, spectra, illuminant="D65"))
    # Row 0 is d = 0 (white): dividing by it makes T(0) = (1, 1, 1) exactly. The sRGB
    # channels have negative spectral lobes, so a colour that turns blue-green can push
    # blue a hair above 1 (5e-5 at 0.5 m) and deep water leaves the gamut (negative red
    # past ~8 m). A passive medium transmits at most everything: clip to [0, 1].
    return np.clip(rgb[1:] / rgb[0], 0.0, 1.0)


def water_transmittance_rgb_table(depths_m, absorption=None) -> np.ndarray:
    """Linear-sRGB transmittance of white (D65) light through ``depths_m`` of water.

    Integrates exp(-a(lambda) d) against the CIE 1931 observer under D65 (colour-science)
    for each depth -- exp does not commute with the integral, so deep water is tabulated
    rather than derived from one RGB coefficient. ``absorption`` is ``None`` for pure
    water (Pope and Fry 1997) or a pair ``(wavelengths_nm, a_per_m)``.
    Returns an (n_depths, 3) float64 array, T(0) = (1, 1, 1), clipped to [0, 1] (the
    colour of deep water lies outside the sRGB gamut). Depths in metres.
    """
    depths = tuple(float(x) for x in np.atleast_1d(np.asarray(depths_m, dtype=np.float64)))
    if any(d < 0.0 for d in depths):
        raise ValueError("depths_m must be >= 0")
    key = None
    if absorption is not None:
        wl, a = absorption
        key = (tuple(np.asarray(wl, dtype=np.float64)), tuple(np.asarray(a, dtype=np.float64)))
    return _transmittance_table(depths, key).copy()


@functools.lru_cache(maxsize=8)
def _effective_absorption(fit_depths: tuple[float, ...]) -> np.ndarray:
    table = _transmittance_table(fit_depths, None)
    d = np.asarray(fit_depths, dtype=np.float64)
    coeffs = np.empty(3)
    for c in range(3):
        t = table[:, c]
        # Start from the log-linear fit where T is well inside the gamut, then minimise
        # sum (T - exp(-a d))^2 in linear space by Gauss-Newton: near-zero, gamut-clipped
        # values then carry (almost) no weight.
        keep = t > 0.05
        a = np.dot(d[keep], -np.log(t[keep])) / max(np.dot(d[keep], d[keep]), 1e-12)
        for _ in range(20):
            model = np.exp(-a * d)
            jac = -d * model
            a -= np.dot(jac, model - t) / max(np.dot(jac, jac), 1e-30)
        coeffs[c] = a
    return coeffs


def effective_absorption_rgb(fit_depths_m=DEFAULT_FIT_DEPTHS_M) -> np.ndarray:
    """Per-channel absorption coefficients a_rgb [1/m] for kernels that use exp(-a_rgb d).

    Least-squares fit of exp(-a_c d) to ``water_transmittance_rgb_table`` (in linear
    transmittance) over ``fit_depths_m`` (default 0-10 m, the path lengths a view ray
    spends under a calm sea). The spectral table is the exact answer; this is its best
    single-exponential approximation (about (0.343, 0.0499, 0.0029) /m for pure water,
    within 0.06 of the table for red and 0.01 for green and blue over 0-10 m).
    """
    depths = tuple(float(x) for x in np.asarray(fit_depths_m, dtype=np.float64))
    return _effective_absorption(depths).copy()


def blackbody_spectrum(temperature_k: float) -> tuple[np.ndarray, np.ndarray]:
    """Planck spectral radiance (colour.sd_blackbody) on the integration grid.

    Returns (wavelengths [nm], radiance [W / (sr m^2 m)]).
    """
    if not temperature_k > 0.0:
        raise ValueError(f"temperature_k must be > 0, got {temperature_k}")
    colour = _import_colour()
    shape = colour.SpectralShape(*SPECTRAL_RANGE_NM, SPECTRAL_STEP_NM)
    sd = colour.sd_blackbody(float(temperature_k), shape)
    return sd.wavelengths.copy(), sd.values.copy()


@functools.lru_cache(maxsize=64)
def _blackbody_rgb(temperature_k: float) -> np.ndarray:
    wavelengths, values = blackbody_spectrum(temperature_k)
    xyz = spectra_to_xyz(wavelengths, values, illuminant=None)
    rgb = xyz_to_linear_srgb(xyz / xyz[1])
    return np.clip(rgb, 0.0, None)


def blackbody_rgb(temperature_k: float) -> np.ndarray:
    """Linear-sRGB colour of a blackbody at ``temperature_k`` [K], luminance Y = 1.

    colour.sd_blackbody -> XYZ (CIE 1931) -> linear sRGB. Very low temperatures fall
    outside the sRGB gamut; negative components are clipped to 0.
    """
    if not temperature_k > 0.0:
        raise ValueError(f"temperature_k must be > 0, got {temperature_k}")
    return _blackbody_rgb(float(temperature_k)).copy()


def spectral_power_to_rgb(wavelengths_nm, values) -> np.ndarray:
    """Linear-sRGB colour of an emission spectrum (relative units, not normalised).

    Emission spectra here share one scale: multiply two spectra and their RGB ratio is
    meaningful (used for the attenuated sun).
    """
    return xyz_to_linear_srgb(spectra_to_xyz(wavelengths_nm, values, illuminant=None))
