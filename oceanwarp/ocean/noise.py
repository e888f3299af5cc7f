"""`ocean.model: noise`: the project seed's first wave source, drifting Perlin layers.

A heightmap that is a sum of `octaves` layers of periodic Perlin gradient noise on one
patch of side L (`ocean.patch_size`). Layer i has

    wavelength  lambda_i = wavelength / lacunarity^i   (snapped so P_i = L / lambda_i
                                                         cells tile the patch)
    amplitude   a_i      = amplitude gain^i
    drift speed s_i      = speed / sqrt(lacunarity)^i  (longer features move faster,
                                                         like deep-water waves)
    direction   theta_i  from a hash of (seed, i), uniform in [0, 2 pi)

and its texture coordinates drift: p_i(x, t) = (x - s_i d_i t) P_i / L. The first
`sine_layers` layers are shaped by a sine, a_i sin(k_i.x - s_i |k_i| t + 2 pi W n_i(p_i)),
with k_i the patch lattice wavenumber nearest to (2 pi / lambda_i) d_i and a noise warp of
W = SINE_WARP turns; the others are a_i n_i(p_i). The noise n is classic 2D Perlin
gradient noise (gradients at integer lattice points from a hash of (seed, layer, lattice
point wrapped by P_i), quintic fade), so every layer, and the sum, tiles the patch.
Slopes come from the analytic gradient. The frame has one cascade, no horizontal
displacement (Dx = Dz = Dxx = Dzz = Dxz = 0) and no foam.

Normals: the frame's normal is (-dh/dx, 1, -dh/dz) from that analytic gradient, exact
to float32. ``noise_normal_tetrahedron`` is the seed's four-tap alternative (I. Quilez,
"normals for an SDF"): the surface as the implicit function f(x, y, z) = y - h(x, z),
n = normalize(sum_i k_i f(p + e k_i)) over the tetrahedron corners k_i = (1,-1,-1),
(-1,-1,1), (-1,1,-1), (1,1,1). The y part sums to 4 e (0, 1, 0), so it needs the height
at four points (x +- e, z +- e) only: the x and z rows are central differences averaged
over the other axis (error O(e^2)), the y row carries -4 e^2 h_xz (first order in e).
The step e is ``TETRAHEDRON_STEP`` times the finest layer's lattice cell, which
balances truncation against float32 rounding of the heights and lattice coordinates:
measured within 0.019 degrees of the analytic normal for the default layers and 0.07
degrees for 8 steep octaves (tests/test_normals.py). It costs four height evaluations
where the analytic gradient costs about one, and is never more accurate, so the frame
keeps the analytic slopes; the tetrahedron normal cross-checks them and serves callers
that have only heights.
"""

import math
import os

import numpy as np
import warp as wp

from oceanwarp.ocean.frame import OceanFrame, vec8
from oceanwarp.util import parallel, warp_runtime
from oceanwarp.util.hashing import lowbias32

wp.set_module_options({"enable_backward": False})

SINE_WARP = wp.constant(0.5)
"""Noise warp of the sine layers' phase [turns per unit of noise]."""
TETRAHEDRON_STEP = 1.0e-2
"""Step of ``noise_normal_tetrahedron``, relative to the finest layer's lattice cell [1]."""


@wp.struct
class NoiseLayer:
    amplitude: float  # [m]
    cells: int  # lattice cells per patch side (the noise period) [1]
    velocity: wp.vec2d  # drift (x, z) [m/s]
    wavevector: wp.vec2d  # sine layers: lattice wavenumber (kx, kz) [rad/m]
    omega: wp.float64  # sine layers: angular frequency [rad/s]
    sine: int  # 1: shaped by a sine
    key: wp.uint32  # hash key of (seed, layer)


HASH_GOLDEN = wp.constant(wp.uint32(0x9E3779B9))


@wp.func
def lattice_gradient(key: wp.uint32, i: int, j: int, period: int) -> wp.vec2:
    """Unit gradient at lattice point (i, j) wrapped by the period."""
    iw = wp.uint32(((i % period) + period) % period)
    jw = wp.uint32(((j % period) + period) % period)
    h = lowbias32(key ^ lowbias32(iw ^ lowbias32(jw + HASH_GOLDEN)))
    a = float(h) * (6.283185307179586 / 4294967296.0)
    return wp.vec2(wp.cos(a), wp.sin(a))


