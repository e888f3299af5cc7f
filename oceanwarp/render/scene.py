"""Scene objects: signed-distance spheres, boxes and capsules, optionally riding the waves.

Each `SceneObject` of the config becomes one `ObjectParams` (a Warp struct) per frame:
shape, centre, the rotation world <- local, size and material. ``scene_map`` is the
union of their signed distances; rays are sphere-traced against it inside each
object's bounding sphere only, so a scene costs nothing where rays miss its objects.

Floating objects (``float: true``) are placed on the host once per frame: the centre
sits ``draft`` below the ocean surface above its (x, z) (`heights_at` with all cascades)
and the object is tilted so that its local +Y follows the ocean normal there, after its
own Euler rotation (XYZ order: R = Rz Ry Rx, applied to local coordinates).

Device functions: ``scene_map``, ``trace_objects``, ``object_normal`` (four SDF taps on
a tetrahedron, below), ``sun_visibility`` (a shadow ray toward the sun with the penumbra of the
finite sun: the smallest d / (t tan(sun radius)) along the ray, smoothstepped).

Normals by the tetrahedron technique (I. Quilez, "normals for an SDF",
https://iquilezles.org/articles/normalsSDF/): n = normalize(sum_i k_i d(p + h k_i)) with
k_i the corners (1,-1,-1), (-1,-1,1), (-1,1,-1), (1,1,1) of a tetrahedron: four
distance evaluations where central differences take six. Since sum_i k_i = 0 and
sum_i k_i k_i^T = 4 I it is the gradient, but only to first order: the third moment
sum_i k_i k_i k_i does not vanish (its xyz entries are 4), which leaves an error of h
times the mixed second derivatives (d_yz, d_xz, d_xy), at most h / (2 r) rad on a sphere
of radius r. The taps are offsets from the object's centre (p - c + h k_i, in world
axes, each rotated into the object's frame for its distance), so their float32 rounding
(~1e-7 of the size over the step) depends on the object's size, not on its distance from
the world origin. (Rotating p - c into the object's frame once and tapping there is as
accurate, but its rounding differed between the beauty's and the passes' kernel modules,
by up to 3e-4 of an object's radiance, which broke the exact sum of the render passes;
probably their different compiler flags.) The step
h = ``NORMAL_EPSILON`` times the object's largest size component balances the two:
measured on a 1.7 m sphere, within 0.028 degrees of (p - c) / r (mean 0.004) at 30 m
and at 5 km from the origin alike, where the former world-frame central differences
erred by up to 0.16 degrees beyond 300 m. Box edges are rounded over about h, far below
a pixel at any distance the march resolves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from oceanwarp.ocean.frame import OceanFrame
from oceanwarp.ocean.sampling import surface_at
from oceanwarp.schema import ObjectShape, SceneObject

wp.set_module_options({"enable_backward": False})

SHAPE_SPHERE = wp.constant(0)
SHAPE_BOX = wp.constant(1)
SHAPE_CAPSULE = wp.constant(2)
_SHAPE_IDS = {ObjectShape.sphere: 0, ObjectShape.box: 1, ObjectShape.capsule: 2}

TRACE_STEPS = wp.constant(128)
"""Sphere-tracing step limit per ray."""
HIT_EPSILON = wp.constant(2.0e-4)
"""Surface distance accepted as a hit, relative to the distance along the ray [1]."""
NORMAL_EPSILON = wp.constant(5.0e-4)
"""Tetrahedron step h of object normals, relative to the object's largest size [1]:
first-order truncation (~h / 2 rad on a sphere) against float32 rounding (~1e-7 / h)."""
FLOAT_ITERATIONS = 6
"""Fixed-point steps of the displacement inversion when placing floating objects."""


@wp.struct
class ObjectParams:
    """One object, kernel side."""

    shape: int
    """SHAPE_SPHERE, SHAPE_BOX or SHAPE_CAPSULE."""
    center: wp.vec3
    """[m]"""
    rotation: wp.mat33
    """World <- local rotation."""
    size: wp.vec3
    """Sphere: radius in x; box: half extents; capsule: radius in x, half length in y [m]."""
    bound: float
    """Bounding-sphere radius [m]."""
    albedo: wp.vec3
    roughness: float
    metallic: float
    diffuse_roughness: float
    """Oren-Nayar sigma of the diffuse lobe (`brdf.eon_diffuse`) [1]."""


@dataclass(frozen=True)
class PlacedObject:
    """Where an object is in one frame (host side, for tests and exporters)."""

    center: np.ndarray
    rotation: np.ndarray
    """3 x 3, world <- local."""


# ----------------------------------------------------------------------------- device


@wp.func
def shape_distance(shape: int, size: wp.vec3, p: wp.vec3):
    """Signed distance [m] of local point ``p`` to a primitive centred at the origin."""
    if shape == SHAPE_BOX:
        q = wp.vec3(wp.abs(p[0]), wp.abs(p[1]), wp.abs(p[2])) - size
        outside = wp.length(wp.max(q, wp.vec3(0.0)))
        return outside + wp.min(wp.max(q[0], wp.max(q[1], q[2])), 0.0)
    if shape == SHAPE_CAPSULE:
        y = wp.clamp(p[1], -size[1], size[1])
        return wp.length(p - wp.vec3(0.0, y, 0.0)) - size[0]
    return wp.length(p) - size[0]


@wp.func
def object_distance(obj: ObjectParams, p: wp.vec3):
    """Signed distance [m] of world point ``p`` to one object."""
    local = wp.transpose(obj.rotation) * (p - obj.center)
    return shape_distance(obj.shape, obj.size, local)


@wp.func
def scene_map(objects: wp.array(dtype=ObjectParams), count: int, p: wp.vec3):
    """(distance [m], object index) of the nearest object to ``p``; (1e30, -1) if none."""
    best = wp.float32(1.0e30)
    best_id = wp.int32(-1)
    for i in range(count):
        d = object_distance(objects[i], p)
        if d < best:
            best = d
            best_id = i
    return best, best_id


@wp.func
def _bound_interval(obj: ObjectParams, o: wp.vec3, d: wp.vec3):
    """Ray parameters (t0, t1) inside the object's bounding sphere; t1 < t0 if missed."""
    oc = o - obj.center
    b = wp.dot(oc, d)
    c = wp.dot(oc, oc) - obj.bound * obj.bound
    disc = b * b - c
    if disc < 0.0:
        return 1.0, -1.0
    s = wp.sqrt(disc)
    return -b - s, -b + s


