"""The ocean sampled on a regular mesh grid, for mesh exports (Warp kernels, numpy out).

The mesh is ``n x n`` vertices covering ``extent = (X, Z)`` metres centred on the
origin: vertex ``v = j * n + i`` is the *undisplaced* grid point

    x0 = -X / 2 + i X / (n - 1),    z0 = -Z / 2 + j Z / (n - 1)

and its exported position is the displaced point P = (x0 + Dx, h, z0 + Dz) summed over
all cascades (bilinear, wrapping: the ocean tiles where the extent exceeds a patch),
with the exact normal normalize(dP/dz x dP/dx) and the foam of
`oceanwarp.ocean.sampling` (whose device functions do all the sampling here).

Every output vector is multiplied by ``basis``, a rotation from the simulation's
Y-up frame to the stage's (identity for Y up, (x, y, z) -> (x, -z, y) for Z up).

`oceanwarp.pipeline.usd` samples frames here; the writer `oceanwarp.io.usd` stays free
of Warp and only sees numpy arrays.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
import warp as wp

from oceanwarp.ocean.frame import F_DX, F_DXX, F_DXZ, F_DZ, F_DZZ, F_H, OceanFrame, vec8
from oceanwarp.ocean.sampling import patch_vector, sample_foam, sample_normal, sample_ocean
from oceanwarp.util import parallel

wp.set_module_options({"enable_backward": False})

Y_UP = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
"""Simulation frame to a Y-up stage: identity."""
Z_UP = ((1.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0))
"""Simulation frame (Y up) to a Z-up stage: +90 deg about X, (x, y, z) -> (x, -z, y);
a rotation (det +1), so right-handed winding and normals stay right-handed."""


# ----------------------------------------------------------------------------- device


@wp.func
def grid_point(origin: wp.vec2, spacing: wp.vec2, i: int, j: int):
    """Undisplaced world point (x0, z0) [m] of vertex (i, j)."""
    return wp.vec2(origin[0] + float(i) * spacing[0], origin[1] + float(j) * spacing[1])


@wp.func
def displacement(s: vec8):
    """(Dx, h, Dz) [m] of a summed sample: the displaced point minus the grid point."""
    return wp.vec3(s[F_DX], s[F_H], s[F_DZ])


@wp.kernel
def grid_surface(
    fields: wp.array3d(dtype=vec8),
    foam: wp.array3d(dtype=float),
    patches: wp.vec4,
    count: int,
    origin: wp.vec2,
    spacing: wp.vec2,
    basis: wp.mat33,
    points: wp.array2d(dtype=wp.vec3),
    normals: wp.array2d(dtype=wp.vec3),
    coverage: wp.array2d(dtype=float),
    row0: int,
):
    """Position [m], unit normal and foam coverage of every vertex [j, i] (rows from row0)."""
    j, i = wp.tid()
    j += row0
    g = grid_point(origin, spacing, i, j)
    s = sample_ocean(fields, patches, count, g[0], g[1])
    points[j, i] = basis * (wp.vec3(g[0], 0.0, g[1]) + displacement(s))
    normals[j, i] = basis * sample_normal(s)
    coverage[j, i] = sample_foam(foam, patches, count, g[0], g[1])


@wp.kernel
def grid_displacement(
    fields: wp.array3d(dtype=vec8),
    patches: wp.vec4,
    count: int,
    origin: wp.vec2,
    spacing: wp.vec2,
    out: wp.array2d(dtype=wp.vec3),
    row0: int,
):
    """Displacement (Dx, h, Dz) [m] of every vertex [j, i], in the simulation frame."""
    j, i = wp.tid()
    j += row0
    g = grid_point(origin, spacing, i, j)
    out[j, i] = displacement(sample_ocean(fields, patches, count, g[0], g[1]))


@wp.kernel
def grid_velocity(
    fields: wp.array3d(dtype=vec8),
    patches: wp.vec4,
    count: int,
    origin: wp.vec2,
    spacing: wp.vec2,
    before: wp.array2d(dtype=wp.vec3),
    inv_dt: float,
    basis: wp.mat33,
    velocities: wp.array2d(dtype=wp.vec3),
    row0: int,
):
    """Velocity [m/s] of every vertex: (displacement now - ``before``) / dt, rotated.

    Differencing the displacements (metres), not the positions (up to the extent), keeps
    float32 cancellation small.
    """
    j, i = wp.tid()
    j += row0
    g = grid_point(origin, spacing, i, j)
    d = displacement(sample_ocean(fields, patches, count, g[0], g[1]))
    velocities[j, i] = basis * ((d - before[j, i]) * inv_dt)


@wp.kernel
def texel_normal(fields: wp.array3d(dtype=vec8), cascade: int,
                 normals: wp.array2d(dtype=wp.vec3)):
    """Unit normal of one cascade's displaced surface at its own texel [iz, ix]."""
    iz, ix = wp.tid()
    normals[iz, ix] = sample_normal(fields[cascade, iz, ix])


