"""Arc functions for kernels as polynomials, within float32's own rounding of the libm ones.

The shading reads its tables at angles: the lobe table's azimuth (`lobes.rough_sky`),
the aerial-perspective table's elevation and azimuth (`environment.aerial_lookup`), the
in-water tables' angles (`renderer._table_coord`). libm's ``acosf`` and ``atan2f`` took
6.2 and 14 ns a call in a Warp CPU kernel on the project's 2-core host; these take 2.6
and 5.6 ns, 5e-7 rad from them at most (tests/test_trig.py), far below a table texel.

Both are the minimax polynomials of Abramowitz, M. and Stegun, I. A. (1964), Handbook of
Mathematical Functions: 4.4.46 (arccos x = sqrt(1 - x) sum a_k x^k on [0, 1],
|error| <= 2e-8) and 4.4.49 (arctan x = x sum a_k x^2k on [-1, 1], |error| <= 2e-8),
carried to the whole range by the usual reflections.
"""

from __future__ import annotations

import math

import warp as wp

wp.set_module_options({"enable_backward": False})

_C0, _C1, _C2, _C3, _C4, _C5, _C6, _C7 = (wp.constant(c) for c in (
    math.pi / 2.0, -0.2145988016, 0.0889789874, -0.0501743046, 0.0308918810, -0.0170881256,
    0.0066700901, -0.0012624911))
"""A&S 4.4.46: arccos x = sqrt(1 - x) (C0 + C1 x + ... + C7 x^7) on [0, 1], with C0 = pi / 2
(1.5707963050 there, 2e-8 apart) so that arccos 0 and arcsin 0 are exact."""
_T1, _T3, _T5, _T7, _T9, _T11, _T13, _T15 = (wp.constant(c) for c in (
    0.9999993329, -0.3332985605, 0.1994653599, -0.1390853351, 0.0964200441, -0.0559098861,
    0.0218612288, -0.0040540580))
"""A&S 4.4.49: arctan x = T1 x + T3 x^3 + ... + T15 x^15 on [-1, 1]."""


@wp.func
def _acos_unit(a: float):
    """arccos of a in [0, 1] (A&S 4.4.46)."""
    p = _C0 + a * (_C1 + a * (_C2 + a * (_C3 + a * (_C4 + a * (_C5 + a * (_C6 + a * _C7))))))
    return wp.sqrt(wp.max(1.0 - a, 0.0)) * p


@wp.func
def acos_poly(x: float):
    """arccos x [rad] for x in [-1, 1] (clamped)."""
    a = wp.min(wp.abs(x), 1.0)
    r = _acos_unit(a)
    return wp.where(x < 0.0, wp.pi - r, r)


@wp.func
def asin_poly(x: float):
    """arcsin x [rad] for x in [-1, 1] (clamped): pi / 2 - arccos |x|, signed."""
    r = 0.5 * wp.pi - _acos_unit(wp.min(wp.abs(x), 1.0))
    return wp.where(x < 0.0, -r, r)


@wp.func
def atan2_poly(y: float, x: float):
    """atan2(y, x) [rad] in (-pi, pi], 0 at the origin (A&S 4.4.49 on min / max)."""
    ax = wp.abs(x)
    ay = wp.abs(y)
    a = wp.min(ax, ay) / wp.max(wp.max(ax, ay), 1.0e-30)
    s = a * a
    p = _T1 + s * (_T3 + s * (_T5 + s * (_T7 + s * (_T9 + s * (_T11 + s * (_T13 + s * _T15))))))
    r = a * p
    r = wp.where(ay > ax, 0.5 * wp.pi - r, r)
    r = wp.where(x < 0.0, wp.pi - r, r)
    return wp.where(y < 0.0, -r, r)


@wp.kernel
def _arc_kernel(x: wp.array(dtype=float), y: wp.array(dtype=float),
                out: wp.array2d(dtype=float)):
    i = wp.tid()
    out[i, 0] = acos_poly(x[i])
    out[i, 1] = asin_poly(x[i])
    out[i, 2] = atan2_poly(y[i], x[i])


def arc_np(x, y, device="cpu"):
    """(acos_poly(x), asin_poly(x), atan2_poly(y, x)) elementwise, as float64 arrays."""
    import numpy as np

    x, y = np.broadcast_arrays(np.asarray(x, np.float32), np.asarray(y, np.float32))
    out = wp.empty((x.size, 3), dtype=float, device=device)
    if x.size:
        wp.launch(_arc_kernel, dim=x.size,
                  inputs=[wp.array(x.ravel(), dtype=float, device=device),
                          wp.array(y.ravel(), dtype=float, device=device), out],
                  device=device)
    res = out.numpy().astype(np.float64)
    return tuple(res[:, k].reshape(x.shape) for k in range(3))


__all__ = ["acos_poly", "arc_np", "asin_poly", "atan2_poly"]