@wp.func
def trace_objects(objects: wp.array(dtype=ObjectParams), count: int, o: wp.vec3, d: wp.vec3,
                  tmax: float):
    """Nearest object hit along the ray: (t [m], object index), or (tmax, -1)."""
    best_t = tmax
    best_id = wp.int32(-1)
    for i in range(count):
        obj = objects[i]
        t0, t1 = _bound_interval(obj, o, d)
        t = wp.max(t0, 0.0)
        t_end = wp.min(t1, best_t)
        if t < t_end:
            for _step in range(TRACE_STEPS):
                dist = object_distance(obj, o + t * d)
                if dist < HIT_EPSILON * (1.0 + t):
                    best_t = t
                    best_id = i
                    break
                t += dist
                if t >= t_end:
                    break
    return best_t, best_id


@wp.func
def object_normal(obj: ObjectParams, p: wp.vec3):
    """Unit outward normal (world) of one object at world point ``p``: four SDF taps on a
    tetrahedron of step h around ``p``, taken relative to the object's centre (module
    docstring)."""
    h = NORMAL_EPSILON * wp.max(obj.size[0], wp.max(obj.size[1], obj.size[2]))
    rt = wp.transpose(obj.rotation)
    dp = p - obj.center
    k0 = wp.vec3(1.0, -1.0, -1.0)
    k1 = wp.vec3(-1.0, -1.0, 1.0)
    k2 = wp.vec3(-1.0, 1.0, -1.0)
    k3 = wp.vec3(1.0, 1.0, 1.0)
    g = (k0 * shape_distance(obj.shape, obj.size, rt * (dp + h * k0))
         + k1 * shape_distance(obj.shape, obj.size, rt * (dp + h * k1))
         + k2 * shape_distance(obj.shape, obj.size, rt * (dp + h * k2))
         + k3 * shape_distance(obj.shape, obj.size, rt * (dp + h * k3)))
    length = wp.length(g)
    if length > 0.0:
        return g / length
    return wp.vec3(0.0, 1.0, 0.0)


@wp.func
def sun_visibility(objects: wp.array(dtype=ObjectParams), count: int, p: wp.vec3,
                   sun_dir: wp.vec3, tan_sun_radius: float, skip: int):
    """Fraction of the sun seen from ``p`` past the objects (1 = unshadowed).

    ``skip`` is an object not to test (the one ``p`` lies on; -1 for none): its own
    shading already has n.l. The penumbra follows the sun's angular radius.
    """
    vis = wp.float32(1.0)
    for i in range(count):
        if i != skip:
            obj = objects[i]
            t0, t1 = _bound_interval(obj, p, sun_dir)
            t = wp.max(t0, 1.0e-3)
            if t < t1:
                for _step in range(TRACE_STEPS):
                    dist = object_distance(obj, p + t * sun_dir)
                    vis = wp.min(vis, dist / (t * tan_sun_radius))
                    if vis <= 0.0:
                        break
                    t += wp.max(dist, 1.0e-3 * (1.0 + t))
                    if t >= t1:
                        break
    v = wp.clamp(vis, 0.0, 1.0)
    return v * v * (3.0 - 2.0 * v)


