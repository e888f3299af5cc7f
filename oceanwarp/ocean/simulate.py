"""The FFT ocean (Tessendorf): per-config amplitudes once, per-frame fields by Warp launches.

`OceanSimulation(cfg).frame(t)` returns an `OceanFrame` (see `frame.py`) whose arrays are
filled by Warp kernels only: no numpy and no host copies in the per-frame path, on any
Warp device. The host side (numpy, once per config) builds each cascade's initial
amplitudes h0(k) and frequencies w(k) from `spectrum.py`.

Conventions (all tested in tests/test_ocean.py)
-----------------------------------------------
Grid: cascade c is a square patch of side L_c with N x N samples, texel [c, iz, ix] at
x = ix L/N, z = iz L/N; wavenumbers k = 2 pi (nx, nz) / L with integer nx, nz in
[-N/2, N/2). Fields are synthesised as h(x) = sum_k h(k) e^{+i k.x} (inverse FFT with
scale 1, no 1/N^2).

Time: h(k, t) = h0(k) e^{-i w t} + conj(h0(-k)) e^{+i w t}. With the e^{+i k.x} synthesis
the h0(k) term is A cos(k.x - w t + phi): the energy put at wavenumber k travels along +k,
the direction the spectrum's wind blows toward. (Tessendorf's notes write e^{+i w t};
with our synthesis sign that would send every wave backwards.) w is the finite-depth
dispersion of `spectrum.dispersion`, the very w the spectrum used (never deep water when
a depth is set). With `ocean.loop_period` T > 0, w is rounded to the nearest multiple of
2 pi / T and time is reduced modulo T, so frame(t + T) equals frame(t).

Displacement: D(k) = +i lambda (k/|k|) h(k), i.e. Tessendorf's -i k/|k| h applied as
x - lambda D. For one wave A cos(theta) this is D = -lambda A k^ sin(theta): points
ahead of a crest move back toward it, so crests sharpen and troughs flatten
(corr(h, J) < 0 for lambda > 0). Slopes hx, hz = i k h. Derivatives of the displacement
(choppiness included, as `frame.py` wants): Dxx = -lambda kx^2/k h, Dzz = -lambda kz^2/k h,
Dxz = -lambda kx kz/k h, so J = (1 + Dxx)(1 + Dzz) - Dxz^2.

Random phases: each mode's two standard normals come from a splitmix64 hash of
(seed, cascade index, signed nx, signed nz), then Box-Muller, so they do not depend on
thread count, device or N (doubling N keeps every low-k mode bit for bit).
h0(k) = (xi_r + i xi_i)/sqrt(2) sqrt(Psi(k) dk^2 / 2), zero at k = 0, on the Nyquist row
and column, and outside the cascade's band; the expected spatial height variance is then
m0 = sum Psi dk^2.

Packing: the eight fields are real, so two share one complex transform (A + iB):
(Dx, h), (Dz, hx), (hz, Dxx), (Dzz, Dxz) -- the order of `vec8`, which makes the assemble
kernel a straight copy. One InverseFFT2D of batch 4 C does all cascades; its output is
left transposed, so the spectrum is written with kx along the rows and the result comes
out directly as [iz, ix].

Foam model (a pure function of t, so frames can be rendered in any order anywhere)
-------------------------------------------------------------------------------
    ramp(J)   = clamp((threshold - J) / softness, 0, 1)
    foam(t)   = max_{j=0..S} min(1, coverage exp(-(t - t_j)/decay) ramp(J(t_j)))
    t_j       = t - j window / S,  S = foam.window_samples  (t_0 = t is the frame itself)

i.e. each texel shows the freshest, strongest breaking seen in the last `window` seconds,
faded by its age. J(t_j) is evaluated exactly at the past times: per pair of past times
the three second-derivative fields of two times take 3 complex transforms (6 real fields),
one pass of a batch-3C FFT per pair. Foam is per cascade, from each cascade's own
Jacobian (`sampling.sample_foam` combines cascades as 1 - prod(1 - foam_c)). Because
each cascade holds only its band of the slopes, its J strays less from 1 than the summed
surface's would: thresholds around 0.6-0.7 give whitecaps in a gale (wind 25 m/s) and
none in light air, while 0.4 gives almost none even in a gale. Foam sits on the
undisplaced texel grid, like every other field, and is continuous in t (the sample
times slide with t).

Performance and determinism
---------------------------
On the CPU each Warp thread of the per-frame kernels handles a strip of 32 columns held
in `wp.types.vector(32)` values, so LLVM emits wide SIMD code (lanes = 1 on CUDA, same
source); per-mode constants are precomputed tables in the FFT's input layout. The phase
w t is formed in float64 and reduced to one turn before a branch-free float32 sin/cos,
so precision does not decay with t. Every launch is split into `threads` contiguous
blocks launched from Python threads (a CPU launch is a serial loop on one core and
releases the GIL); every output element is computed by the same code whatever the
split, so results are bit-identical for any thread count.
"""

import functools
import math
import os
from dataclasses import dataclass

import numpy as np
import warp as wp

from oceanwarp.ocean import sampling
from oceanwarp.ocean.frame import OceanFrame, vec8
from oceanwarp.util import parallel, warp_runtime

wp.set_module_options({"enable_backward": False})

PACKED_PLANES = 4
"""Complex transforms per cascade for the eight real fields."""
HISTORY_PLANES = 3
"""Complex transforms per pair of past times for the foam history (6 real fields)."""

TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------------------------------
# Host side, once per config: seeded normals, amplitudes, frequencies
# ---------------------------------------------------------------------------------------

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def _splitmix64(z: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser on uint64 arrays (wrapping arithmetic)."""
    z = (z + _GOLDEN).astype(np.uint64)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def _zigzag(n: np.ndarray) -> np.ndarray:
    n = np.asarray(n, dtype=np.int64)
    return ((n << np.int64(1)) ^ (n >> np.int64(63))).astype(np.uint64)


def mode_normals(seed: int, cascade: int, nx: np.ndarray, nz: np.ndarray):
    """Two independent standard normals per mode, from a hash of (seed, cascade, nx, nz).

    nx, nz are the signed integer wavenumber indices (k = 2 pi n / L). Returns
    (xi_r, xi_i) float64 arrays of the broadcast shape of nx and nz.
    """
    nx, nz = np.broadcast_arrays(np.asarray(nx, dtype=np.int64), np.asarray(nz, dtype=np.int64))
    with np.errstate(over="ignore"):
        base = _splitmix64(np.uint64(seed) ^ _splitmix64(np.uint64(cascade + 1)))
        key = _zigzag(nx) | (_zigzag(nz) << np.uint64(32))
        z1 = _splitmix64(base ^ key)
        z2 = _splitmix64(z1)
    scale = 2.0**-53
    u1 = ((z1 >> np.uint64(11)).astype(np.float64) + 1.0) * scale  # (0, 1]
    u2 = (z2 >> np.uint64(11)).astype(np.float64) * scale  # [0, 1)
    r = np.sqrt(-2.0 * np.log(u1))
    return r * np.cos(TWO_PI * u2), r * np.sin(TWO_PI * u2)


def wavenumber_grid(n: int, patch_size: float):
    """Centred integer indices and wavenumbers, arrays [iz, ix] with n = index - N/2."""
    m = np.arange(n, dtype=np.int64) - n // 2
    nz, nx = np.meshgrid(m, m, indexing="ij")
    dk = TWO_PI / patch_size
    return nx, nz, nx * dk, nz * dk


def _surface_tension(ocean) -> float:
    return float(ocean.surface_tension) if ocean.capillary else 0.0


def angular_frequency(ocean, k: np.ndarray) -> np.ndarray:
    """w(k) [rad/s] of the dispersion the spectrum uses, looped if a period is set; w(0) = 0."""
    from oceanwarp.ocean import spectrum

    k = np.asarray(k, dtype=np.float64)
    w = np.zeros_like(k)
    pos = k > 0
    w[pos] = spectrum.dispersion(k[pos], ocean.depth, ocean.gravity, _surface_tension(ocean))
    if ocean.loop_period > 0:
        w0 = TWO_PI / ocean.loop_period
        w = np.round(w / w0) * w0
    return w


def initial_amplitudes(ocean, seed: int, cascade: int, band, n: int | None = None,
                       psi: np.ndarray | None = None) -> np.ndarray:
    """h0(k) of one cascade, complex128 [iz, ix] in centred order (index - N/2 = n).

    `band` is (patch_size, k_min, k_max) from `spectrum.cascade_bands`. `psi` (the masked
    spectrum on this grid, from `band_spectrum`) may be passed to reuse it across seeds.
    """
    n = n or ocean.resolution
    patch_size = band[0]
    nx, nz, _, _ = wavenumber_grid(n, patch_size)
    if psi is None:
        psi = band_spectrum(ocean, n, band)
    xr, xi = mode_normals(seed, cascade, nx, nz)
    dk = TWO_PI / patch_size
    amp = np.sqrt(psi * dk * dk / 2.0) / math.sqrt(2.0)
    return amp * (xr + 1j * xi)


def band_spectrum(ocean, n: int, band) -> np.ndarray:
    """Psi(k) [m^4] on one cascade's grid, zero outside its band, at k = 0 and Nyquist."""
    from oceanwarp.ocean import spectrum

    patch_size, k_min, k_max = band
    nx, nz, kx, kz = wavenumber_grid(n, patch_size)
    k = np.hypot(kx, kz)
    keep = (k > 0) & (k >= k_min) & (k < k_max) & (nx > -n // 2) & (nz > -n // 2)
    psi = np.zeros((n, n), dtype=np.float64)
    if np.any(keep):
        psi[keep] = spectrum.wavenumber_spectrum(kx[keep], kz[keep], ocean)
    psi[~np.isfinite(psi)] = 0.0
    return np.maximum(psi, 0.0)


def _to_planes(centred: np.ndarray, rows_are_x: bool) -> np.ndarray:
    """[.., iz, ix] centred order -> FFT order, rows = kx when the FFT output is transposed."""
    out = np.fft.ifftshift(centred, axes=(-2, -1))
    return np.swapaxes(out, -1, -2) if rows_are_x else out


# ---------------------------------------------------------------------------------------
# Per-frame kernels, generated per lane width
# ---------------------------------------------------------------------------------------
#
# On the CPU one Warp thread handles a strip of `lanes` (32) adjacent columns held in
# wp.types.vector(lanes) values, so LLVM emits wide SIMD code; on CUDA lanes = 1 and
# the same code is scalar. Every per-mode table is stored in the FFT input layout
# [c, row, column] ("planes"), rows along kx when the FFT output comes out transposed.


@dataclass(frozen=True)
class _Kernels:
    lanes: int
    lane: type
    lane64: type
    evolve_spectrum: wp.Kernel
    evolve_jacobian_spectrum: wp.Kernel
    assemble_fields: wp.Kernel
    accumulate_foam_history: wp.Kernel


@functools.cache
def _kernels(lanes: int, rows_are_x: bool) -> _Kernels:
    """Build the per-frame kernels for strips of `lanes` columns per thread."""
    if lanes == 1:
        lane, lane64 = wp.float32, wp.float64
    else:
        lane = wp.types.vector(length=lanes, dtype=wp.float32)
        lane64 = wp.types.vector(length=lanes, dtype=wp.float64)
    module = f"oceanwarp.ocean.simulate.lanes{lanes}_{'x' if rows_are_x else 'z'}"
    Table = wp.array3d(dtype=lane)
    Table64 = wp.array3d(dtype=lane64)
    Plane = wp.array3d(dtype=lane)
    ROWS_ARE_X = bool(rows_are_x)
    LANES = lanes

    @wp.func(module=module)
    def mul(a: lane, b: lane) -> lane:
        """Lane-wise product."""
        if wp.static(LANES == 1):
            return a * b
        else:
            return wp.cw_mul(a, b)

    @wp.func(module=module)
    def rotation(freq: lane64, t: wp.float64):
        """(cos, sin) of the phase 2 pi freq t, lane-wise, for any t.

        The turns freq t are formed in float64 and reduced to [-1/2, 1/2] with the
        round-to-nearest trick (x + 1.5 2^52) - 1.5 2^52; then a quadrant split and
        Taylor polynomials on [-pi/4, pi/4] (error < 2e-7). Branch-free, so it vectorises.
        """
        turns = freq * t
        big = lane64(6755399441055744.0)
        x = lane(turns - ((turns + big) - big))
        big32 = lane(12582912.0)
        q = (x * 4.0 + big32) - big32
        th = (x - q * 0.25) * 6.283185307179586
        t2 = mul(th, th)
        one = lane(1.0)
        s = one - t2 * (1.0 / 72.0)
        s = one - mul(t2, s) * (1.0 / 42.0)
        s = one - mul(t2, s) * (1.0 / 20.0)
        s = one - mul(t2, s) * (1.0 / 6.0)
        s = mul(th, s)
        c = one - t2 * (1.0 / 90.0)
        c = one - mul(t2, c) * (1.0 / 56.0)
        c = one - mul(t2, c) * (1.0 / 30.0)
        c = one - mul(t2, c) * (1.0 / 12.0)
        c = one - mul(t2, c) * 0.5
        # rotate by q quarter turns, q in {-2..2}: exact small-integer formulas
        q2 = mul(q, q)
        cq = (lane(6.0) - q2 * 7.0 + mul(q2, q2)) * (1.0 / 6.0)
        sq = mul(q, lane(4.0) - q2) * (1.0 / 3.0)
        return mul(c, cq) - mul(s, sq), mul(s, cq) + mul(c, sq)

    @wp.func(module=module)
    def foam_ramp(J: lane, threshold: float, softness: float) -> lane:
        """0 where J >= threshold, 1 where J <= threshold - softness, linear between."""
        r = (lane(threshold) - J) * (1.0 / softness)
        return wp.min(wp.max(r, lane(0.0)), lane(1.0))

    @wp.func(module=module)
    def jacobian(dxx: lane, dzz: lane, dxz: lane) -> lane:
        return mul(lane(1.0) + dxx, lane(1.0) + dzz) - mul(dxz, dxz)

    @wp.func(module=module)
    def wavenumbers(krow: wp.array2d(dtype=float), kcol: wp.array2d(dtype=lane),
                    c: int, r: int, s: int):
        """(kx, kz) of a strip: one is the row's scalar, the other the columns' lanes."""
        if wp.static(ROWS_ARE_X):
            return lane(krow[c, r]), kcol[c, s]
        else:
            return kcol[c, s], lane(krow[c, r])

    @wp.func(module=module)
    def strip_unit(unit: int, strips: int, n: int):
        """(cascade, row, strip) of work unit `unit`: units run over strips, then rows
        of each cascade's n x n grid, then cascades."""
        row = unit // strips
        c = row // n
        return c, row - c * n, unit % strips

    @wp.kernel(enable_backward=False, module=module)
    def evolve_spectrum(
        u_re: Table, u_im: Table, v_re: Table, v_im: Table, freq: Table64, inv_k: Table,
        krow: wp.array2d(dtype=float), kcol: wp.array2d(dtype=lane),
        t: wp.float64, choppiness: float, first: int,
        re: Plane, im: Plane,
    ):
        """The 4 packed spectra per cascade at time t.

        h = a e^{-i w t} + b e^{+i w t} with a = h0(k), b = conj(h0(-k)), from the
        tables u = a + b, v = (Im a - Im b, Re a - Re b). Planes 4c..4c+3 hold
        (Dx + i h), (Dz + i hx), (hz + i Dxx), (Dzz + i Dxz).
        """
        c, r, s = strip_unit(wp.tid() + first, u_re.shape[2], u_re.shape[1])
        cs, sn = rotation(freq[c, r, s], t)
        hr = mul(u_re[c, r, s], cs) + mul(v_re[c, r, s], sn)
        hi = mul(u_im[c, r, s], cs) - mul(v_im[c, r, s], sn)
        kx, kz = wavenumbers(krow, kcol, c, r, s)
        ik = inv_k[c, r, s]
        lx = mul(kx, ik) * choppiness  # lambda kx / k
        lz = mul(kz, ik) * choppiness
        mxx = -mul(kx, lx)  # Dxx = mxx h
        mzz = -mul(kz, lz)
        mxz = -mul(kx, lz)
        b = 4 * c
        # P = A + iB: re = Re A - Im B, im = Im A + Re B, with i h = (-hi, hr).
        re[b, r, s] = -mul(lx, hi) - hi  # A = Dx = lx (i h), B = h
        im[b, r, s] = mul(lx, hr) + hr
        re[b + 1, r, s] = -mul(lz, hi) - mul(kx, hr)  # A = Dz, B = hx = kx (i h)
        im[b + 1, r, s] = mul(lz, hr) - mul(kx, hi)
        re[b + 2, r, s] = -mul(kz + mxx, hi)  # A = hz = kz (i h), B = Dxx = mxx h
        im[b + 2, r, s] = mul(kz + mxx, hr)
        re[b + 3, r, s] = mul(mzz, hr) - mul(mxz, hi)  # A = Dzz, B = Dxz
        im[b + 3, r, s] = mul(mzz, hi) + mul(mxz, hr)

    @wp.kernel(enable_backward=False, module=module)
    def evolve_jacobian_spectrum(
        u_re: Table, u_im: Table, v_re: Table, v_im: Table, freq: Table64, inv_k: Table,
        krow: wp.array2d(dtype=float), kcol: wp.array2d(dtype=lane),
        ta: wp.float64, tb: wp.float64, has_b: int, choppiness: float, first: int,
        re: Plane, im: Plane,
    ):
        """Packed spectra of Dxx, Dzz, Dxz at two past times ta and tb (b zero if has_b = 0).

        Planes 3c..3c+2 hold (Dxx_a + i Dzz_a), (Dxz_a + i Dxx_b), (Dzz_b + i Dxz_b).
        """
        c, r, s = strip_unit(wp.tid() + first, u_re.shape[2], u_re.shape[1])
        ur = u_re[c, r, s]
        ui = u_im[c, r, s]
        vr = v_re[c, r, s]
        vi = v_im[c, r, s]
        f = freq[c, r, s]
        kx, kz = wavenumbers(krow, kcol, c, r, s)
        ik = inv_k[c, r, s]
        lx = mul(kx, ik) * choppiness
        lz = mul(kz, ik) * choppiness
        mxx = -mul(kx, lx)
        mzz = -mul(kz, lz)
        mxz = -mul(kx, lz)
        cs, sn = rotation(f, ta)
        ar = mul(ur, cs) + mul(vr, sn)
        ai = mul(ui, cs) - mul(vi, sn)
        br = lane(0.0)
        bi = lane(0.0)
        if has_b != 0:
            cs, sn = rotation(f, tb)
            br = mul(ur, cs) + mul(vr, sn)
            bi = mul(ui, cs) - mul(vi, sn)
        p = 3 * c
        # (m_A h_a) + i (m_B h_b) with real multipliers: re = mA ar - mB bi, im = mA ai + mB br
        re[p, r, s] = mul(mxx, ar) - mul(mzz, ai)
        im[p, r, s] = mul(mxx, ai) + mul(mzz, ar)
        re[p + 1, r, s] = mul(mxz, ar) - mul(mxx, bi)
        im[p + 1, r, s] = mul(mxz, ai) + mul(mxx, br)
        re[p + 2, r, s] = mul(mzz, br) - mul(mxz, bi)
        im[p + 2, r, s] = mul(mzz, bi) + mul(mxz, br)

    @wp.kernel(enable_backward=False, module=module)
    def assemble_fields(
        out_re: Plane, out_im: Plane,
        threshold: float, softness: float, coverage: float, first: int,
        fields: wp.array3d(dtype=vec8), foam: Plane,
    ):
        """fields[c, iz, ix] from the 4 transforms (already in vec8 order); foam of the
        current Jacobian: min(1, coverage ramp(J)) (the age-0 term of the foam model)."""
        c, iz, s = strip_unit(wp.tid() + first, foam.shape[2], foam.shape[1])
        b = 4 * c
        dx = out_re[b, iz, s]
        h = out_im[b, iz, s]
        dz = out_re[b + 1, iz, s]
        hx = out_im[b + 1, iz, s]
        hz = out_re[b + 2, iz, s]
        dxx = out_im[b + 2, iz, s]
        dzz = out_re[b + 3, iz, s]
        dxz = out_im[b + 3, iz, s]
        if wp.static(LANES == 1):
            fields[c, iz, s] = vec8(dx, h, dz, hx, hz, dxx, dzz, dxz)
        else:
            x0 = s * LANES
            for j in range(wp.static(LANES)):
                fields[c, iz, x0 + j] = vec8(dx[j], h[j], dz[j], hx[j], hz[j], dxx[j],
                                             dzz[j], dxz[j])
        ramp = foam_ramp(jacobian(dxx, dzz, dxz), threshold, softness)
        foam[c, iz, s] = wp.min(ramp * coverage, lane(1.0))

    @wp.kernel(enable_backward=False, module=module)
    def accumulate_foam_history(
        hist_re: Plane, hist_im: Plane, weight_a: float, weight_b: float, has_b: int,
        threshold: float, softness: float, coverage: float, first: int, foam: Plane,
    ):
        """foam = max(foam, min(1, coverage weight ramp(J))) for two past times a and b."""
        c, iz, s = strip_unit(wp.tid() + first, foam.shape[2], foam.shape[1])
        p = 3 * c
        ja = jacobian(hist_re[p, iz, s], hist_im[p, iz, s], hist_re[p + 1, iz, s])
        f = wp.max(foam[c, iz, s],
                   wp.min(foam_ramp(ja, threshold, softness) * (coverage * weight_a),
                          lane(1.0)))
        if has_b != 0:
            jb = jacobian(hist_im[p + 1, iz, s], hist_re[p + 2, iz, s], hist_im[p + 2, iz, s])
            f = wp.max(f, wp.min(foam_ramp(jb, threshold, softness) * (coverage * weight_b),
                                 lane(1.0)))
        foam[c, iz, s] = f

    return _Kernels(lanes, lane, lane64, evolve_spectrum, evolve_jacobian_spectrum,
                    assemble_fields, accumulate_foam_history)


@dataclass
class _ModeTables:
    """Per-mode constants on the device, in the FFT input layout, as lane views."""

    u_re: wp.array
    u_im: wp.array
    v_re: wp.array
    v_im: wp.array
    freq: wp.array  # w / 2 pi [1/s], float64
    inv_k: wp.array  # 1/|k| [m], 0 at k = 0 and on the Nyquist row/column
    krow: wp.array  # (C, N) wavenumber of each row [rad/m]
    kcol: wp.array  # (C, N / lanes) lanes: wavenumber of each column [rad/m]

    def inputs(self) -> list:
        return [self.u_re, self.u_im, self.v_re, self.v_im, self.freq, self.inv_k,
                self.krow, self.kcol]


def _lane_view(array: wp.array, lanes: int, lane) -> wp.array:
    """View a float32 (.., m) array with m % lanes == 0 as (.., m / lanes) lane vectors."""
    if lanes == 1:
        return array
    shape = tuple(array.shape)
    return array.reshape(shape[:-1] + (shape[-1] // lanes, lanes)).view(lane)


# ---------------------------------------------------------------------------------------
# Thin launch wrappers: one per kernel, each taking device=; `first`/`count` select a
# block of work units (one unit = one row strip of `lanes` columns)
# ---------------------------------------------------------------------------------------


def _launch(kernel, count: int, inputs, device) -> None:
    if count > 0:
        wp.launch(kernel, dim=count, inputs=inputs, device=device)


def evolve_spectrum(kernels: _Kernels, tables: _ModeTables, t: float, choppiness: float,
                    re, im, first: int, count: int, *, device) -> None:
    """Packed spectra of the 8 fields at t [s] into the FFT input planes (lane views)."""
    _launch(kernels.evolve_spectrum, count,
            [*tables.inputs(), float(t), float(choppiness), int(first), re, im], device)


def evolve_jacobian_spectrum(kernels: _Kernels, tables: _ModeTables, ta: float, tb: float,
                             has_b: bool, choppiness: float, re, im, first: int, count: int,
                             *, device) -> None:
    """Packed spectra of Dxx, Dzz, Dxz at the past times ta, tb [s]."""
    _launch(kernels.evolve_jacobian_spectrum, count,
            [*tables.inputs(), float(ta), float(tb), int(bool(has_b)), float(choppiness),
             int(first), re, im], device)


def assemble_fields(kernels: _Kernels, out_re, out_im, foam_cfg, fields, foam, first: int,
                    count: int, *, device) -> None:
    """vec8 fields and the current-Jacobian foam from the transformed planes."""
    _launch(kernels.assemble_fields, count,
            [out_re, out_im, float(foam_cfg.threshold), float(foam_cfg.softness),
             float(foam_cfg.coverage), int(first), fields, foam], device)


def accumulate_foam_history(kernels: _Kernels, hist_re, hist_im, weight_a: float,
                            weight_b: float, has_b: bool, foam_cfg, foam, first: int,
                            count: int, *, device) -> None:
    """Fold the faded foam of two past times into `foam` (max)."""
    _launch(kernels.accumulate_foam_history, count,
            [hist_re, hist_im, float(weight_a), float(weight_b), int(bool(has_b)),
             float(foam_cfg.threshold), float(foam_cfg.softness), float(foam_cfg.coverage),
             int(first), foam], device)


# ---------------------------------------------------------------------------------------
# Host queries over frames
# ---------------------------------------------------------------------------------------


def sample_grid(frame: OceanFrame, xs, zs) -> np.ndarray:
    """Displaced positions (x + Dx, h, z + Dz) [m], summed over cascades, of *undisplaced*
    world points (xs, zs) (broadcast together): `sampling.displaced_at`, the one bilinear
    sampler of frames, under the name its callers import from here. float64, shape
    broadcast(xs, zs).shape + (3,)."""
    return sampling.displaced_at(frame, xs, zs)


# ---------------------------------------------------------------------------------------
# The simulation
# ---------------------------------------------------------------------------------------


def _slope_variance_table(ocean, patch_sizes, resolution) -> tuple[tuple[float, float], ...]:
    """(k, slope variance of the continuous spectrum above k), k from the first patch's
    fundamental to 4x the finest Nyquist, 3 values per octave."""
    from oceanwarp.ocean import spectrum

    k_lo = TWO_PI / patch_sizes[0]
    k_hi = 4.0 * math.pi * resolution / patch_sizes[-1]
    count = max(2, int(round(3 * math.log2(k_hi / k_lo))) + 1)
    ks = np.geomspace(k_lo, k_hi, count)
    var = np.asarray(spectrum.slope_variance_above(ocean, ks), dtype=np.float64)
    return tuple((float(k), float(v)) for k, v in zip(ks, var, strict=True))


SLOPE_COV_PER_DECADE = 300
"""Wavenumbers per decade of the slope covariance quadrature [1/decade]."""
SLOPE_COV_DIRECTIONS = 180
"""Directions of k in the slope covariance quadrature (periodic: exact for the spreading's
smooth harmonics) [1]."""


def slope_covariance_above(ocean, k_values) -> np.ndarray:
    """Per-axis slope statistics [1] of the modes with k < |k'| < k_max: (var_xx, var_zz,
    cov_xz) = int (kx^2, kz^2, kx kz) Psi(kx, kz) dkx dkz over the directional spectrum
    (`spectrum.wavenumber_spectrum`: wind sea, its spreading and against-wind factor,
    swell), in world x and z, shape (len(k_values), 3). Up-wind and cross-wind variances
    as Cox and Munk (1954) measured them; their sum is `spectrum.slope_variance_above`
    (the same upper end k_max, the gravity-capillary crossover, or 100 times it with
    ocean.capillary). Polar quadrature: trapezoid in ln k (SLOPE_COV_PER_DECADE) and the
    periodic rule in direction (SLOPE_COV_DIRECTIONS)."""
    from oceanwarp.ocean import spectrum

    kv = np.atleast_1d(np.asarray(k_values, dtype=np.float64))
    out = np.zeros((kv.size, 3))
    total = spectrum.slope_variance_above(ocean, np.array([max(kv.min(), 1e-6)]))
    if float(np.asarray(total).reshape(-1)[0]) <= 0.0:
        return out
    st = float(ocean.surface_tension) or spectrum.SURFACE_TENSION_WATER
    k_max = math.sqrt(ocean.gravity / st) * (100.0 if ocean.capillary else 1.0)
    k_lo = max(min(float(kv.min()), k_max / 10.0), 1e-6)
    count = max(2, int(math.ceil(SLOPE_COV_PER_DECADE * math.log10(k_max / k_lo))) + 1)
    k = np.geomspace(k_lo, k_max, count)
    theta = np.arange(SLOPE_COV_DIRECTIONS) * (2.0 * math.pi / SLOPE_COV_DIRECTIONS)
    c, s = np.cos(theta), np.sin(theta)
    kx = k[:, None] * c[None, :]
    kz = k[:, None] * s[None, :]
    psi = np.asarray(spectrum.wavenumber_spectrum(kx, kz, ocean), dtype=np.float64)
    dtheta = 2.0 * math.pi / SLOPE_COV_DIRECTIONS
    # dkx dkz = k dk dtheta = k^2 dln(k) dtheta; the slope weights add k^2.
    k4 = (k**4)[:, None] * psi * dtheta
    y = np.stack([(k4 * c * c).sum(1), (k4 * s * s).sum(1), (k4 * c * s).sum(1)], axis=-1)
    du = np.diff(np.log(k))[:, None]
    seg = 0.5 * (y[1:] + y[:-1]) * du
    above = np.concatenate([np.cumsum(seg[::-1], axis=0)[::-1], np.zeros((1, 3))])
    lk = np.log(np.clip(kv, k[0], k[-1]))
    for j in range(3):
        out[:, j] = np.interp(lk, np.log(k), above[:, j])
    out[kv >= k_max] = 0.0
    return out


def _slope_covariance_table(ocean, patch_sizes,
                            resolution) -> tuple[tuple[float, float, float, float], ...]:
    """(k, var_xx, var_zz, cov_xz of the slopes above k) on `_slope_variance_table`'s k."""
    ks = np.array([k for k, _ in _slope_variance_table(ocean, patch_sizes, resolution)])
    cov = slope_covariance_above(ocean, ks)
    return tuple((float(k), float(a), float(b), float(c))
                 for k, (a, b, c) in zip(ks, cov, strict=True))


class OceanSimulation:
    """Tessendorf FFT ocean of a validated `Config`: allocate once, `frame(t)` per frame.

    Args:
        cfg: validated `oceanwarp.schema.Config` (uses `cfg.seed` and `cfg.ocean`).
        device: Warp device ("cpu", "cuda", "cuda:N").
        threads: CPU threads that launch blocks of each kernel and of the FFT
            (default: all cores); ignored on CUDA; results are bit-identical for any value.
        lanes: columns per Warp thread of the per-frame kernels (default: the FFT's, 32
            on the CPU, 1 on CUDA); lanes=1 runs CUDA's scalar code path on the CPU.

    The arrays of a returned `OceanFrame` are this simulation's own buffers: the next
    `frame()` call overwrites them (`wp.clone` them to keep a frame). Heights and points
    of a frame are queried with `oceanwarp.ocean.sampling` (`heights_at`, `surface_at`,
    `displaced_at`).
    """

    def __init__(self, cfg, device: str = "cpu", threads: int | None = None,
                 lanes: int | None = None):
        warp_runtime.init()
        from oceanwarp.ocean import spectrum
        from oceanwarp.ocean.fft import InverseFFT2D

        self.cfg = cfg
        self.ocean = ocean = cfg.ocean
        self.seed = int(cfg.seed)
        self.device = wp.get_device(device)
        self.threads = int(threads or os.cpu_count() or 1)
        self.n = n = int(ocean.resolution)
        bands = list(spectrum.cascade_bands(ocean))[: ocean.cascades]
        self.bands = tuple((float(L), float(a), float(b)) for L, a, b in bands)
        self.cascades = C = len(self.bands)
        self.patch_sizes = tuple(b[0] for b in self.bands)
        self.period = float(ocean.loop_period)

        # Transforms: 4 per cascade for the frame, 3 per cascade per pair of past times.
        self._fft = InverseFFT2D(n, batch=PACKED_PLANES * C, device=self.device, scale=1.0,
                                 threads=self.threads)
        self.rows_are_x = bool(self._fft.transposed_output)
        self.lanes = lanes = int(lanes or getattr(self._fft, "lanes", 1))
        if n % lanes or self._fft.re.shape[2] % lanes:
            raise ValueError(f"lanes={lanes} must divide N={n} and the FFT's row pitch")
        self._k = _kernels(lanes, self.rows_are_x)
        self._units = C * n * (n // lanes)
        lane = self._k.lane
        self._in = [_lane_view(a, lanes, lane) for a in (self._fft.re, self._fft.im)]
        self._out = [_lane_view(a, lanes, lane) for a in (self._fft.out_re, self._fft.out_im)]
        foam_cfg = ocean.foam
        samples = int(foam_cfg.window_samples) if foam_cfg.window > 0 else 0
        self.history_samples = samples
        self.history_dt = foam_cfg.window / samples if samples else 0.0
        self._hist = None
        if samples:
            self._hist = InverseFFT2D(n, batch=HISTORY_PLANES * C, device=self.device,
                                      scale=1.0, threads=self.threads)
            self._hist_in = [_lane_view(a, lanes, lane) for a in (self._hist.re, self._hist.im)]
            self._hist_out = [_lane_view(a, lanes, lane)
                              for a in (self._hist.out_re, self._hist.out_im)]
        self._split = parallel.Splitter(self.device, self.threads, "ocean")

        # Host side, once: frequencies, wavenumbers and amplitudes (float64 -> float32).
        omega = np.zeros((C, n, n), dtype=np.float64)
        inv_k = np.zeros((C, n, n), dtype=np.float64)
        krow = np.zeros((C, n), dtype=np.float64)
        kcol = np.zeros((C, n), dtype=np.float64)
        h0 = np.zeros((C, n, n), dtype=np.complex128)
        signed = np.fft.fftfreq(n, 1.0 / n)  # FFT order -> signed index
        for c, band in enumerate(self.bands):
            nx, nz, kx, kz = wavenumber_grid(n, band[0])
            k = np.hypot(kx, kz)
            omega[c] = angular_frequency(ocean, k)
            resolved = (k > 0) & (nx > -n // 2) & (nz > -n // 2)
            inv_k[c][resolved] = 1.0 / k[resolved]
            h0[c] = initial_amplitudes(ocean, self.seed, c, band, n)
            krow[c] = kcol[c] = signed * (TWO_PI / band[0])
        self._omega_host = omega
        f32 = np.float32
        self._tables = _ModeTables(
            u_re=self._table(np.zeros((C, n, n), f32)),
            u_im=self._table(np.zeros((C, n, n), f32)),
            v_re=self._table(np.zeros((C, n, n), f32)),
            v_im=self._table(np.zeros((C, n, n), f32)),
            freq=self._table(_to_planes(omega, self.rows_are_x) / TWO_PI, np.float64),
            inv_k=self._table(_to_planes(inv_k, self.rows_are_x).astype(f32)),
            krow=wp.array(krow.astype(f32), dtype=float, device=self.device),
            kcol=self._table(kcol.astype(f32)),
        )
        self.set_amplitudes(h0)

        self.fields = wp.zeros((C, n, n), dtype=vec8, device=self.device)
        self.foam = wp.zeros((C, n, n), dtype=float, device=self.device)
        self._foam_lanes = _lane_view(self.foam, lanes, lane)
        self.unresolved_slope_variance = _slope_variance_table(ocean, self.patch_sizes, n)
        self.unresolved_slope_covariance = _slope_covariance_table(ocean, self.patch_sizes, n)

    def _table(self, host: np.ndarray, dtype=np.float32) -> wp.array:
        """A device table (.., m) -> (.., m / lanes) lane vectors."""
        host = np.ascontiguousarray(host, dtype=dtype)
        lanes = self.lanes
        lane = self._k.lane if dtype == np.float32 else self._k.lane64
        if lanes > 1:
            host = host.reshape(host.shape[:-1] + (host.shape[-1] // lanes, lanes))
        return wp.array(host, dtype=lane, device=self.device)

    # ------------------------------------------------------------------ amplitudes

    def set_amplitudes(self, h0: np.ndarray) -> None:
        """Replace h0(k): complex (C, N, N) [c, iz, ix] in centred order (index - N/2 = n).

        For tests and custom spectra; the usual h0 is built from the config. k = 0 and
        the Nyquist row and column are zeroed.
        """
        h0 = np.array(h0, dtype=np.complex128)
        if h0.shape != (self.cascades, self.n, self.n):
            raise ValueError(f"expected shape {(self.cascades, self.n, self.n)}, got {h0.shape}")
        h0[:, 0, :] = 0.0
        h0[:, :, 0] = 0.0
        h0[:, self.n // 2, self.n // 2] = 0.0
        self._h0_host = h0
        a = _to_planes(h0, self.rows_are_x)  # FFT order: index m is wavenumber index m
        a_neg = np.roll(a[:, ::-1, ::-1], 1, axis=(1, 2))  # h0(-k)
        b = np.conj(a_neg)
        t = self._tables
        t.u_re.assign(self._table((a.real + b.real).astype(np.float32)))
        t.u_im.assign(self._table((a.imag + b.imag).astype(np.float32)))
        t.v_re.assign(self._table((a.imag - b.imag).astype(np.float32)))
        t.v_im.assign(self._table((a.real - b.real).astype(np.float32)))

    def amplitudes(self) -> np.ndarray:
        """h0(k) as complex64 (C, N, N) [c, iz, ix] in centred order."""
        return self._h0_host.astype(np.complex64)

    def angular_frequencies(self) -> np.ndarray:
        """w(k) [rad/s] (C, N, N) [c, iz, ix] in centred order."""
        return self._omega_host.copy()

    # ------------------------------------------------------------------ per frame

    def _reduce(self, t: float) -> float:
        return t % self.period if self.period > 0 else t

    def _compute_fields(self, t: float) -> None:
        k, dev, tables = self._k, self.device, self._tables
        te = self._reduce(t)
        lam = self.ocean.choppiness
        re, im = self._in
        self._split(lambda first, count: evolve_spectrum(
            k, tables, te, lam, re, im, first, count, device=dev), self._units)
        self._fft.execute()
        out_re, out_im = self._out
        foam_cfg = self.ocean.foam
        self._split(lambda first, count: assemble_fields(
            k, out_re, out_im, foam_cfg, self.fields, self._foam_lanes, first, count,
            device=dev), self._units)

    def _foam_history(self, t: float) -> None:
        k, dev, tables = self._k, self.device, self._tables
        samples, dt = self.history_samples, self.history_dt
        foam_cfg = self.ocean.foam
        lam = self.ocean.choppiness
        re, im = self._hist_in
        out_re, out_im = self._hist_out
        for pair in range((samples + 1) // 2):
            ja, jb = 2 * pair + 1, 2 * pair + 2
            ta, tb = self._reduce(t - ja * dt), self._reduce(t - jb * dt)
            has_b = jb <= samples
            wa = math.exp(-ja * dt / foam_cfg.decay)
            wb = math.exp(-jb * dt / foam_cfg.decay)
            self._split(lambda first, count, ta=ta, tb=tb, has_b=has_b:
                        evolve_jacobian_spectrum(k, tables, ta, tb, has_b, lam, re, im,
                                                 first, count, device=dev), self._units)
            self._hist.execute()
            self._split(lambda first, count, wa=wa, wb=wb, has_b=has_b:
                        accumulate_foam_history(k, out_re, out_im, wa, wb, has_b, foam_cfg,
                                                self._foam_lanes, first, count, device=dev),
                        self._units)

    def frame(self, t: float, history: bool = True) -> OceanFrame:
        """The ocean at time t [s]: fields and foam of every cascade (Warp launches only).

        `history=False` skips the foam history: foam then comes from the current
        Jacobian only (cheaper; not the documented foam model).
        """
        t = float(t)
        self._compute_fields(t)
        if history and self.history_samples:
            self._foam_history(t)
        return OceanFrame(time=t, patch_sizes=self.patch_sizes, fields=self.fields,
                          foam=self.foam,
                          unresolved_slope_variance=self.unresolved_slope_variance,
                          unresolved_slope_covariance=self.unresolved_slope_covariance)

    # ------------------------------------------------------------------ debugging

    def packed_spectra(self, t: float) -> np.ndarray:
        """The 4 packed spectra per cascade at t, complex64 (C, 4, N, N) in standard FFT
        order [mz, mx] (numpy.fft.ifft2(P) * N^2 is then [iz, ix]). Debug and tests only."""
        re, im = self._in
        k, dev, tables = self._k, self.device, self._tables
        te = self._reduce(float(t))
        evolve_spectrum(k, tables, te, self.ocean.choppiness, re, im, 0, self._units,
                        device=dev)
        n = self.n
        planes = (self._fft.re.numpy()[:, :, :n] + 1j * self._fft.im.numpy()[:, :, :n])
        planes = planes.reshape(self.cascades, PACKED_PLANES, n, n)
        if self.rows_are_x:
            planes = np.swapaxes(planes, -1, -2)
        return np.ascontiguousarray(planes, dtype=np.complex64)


def make_ocean(cfg, device: str = "cpu", threads: int | None = None):
    """The wave source of `cfg.ocean.model`: OceanSimulation (fft) or NoiseOcean (noise)."""
    model = getattr(cfg.ocean.model, "value", cfg.ocean.model)
    if model == "noise":
        from oceanwarp.ocean.noise import NoiseOcean

        return NoiseOcean(cfg, device=device, threads=threads)
    return OceanSimulation(cfg, device=device, threads=threads)
