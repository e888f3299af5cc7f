"""The ocean's state at one time, as the renderer, the baker and the USD exporter see it.

A frame holds C cascades (1 to 4). Each cascade is a square patch of side
`patch_size` metres that tiles the infinite plane, sampled on an N x N grid:
texel [c, iz, ix] is the point x = ix * L / N, z = iz * L / N of the *undisplaced*
surface. Its `fields` texel holds, in this order (the `F_*` indices below):

    Dx, h, Dz      horizontal displacement x, height, horizontal displacement z [m]
    hx, hz         height slopes dh/dx, dh/dz of the undisplaced grid [1]
    Dxx, Dzz, Dxz  derivatives of the horizontal displacement [1]

and `foam` holds the foam coverage in [0, 1]. The world surface is the sum over
cascades of the displaced points: P(x, z) = (x + sum Dx, sum h, z + sum Dz).
Exact tangents are dP/dx = (1 + Dxx, hx, Dxz) and dP/dz = (Dxz, hz, 1 + Dzz)
(sums over cascades), the normal is normalize(cross(dP/dz, dP/dx)), and the
Jacobian is J = (1 + Dxx)(1 + Dzz) - Dxz^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import warp as wp

vec8 = wp.types.vector(length=8, dtype=wp.float32)

F_DX, F_H, F_DZ, F_HX, F_HZ, F_DXX, F_DZZ, F_DXZ = range(8)


@dataclass
class OceanFrame:
    """All cascades share one resolution N, so they live in one array each."""

    time: float  # [s]
    patch_sizes: tuple[float, ...]  # side of each cascade's patch [m], largest first
    fields: wp.array  # wp.array3d(dtype=vec8), shape (C, N, N), indexed [c, iz, ix]
    foam: wp.array  # wp.array3d(dtype=wp.float32), shape (C, N, N), coverage in [0, 1]
    # Variance of the slopes the grid cannot resolve, for the renderer's horizon
    # filtering: pairs (k [rad/m], variance of the slopes of all modes with
    # wavenumber above k, in the continuous spectrum [1]), k increasing. Empty when
    # unknown (e.g. the noise model).
    unresolved_slope_variance: tuple[tuple[float, float], ...] = ()
    # The same slopes per axis, for the anisotropic (Beckmann) lobe of the shading:
    # (k [rad/m], var_xx, var_zz, cov_xz of the slopes dh/dx, dh/dz of all modes above k
    # [1]), in world x and z, on the same k; var_xx + var_zz is the variance above.
    # Empty when unknown.
    unresolved_slope_covariance: tuple[tuple[float, float, float, float], ...] = ()

    @property
    def resolution(self) -> int:
        return self.fields.shape[1]

    @property
    def device(self):
        return self.fields.device