@wp.func
def fade(t: float) -> float:
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


@wp.func
def fade_derivative(t: float) -> float:
    return 30.0 * t * t * (t - 1.0) * (t - 1.0)


@wp.func
def perlin_periodic(px: float, pz: float, period: int, key: wp.uint32) -> wp.vec3:
    """Periodic 2D Perlin noise at (px, pz) in lattice units: (value, d/dpx, d/dpz)."""
    fx0 = wp.floor(px)
    fz0 = wp.floor(pz)
    i = int(fx0)
    j = int(fz0)
    fx = px - fx0
    fz = pz - fz0
    g00 = lattice_gradient(key, i, j, period)
    g10 = lattice_gradient(key, i + 1, j, period)
    g01 = lattice_gradient(key, i, j + 1, period)
    g11 = lattice_gradient(key, i + 1, j + 1, period)
    va = wp.dot(g00, wp.vec2(fx, fz))
    vb = wp.dot(g10, wp.vec2(fx - 1.0, fz))
    vc = wp.dot(g01, wp.vec2(fx, fz - 1.0))
    vd = wp.dot(g11, wp.vec2(fx - 1.0, fz - 1.0))
    u = fade(fx)
    v = fade(fz)
    du = fade_derivative(fx)
    dv = fade_derivative(fz)
    cross = va - vb - vc + vd
    value = va + u * (vb - va) + v * (vc - va) + u * v * cross
    grad = (g00 + u * (g10 - g00) + v * (g01 - g00) + (u * v) * (g00 - g10 - g01 + g11)
            + wp.vec2(du * (vb - va + v * cross), dv * (vc - va + u * cross)))
    return wp.vec3(value, grad[0], grad[1])


@wp.func
def wrap64(u: wp.float64, period: wp.float64) -> wp.float64:
    return u - wp.floor(u / period) * period


@wp.func
def noise_surface(layers: wp.array(dtype=NoiseLayer), patch: wp.float64, x: wp.float64,
                  z: wp.float64, t: wp.float64) -> wp.vec3:
    """(h, dh/dx, dh/dz) of the layered noise at world (x, z) [m] and time t [s]."""
    h = wp.float32(0.0)
    hx = wp.float32(0.0)
    hz = wp.float32(0.0)
    two_pi = wp.float64(6.283185307179586)
    for li in range(layers.shape[0]):
        layer = layers[li]
        cells = wp.float64(layer.cells)
        scale = cells / patch  # lattice units per metre
        px = wrap64((x - layer.velocity[0] * t) * scale, cells)
        pz = wrap64((z - layer.velocity[1] * t) * scale, cells)
        nz = perlin_periodic(float(px), float(pz), layer.cells, layer.key)
        s = float(scale)
        a = layer.amplitude
        if layer.sine != 0:
            k = layer.wavevector
            phase = wrap64(k[0] * x + k[1] * z - layer.omega * t, two_pi)
            warp = 6.283185307179586 * SINE_WARP
            ph = float(phase) + warp * nz[0]
            h += a * wp.sin(ph)
            ca = a * wp.cos(ph)
            hx += ca * (float(k[0]) + warp * nz[1] * s)
            hz += ca * (float(k[1]) + warp * nz[2] * s)
        else:
            h += a * nz[0]
            hx += a * nz[1] * s
            hz += a * nz[2] * s
    return wp.vec3(h, hx, hz)


@wp.func
def noise_normal_tetrahedron(layers: wp.array(dtype=NoiseLayer), patch: wp.float64,
                             x: wp.float64, z: wp.float64, t: wp.float64,
                             step: wp.float64) -> wp.vec3:
    """Unit normal of the layered noise at (x, z) [m], time t [s], from four height taps
    on a tetrahedron of step ``step`` [m] (module docstring)."""
    h0 = noise_surface(layers, patch, x + step, z - step, t)[0]  # k = (1, -1, -1)
    h1 = noise_surface(layers, patch, x - step, z + step, t)[0]  # k = (-1, -1, 1)
    h2 = noise_surface(layers, patch, x - step, z - step, t)[0]  # k = (-1, 1, -1)
    h3 = noise_surface(layers, patch, x + step, z + step, t)[0]  # k = (1, 1, 1)
    e = float(step)
    # sum_i k_i (k_i.y e - h_i): the y row of sum k_i k_i^T = 4 I gives the 4 e.
    g = wp.vec3(-h0 + h1 + h2 - h3, 4.0 * e + h0 + h1 - h2 - h3, h0 - h1 + h2 - h3)
    return wp.normalize(g)