@wp.kernel
def _object_normal_kernel(objects: wp.array(dtype=ObjectParams), index: int,
                          points: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    out[i] = object_normal(objects[index], points[i])


# ----------------------------------------------------------------------------- host


def object_normal_np(objects: SceneObjects, index: int, points, device=None) -> np.ndarray:
    """``object_normal`` of object ``index`` of ``objects`` (as placed) at world
    ``points`` (..., 3) [m]: unit normals (..., 3). ``device`` defaults to the objects'."""
    dev = objects.device if device is None else wp.get_device(device)
    pts = np.asarray(points, dtype=np.float32)
    flat = wp.array(np.ascontiguousarray(pts.reshape(-1, 3)), dtype=wp.vec3, device=dev)
    arr = objects.array if dev == objects.device else objects.array.to(dev)
    out = wp.empty(flat.shape[0], dtype=wp.vec3, device=dev)
    if flat.shape[0]:
        wp.launch(_object_normal_kernel, dim=flat.shape[0], inputs=[arr, int(index), flat, out],
                  device=dev)
    return out.numpy().reshape(pts.shape)


def euler_xyz(degrees) -> np.ndarray:
    """Rotation matrix R = Rz Ry Rx of Euler angles (x, y, z) [deg]."""
    ax, ay, az = (math.radians(a) for a in degrees)
    cx, sx, cy, sy, cz, sz = (math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay),
                              math.cos(az), math.sin(az))
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def rotation_to(normal) -> np.ndarray:
    """The smallest rotation taking +Y to unit ``normal`` (Rodrigues)."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    up = np.array([0.0, 1.0, 0.0])
    axis = np.cross(up, n)
    s = np.linalg.norm(axis)
    c = float(np.dot(up, n))
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def _bound_radius(shape: ObjectShape, size) -> float:
    if shape == ObjectShape.box:
        return float(np.linalg.norm(size))
    if shape == ObjectShape.capsule:
        return float(size[0] + size[1])
    return float(size[0])


def place_objects(objects: list[SceneObject], frame: OceanFrame | None) -> list[PlacedObject]:
    """Centres and rotations of the objects in ``frame`` (floating ones ride the surface)."""
    placed = [PlacedObject(np.asarray(o.position, dtype=np.float64), euler_xyz(o.rotation))
              for o in objects]
    floating = [i for i, o in enumerate(objects) if o.float]
    if floating and frame is not None:
        xs = np.array([objects[i].position[0] for i in floating])
        zs = np.array([objects[i].position[2] for i in floating])
        heights, normals = surface_at(frame, xs, zs, iterations=FLOAT_ITERATIONS)
        for j, i in enumerate(floating):
            o = objects[i]
            center = np.array([o.position[0], float(heights[j]) - o.draft, o.position[2]])
            rotation = rotation_to(normals[j]) @ euler_xyz(o.rotation)
            placed[i] = PlacedObject(center, rotation)
    return placed


def object_params(objects: list[SceneObject], placed: list[PlacedObject]) -> list[ObjectParams]:
    """The kernel structs of the objects at their placed poses."""
    out = []
    for o, p in zip(objects, placed, strict=True):
        s = ObjectParams()
        s.shape = _SHAPE_IDS[o.shape]
        s.center = wp.vec3(*p.center.astype(np.float32))
        s.rotation = wp.mat33(*p.rotation.astype(np.float32).reshape(-1))
        s.size = wp.vec3(*o.size)
        s.bound = _bound_radius(o.shape, o.size) * 1.001 + 1e-4
        s.albedo = wp.vec3(*o.material.albedo)
        s.roughness = float(o.material.roughness)
        s.metallic = float(o.material.metallic)
        s.diffuse_roughness = float(o.material.diffuse_roughness)
        out.append(s)
    return out


class SceneObjects:
    """The objects of a config on one device: `update(frame)` places them per frame."""

    def __init__(self, objects: list[SceneObject], device="cpu"):
        self.objects = list(objects)
        self.device = wp.get_device(device)
        self.count = len(self.objects)
        # An array of at least one element, so kernels always get a valid array.
        self.array = wp.empty(max(self.count, 1), dtype=ObjectParams, device=self.device)
        self.placed: list[PlacedObject] = []
        self.update(None)

    def update(self, frame: OceanFrame | None) -> list[PlacedObject]:
        """Place the objects for ``frame`` and upload them."""
        self.placed = place_objects(self.objects, frame)
        if self.count:
            params = object_params(self.objects, self.placed)
            host = wp.array(params, dtype=ObjectParams, device="cpu")
            wp.copy(self.array, host)
        return self.placed
