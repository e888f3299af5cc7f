"""Host-side bounds of a frame's surface for the march (`oceanwarp.render.march`).

Per cascade: the height extremes (the march's slab), the RMS slope, and a curvature
bound -- the largest change of the displaced surface's world slope per metre between
neighbouring texels, which bounds how fast a ray's gap can close beyond its tangent.
For the first cascade, per `FieldPyramid` level, the far field's LOD tables: the largest
height difference of the filtered level to level 0 and the level's own curvature bound
(a ray that may pass a few pixel footprints into crests steps by the coarsest level
within that allowance). The kernels reduce on the device; `surface_bounds` reads the
per-row results back once and returns a `SurfaceBounds`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from oceanwarp.ocean.frame import F_DX, F_DXX, F_DXZ, F_DZ, F_DZZ, F_H, F_HX, F_HZ, OceanFrame
from oceanwarp.ocean.frame import vec8 as Vec8
from oceanwarp.ocean.sampling import FieldPyramid, patch_vector, sample_pyramid

wp.set_module_options({"enable_backward": False})

MAX_LOD = 16
"""Pyramid levels the LOD tables hold (a `LodVec`)."""
LodVec = wp.types.vector(length=MAX_LOD, dtype=wp.float32)
LOD_MARGIN = 1.1
"""Safety factor on the tabulated level residuals and curvatures (sampled maxima) [1]."""
BOUNDS_CHUNK = 16
"""Texels of a row that one thread of the bounds kernels reduces on CUDA: (cascade, row,
chunk) threads keep a GPU busy (one thread per row left an H100 at 2.7 ms for N = 512).
On the CPU a thread takes a whole row (fewer atomics; a launch is one serial loop)."""


@dataclass(frozen=True)
class SurfaceBounds:
    """Extremes of a frame's cascades (host side)."""

    h_min: np.ndarray
    """Per cascade minimum height [m]."""
    h_max: np.ndarray
    """Per cascade maximum height [m]."""
    slope_rms: np.ndarray
    """Per cascade RMS slope of the displaced surface [1]."""
    curvature: np.ndarray
    """Per cascade largest change of the displaced surface's slope per metre [1/m], between
    neighbouring texels: the curvature bound of the (bilinear) surface the march sees."""
    lod_residual: np.ndarray | None = None
    """First cascade, per `FieldPyramid` level: largest height difference to level 0 [m]."""
    lod_curvature: np.ndarray | None = None
    """First cascade, per level: curvature bound of that filtered surface [1/m]."""

    def slab(self, cascades: int) -> tuple[float, float]:
        """[h_min, h_max] of the sum of the first ``cascades`` cascades [m]."""
        lo = float(np.sum(self.h_min[:cascades]))
        hi = float(np.sum(self.h_max[:cascades]))
        pad = 1e-4 * max(1.0, hi - lo)
        return lo - pad, hi + pad


@wp.func
def squared_slope(s: Vec8):
    """Squared slope |grad H|^2 of the displaced surface of a sample, from its tangents."""
    tx = wp.vec3(1.0 + s[F_DXX], s[F_HX], s[F_DXZ])
    tz = wp.vec3(s[F_DXZ], s[F_HZ], 1.0 + s[F_DZZ])
    n = wp.cross(tz, tx)
    ny2 = wp.max(n[1] * n[1], 1.0e-12)
    return (n[0] * n[0] + n[2] * n[2]) / ny2


@wp.func
def world_gradient(s: Vec8):
    """World-space gradient (dH/dx, dH/dz) of the displaced surface at a sample."""
    a = 1.0 + s[F_DXX]
    b = s[F_DXZ]
    d = 1.0 + s[F_DZZ]
    det = a * d - b * b
    inv = 1.0 / wp.where(wp.abs(det) > 1.0e-3, det, 1.0e-3)
    return wp.vec2((d * s[F_HX] - b * s[F_HZ]) * inv, (a * s[F_HZ] - b * s[F_HX]) * inv)


@wp.kernel
def cascade_row_extremes(fields: wp.array3d(dtype=Vec8), patches: wp.vec4, chunk: int,
                         out: wp.array2d(dtype=float)):
    """Per (cascade, row, chunk of columns): min h, max h, sum of squared slopes, largest
    slope change per metre, combined per row by atomics into ``out`` (from
    `reset_row_extremes`)."""
    c, j, k = wp.tid()
    n = fields.shape[2]
    texel = patches[c] / float(n)
    jn = wp.where(j + 1 < n, j + 1, 0)
    lo = wp.float32(1.0e30)
    hi = wp.float32(-1.0e30)
    s2 = wp.float32(0.0)
    kappa = wp.float32(0.0)
    i0 = k * chunk
    s = fields[c, j, i0]
    g = world_gradient(s)
    for i in range(i0, wp.min((k + 1) * chunk, n)):
        lo = wp.min(lo, s[F_H])
        hi = wp.max(hi, s[F_H])
        s2 += squared_slope(s)
        # The next texel along the row (the patch wraps) is the next iteration's own: its
        # sample and gradient are carried over instead of read and computed again.
        sx = fields[c, j, wp.where(i + 1 < n, i + 1, 0)]
        gx = world_gradient(sx)
        sz = fields[c, jn, i]
        # World distance to the neighbours' displaced positions (the patch wraps).
        lx = wp.length(wp.vec2(texel + sx[F_DX] - s[F_DX], sx[F_DZ] - s[F_DZ]))
        lz = wp.length(wp.vec2(sz[F_DX] - s[F_DX], texel + sz[F_DZ] - s[F_DZ]))
        kx = wp.length(gx - g) / wp.max(lx, 1.0e-6)
        kz = wp.length(world_gradient(sz) - g) / wp.max(lz, 1.0e-6)
        kappa = wp.max(kappa, wp.max(kx, kz))
        s = sx
        g = gx
    # The chunks of a row meet in its output row (min and max are exact in any order).
    row = c * n + j
    wp.atomic_min(out, row, 0, lo)
    wp.atomic_max(out, row, 1, hi)
    wp.atomic_add(out, row, 2, s2)
    wp.atomic_max(out, row, 3, kappa)