def texel_normals(frame: OceanFrame, cascade: int) -> np.ndarray:
    """(N, N, 3) float32 unit normals of cascade `cascade` of `frame`, one per texel
    (the baked normal map), on the frame's device."""
    n = frame.fields.shape[1]
    out = wp.empty((n, n), dtype=wp.vec3, device=frame.device)
    wp.launch(texel_normal, dim=(n, n), inputs=[frame.fields, int(cascade), out],
              device=frame.device)
    return out.numpy()


# ----------------------------------------------------------------------------- host

MIN_ROWS_PER_THREAD = 32
"""On the CPU each Python thread launches a block of at least this many grid rows (a
Warp CPU launch is a serial loop that releases the GIL; a hand-off costs ~0.1 ms)."""


def launch_rows(kernel, n: int, inputs: list, device, threads: int = 1) -> None:
    """Launch `kernel` over the (n, n) grid, as `threads` row blocks on the CPU (each
    launch gets its first row as the last input); one launch on CUDA."""
    parts = 1 if device.is_cuda else max(1, min(int(threads), n // MIN_ROWS_PER_THREAD))
    parallel.for_blocks(lambda first, rows: wp.launch(kernel, dim=(rows, n),
                                                      inputs=[*inputs, first], device=device),
                        n, parts, "usd-grid")


@dataclass
class GridSample:
    """One frame of the mesh, numpy, vertex v = j * n + i (host copies, owned)."""

    points: np.ndarray  # (n*n, 3) float32 [m]
    normals: np.ndarray  # (n*n, 3) float32, unit
    foam: np.ndarray  # (n*n,) float32 coverage in [0, 1]


class GridSampler:
    """Samples frames on one mesh grid; device buffers allocated once.

    Args:
        n: vertices per side (>= 2).
        extent: (X, Z) side lengths [m] of the covered rectangle, centred on the origin.
        basis: 3x3 rotation from the simulation (Y up) to the stage frame (`Y_UP`, `Z_UP`).
        device: Warp device of the frames that will be sampled.
        threads: CPU threads launching row blocks (default: all cores); ignored on CUDA.
            Every vertex is computed by the same code whatever the split.
    """

    def __init__(self, n: int, extent: tuple[float, float], basis=Y_UP, device="cpu",
                 threads: int | None = None):
        if n < 2:
            raise ValueError(f"a grid needs at least 2 vertices per side, got {n}")
        if not all(e > 0.0 for e in extent):
            raise ValueError(f"extent must be positive, got {tuple(extent)}")
        self.n = int(n)
        self.extent = (float(extent[0]), float(extent[1]))
        self.device = wp.get_device(device)
        self.threads = int(threads or os.cpu_count() or 1)
        self.origin = wp.vec2(-0.5 * self.extent[0], -0.5 * self.extent[1])
        self.spacing = wp.vec2(self.extent[0] / (n - 1), self.extent[1] / (n - 1))
        self.basis = wp.mat33(*(float(x) for row in basis for x in row))
        shape = (self.n, self.n)
        self._points = wp.empty(shape, dtype=wp.vec3, device=self.device)
        self._normals = wp.empty(shape, dtype=wp.vec3, device=self.device)
        self._foam = wp.empty(shape, dtype=float, device=self.device)
        self._before = wp.empty(shape, dtype=wp.vec3, device=self.device)
        self._velocities = wp.empty(shape, dtype=wp.vec3, device=self.device)

    def grid_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Undisplaced x0 (n,) and z0 (n,) [m] of the grid, float64."""
        n, (ex, ez) = self.n, self.extent
        return (-0.5 * ex + np.arange(n) * (ex / (n - 1)),
                -0.5 * ez + np.arange(n) * (ez / (n - 1)))

    def _host(self, a: wp.array) -> np.ndarray:
        """An owned host copy (a CPU array's .numpy() is a view of the reused buffer)."""
        return a.numpy() if self.device.is_cuda else a.numpy().copy()

    def _common(self, frame: OceanFrame):
        if frame.device != self.device:
            raise ValueError(f"frame is on {frame.device}, sampler on {self.device}")
        return [frame.fields, patch_vector(frame), frame.fields.shape[0], self.origin,
                self.spacing]

    def surface(self, frame: OceanFrame) -> GridSample:
        """Positions, normals and foam of `frame` on the grid."""
        fields, patches, count, origin, spacing = self._common(frame)
        launch_rows(grid_surface, self.n,
                    [fields, frame.foam, patches, count, origin, spacing, self.basis,
                     self._points, self._normals, self._foam], self.device, self.threads)
        m = self.n * self.n
        return GridSample(points=self._host(self._points).reshape(m, 3),
                          normals=self._host(self._normals).reshape(m, 3),
                          foam=self._host(self._foam).reshape(m))

    def hold_displacement(self, frame: OceanFrame) -> None:
        """Keep the displacement of `frame` (the earlier time of a velocity difference).

        Frames may share buffers with the next `frame()` call, so this samples now.
        """
        launch_rows(grid_displacement, self.n, [*self._common(frame), self._before],
                    self.device, self.threads)

    def velocity_since_held(self, frame: OceanFrame, dt: float) -> np.ndarray:
        """(displacement of `frame` - held displacement) / dt [m/s], (n*n, 3) float32."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0, got {dt}")
        launch_rows(grid_velocity, self.n,
                    [*self._common(frame), self._before, 1.0 / float(dt), self.basis,
                     self._velocities], self.device, self.threads)
        return self._host(self._velocities).reshape(self.n * self.n, 3)


def quad_topology(n: int) -> tuple[np.ndarray, np.ndarray]:
    """faceVertexCounts and faceVertexIndices (int32) of the (n-1)^2 quads of the grid.

    Each quad is (i, j) -> (i, j+1) -> (i+1, j+1) -> (i+1, j): counter-clockwise seen
    from +y in the simulation's right-handed frame, so right-handed normals point up.
    """
    idx = np.arange(n * n, dtype=np.int32).reshape(n, n)  # [j, i]
    v00 = idx[:-1, :-1]
    quads = np.stack([v00, idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1)
    counts = np.full((n - 1) * (n - 1), 4, dtype=np.int32)
    return counts, np.ascontiguousarray(quads.reshape(-1))


def grid_uvs(n: int) -> np.ndarray:
    """Texture coordinates (n*n, 2) float32: u along +x, v along -z, [0, 1] over the mesh
    (seen from above, u right and v up, so the uv winding matches the faces')."""
    t = np.linspace(0.0, 1.0, n, dtype=np.float64)
    u = np.broadcast_to(t[None, :], (n, n))
    v = np.broadcast_to(1.0 - t[:, None], (n, n))
    return np.stack([u, v], axis=-1).reshape(n * n, 2).astype(np.float32)


# ----------------------------------------------------------------------------- camera grid
#
# A polar grid on the sea plane y = 0 around the point below the eye, built from a
# pinhole camera (eye, forward, right, up, tan(vfov / 2), aspect, image height):
# sectors (columns) across the visible azimuths, rings (rows) from just below the lowest
# image ray out to the far distance. A sea point at horizontal distance r from an eye at
# height h is seen at depression beta = atan(h / r); one ring step of d beta and one
# sector step of d azimuth subtend about d beta and d azimuth (r >> h) on screen, so
# both are `pixels_per_vertex` pixel angles (2 tan(vfov / 2) / H): rings uniform in beta
# out to `coarsen_distance`, then log-uniform in r to `max_distance`, the first far step
# 1.5x the last near one; sectors uniform in tan(azimuth - heading) (the image x of a
# level camera) where the sector spans less than +-80 degrees, else in azimuth.
# A margin of `margin_px` pixels and `margin_m` metres (the waves' displacement) widens
# the grid past the frustum. The counts (rings, sectors) come from all the frames'
# poses at once (`camera_grid_plan`), so the topology is the same in every frame; each
# frame's grid follows its own pose (`camera_grid_points`).

CAMERA_GRID_COARSEN_GROWTH = 1.5
"""First far ring step over the last near one past `coarsen_distance` [1]."""
CAMERA_GRID_TAN_LIMIT_DEG = 80.0
"""Largest |azimuth - heading| [deg] for sectors uniform in tan(azimuth - heading)."""
_BORDER_SAMPLES = 65


@dataclass(frozen=True)
class CameraView:
    """A pinhole camera as the grid needs it (Y up, host float64)."""

    eye: tuple[float, float, float]
    forward: tuple[float, float, float]
    right: tuple[float, float, float]
    up: tuple[float, float, float]
    tan_half_fov: float
    """tan(vertical fov / 2) [1]."""
    aspect: float
    """Image width / height [1]."""
    height_px: int
    """Image height [px]."""

    @property
    def pixel_angle(self) -> float:
        """Angle of one pixel at the image centre [rad]."""
        return 2.0 * self.tan_half_fov / self.height_px


@dataclass(frozen=True)
class CameraGridPlan:
    """The fixed topology of a camera grid and how it is laid out per frame."""

    rings: int
    """Vertex rows, near to far [1]."""
    near_rings: int
    """Of which uniform in depression angle, out to `coarsen_distance` [1]."""
    sectors: int
    """Vertex columns across the azimuths [1]."""
    pixels_per_vertex: float
    """Requested on-screen vertex spacing [px]."""
    coarsen_distance: float
    """Distance past which the rings coarsen [m]."""
    max_distance: float
    """Far edge of the grid [m]."""
    margin_px: float
    """Margin around the frustum [px]."""
    margin_m: float
    """Margin for the waves' displacement [m]."""

    @property
    def vertices(self) -> int:
        return self.rings * self.sectors


class CameraGridError(ValueError):
    """The camera cannot carry a camera grid (under water, sees the nadir, ...)."""


def _view_arrays(view: CameraView):
    f, r, u = (np.asarray(v, dtype=np.float64) for v in (view.forward, view.right, view.up))
    return np.asarray(view.eye, dtype=np.float64), f, r, u


def _border_rays(view: CameraView) -> np.ndarray:
    """(K, 3) unit rays through the image border (corners included)."""
    _, f, r, u = _view_arrays(view)
    t = np.linspace(-1.0, 1.0, _BORDER_SAMPLES)
    one = np.ones_like(t)
    sx = np.concatenate([t, t, -one, one]) * view.tan_half_fov * view.aspect
    sy = np.concatenate([-one, one, t, t]) * view.tan_half_fov
    d = f[None, :] + sx[:, None] * r[None, :] + sy[:, None] * u[None, :]
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _sees(view: CameraView, direction) -> bool:
    _, f, r, u = _view_arrays(view)
    d = np.asarray(direction, dtype=np.float64)
    z = d @ f
    if z <= 0.0:
        return False
    return (abs(d @ r) <= z * view.tan_half_fov * view.aspect
            and abs(d @ u) <= z * view.tan_half_fov)


def _layout(view: CameraView, ppv: float, coarsen: float, far: float, margin_px: float,
            margin_m: float):
    """(heading, azimuth range (lo, hi) from the heading, tan mapping?, near radius,
    near depression) of one pose."""
    eye, f, _, _ = _view_arrays(view)
    h = float(eye[1])
    if not h > margin_m:
        raise CameraGridError(
            f"--grid camera needs the eye above the waves: eye at y = {h:g} m, waves reach "
            f"{margin_m:g} m (use --grid N for this camera)")
    if _sees(view, (0.0, -1.0, 0.0)):
        raise CameraGridError("--grid camera: the camera sees the point straight below it "
                              "(a polar grid has its pole there); use --grid N")
    rays = _border_rays(view)
    horiz = f[[0, 2]]
    if np.hypot(*horiz) < 1e-6:
        raise CameraGridError("--grid camera: the camera looks straight up or down")
    heading = math.atan2(horiz[1], horiz[0])
    rel = np.angle(np.exp(1j * (np.arctan2(rays[:, 2], rays[:, 0]) - heading)))
    pixel = view.pixel_angle
    pad = margin_px * pixel
    below = -rays[:, 1]
    beta_max = float(below.max())  # sin of the steepest depression in the image
    beta_max = math.asin(min(max(beta_max, 0.0), 1.0)) if beta_max > 0.0 else 0.0
    beta_near = min(beta_max + pad, math.radians(89.0))
    r_near = max(h / math.tan(max(beta_near, 1e-6)) - margin_m, 0.05 * h)
    r_near = min(r_near, 0.5 * min(coarsen, far))
    pad_a = pad + margin_m / r_near
    lo, hi = float(rel.min()) - pad_a, float(rel.max()) + pad_a
    if hi - lo > 1.9 * math.pi:
        raise CameraGridError("--grid camera: the view spans every azimuth; use --grid N")
    use_tan = max(abs(lo), abs(hi)) < math.radians(CAMERA_GRID_TAN_LIMIT_DEG)
    return heading, (lo, hi), use_tan, r_near, h


def _counts(view: CameraView, ppv: float, coarsen: float, far: float, margin_px: float,
            margin_m: float) -> tuple[int, int, int]:
    """(near rings, far rings, sectors) one pose needs."""
    _, (lo, hi), use_tan, r_near, h = _layout(view, ppv, coarsen, far, margin_px, margin_m)
    step = ppv * view.pixel_angle
    span = (math.tan(hi) - math.tan(lo)) if use_tan else (hi - lo)
    sectors = int(math.ceil(span / step)) + 1
    coarsen = min(coarsen, far)
    near = max(int(math.ceil((math.atan(h / r_near) - math.atan(h / coarsen)) / step)), 1)
    far_rings = 0
    if far > coarsen * (1.0 + 1e-9):
        dr = step * (coarsen * coarsen + h * h) / h
        q = 1.0 + CAMERA_GRID_COARSEN_GROWTH * dr / coarsen
        far_rings = max(int(math.ceil(math.log(far / coarsen) / math.log(q))), 1)
    return near, far_rings, sectors


def camera_grid_plan(views, pixels_per_vertex: float = 2.0, coarsen_distance: float = 2000.0,
                     max_distance: float = 20000.0, margin_px: float = 8.0,
                     margin_m: float = 1.0) -> CameraGridPlan:
    """The topology that every pose of `views` (an iterable of `CameraView`) can carry:
    the largest ring and sector counts any of them needs."""
    if not pixels_per_vertex > 0.0 or not math.isfinite(pixels_per_vertex):
        raise CameraGridError(f"--pixels-per-vertex: must be > 0, got {pixels_per_vertex}")
    if not (coarsen_distance > 0.0 and max_distance > 0.0):
        raise CameraGridError("camera grid distances must be > 0")
    counts = [_counts(v, pixels_per_vertex, coarsen_distance, max_distance, margin_px,
                      margin_m) for v in views]
    if not counts:
        raise CameraGridError("a camera grid needs at least one camera pose")
    near = max(c[0] for c in counts)
    far = max(c[1] for c in counts)
    sectors = max(max(c[2] for c in counts), 2)
    return CameraGridPlan(rings=near + far + 1, near_rings=near, sectors=sectors,
                          pixels_per_vertex=float(pixels_per_vertex),
                          coarsen_distance=float(min(coarsen_distance, max_distance)),
                          max_distance=float(max_distance), margin_px=float(margin_px),
                          margin_m=float(margin_m))


def camera_grid_points(view: CameraView, plan: CameraGridPlan):
    """Undisplaced points of the grid of one pose: (x0, z0, spacing), each (rings *
    sectors,) float64 [m], vertex v = ring * sectors + sector; ``spacing`` is the larger
    of the two edge lengths at the vertex (what the mesh resolves)."""
    heading, (lo, hi), use_tan, r_near, h = _layout(
        view, plan.pixels_per_vertex, plan.coarsen_distance, plan.max_distance,
        plan.margin_px, plan.margin_m)
    coarsen = max(plan.coarsen_distance, r_near * 1.001)
    beta = np.linspace(math.atan(h / r_near), math.atan(h / coarsen), plan.near_rings + 1)
    radii = h / np.tan(beta)
    far_rings = plan.rings - plan.near_rings - 1
    if far_rings > 0:
        ratio = np.log(plan.max_distance / coarsen)
        radii = np.concatenate(
            [radii, coarsen * np.exp(ratio * np.arange(1, far_rings + 1) / far_rings)])
    t = np.linspace(0.0, 1.0, plan.sectors)
    if use_tan:
        az = np.arctan(math.tan(lo) + t * (math.tan(hi) - math.tan(lo)))
    else:
        az = lo + t * (hi - lo)
    az = az + heading
    rr, aa = np.meshgrid(radii, az, indexing="ij")  # [ring, sector]
    x0 = view.eye[0] + rr * np.cos(aa)
    z0 = view.eye[2] + rr * np.sin(aa)
    dr = np.gradient(radii) if radii.size > 1 else np.ones(1)
    da = np.gradient(az) if az.size > 1 else np.ones(1)
    spacing = np.maximum(np.abs(dr)[:, None], rr * np.abs(da)[None, :])
    return x0.reshape(-1), z0.reshape(-1), spacing.reshape(-1)


def rect_quad_topology(rows: int, cols: int, flip: bool = False) -> tuple[np.ndarray,
                                                                        np.ndarray]:
    """faceVertexCounts and faceVertexIndices (int32) of the quads of a rows x cols grid
    of vertices v = row * cols + col: (c, r) -> (c, r+1) -> (c+1, r+1) -> (c+1, r), or
    the reverse with ``flip`` (for a layout whose rows and columns turn the other way)."""
    idx = np.arange(rows * cols, dtype=np.int32).reshape(rows, cols)
    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1)
    if flip:
        quads = quads[..., ::-1]
    counts = np.full((rows - 1) * (cols - 1), 4, dtype=np.int32)
    return counts, np.ascontiguousarray(quads.reshape(-1))


def grid_vertex_normals(points: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Unit normals (V, 3) float32 of a rows x cols vertex grid from its own geometry
    (central differences along rows and columns), oriented toward +y of the simulation
    frame's points: the normals of the surface the mesh resolves."""
    p = np.asarray(points, dtype=np.float64).reshape(rows, cols, 3)
    d_row = np.gradient(p, axis=0)
    d_col = np.gradient(p, axis=1)
    n = np.cross(d_row, d_col)
    n *= np.where(n[..., 1:2] < 0.0, -1.0, 1.0)
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(length > 0.0, n / np.maximum(length, 1e-300), [0.0, 1.0, 0.0])
    return n.reshape(-1, 3).astype(np.float32)


@wp.func
def jacobian(s: vec8):
    """Jacobian J = (1 + Dxx)(1 + Dzz) - Dxz^2 of the horizontal displacement [1]: 1 flat,
    below 0 where the surface folds over (a cusp)."""
    return (1.0 + s[F_DXX]) * (1.0 + s[F_DZZ]) - s[F_DXZ] * s[F_DXZ]


@wp.kernel
def points_surface(
    fields: wp.array3d(dtype=vec8),
    foam: wp.array3d(dtype=float),
    patches: wp.vec4,
    count: int,
    grid: wp.array(dtype=wp.vec2),
    points: wp.array(dtype=wp.vec3),
    coverage: wp.array(dtype=float),
    jacobians: wp.array(dtype=float),
):
    """Displaced point [m] (simulation frame), foam coverage and Jacobian of every
    undisplaced grid point (x0, z0)."""
    v = wp.tid()
    g = grid[v]
    s = sample_ocean(fields, patches, count, g[0], g[1])
    points[v] = wp.vec3(g[0], 0.0, g[1]) + displacement(s)
    coverage[v] = sample_foam(foam, patches, count, g[0], g[1])
    jacobians[v] = jacobian(s)


@wp.kernel
def points_displacement(
    fields: wp.array3d(dtype=vec8),
    patches: wp.vec4,
    count: int,
    grid: wp.array(dtype=wp.vec2),
    out: wp.array(dtype=wp.vec3),
):
    """Displacement (Dx, h, Dz) [m] of every undisplaced grid point (x0, z0)."""
    v = wp.tid()
    g = grid[v]
    out[v] = displacement(sample_ocean(fields, patches, count, g[0], g[1]))


@dataclass
class PointsSample:
    """One frame sampled at arbitrary grid points (host copies, simulation frame)."""

    points: np.ndarray  # (V, 3) float32 [m]
    foam: np.ndarray  # (V,) float32 coverage in [0, 1]
    jacobian: np.ndarray  # (V,) float32 [1]


class PointsSampler:
    """Samples frames at V undisplaced points (x0, z0) given per call; buffers allocated
    once. The wrappers launch `points_surface` / `points_displacement` on `device`."""

    def __init__(self, count: int, device="cpu"):
        self.count = int(count)
        self.device = wp.get_device(device)
        self._grid = wp.empty(self.count, dtype=wp.vec2, device=self.device)
        self._points = wp.empty(self.count, dtype=wp.vec3, device=self.device)
        self._foam = wp.empty(self.count, dtype=float, device=self.device)
        self._jacobian = wp.empty(self.count, dtype=float, device=self.device)
        self._disp = wp.empty(self.count, dtype=wp.vec3, device=self.device)

    def _host(self, a: wp.array) -> np.ndarray:
        return a.numpy() if self.device.is_cuda else a.numpy().copy()

    def set_points(self, x0: np.ndarray, z0: np.ndarray) -> None:
        xz = np.ascontiguousarray(np.stack([x0, z0], axis=-1), dtype=np.float32)
        if xz.shape != (self.count, 2):
            raise ValueError(f"expected {self.count} grid points, got {xz.shape[0]}")
        self._grid.assign(wp.array(xz, dtype=wp.vec2, device="cpu"))

    def _common(self, frame: OceanFrame):
        if frame.device != self.device:
            raise ValueError(f"frame is on {frame.device}, sampler on {self.device}")
        return [frame.fields, patch_vector(frame), frame.fields.shape[0]]

    def surface(self, frame: OceanFrame) -> PointsSample:
        """Displaced points, foam and Jacobian of `frame` at the current grid points."""
        fields, patches, count = self._common(frame)
        if self.count:
            wp.launch(points_surface, dim=self.count,
                      inputs=[fields, frame.foam, patches, count, self._grid, self._points,
                              self._foam, self._jacobian], device=self.device)
        return PointsSample(points=self._host(self._points), foam=self._host(self._foam),
                            jacobian=self._host(self._jacobian))

    def displacement(self, frame: OceanFrame) -> np.ndarray:
        """(V, 3) float32 displacement (Dx, h, Dz) [m] of `frame` at the grid points."""
        if self.count:
            wp.launch(points_displacement, dim=self.count,
                      inputs=[*self._common(frame), self._grid, self._disp],
                      device=self.device)
        return self._host(self._disp)


def unresolved_slope_variance_at(table, k) -> np.ndarray:
    """Total slope variance <sx^2 + sz^2> [1] of the waves above wavenumbers `k` [rad/m]
    from a frame's `unresolved_slope_variance` table (pairs (k, total) or rows (k,
    var_xx, var_zz[, cov_xz]) per axis), interpolated in log k; 0 for an empty table."""
    k = np.asarray(k, dtype=np.float64)
    rows = [tuple(float(x) for x in row) for row in table or ()]
    rows = [r for r in rows if r[0] > 0.0]
    if not rows:
        return np.zeros_like(k)
    ks = np.array([r[0] for r in rows])
    total = np.array([r[1] if len(r) == 2 else r[1] + r[2] for r in rows])
    order = np.argsort(ks)
    return np.interp(np.log(np.maximum(k, 1e-12)), np.log(ks[order]), total[order])
