"""Host-side spectral optics: pure-water absorption, blackbody colour, spectral -> RGB.

Everything here runs once per configuration on the host (numpy + colour-science) and
hands small tables or coefficients to the kernels. colour-science takes seconds to
import, so it is imported inside the functions, and what a render needs of it (the
observer's integration weights, D65, the sRGB matrix, blackbody spectra) is computed by
it once per machine and kept (`colour_tables`, `oceanwarp.util.table_cache`).

Colour conventions: CIE 1931 2 degree observer, illuminant D65, linear sRGB primaries
(``colour.RGB_COLOURSPACES['sRGB']``, no transfer function) -- the renderer's working
space. Spectra are integrated on a 1 nm grid over ``SPECTRAL_RANGE_NM``, the range of
the Pope and Fry measurements; normalisations use the same range, so truncating the
observer at 700 nm (which holds 0.1 % of its Y weight) cancels out.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import warp as wp

from oceanwarp.util import table_cache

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


COLOUR_TABLES_VERSION = 1
"""Format of the colour-science tables file (`colour_tables`); part of its name."""


def _kept(name: str, compute) -> dict[str, np.ndarray]:
    """``compute()`` kept between processes (`table_cache.kept`), keyed by
    colour-science's version, this module's source and its integration grid."""
    from importlib import metadata

    key = (COLOUR_TABLES_VERSION, metadata.version("colour-science"),
           table_cache.source_digest(__file__), SPECTRAL_RANGE_NM, SPECTRAL_STEP_NM,
           _CMFS_NAME)
    return table_cache.kept(name, key, compute)


def _colour_tables_from_colour() -> dict[str, np.ndarray]:
    """What colour-science gives on the integration grid (`colour_tables`)."""
    colour = _import_colour()
    shape = colour.SpectralShape(*SPECTRAL_RANGE_NM, SPECTRAL_STEP_NM)
    cmfs = colour.MSDS_CMFS[_CMFS_NAME].copy().align(shape)
    d65 = colour.SDS_ILLUMINANTS["D65"].copy().align(shape)
    grid = cmfs.wavelengths.copy()
    # msds_to_XYZ's integration is linear in the spectrum: its result for each unit
    # impulse of the grid is that wavelength's weight, W (n, 3), so XYZ = S^T W exactly.
    impulses = colour.MultiSpectralDistributions(np.eye(grid.size), grid)
    emission = colour.msds_to_XYZ(impulses, cmfs, method="Integration", k=1.0)
    lit = colour.msds_to_XYZ(impulses, cmfs, d65, method="Integration") / 100.0
    srgb = colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB
    return {"grid": grid, "cmfs": cmfs.values.copy(), "d65": d65.values.copy(),
            "emission": np.asarray(emission, dtype=np.float64).reshape(grid.size, 3),
            "d65_lit": np.asarray(lit, dtype=np.float64).reshape(grid.size, 3),
            "xyz_to_srgb": np.asarray(srgb, dtype=np.float64)}


@functools.lru_cache(maxsize=1)
def colour_tables() -> dict[str, np.ndarray]:
    """colour-science's observer, D65, integration weights and sRGB matrix on the
    integration grid: ``grid`` (n,) [nm], ``cmfs`` (n, 3), ``d65`` (n,), ``emission`` and
    ``d65_lit`` (n, 3: `spectra_to_xyz`'s weights per wavelength without and with the
    illuminant), ``xyz_to_srgb`` (3, 3).

    Importing colour-science takes 2-2.5 s (it loads its plotting module), most of a
    render's start-up once the kernels are compiled; these tables are all a render needs
    of it, so they are computed by colour-science once and kept in the kernel cache
    (`oceanwarp.util.table_cache`; recomputed when missing or unreadable).
    tests/test_optics.py holds them to colour-science itself."""
    return _kept("colour", _colour_tables_from_colour)


def _observer():
    """(wavelengths, CMFs (n, 3), D65 SPD (n,)) on the integration grid."""
    t = colour_tables()
    return t["grid"], t["cmfs"], t["d65"]


def xyz_to_linear_srgb(xyz: np.ndarray) -> np.ndarray:
    """CIE XYZ (D65 white) -> linear sRGB, no transfer function: colour-science's sRGB
    matrix (colour.XYZ_to_RGB with the space's own D65 white adapts nothing)."""
    return np.asarray(xyz, dtype=np.float64) @ xyz_to_linear_srgb_matrix().T


def xyz_to_linear_srgb_matrix() -> np.ndarray:
    """The 3x3 matrix M with rgb = M @ xyz for linear sRGB (colour-science's sRGB space)."""
    return colour_tables()["xyz_to_srgb"].copy()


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
    tables = colour_tables()
    grid = tables["grid"]
    values = np.asarray(values, dtype=np.float64)
    single = values.ndim == 1
    table = values[:, None] if single else values
    resampled = np.stack(
        [np.interp(grid, wavelengths_nm, table[:, j]) for j in range(table.shape[1])], axis=1
    )
    if illuminant is None:
        xyz = resampled.T @ tables["emission"]
    elif illuminant == "D65":
        xyz = resampled.T @ tables["d65_lit"]
    else:
        colour = _import_colour()
        shape = colour.SpectralShape(*SPECTRAL_RANGE_NM, SPECTRAL_STEP_NM)
        cmfs = colour.MSDS_CMFS[_CMFS_NAME].copy().align(shape)
        msds = colour.MultiSpectralDistributions(resampled, grid)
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


@functools.lru_cache(maxsize=16)
def _effective_absorption(fit_depths: tuple[float, ...], absorption: tuple | None = None
                          ) -> np.ndarray:
    table = _transmittance_table(fit_depths, absorption)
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
    t = _blackbody(float(temperature_k))
    return t["wavelengths"].copy(), t["radiance"].copy()


@functools.lru_cache(maxsize=64)
def _blackbody(temperature_k: float) -> dict[str, np.ndarray]:
    def compute():
        colour = _import_colour()
        shape = colour.SpectralShape(*SPECTRAL_RANGE_NM, SPECTRAL_STEP_NM)
        sd = colour.sd_blackbody(temperature_k, shape)
        return {"wavelengths": sd.wavelengths.copy(), "radiance": sd.values.copy()}

    return _kept(f"blackbody-{temperature_k!r}", compute)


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


# ----------------------------------------------------------------------------- water IOPs

# Bricaud, A., Morel, A., Babin, M., Allali, K. and Claustre, H. (1998), "Variations of
# light absorption by suspended particles with chlorophyll a concentration in oceanic
# (case 1) waters: analysis and implications for bio-optical models", J. Geophys. Res.
# 103(C13), 31033-31044, Table 2: total particulate absorption (phytoplankton and the
# non-algal particles that covary with it) a_p(lambda) = A_p(lambda) Chl^E_p(lambda),
# Chl in mg/m^3, a_p in 1/m. The table is published every 2 nm (400-700 nm); here every
# 10 nm (its own values at those wavelengths), linearly interpolated in between and held
# constant below 400 nm.
_BRICAUD_1998_NM = np.arange(400.0, 701.0, 10.0)
_BRICAUD_1998_A_P = np.array(
    [
        0.043321, 0.046699, 0.049477, 0.051299, 0.052019, 0.047932, 0.044552, 0.041530,
        0.037742, 0.034124, 0.028819, 0.023181, 0.018943, 0.015987, 0.013722, 0.011825,
        0.010031, 0.0090396, 0.0088089, 0.0089436, 0.0085428, 0.0085282, 0.0089570,
        0.0093245, 0.0097295, 0.010298, 0.013335, 0.019890, 0.018300, 0.0086832, 0.0039342,
    ]
)  # fmt: skip
_BRICAUD_1998_E_P = np.array(
    [
        0.702647, 0.688172, 0.671195, 0.654277, 0.634965, 0.615096, 0.612358, 0.612938,
        0.606533, 0.620026, 0.655743, 0.706004, 0.755131, 0.791979, 0.821776, 0.838542,
        0.841254, 0.836425, 0.827631, 0.811726, 0.804944, 0.824808, 0.843808, 0.845543,
        0.837388, 0.814236, 0.822965, 0.817742, 0.835229, 0.931388, 1.013164,
    ]
)  # fmt: skip

# Pure sea water scattering: Morel, A. (1974), "Optical properties of pure water and pure
# sea water", in Optical Aspects of Oceanography (Jerlov and Steemann Nielsen, eds.),
# 1-24: b_w(500 nm) = 0.00288 /m for sea water (S = 35-38 PSU), b_w ~ lambda^-4.32; the
# molecular volume scattering function is beta(psi) ~ 1 + 0.835 cos^2 psi (depolarisation
# 0.09), symmetric, so half of b_w is backscattered.
SEAWATER_SCATTERING_500 = 0.00288
"""Scattering coefficient of pure sea water at 500 nm [1/m] (Morel 1974)."""
SEAWATER_SCATTERING_EXPONENT = 4.32
"""b_w ~ lambda^-4.32 (Morel 1974) [1]."""
MOLECULAR_PHASE_ANISOTROPY = 0.835
"""p_w(psi) = 3 (1 + 0.835 cos^2 psi) / (4 pi (3 + 0.835)) (Morel 1974) [1]."""

# Particle scattering, Morel and Maritorena (2001), "Bio-optical properties of oceanic
# waters: a reappraisal", J. Geophys. Res. 106(C4), 7163-7180, eqs. 12-15 (after Loisel
# and Morel 1998): b_p(550) = 0.416 Chl^0.766; b_p(lambda) = b_p(550) (lambda/550)^nu with
# nu = 0.5 (log10 Chl - 0.3) for 0.02 <= Chl <= 2 and nu = 0 above 2; the backscattering
# ratio b~_bp = 0.002 + 0.01 (0.5 - 0.25 log10 Chl) (lambda/550)^nu.
PARTICLE_SCATTERING_550 = 0.416
"""b_p(550) = 0.416 Chl^0.766 [1/m] (Morel and Maritorena 2001)."""
PARTICLE_SCATTERING_EXPONENT = 0.766
"""Exponent of Chl in b_p(550) (Morel and Maritorena 2001) [1]."""
CHL_SLOPE_RANGE = (0.02, 2.0)
"""Chl [mg/m^3] range of nu's log law; held at its ends outside (MM01 eq. 15)."""

# Yellow substance (CDOM) covarying with the particles, as in Morel and Maritorena (2001)
# and Morel (1988): a_y(lambda) = r a_p(440) exp(-0.014 (lambda - 440)), r = water.cdom_ratio
# (0.2 by default).
CDOM_SLOPE = 0.014
"""Spectral slope S of the yellow-substance absorption [1/nm] (Bricaud et al. 1981)."""


def _chlorophyll(chl) -> float:
    chl = float(chl)
    if not (chl >= 0.0 and math.isfinite(chl)):
        raise ValueError(f"chlorophyll must be a finite concentration >= 0 [mg/m^3], got {chl}")
    return chl


def seawater_scattering(wavelengths_nm) -> np.ndarray:
    """Pure sea water scattering b_w(lambda) [1/m] (Morel 1974)."""
    wl = np.asarray(wavelengths_nm, dtype=np.float64)
    return SEAWATER_SCATTERING_500 * (wl / 500.0) ** -SEAWATER_SCATTERING_EXPONENT


def particle_absorption(wavelengths_nm, chlorophyll: float) -> np.ndarray:
    """Total particulate absorption a_p(lambda) [1/m] (Bricaud et al. 1998)."""
    chl = _chlorophyll(chlorophyll)
    wl = np.asarray(wavelengths_nm, dtype=np.float64)
    if chl == 0.0:
        return np.zeros_like(wl)
    a = np.interp(wl, _BRICAUD_1998_NM, _BRICAUD_1998_A_P)
    e = np.interp(wl, _BRICAUD_1998_NM, _BRICAUD_1998_E_P)
    return a * chl**e


def _particle_slope(chl: float) -> float:
    lo, hi = CHL_SLOPE_RANGE
    if chl > hi:
        return 0.0
    return 0.5 * (math.log10(max(chl, lo)) - 0.3)


def water_iops_spectral(wavelengths_nm, chlorophyll: float, cdom_ratio: float = 0.2):
    """Spectral inherent optical properties of Case 1 sea water: (a, b, bb) [1/m].

    a = pure water (Pope and Fry 1997) + particles (Bricaud et al. 1998) + yellow
    substance (``cdom_ratio`` a_p(440) exp(-0.014 (lambda - 440))); b = pure sea water
    (Morel 1974) + particles (Morel and Maritorena 2001); bb = b_w / 2 + b~_bp b_p.
    ``chlorophyll`` [mg/m^3]; 0 is pure sea water. Wavelengths [nm] in 380-700.
    """
    chl = _chlorophyll(chlorophyll)
    wl = np.asarray(wavelengths_nm, dtype=np.float64)
    a_w = np.interp(wl, _POPE_FRY_WAVELENGTHS_NM, _POPE_FRY_1997)
    a_p = particle_absorption(wl, chl)
    a_p440 = float(particle_absorption(np.array([440.0]), chl)[0])
    a_y = float(cdom_ratio) * a_p440 * np.exp(-CDOM_SLOPE * (wl - 440.0))
    b_w = seawater_scattering(wl)
    b_p, bb_ratio = _particle_scattering(wl, chl)
    return a_w + a_p + a_y, b_w + b_p, 0.5 * b_w + bb_ratio * b_p


def _particle_scattering(wl: np.ndarray, chl: float):
    """(b_p [1/m], backscattering ratio b~_bp [1]) of Morel and Maritorena (2001)."""
    if chl == 0.0:
        return np.zeros_like(wl), np.zeros_like(wl)
    nu = _particle_slope(chl)
    shape = (wl / 550.0) ** nu
    b_p = PARTICLE_SCATTERING_550 * chl**PARTICLE_SCATTERING_EXPONENT * shape
    log_chl = math.log10(max(chl, CHL_SLOPE_RANGE[0]))
    ratio = 0.002 + 0.01 * (0.5 - 0.25 * log_chl) * shape
    return b_p, ratio


def henyey_greenstein_backscatter(g):
    """Backscattered fraction of a Henyey-Greenstein phase function of asymmetry g [1]."""
    g = np.asarray(g, dtype=np.float64)
    safe = np.where(np.abs(g) < 1e-6, 1e-6, g)
    return np.where(np.abs(g) < 1e-6, 0.5 - 0.375 * g,
                    (1.0 - safe) / (2.0 * safe) * ((1.0 + safe) / np.sqrt(1.0 + safe**2) - 1.0))


def henyey_greenstein_g(backscatter_ratio: float) -> float:
    """The HG asymmetry g in [0, 1) whose backscattered fraction is ``backscatter_ratio``.

    B(g) = (1 - g) / (2 g) ((1 + g) / sqrt(1 + g^2) - 1) = r is algebraic: with c = 1 - 2r,
    squaring (1 + g) / sqrt(1 + g^2) = 1 + 2 g r / (1 - g) and dividing by g leaves the
    cubic (c^2 - 1) g^3 - 2 c g^2 + (c^2 + 3) g - 2 c = 0, whose root in [0, 1) that
    satisfies B(g) = r is g (`numpy.roots`; squaring may add roots, so the one with the
    smallest residual is taken). Held to scipy's brentq on B in tests/test_optics.py
    (scipy.optimize itself takes a second to import, paid by every render)."""
    r = float(backscatter_ratio)
    if not 0.0 < r <= 0.5:
        raise ValueError(f"backscatter ratio must be in (0, 0.5], got {r}")
    if r == 0.5:
        return 0.0
    c = 1.0 - 2.0 * r
    roots = np.roots([c * c - 1.0, -2.0 * c, c * c + 3.0, -2.0 * c])
    real = roots[np.abs(roots.imag) <= 1e-7 * np.maximum(np.abs(roots), 1.0)].real
    real = np.clip(real[(real > -1e-9) & (real < 1.0 + 1e-9)], 0.0, 1.0 - 1e-12)
    residual = np.abs(henyey_greenstein_backscatter(real) - r)
    return float(real[np.argmin(residual)])


@dataclasses.dataclass(frozen=True)
class WaterMedium:
    """The water as a homogeneous medium, per linear-sRGB channel (band-effective values).

    An RGB-equivalent medium of the spectral water: its absorption reproduces the spectral
    transmittance over 0-10 m (`effective_absorption_rgb`) and its scattering the spectral
    body colour (`water_body_rrs_spectral_rgb`): the channel means of b and b_b
    (`band_average_rgb`) are scaled per channel by ``scattering_scale`` so that the light
    this medium's own phase functions send back (`body_rrs`: Gordon et al.'s 1988 rrs of
    the channel's u = b_b / (a + b_b), Lee et al.'s 2002 returning light, and
    `transport_gain`, the Monte Carlo calibration of these phase functions) equals the
    spectrally integrated one (`_equivalent_scattering`). Both the fast path's body and the
    reference integrator's transport read these numbers.

    Scattering is a mixture: a fraction ``molecular_fraction`` of ``scattering`` has the
    molecular phase function p_w(psi) ~ 1 + 0.835 cos^2 psi (symmetric, Morel 1974); the
    rest is particle scattering with backscattering ratio ``particle_backscatter_ratio``,
    modelled as a Henyey-Greenstein lobe of asymmetry ``particle_g`` with the same
    backscattered fraction (g ~ 0.92-0.95 for b~_bp ~ 0.006-0.012).
    """

    chlorophyll: float
    """Chlorophyll a concentration [mg/m^3]."""
    absorption: tuple[float, float, float]
    """Absorption coefficient a [1/m] (``water.absorption`` when set)."""
    scattering: tuple[float, float, float]
    """Scattering coefficient b [1/m]."""
    backscattering: tuple[float, float, float]
    """Backscattering coefficient b_b = b_w / 2 + b~_bp b_p [1/m]."""
    molecular_fraction: tuple[float, float, float]
    """b_w / b: the share of scattering with the molecular phase function [1]."""
    particle_backscatter_ratio: tuple[float, float, float]
    """b_bp / b_p of the particles [1] (0 when there are none)."""
    particle_g: tuple[float, float, float]
    """Henyey-Greenstein asymmetry of the particles matching that ratio [1]."""
    scattering_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """The factor k on the channel means of b and b_b that makes the RGB body the spectral
    one [1] (the phase functions keep their shape)."""
    molecular_anisotropy: float = MOLECULAR_PHASE_ANISOTROPY
    """The 0.835 of p_w(psi) ~ 1 + 0.835 cos^2 psi [1]."""

    @property
    def extinction(self) -> tuple[float, float, float]:
        """c = a + b [1/m]."""
        return tuple(a + b for a, b in zip(self.absorption, self.scattering, strict=True))

    @property
    def molecular_backscatter_share(self) -> np.ndarray:
        """s = (b_w / 2) / b_b: the share of backscattering by the water itself [1]."""
        b = np.asarray(self.scattering, dtype=np.float64)
        bb = np.asarray(self.backscattering, dtype=np.float64)
        mol = 0.5 * np.asarray(self.molecular_fraction, dtype=np.float64) * b
        return np.where(bb > 0.0, mol / np.maximum(bb, 1e-30), 1.0)

    @property
    def body_rrs(self) -> np.ndarray:
        """L_u(0-) / E_d(0-) [1/sr] of the optically deep body for the sun at the zenith,
        over the refracted views 0.7-1: `gordon_body_rrs` of the channels' u = b_b / (a +
        b_b) times `transport_gain` at cosine 1 (this medium's phase functions)."""
        a = np.asarray(self.absorption, dtype=np.float64)
        bb = np.asarray(self.backscattering, dtype=np.float64)
        u = np.where(a + bb > 0.0, bb / np.maximum(a + bb, 1e-30), 0.0)
        return gordon_body_rrs(u) * transport_gain(self.molecular_backscatter_share, 1.0)


@functools.lru_cache(maxsize=8)
def _band_weights(fit_depths: tuple[float, ...], key) -> tuple[np.ndarray, np.ndarray]:
    """(wavelength grid, (3, n) weights): daylight in water as each channel sees it.

    w_c(lambda) = max(rbar_c(lambda), 0) D65(lambda) Tbar(lambda), rbar = the linear-sRGB
    colour-matching functions (colour-science's XYZ -> sRGB matrix times the CIE 1931
    observer), Tbar the mean transmittance exp(-a d) over the depths the absorption is
    fitted on, normalised to sum 1 per channel.
    """
    grid, cmfs, d65 = _observer()
    wl, a = (np.asarray(x, dtype=np.float64) for x in key)
    a_grid = np.interp(grid, wl, a)
    tbar = np.exp(-np.outer(np.asarray(fit_depths), a_grid)).mean(axis=0)
    rbar = np.clip(cmfs @ xyz_to_linear_srgb_matrix().T, 0.0, None)  # (n, 3)
    w = (rbar * (d65 * tbar)[:, None]).T
    return grid, w / w.sum(axis=1, keepdims=True)


def band_average_rgb(wavelengths_nm, values, absorption=None,
                     fit_depths_m=DEFAULT_FIT_DEPTHS_M) -> np.ndarray:
    """Per-channel mean of a spectral coefficient, weighted by daylight in water.

    ``absorption``: the water's (wavelengths_nm, a [1/m]) that filters the daylight
    (default pure water). See `_band_weights`.
    """
    if absorption is None:
        absorption = (_POPE_FRY_WAVELENGTHS_NM, _POPE_FRY_1997)
    key = tuple(tuple(np.asarray(x, dtype=np.float64)) for x in absorption)
    depths = tuple(float(x) for x in np.asarray(fit_depths_m, dtype=np.float64))
    grid, w = _band_weights(depths, key)
    v = np.interp(grid, np.asarray(wavelengths_nm, dtype=np.float64),
                  np.asarray(values, dtype=np.float64))
    return w @ v


@functools.lru_cache(maxsize=16)
def _water_medium(chl: float, cdom_ratio: float, override: tuple | None) -> WaterMedium:
    grid = np.arange(SPECTRAL_RANGE_NM[0], SPECTRAL_RANGE_NM[1] + 0.5, SPECTRAL_STEP_NM)
    a, b, bb = water_iops_spectral(grid, chl, cdom_ratio)
    key = (tuple(grid), tuple(a))
    if override is not None:
        absorption = np.asarray(override, dtype=np.float64)
    elif chl == 0.0:  # pure sea water: exactly the pure-water fit
        absorption = effective_absorption_rgb()
    else:
        absorption = _effective_absorption(tuple(float(x) for x in DEFAULT_FIT_DEPTHS_M), key)
    medium = (grid, a)
    b_rgb = band_average_rgb(grid, b, medium)
    bb_rgb = band_average_rgb(grid, bb, medium)
    b_w = seawater_scattering(grid)
    bw_rgb = band_average_rgb(grid, b_w, medium)
    bbp_rgb = bb_rgb - 0.5 * bw_rgb
    bp_rgb = b_rgb - bw_rgb
    ratio = np.where(bp_rgb > 0.0, bbp_rgb / np.maximum(bp_rgb, 1e-30), 0.0)
    g = tuple(henyey_greenstein_g(r) if r > 0.0 else 0.0 for r in ratio)
    # The equivalent scattering is fitted against the constituents' own absorption fit,
    # so that the ``water.absorption`` override changes a alone (and the body with it).
    fitted = (effective_absorption_rgb() if chl == 0.0 else
              _effective_absorption(tuple(float(x) for x in DEFAULT_FIT_DEPTHS_M), key))
    share = np.where(bb_rgb > 0.0, 0.5 * bw_rgb / np.maximum(bb_rgb, 1e-30), 1.0)
    gain = transport_gain(share, 1.0)
    k = _equivalent_scattering(fitted, bb_rgb, _body_rrs_rgb(chl, cdom_ratio) / gain)
    as_t = lambda x: tuple(float(v) for v in x)  # noqa: E731
    return WaterMedium(
        chlorophyll=chl, absorption=as_t(absorption), scattering=as_t(k * b_rgb),
        backscattering=as_t(k * bb_rgb), molecular_fraction=as_t(bw_rgb / b_rgb),
        particle_backscatter_ratio=as_t(ratio), particle_g=g, scattering_scale=as_t(k),
    )


def _equivalent_scattering(a_rgb, bb_rgb, body_rgb) -> np.ndarray:
    """Per channel the k >= 0 with `gordon_body_rrs`(k b_b / (a + k b_b)) = ``body_rgb``
    (the spectral body over `transport_gain`; k leaves the backscatter share s alone):
    the u that Gordon's quadratic and Lee's return give it (`gordon_u`), then
    b_b' = u a / (1 - u). Jensen's inequality and the channel weights make the spectral
    body 22-28 % darker than Gordon's rrs of the channel means for clear water (Chl 0.05,
    G and B), within 3 % of it for Chl 0.3-5; the gain (0.80-0.93) then asks for more
    backscattering. The red of clear water's body lies outside the sRGB gamut (0 after
    clipping), so its k is 0."""
    a = np.asarray(a_rgb, dtype=np.float64)
    bb = np.asarray(bb_rgb, dtype=np.float64)
    u = gordon_u(np.asarray(body_rgb, dtype=np.float64))
    want = u * a / (1.0 - u)
    return np.where(bb > 0.0, want / np.maximum(bb, 1e-30), 0.0)


def water_medium(water_cfg) -> WaterMedium:
    """The `WaterMedium` of a ``water`` config section (``chlorophyll``, ``cdom_ratio``,
    ``absorption`` override): spectral IOPs (`water_iops_spectral`) made band-effective.

    Absorption: the single-exponential fit of the spectral transmittance over 0-10 m, as
    `effective_absorption_rgb` (exactly it for pure sea water); scattering and
    backscattering: the channel means of `band_average_rgb` times the per-channel
    ``scattering_scale`` that makes the RGB medium's body the spectral body (`WaterMedium`).
    """
    override = getattr(water_cfg, "absorption", None)
    key = None if override is None else tuple(float(x) for x in override)
    return _water_medium(_chlorophyll(getattr(water_cfg, "chlorophyll", 0.0)),
                         float(getattr(water_cfg, "cdom_ratio", 0.2)), key)


# ----------------------------------------------------------------------------- water body

# Below-surface remote-sensing reflectance of an optically deep body, Gordon, H. R. et al.
# (1988), "A semianalytic radiance model of ocean color", J. Geophys. Res. 93(D9),
# 10909-10924, eq. 2 with their Monte Carlo fit: rrs = L_u(0-) / E_d(0-) = l1 u + l2 u^2,
# u = b_b / (a + b_b), l1 = 0.0949, l2 = 0.0794 [1/sr].
GORDON_1988_L1 = 0.0949
"""Linear coefficient l1 of rrs(u) [1/sr] (Gordon et al. 1988)."""
GORDON_1988_L2 = 0.0794
"""Quadratic coefficient l2 of rrs(u) [1/sr] (Gordon et al. 1988)."""
# Above the surface: Lee, Z., Carder, K. L. and Arnone, R. A. (2002), "Deriving inherent
# optical properties from water color: a multiband quasi-analytical algorithm for optically
# deep waters", Applied Optics 41(27), 5755-5772, eq. 4: Rrs = 0.52 rrs / (1 - 1.7 rrs),
# 0.52 ~ the two interface transmittances over n^2 at near-nadir view, 1.7 rrs the upwelling
# light the surface reflects back down and that returns (internal reflection).
LEE_2002_INTERNAL_REFLECTION = 1.7
"""The 1.7 of Rrs = 0.52 rrs / (1 - 1.7 rrs) [sr] (Lee et al. 2002)."""
LEE_2002_TRANSMISSION = 0.52
"""The 0.52 of Rrs = 0.52 rrs / (1 - 1.7 rrs) [1] (Lee et al. 2002)."""


# The transport of *this* medium (molecular 1 + 0.835 cos^2 and Henyey-Greenstein particles
# of the backscattering ratio's g ~ 0.95) against Gordon's fit (made for measured ocean phase
# functions): L_u(0-) / E_d(0-) = gordon_body_rrs(u) (mu_i + 1) / (mu_i + mu_v) G(s, mu_i),
# G = (A0 + A1 s) (1 + (B0 + B1 (1 - s)) (1 - mu_i)), s the molecular share of b_b and mu_i
# the cosine of the light under water. Least-squares fit (tools/fit_water_body.py) to the
# independent Monte Carlo of tests/test_water_optics.py (`_mc_upwelling`, 300k photons)
# of the RGB media of Chl 0-3 mg/m^3 (G and B), refracted sun cosines 0.7-1, the mean over
# the refracted views 0.7-1 (the Snell window's centre): residuals within 5 % (the media
# made with these constants; a second pass moved the gain by < 2 %). HG's
# backscatter lobe is flat toward 180 degrees, so high suns send back less than Gordon's
# 0.0949 u and low suns more, the more so the more the particles backscatter.
TRANSPORT_A = (0.8230, 0.0951)
"""(A0, A1) of the zenith-sun gain A0 + A1 s [1] (fitted, see above)."""
TRANSPORT_B = (0.0267, 1.4261)
"""(B0, B1) of the sun-angle slope B0 + B1 (1 - s) [1] (fitted, see above)."""


def transport_gain(share, mu_i) -> np.ndarray:
    """G(s, mu_i) [1]: this medium's body over Gordon's with the path-length factor, for
    light arriving under water at cosine ``mu_i``, s = ``share`` the molecular share of
    backscattering (the fit above)."""
    s = np.clip(np.asarray(share, dtype=np.float64), 0.0, 1.0)
    a0, a1 = TRANSPORT_A
    b0, b1 = TRANSPORT_B
    return (a0 + a1 * s) * (1.0 + (b0 + b1 * (1.0 - s)) * (1.0 - float(mu_i)))


def body_gain(medium: WaterMedium, mu_i: float) -> np.ndarray:
    """Per channel G(s, mu_i) / G(s, 1) [1]: how the body of light arriving at cosine
    ``mu_i`` under water exceeds `WaterMedium.body_rrs` (the zenith sun's), beside the
    path-length factor."""
    s = medium.molecular_backscatter_share
    return transport_gain(s, mu_i) / transport_gain(s, 1.0)


def gordon_body_rrs(u) -> np.ndarray:
    """L_u(0-) / E_d(0-) [1/sr] of a deep body with u = b_b / (a + b_b) [1]: Gordon et al.'s
    (1988) rrs = 0.0949 u + 0.0794 u^2 with the returning light 1 / (1 - 1.7 rrs) of Lee
    et al. (2002)."""
    u = np.asarray(u, dtype=np.float64)
    rrs = GORDON_1988_L1 * u + GORDON_1988_L2 * u * u
    return rrs / (1.0 - LEE_2002_INTERNAL_REFLECTION * rrs)


def gordon_u(body_rrs) -> np.ndarray:
    """The inverse of `gordon_body_rrs`: the u in [0, 1) of a body L_u(0-) / E_d(0-) [1/sr]
    (rrs = x / (1 + 1.7 x), then the positive root of 0.0794 u^2 + 0.0949 u = rrs)."""
    x = np.asarray(body_rrs, dtype=np.float64)
    if np.any(x < 0.0) or np.any(x >= gordon_body_rrs(1.0)):
        raise ValueError(f"body rrs must be in [0, {float(gordon_body_rrs(1.0)):.4f}) /sr, got {x}")
    rrs = x / (1.0 + LEE_2002_INTERNAL_REFLECTION * x)
    l1, l2 = GORDON_1988_L1, GORDON_1988_L2
    return 2.0 * rrs / (l1 + np.sqrt(l1 * l1 + 4.0 * l2 * rrs))


def water_rrs_spectral(wavelengths_nm, chlorophyll: float, cdom_ratio: float = 0.2,
                       above: bool = False) -> np.ndarray:
    """Remote-sensing reflectance of optically deep Case 1 water [1/sr].

    ``above=False``: rrs = L_u(0-) / E_d(0-) just below the surface (Gordon et al. 1988);
    ``above=True``: Rrs = L_w / E_d(0+) above it (Lee et al. 2002's conversion), the
    quantity ocean-colour sensors and the bio-optical models' tables report.
    """
    a, _b, bb = water_iops_spectral(wavelengths_nm, chlorophyll, cdom_ratio)
    u = bb / (a + bb)
    rrs = GORDON_1988_L1 * u + GORDON_1988_L2 * u * u
    if above:
        return LEE_2002_TRANSMISSION * rrs / (1.0 - LEE_2002_INTERNAL_REFLECTION * rrs)
    return rrs


@functools.lru_cache(maxsize=16)
def _body_rrs_rgb(chl: float, cdom_ratio: float) -> np.ndarray:
    grid = np.arange(SPECTRAL_RANGE_NM[0], SPECTRAL_RANGE_NM[1] + 0.5, SPECTRAL_STEP_NM)
    rrs = water_rrs_spectral(grid, chl, cdom_ratio)
    # The light that the surface reflects back down and that returns (Lee et al. 2002),
    # kept below the surface: L_u(0-) = rrs E_d(0-) / (1 - 1.7 rrs).
    lu = rrs / (1.0 - LEE_2002_INTERNAL_REFLECTION * rrs)
    rgb = xyz_to_linear_srgb(spectra_to_xyz(grid, lu, illuminant="D65"))
    # Deep water's colour lies outside the sRGB gamut (red goes negative): clip at 0.
    return np.clip(rgb, 0.0, None)


def water_body_rrs_spectral_rgb(water_cfg) -> np.ndarray:
    """Linear-sRGB L_u(0-) / E_d(0-) [1/sr] of the optically deep body under daylight,
    computed spectrally.

    The spectrum rrs(lambda) / (1 - 1.7 rrs(lambda)) (`water_rrs_spectral`, Gordon et al.
    1988 and Lee et al. 2002) is a reflectance: integrated under D65 against the CIE 1931
    observer and turned into linear sRGB with colour-science (a white of 1 sr^-1 gives
    (1, 1, 1)). The ``water.absorption`` override does not enter (it is a per-channel
    coefficient, not a spectrum).
    """
    chl = _chlorophyll(getattr(water_cfg, "chlorophyll", 0.0))
    return _body_rrs_rgb(chl, float(getattr(water_cfg, "cdom_ratio", 0.2))).copy()


def water_body_rrs_rgb(water_cfg) -> np.ndarray:
    """L_u(0-) / E_d(0-) [1/sr] of the optically deep body, per linear-sRGB channel, as
    the renderer uses it: `WaterMedium.body_rrs` of `water_medium` (the RGB-equivalent
    medium's own body), which is `water_body_rrs_spectral_rgb` exactly unless
    ``water.absorption`` overrides the absorption (then the body follows the override).
    The renderer multiplies it by the irradiance that enters the water, the path-length
    factor and `body_gain`.
    """
    return water_medium(water_cfg).body_rrs


# ----------------------------------------------------------------------------- azimuth

# Single scattering of a collimated beam in a semi-infinite medium (Chandrasekhar 1960,
# Radiative Transfer, ch. I): the beam of irradiance E_0 on the horizontal, going down at
# cosine mu_s, sends up toward cosine mu_v the radiance L_1 = E_0 b p(psi) / (c (mu_s +
# mu_v)), psi the angle between the two. The fast body (`renderer._body`) models the
# azimuthal mean of the upwelling light (Gordon's rrs, the path-length factor, the fitted
# gain: all azimuth means) and adds this term's departure from its own azimuthal mean,
# b (p(psi) - <p>_phi) E_0 / (c' (mu_s + mu_v)), for both phase functions. The particles'
# Henyey-Greenstein lobe (g ~ 0.95-0.97) scatters 99 % of their light forward, which goes
# on nearly as if unscattered (with the plain c = a + b both terms are 5-7x weaker for
# Chl 1, where b_p / (a + b_b) ~ 7). For the particles' own structure c' is the quasi-
# single-scattering extinction a + b_b of Gordon, H. R. (1973), "Simple calculation of
# the diffuse reflectance of the ocean", Applied Optics 12(12), 2803-2804. The molecular
# p_w ~ 1 + k cos^2 psi is a P_2 structure, and small-angle scattering multiplies a beam's
# Legendre moment l by the phase function's, g^l for HG and 2k / (5 (3 + k)) for p_w's
# l = 2: its extinction is c_2 = a + b_w (1 - 2k / (5 (3 + k))) + b_p (1 - g^2) (between
# a + b_b and c: 0.097 /m against 0.070 and 0.55 for Chl 1's green). Against the
# independent Monte Carlo of the same medium (tests/test_water_optics.py, refracted sun
# and views 32 degrees from the nadir, 45 degree wedges) this is the structure of clear
# water (Chl 0.05: within 0.016 of the mean) and 28-55 % of Chl 1's, with its sign (green
# -0.058 against -0.106 toward the anti-solar point): multiple scattering's share, which
# grows with b_p / (a + b_b) (0.7 for Chl 0.05, 7 for Chl 1), is not modelled.
#
# HG's azimuthal mean is closed-form. With cos psi = -mu_s mu_v + sin_s sin_v cos phi,
# p_HG = (1 - g^2) / (4 pi (A - B cos phi)^(3/2)), A = 1 + g^2 + 2 g mu_s mu_v,
# B = 2 g sin_s sin_v, and (1 / pi) int_0^pi (A - B cos phi)^(-3/2) dphi
# = 2 E(m) / (pi (A - B) sqrt(A + B)), m = 2 B / (A + B) (Gradshteyn and Ryzhik 2.571.5),
# E the complete elliptic integral of the second kind, here by the polynomial of
# Abramowitz, M. and Stegun, I. A. (1964), Handbook of Mathematical Functions, 17.3.36
# (|error| <= 2e-8 for 0 <= m < 1). Below the surface both cosines lie inside Snell's
# window (<= 48.6 degrees from the vertical), so psi >= 83 degrees and m <= 0.9 here.
_AS_17_3_36_A = (0.44325141463, 0.06260601220, 0.04757383546, 0.01736506451)
_AS_17_3_36_B = (0.24998368310, 0.09200180037, 0.04069697526, 0.00526449639)
_E_A1, _E_A2, _E_A3, _E_A4 = (wp.constant(x) for x in _AS_17_3_36_A)
_E_B1, _E_B2, _E_B3, _E_B4 = (wp.constant(x) for x in _AS_17_3_36_B)


@wp.func
def elliptic_e(m: float):
    """Complete elliptic integral of the second kind E(m) = int_0^(pi/2) sqrt(1 - m sin^2)
    for 0 <= m < 1 (Abramowitz and Stegun 17.3.36, parameter m = k^2)."""
    m1 = wp.max(1.0 - m, 1.0e-12)
    a = 1.0 + m1 * (_E_A1 + m1 * (_E_A2 + m1 * (_E_A3 + m1 * _E_A4)))
    b = m1 * (_E_B1 + m1 * (_E_B2 + m1 * (_E_B3 + m1 * _E_B4)))
    return a - b * wp.log(m1)


@wp.func
def henyey_greenstein(g: float, cos_psi: float):
    """The Henyey-Greenstein phase function p(psi) of asymmetry g [1/sr]."""
    d = 1.0 + g * g - 2.0 * g * cos_psi
    return (1.0 - g * g) / (4.0 * wp.pi * d * wp.sqrt(d))


@wp.func
def henyey_greenstein_azimuth_mean(g: float, mu_s: float, mu_v: float):
    """<p_HG(psi)>_phi [1/sr]: HG's mean over the relative azimuth for a beam going down at
    cosine ``mu_s`` scattered up toward cosine ``mu_v`` (closed form, see above)."""
    sin_sv = wp.sqrt(wp.max((1.0 - mu_s * mu_s) * (1.0 - mu_v * mu_v), 0.0))
    a = 1.0 + g * g + 2.0 * g * mu_s * mu_v
    b = 2.0 * wp.abs(g) * sin_sv
    s = a + b
    return (1.0 - g * g) * elliptic_e(2.0 * b / s) / (2.0 * wp.pi * wp.pi * (a - b) * wp.sqrt(s))


@wp.func
def particle_azimuth_structure(g: wp.vec3, cos_psi: float,
                               mean: wp.array(dtype=wp.vec3), mu_v: float):
    """p_HG(psi) - <p_HG>_phi per channel [1/sr]: the particles' single scattering
    toward ``cos_psi`` less its mean over the azimuth (`renderer._body`), the mean read
    from `azimuth_mean_table`'s ``mean`` (linear in mu_v)."""
    x = wp.clamp(mu_v, 0.0, 1.0) * float(mean.shape[0] - 1)
    i = wp.min(int(x), mean.shape[0] - 2)
    m = wp.lerp(mean[i], mean[i + 1], x - float(i))
    return wp.vec3(henyey_greenstein(g[0], cos_psi) - m[0],
                   henyey_greenstein(g[1], cos_psi) - m[1],
                   henyey_greenstein(g[2], cos_psi) - m[2])


@wp.kernel
def _elliptic_e_kernel(m: wp.array(dtype=float), out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = elliptic_e(m[i])


@wp.kernel
def _hg_azimuth_mean_kernel(g: wp.array(dtype=float), mu_s: wp.array(dtype=float),
                            mu_v: wp.array(dtype=float), out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = henyey_greenstein_azimuth_mean(g[i], mu_s[i], mu_v[i])


@wp.kernel
def _azimuth_structure_kernel(g: wp.vec3, mean: wp.array(dtype=wp.vec3),
                              cos_psi: wp.array(dtype=float), mu_v: wp.array(dtype=float),
                              out: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    out[i] = particle_azimuth_structure(g, cos_psi[i], mean, mu_v[i])


def _launch(kernel, arrays, device):
    arrays = np.broadcast_arrays(*(np.asarray(x, dtype=np.float32) for x in arrays))
    n = arrays[0].size
    if n == 0:
        return np.zeros(arrays[0].shape)
    ins = [wp.array(x.ravel(), dtype=float, device=device) for x in arrays]
    out = wp.empty(n, dtype=float, device=device)
    wp.launch(kernel, dim=n, inputs=[*ins, out], device=device)
    return out.numpy().astype(np.float64).reshape(arrays[0].shape)


def elliptic_e_wp(m, device=None) -> np.ndarray:
    """`elliptic_e` evaluated by a kernel on ``device``, for arrays of m in [0, 1)."""
    return _launch(_elliptic_e_kernel, (m,), device)


AZIMUTH_MEAN_NODES = 65
"""Nodes of `azimuth_mean_table`, uniform in mu_v on [0, 1]: linear interpolation of
<p_HG>_phi between them is within 3.3e-4 of the closed form (g 0.9-0.97, mu_s 0.66-1;
tests/test_water_optics.py). As a table the 1080p frame's shading took 5 % less time
than with the three closed forms per pixel."""


def azimuth_mean_table(g, mu_s: float, device=None) -> np.ndarray:
    """<p_HG>_phi [1/sr] of each channel's asymmetry ``g`` (3,) for the refracted sun at
    cosine ``mu_s`` and views up at mu_v = j / (AZIMUTH_MEAN_NODES - 1): (nodes, 3)
    (`particle_azimuth_structure`'s table, `henyey_greenstein_azimuth_mean`)."""
    mu_v = np.linspace(0.0, 1.0, AZIMUTH_MEAN_NODES)
    g = np.asarray(g, dtype=np.float64).reshape(1, -1)
    return henyey_greenstein_azimuth_mean_wp(g, mu_s, mu_v[:, None], device)


def particle_azimuth_structure_wp(g, mean, cos_psi, mu_v, device=None) -> np.ndarray:
    """`particle_azimuth_structure` evaluated by a kernel on ``device``: per-channel
    asymmetries ``g`` (3,), an `azimuth_mean_table` ``mean``, and arrays of cos psi and
    mu_v (broadcast together) -> (..., 3) [1/sr]."""
    cos_psi, mu_v = np.broadcast_arrays(np.asarray(cos_psi, np.float32),
                                        np.asarray(mu_v, np.float32))
    out = wp.empty(cos_psi.size, dtype=wp.vec3, device=device)
    wp.launch(_azimuth_structure_kernel, dim=cos_psi.size,
              inputs=[wp.vec3(*np.asarray(g, np.float32)),
                      wp.array(np.asarray(mean, np.float32), dtype=wp.vec3, device=device),
                      wp.array(cos_psi.ravel(), dtype=float, device=device),
                      wp.array(mu_v.ravel(), dtype=float, device=device), out], device=device)
    return out.numpy().astype(np.float64).reshape(*cos_psi.shape, 3)


def henyey_greenstein_azimuth_mean_wp(g, mu_s, mu_v, device=None) -> np.ndarray:
    """`henyey_greenstein_azimuth_mean` evaluated by a kernel on ``device`` [1/sr]
    (arrays broadcast together)."""
    return _launch(_hg_azimuth_mean_kernel, (g, mu_s, mu_v), device)


def body_azimuth_amplitudes(medium: WaterMedium) -> tuple[np.ndarray, np.ndarray]:
    """(molecular, particle) per channel: the factors that turn the phase functions'
    departures from their azimuthal means into the body's azimuth structure over E_0 /
    (mu_s + mu_v) (`renderer._body`): b_w / c_2 x 3 k / (4 pi (3 + k)) [1/sr] (it
    multiplies cos^2 psi - <cos^2 psi>_phi, Morel 1974's p_w) and b_p / (a + b_b) [1] (it
    multiplies p_HG(psi) - <p_HG>_phi [1/sr]); a + b_b is Gordon's (1973) quasi-single-
    scattering extinction, c_2 that of p_w's P_2 structure (see above)."""
    a = np.asarray(medium.absorption, dtype=np.float64)
    b = np.asarray(medium.scattering, dtype=np.float64)
    bb = np.asarray(medium.backscattering, dtype=np.float64)
    f = np.asarray(medium.molecular_fraction, dtype=np.float64)
    g = np.asarray(medium.particle_g, dtype=np.float64)
    k = float(medium.molecular_anisotropy)
    b_w, b_p = f * b, (1.0 - f) * b
    c_2 = np.maximum(a + b_w * (1.0 - 2.0 * k / (5.0 * (3.0 + k))) + b_p * (1.0 - g * g), 1e-30)
    return b_w / c_2 * 3.0 * k / (4.0 * math.pi * (3.0 + k)), b_p / np.maximum(a + bb, 1e-30)
