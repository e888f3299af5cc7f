"""Tetrahedron-sampled normals (four SDF taps, Quilez) of scene objects and of the noise
wave model, against analytic normals: a sphere's (p - c) / r, a box's face normals, a
capsule's radial and cap normals, and the noise heightfield's analytic gradient."""

from __future__ import annotations

import numpy as np
import pytest

from oceanwarp.util.warp_runtime import init

init()

from oceanwarp import config  # noqa: E402
from oceanwarp.ocean.noise import NoiseOcean  # noqa: E402
from oceanwarp.render import scene  # noqa: E402
from oceanwarp.schema import SceneObject  # noqa: E402

# Angular error bound of object normals [deg]. The tetrahedron is first order: its
# truncation is h times the mixed second derivatives, <= h / (2 r) = 2.5e-4 rad = 0.014
# deg on a sphere at h = 5e-4 r, plus float32 rounding of the taps (~1e-7 of the size
# over the step, ~0.01 deg); measured maxima 0.028 deg.
OBJECT_BOUND_DEG = 0.05


def angle_deg(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def unit(rng, count):
    d = rng.normal(size=(count, 3))
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def placed(obj: SceneObject):
    objs = scene.SceneObjects([obj], device="cpu")
    return objs, objs.placed[0].center, objs.placed[0].rotation


@pytest.mark.parametrize("position", [(3.0, 2.0, -30.0), (4000.0, 1.0, -3000.0)])
def test_sphere_normal_is_radial(position):
    objs, c, _ = placed(SceneObject(shape="sphere", position=position, size=(1.7, 1.7, 1.7),
                                    rotation=(20.0, 35.0, -10.0)))
    rng = np.random.default_rng(1)
    p = (c + 1.7 * unit(rng, 2000)).astype(np.float32)
    n = scene.object_normal_np(objs, 0, p)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-5)
    # The reference uses the float32 point the kernel sees: 5 km from the origin the
    # world point itself is rounded by 0.5 mm, the normal still points from the centre.
    err = angle_deg(n, p.astype(np.float64) - c)
    assert err.max() < OBJECT_BOUND_DEG, err.max()


def test_box_face_normals_are_the_rotated_axes():
    half = np.array([2.0, 0.5, 1.0])
    objs, c, rot = placed(SceneObject(shape="box", position=(-5.0, 1.0, -20.0),
                                      size=tuple(half), rotation=(10.0, -40.0, 25.0)))
    h = float(scene.NORMAL_EPSILON) * half.max()
    rng = np.random.default_rng(2)
    for axis in range(3):
        for sign in (-1.0, 1.0):
            q = rng.uniform(-1.0, 1.0, size=(300, 3)) * (half - 3.0 * h)  # off the edges
            q[:, axis] = sign * half[axis]
            p = (c + q @ rot.T).astype(np.float32)
            n = scene.object_normal_np(objs, 0, p)
            expected = sign * rot[:, axis]
            err = angle_deg(n, np.broadcast_to(expected, n.shape))
            assert err.max() < OBJECT_BOUND_DEG, (axis, sign, err.max())


def test_capsule_normals_are_radial_and_spherical_at_the_caps():
    radius, half_len = 0.6, 1.5
    objs, c, rot = placed(SceneObject(shape="capsule", position=(2.0, 3.0, -15.0),
                                      size=(radius, half_len, 1.0), rotation=(0.0, 0.0, 70.0)))
    rng = np.random.default_rng(3)
    # The cylinder: local normal (cos a, 0, sin a).
    a = rng.uniform(0.0, 2.0 * np.pi, 500)
    y = rng.uniform(-half_len, half_len, 500)
    radial = np.stack([np.cos(a), np.zeros_like(a), np.sin(a)], axis=-1)
    q = radial * radius + np.stack([np.zeros_like(y), y, np.zeros_like(y)], axis=-1)
    p = (c + q @ rot.T).astype(np.float32)
    err = angle_deg(scene.object_normal_np(objs, 0, p), radial @ rot.T)
    assert err.max() < OBJECT_BOUND_DEG, err.max()
    # The caps: (q - (0, +-L, 0)) / r.
    d = unit(rng, 500)
    d[:, 1] = np.abs(d[:, 1])
    for sign in (-1.0, 1.0):
        dd = d * np.array([1.0, sign, 1.0])
        q = dd * radius + np.array([0.0, sign * half_len, 0.0])
        p = (c + q @ rot.T).astype(np.float32)
        err = angle_deg(scene.object_normal_np(objs, 0, p), dd @ rot.T)
        assert err.max() < OBJECT_BOUND_DEG, (sign, err.max())