@wp.kernel
def noise_normal_points(
    layers: wp.array(dtype=NoiseLayer),
    patch: wp.float64,
    t: wp.float64,
    step: wp.float64,
    xs: wp.array(dtype=wp.float64),
    zs: wp.array(dtype=wp.float64),
    out: wp.array(dtype=wp.vec3),
):
    """out[p] = ``noise_normal_tetrahedron`` at world point p."""
    p = wp.tid()
    out[p] = noise_normal_tetrahedron(layers, patch, xs[p], zs[p], t, step)


@wp.kernel
def noise_heightfield(
    layers: wp.array(dtype=NoiseLayer),
    patch: wp.float64,
    t: wp.float64,
    row0: int,
    fields: wp.array3d(dtype=vec8),
):
    """fields[0, iz, ix] = (0, h, 0, dh/dx, dh/dz, 0, 0, 0) of the layered noise at t."""
    i, ix = wp.tid()
    iz = i + row0
    n = fields.shape[1]
    x = wp.float64(ix) * patch / wp.float64(n)
    z = wp.float64(iz) * patch / wp.float64(n)
    s = noise_surface(layers, patch, x, z, t)
    fields[0, iz, ix] = vec8(0.0, s[0], 0.0, s[1], s[2], 0.0, 0.0, 0.0)


@wp.kernel
def noise_points(
    layers: wp.array(dtype=NoiseLayer),
    patch: wp.float64,
    t: wp.float64,
    xs: wp.array(dtype=wp.float64),
    zs: wp.array(dtype=wp.float64),
    out: wp.array(dtype=wp.vec3),
):
    """out[p] = (h, dh/dx, dh/dz) at world point p."""
    p = wp.tid()
    out[p] = noise_surface(layers, patch, xs[p], zs[p], t)


def noise_heightfield_launch(layers, patch: float, t: float, fields, row0: int = 0,
                             rows: int | None = None, *, device) -> None:
    """Thin wrapper: rows [row0, row0 + rows) of the noise heightfield at t [s]."""
    n = fields.shape[1]
    rows = n if rows is None else rows
    if rows > 0:
        wp.launch(noise_heightfield, dim=(rows, n),
                  inputs=[layers, float(patch), float(t), int(row0), fields], device=device)


def _layer_key(seed: int, layer: int) -> int:
    """A 32-bit key from (seed, layer) via splitmix64."""
    z = (seed * 0x9E3779B97F4A7C15 + (layer + 1) * 0xD1B54A32D192ED2D) & (2**64 - 1)
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & (2**64 - 1)
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & (2**64 - 1)
    return (z ^ (z >> 31)) & 0xFFFFFFFF


def noise_layers(cfg) -> list[dict]:
    """The layer parameters of `cfg.ocean.noise` (host side, documented in the module)."""
    ocean, spec = cfg.ocean, cfg.ocean.noise
    L = float(ocean.patch_size)
    out = []
    for i in range(spec.octaves):
        key = _layer_key(int(cfg.seed), i)
        theta = 2.0 * math.pi * ((key >> 8) / float(1 << 24))
        d = (math.cos(theta), math.sin(theta))
        wavelength = spec.wavelength / spec.lacunarity**i
        cells = max(1, int(round(L / wavelength)))
        speed = spec.speed / math.sqrt(spec.lacunarity) ** i
        m, q = round(cells * d[0]), round(cells * d[1])
        if m == 0 and q == 0:
            m = 1
        k = (2.0 * math.pi * m / L, 2.0 * math.pi * q / L)
        out.append(dict(amplitude=spec.amplitude * spec.gain**i, cells=cells,
                        velocity=(speed * d[0], speed * d[1]), wavevector=k,
                        omega=speed * math.hypot(*k), sine=int(i < spec.sine_layers),
                        key=key))
    return out