@wp.kernel
def reset_row_extremes(out: wp.array2d(dtype=float)):
    """The neutral elements of `cascade_row_extremes`' reductions."""
    i = wp.tid()
    out[i, 0] = 1.0e30
    out[i, 1] = -1.0e30
    out[i, 2] = 0.0
    out[i, 3] = 0.0


@wp.kernel
def level_residual_curvature(data: wp.array(dtype=Vec8), offsets: wp.array(dtype=wp.int32),
                             n: int, levels: int, patch: float, chunks: int,
                             out: wp.array3d(dtype=float)):
    """Per (level, row of level 0, chunk of columns) of the first cascade's pyramid:
    largest height residual of the level to level 0, and that level's curvature bound.

    The residual is sampled on every second texel of every second row of level 0.
    """
    lv, j, k = wp.tid()
    texel0 = patch / float(n)
    e = wp.float32(0.0)
    if (j & 1) == 0:
        span = (n + chunks - 1) // chunks
        i0 = k * span
        for i in range(i0 + (i0 & 1), wp.min((k + 1) * span, n), 2):  # the even texels
            h0 = data[offsets[0] + j * n + i][F_H]
            hl = sample_pyramid(data, offsets, n, levels, 0, patch, float(i) * texel0,
                                float(j) * texel0, float(lv))[F_H]
            e = wp.max(e, wp.abs(h0 - hl))
    kappa = wp.float32(0.0)
    nl = n >> lv
    if j < nl and k * ((nl + chunks - 1) // chunks) < nl:
        base = offsets[lv]
        texel = patch / float(nl)
        jn = wp.where(j + 1 < nl, j + 1, 0)
        span_l = (nl + chunks - 1) // chunks
        i0 = k * span_l
        g = world_gradient(data[base + j * nl + i0])
        for i in range(i0, wp.min((k + 1) * span_l, nl)):
            # The next texel's gradient is the next iteration's own (carried over).
            gx = world_gradient(data[base + j * nl + wp.where(i + 1 < nl, i + 1, 0)])
            kx = wp.length(gx - g)
            kz = wp.length(world_gradient(data[base + jn * nl + i]) - g)
            kappa = wp.max(kappa, wp.max(kx, kz) / texel)
            g = gx
    wp.atomic_max(out, lv, j, 0, e)  # out starts at 0 and both are >= 0
    wp.atomic_max(out, lv, j, 1, kappa)


def surface_bounds(frame: OceanFrame, pyramid: FieldPyramid | None = None,
                   chunk: int | None = None) -> SurfaceBounds:
    """Per-cascade height extremes, RMS slopes and curvature bounds of ``frame``.

    With the frame's ``pyramid`` (already updated) it also tabulates, for the first cascade,
    the residual and the curvature of every filtered level (relaxed far-field steps).
    ``chunk``: texels per thread (default `BOUNDS_CHUNK` on CUDA, a whole row on the CPU);
    the tables do not depend on it.
    """
    c, n = frame.fields.shape[0], frame.fields.shape[1]
    if chunk is None:
        chunk = BOUNDS_CHUNK if frame.fields.device.is_cuda else n
    chunk = max(1, min(int(chunk), n))
    chunks = (n + chunk - 1) // chunk
    # Per-row results, small to read back (a pageable copy of per-chunk partials took
    # 7 ms on an H200).
    rows = wp.empty((c * n, 4), dtype=float, device=frame.device)
    wp.launch(reset_row_extremes, dim=c * n, inputs=[rows], device=frame.device)
    wp.launch(cascade_row_extremes, dim=(c, n, chunks),
              inputs=[frame.fields, patch_vector(frame), chunk, rows], device=frame.device)
    lod = None
    if pyramid is not None:
        levels = min(pyramid.levels, MAX_LOD)
        lod = wp.zeros((levels, n, 2), dtype=float, device=frame.device)
        wp.launch(level_residual_curvature, dim=(levels, n, chunks),
                  inputs=[pyramid.data, pyramid.offsets, n, pyramid.levels,
                          float(frame.patch_sizes[0]), chunks, lod], device=frame.device)
    r = rows.numpy().reshape(c, n, 4)  # one wait for both kernels
    lod_residual = lod_curvature = None
    if lod is not None:
        table = lod.numpy().max(axis=1).astype(np.float64)
        lod_residual = np.maximum.accumulate(table[:, 0]) * LOD_MARGIN
        lod_curvature = np.minimum.accumulate(table[:, 1]) * LOD_MARGIN
        lod_residual[0] = 0.0
        lod_curvature[0] = r[0, :, 3].max()
    return SurfaceBounds(
        h_min=r[:, :, 0].min(axis=1).astype(np.float64),
        h_max=r[:, :, 1].max(axis=1).astype(np.float64),
        slope_rms=np.sqrt(r[:, :, 2].sum(axis=1) / (n * n)).astype(np.float64),
        curvature=r[:, :, 3].max(axis=1).astype(np.float64),
        lod_residual=lod_residual,
        lod_curvature=lod_curvature,
    )