def test_box_edges_are_rounded_only_within_the_step():
    # Within the step of an edge the normal blends the two faces; beyond a few steps it
    # is the face's. A check that the step is what the docstring says (of the size).
    half = np.array([1.0, 1.0, 1.0])
    objs, c, _ = placed(SceneObject(shape="box", position=(0.0, 0.0, -10.0), size=tuple(half)))
    h = float(scene.NORMAL_EPSILON)
    offsets = np.array([0.2 * h, 10.0 * h])  # from the edge x = z = 1, along -x on the z face
    q = np.stack([1.0 - offsets, np.zeros(2), np.ones(2)], axis=-1)
    n = scene.object_normal_np(objs, 0, (c + q).astype(np.float32))
    assert n[0, 0] > 0.05  # leans toward +x near the edge
    assert angle_deg(n[1:], np.array([[0.0, 0.0, 1.0]]))[0] < OBJECT_BOUND_DEG


# --------------------------------------------------------------------------------------
# The noise wave model
# --------------------------------------------------------------------------------------


def noise_ocean(**noise):
    cfg = config.from_dict({"seed": 5, "ocean": {
        "model": "noise", "resolution": 32, "patch_size": 200.0, "cascades": 1,
        "noise": noise}})
    return NoiseOcean(cfg)


@pytest.mark.parametrize("noise", [{}, {"octaves": 8, "sine_layers": 3, "amplitude": 2.0}])
def test_noise_tetrahedron_normal_matches_the_analytic_gradient(noise):
    ocean = noise_ocean(**noise)
    rng = np.random.default_rng(4)
    x, z = rng.uniform(-150.0, 350.0, 3000), rng.uniform(-150.0, 350.0, 3000)
    s = ocean.sample(x, z, 4.5).astype(np.float64)
    analytic = np.stack([-s[..., 1], np.ones_like(x), -s[..., 2]], axis=-1)
    n = ocean.normals_tetrahedron(x, z, 4.5)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-5)
    err = angle_deg(n, analytic)
    # Bound [deg]: truncation at e = 1 % of the finest cell plus float32 rounding of the
    # heights and lattice coordinates over 2 e; measured maxima 0.019 (default layers)
    # and 0.068 (8 octaves, 46 degree slopes).
    assert err.max() < 0.1, err.max()
    assert err.mean() < 0.01, err.mean()
    # The steepest slopes are tilted well away from vertical, so the check has teeth.
    assert angle_deg(analytic, np.array([[0.0, 1.0, 0.0]])).max() > 10.0


def test_noise_tetrahedron_error_falls_with_the_step():
    # Truncation-dominated at coarse steps: halving the step divides the mean error by
    # 2 (first order, the y row) to 4 (second order, the x and z rows).
    ocean = noise_ocean(octaves=3, sine_layers=2)
    rng = np.random.default_rng(6)
    x, z = rng.uniform(0.0, 200.0, 2000), rng.uniform(0.0, 200.0, 2000)
    s = ocean.sample(x, z, 1.0).astype(np.float64)
    analytic = np.stack([-s[..., 1], np.ones_like(x), -s[..., 2]], axis=-1)
    cell = 200.0 / max(int(p["cells"]) for p in ocean.layers_host)
    e1 = angle_deg(ocean.normals_tetrahedron(x, z, 1.0, 0.2 * cell), analytic).mean()
    e2 = angle_deg(ocean.normals_tetrahedron(x, z, 1.0, 0.1 * cell), analytic).mean()
    assert 2.0 < e1 / e2 < 4.5, (e1, e2)