class NoiseOcean:
    """The noise wave source with the `OceanSimulation` interface: `frame(t) -> OceanFrame`.

    One cascade of side `ocean.patch_size` and `ocean.resolution` samples per side. The
    returned frame's arrays are this object's buffers, overwritten by the next call.
    """

    def __init__(self, cfg, device: str = "cpu", threads: int | None = None):
        warp_runtime.init()
        self.cfg = cfg
        self.device = wp.get_device(device)
        self.n = n = int(cfg.ocean.resolution)
        self.cascades = 1
        self.patch_sizes = (float(cfg.ocean.patch_size),)
        self.layers_host = noise_layers(cfg)
        structs = []
        for p in self.layers_host:
            s = NoiseLayer()
            s.amplitude = float(p["amplitude"])
            s.cells = int(p["cells"])
            s.velocity = wp.vec2d(*p["velocity"])
            s.wavevector = wp.vec2d(*p["wavevector"])
            s.omega = float(p["omega"])
            s.sine = int(p["sine"])
            s.key = wp.uint32(p["key"])
            structs.append(s)
        self._layers = wp.array(structs, dtype=NoiseLayer, device=self.device)
        self.fields = wp.zeros((1, n, n), dtype=vec8, device=self.device)
        self.foam = wp.zeros((1, n, n), dtype=float, device=self.device)
        self._split = parallel.Splitter(self.device, int(threads or os.cpu_count() or 1), "ocean")

    def _compute_fields(self, t: float) -> None:
        self._split(lambda row0, rows: noise_heightfield_launch(
            self._layers, self.patch_sizes[0], t, self.fields, row0, rows,
            device=self.device), self.n)

    def frame(self, t: float, history: bool = True) -> OceanFrame:
        """The noise ocean at time t [s] (`history` is accepted for interface parity)."""
        t = float(t)
        self._compute_fields(t)
        return OceanFrame(time=t, patch_sizes=self.patch_sizes, fields=self.fields,
                          foam=self.foam)

    def tetrahedron_step(self) -> float:
        """The default step of `normals_tetrahedron` [m]: ``TETRAHEDRON_STEP`` finest cells."""
        cells = max(int(p["cells"]) for p in self.layers_host)
        return TETRAHEDRON_STEP * self.patch_sizes[0] / cells

    def normals_tetrahedron(self, x, z, t: float, step: float | None = None) -> np.ndarray:
        """Unit normals (..., 3) by `noise_normal_tetrahedron` at world points (x, z) [m],
        time t [s], step [m] (default `tetrahedron_step`)."""
        step = self.tetrahedron_step() if step is None else float(step)
        x, z = np.broadcast_arrays(np.asarray(x, dtype=np.float64),
                                   np.asarray(z, dtype=np.float64))
        xs = wp.array(np.ascontiguousarray(x).ravel(), dtype=wp.float64, device=self.device)
        zs = wp.array(np.ascontiguousarray(z).ravel(), dtype=wp.float64, device=self.device)
        out = wp.empty(xs.shape[0], dtype=wp.vec3, device=self.device)
        if xs.shape[0]:
            wp.launch(noise_normal_points, dim=xs.shape[0],
                      inputs=[self._layers, self.patch_sizes[0], float(t), step, xs, zs, out],
                      device=self.device)
        return out.numpy().reshape(x.shape + (3,))

    def sample(self, x, z, t: float) -> np.ndarray:
        """Exact (h, dh/dx, dh/dz) [m, 1, 1] at world points (x, z) [m], time t [s].

        Returns float32 of shape broadcast(x, z).shape + (3,).
        """
        x, z = np.broadcast_arrays(np.asarray(x, dtype=np.float64),
                                   np.asarray(z, dtype=np.float64))
        xs = wp.array(np.ascontiguousarray(x).ravel(), dtype=wp.float64, device=self.device)
        zs = wp.array(np.ascontiguousarray(z).ravel(), dtype=wp.float64, device=self.device)
        out = wp.empty(xs.shape[0], dtype=wp.vec3, device=self.device)
        if xs.shape[0]:
            wp.launch(noise_points, dim=xs.shape[0],
                      inputs=[self._layers, self.patch_sizes[0], float(t), xs, zs, out],
                      device=self.device)
        return out.numpy().reshape(x.shape + (3,))
