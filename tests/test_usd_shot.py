"""`export-usd --shot --grid camera` (#18): the shot as USD sees it, and as Blender renders it.

The stage is read back with pxr and checked against independent computations: the
camera through `Gf.Camera`'s own projection against the renderer's `camera.project`,
the dome's HDRI through OpenEXR's latlong formula (which USD's DomeLight follows)
against `Environment.radiance_np`, the sun's irradiance against `Environment`, the
camera grid's projected edges against the requested spacing, its roughness against
`spectrum.slope_variance_above` evaluated here, both up axes against each other; then
UsdValidation. The Blender part (PyPI `bpy` in .venv-blender, skipped without it)
imports the shot with `tools/blender_import_shot.py`, renders it with Cycles and
compares with `oceanwarp render` of the same frame: horizon row, glint centre, and the
mean radiance of the sky, the sea off the glint and the glint.
"""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom, UsdLux, UsdRender, UsdValidation  # noqa: E402

from oceanwarp import cli, config  # noqa: E402
from oceanwarp.io import usd  # noqa: E402
from oceanwarp.io.images import read_image  # noqa: E402

from .conftest import ROOT  # noqa: E402

W, H = 320, 180
SHOT = f"""\
seed: 7
ocean:
  resolution: 64
  patch_size: 400.0
  cascades: 3
  spectrum: {{type: jonswap, wind_speed: 10.0, wind_direction: -70.0, fetch: 300.0}}
camera: {{position: [0.0, 6.0, 0.0], look_at: [0.0, 2.5, -100.0], fov: 50.0}}
sun: {{elevation: 25.0, azimuth: -80.0}}
render: {{width: {W}, height: {H}, samples: 4}}
animation: {{fps: 24.0, frames: 4}}
scene:
  objects:
    - {{shape: sphere, position: [4, 0, -30], size: [1.2, 1.2, 1.2], float: true, draft: 0.4}}
    - {{shape: box, position: [-10, 1, -45], size: [1, 2, 0.5], rotation: [0, 30, 0]}}
"""
KEYS = """\
  keys:
    - {time: 0.0, position: [0, 6, 0], look_at: [0, 2.5, -100]}
    - {time: 0.125, position: [3, 7, -2], look_at: [10, 2, -100], fov: 40}
"""
CAMERA = "camera: {position: [0.0, 6.0, 0.0], look_at: [0.0, 2.5, -100.0], fov: 50.0}\n"
SHOT_KEYS = SHOT.replace(CAMERA, "camera:\n  position: [0.0, 6.0, 0.0]\n"
                         "  look_at: [0.0, 2.5, -100.0]\n  fov: 50.0\n" + KEYS)
PPV = 2.0


def export(tmp_path, name, text, *extra, frames="0"):
    cfg = tmp_path / f"{name}.yaml"
    cfg.write_text(text)
    out = tmp_path / name / "shot.usdc"
    report = tmp_path / name / "report.json"
    code = cli.main(["export-usd", str(cfg), "-o", str(out), "--frames", frames, "--shot",
                     "--grid", "camera", "--pixels-per-vertex", str(PPV), "--threads", "2",
                     "--hdri-width", "256", "--report", str(report), "-q", *extra])
    assert code == 0
    return cfg, out, json.loads(report.read_text())


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    d = tmp_path_factory.mktemp("shot")
    y = export(d, "y", SHOT, frames="0:1")
    z = export(d, "z", SHOT, "--up-axis", "Z", frames="0:1")
    return {"y": y, "z": z, "dir": d}


def load(path):
    stage = Usd.Stage.Open(str(path))
    assert stage, path
    return stage


def basis(stage) -> np.ndarray:
    """Stage <- simulation (Y up) rotation."""
    return np.eye(3) if UsdGeom.GetStageUpAxis(stage) == "Y" else \
        np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])


def usd_project(stage, frame, points_sim) -> np.ndarray:
    """Pixel (column, row) of simulation-frame points through the stage's camera, by
    pxr's own Gf.Camera frustum (view and projection matrices), y flipped to rows."""
    cam = UsdGeom.Camera(stage.GetPrimAtPath(usd.CAMERA_PATH)).GetCamera(
        Usd.TimeCode(frame))
    frustum = cam.frustum
    m = np.array(frustum.ComputeViewMatrix()) @ np.array(frustum.ComputeProjectionMatrix())
    p = np.asarray(points_sim, dtype=np.float64) @ basis(stage).T
    hom = np.concatenate([p, np.ones((len(p), 1))], axis=1) @ m
    ndc = hom[:, :2] / hom[:, 3:4]
    res = stage.GetPrimAtPath(usd.RENDER_SETTINGS_PATH).GetAttribute("resolution").Get()
    return np.stack([(ndc[:, 0] + 1) * 0.5 * res[0], (1 - ndc[:, 1]) * 0.5 * res[1]], axis=1)


# ----------------------------------------------------------------------------- stage


def test_camera_projects_like_the_renderer(shots):
    from oceanwarp.render.camera import project

    cfg_path, out, _ = shots["y"]
    cfg = config.load(cfg_path)
    stage = load(out)
    settings = UsdRender.Settings(stage.GetPrimAtPath(usd.RENDER_SETTINGS_PATH))
    assert tuple(settings.GetResolutionAttr().Get()) == (W, H)
    assert [str(t) for t in settings.GetCameraRel().GetTargets()] == [usd.CAMERA_PATH]
    assert stage.GetMetadata("renderSettingsPrimPath") == usd.RENDER_SETTINGS_PATH
    cam = UsdGeom.Camera(stage.GetPrimAtPath(usd.CAMERA_PATH))
    va, f = cam.GetVerticalApertureAttr().Get(), cam.GetFocalLengthAttr().Get()
    assert math.degrees(2 * math.atan(va / (2 * f))) == pytest.approx(50.0, abs=1e-4)
    assert cam.GetHorizontalApertureAttr().Get() / va == pytest.approx(W / H, rel=1e-6)
    rng = np.random.default_rng(3)
    pts = np.stack([rng.uniform(-40, 40, 200), rng.uniform(-2, 8, 200),
                    rng.uniform(-300, -10, 200)], axis=1)
    ours = project(cfg.camera, W, H, pts)
    np.testing.assert_allclose(usd_project(stage, 0, pts), ours, atol=1e-3)


def test_animated_camera_follows_the_keys(tmp_path):
    from oceanwarp.render.camera import project

    cfg_path, out, _ = export(tmp_path, "keys", SHOT_KEYS, frames="0:3")
    cfg = config.load(cfg_path)
    stage = load(out)
    pts = np.array([[0.0, 0.0, -50.0], [20.0, 3.0, -200.0], [-15.0, 1.0, -80.0]])
    moved = []
    for f in (0, 1, 3):
        ours = project(cfg.camera, W, H, pts, cfg.frame_time(f))
        np.testing.assert_allclose(usd_project(stage, f, pts), ours, atol=1e-3)
        moved.append(ours)
    assert np.abs(moved[0] - moved[-1]).max() > 10.0  # the keys really move the image


def test_sun_and_dome_carry_the_renderers_light(shots):
    from oceanwarp.render.environment import Environment

    cfg_path, out, _ = shots["y"]
    cfg = config.load(cfg_path)
    env = Environment.from_config(cfg)
    stage = load(out)
    sun = UsdLux.DistantLight(stage.GetPrimAtPath(usd.SUN_PATH))
    assert sun.GetAngleAttr().Get() == pytest.approx(cfg.sun.angular_diameter)
    assert sun.GetNormalizeAttr().Get() is True  # intensity is then an illuminance
    e = (sun.GetIntensityAttr().Get() * 2 ** sun.GetExposureAttr().Get()
         * np.array(sun.GetColorAttr().Get()))
    np.testing.assert_allclose(e, env.sun_irradiance, rtol=1e-6)
    # The light travels along its -Z: from the sun.
    m = np.array(UsdGeom.Xformable(sun).ComputeLocalToWorldTransform(0))
    np.testing.assert_allclose(-m[2, :3], -env.sun_dir, atol=1e-6)

    dome = UsdLux.DomeLight(stage.GetPrimAtPath(usd.DOME_PATH))
    asset = dome.GetTextureFileAttr().Get()
    assert asset.path == "./shot.sky.exr"  # relative, beside the stage
    assert asset.resolvedPath and (out.parent / "shot.sky.exr").is_file()
    assert dome.GetTextureFormatAttr().Get() == "latlong"
    assert dome.GetIntensityAttr().Get() == 1.0 and dome.GetExposureAttr().Get() == 0.0
    img, _ = read_image(out.parent / "shot.sky.exr")
    h, w = img.shape[:2]
    # OpenEXR latlong: pixel x -> longitude +pi .. -pi, y -> latitude +pi/2 .. -pi/2;
    # longitude 0 is +Z, pi/2 is +X: direction (cos lat sin lon, sin lat, cos lat cos lon).
    rows, cols = np.meshgrid(np.arange(5, h // 2, 9), np.arange(0, w, 13), indexing="ij")
    lon = math.pi - (cols + 0.5) / w * 2 * math.pi
    lat = math.pi / 2 - (rows + 0.5) / h * math.pi
    d = np.stack([np.cos(lat) * np.sin(lon), np.sin(lat), np.cos(lat) * np.cos(lon)], -1)
    expected = env.radiance_np(d.reshape(-1, 3)).reshape(d.shape)
    # half-float storage (2^-11) and the sky-view table `latlong` resamples: 0.5 %
    np.testing.assert_allclose(img[rows, cols], expected, rtol=5e-3, atol=1e-6)


def test_objects_are_prims_and_floating_ones_ride_the_waves(shots):
    from oceanwarp.ocean.sampling import surface_at
    from oceanwarp.ocean.simulate import make_ocean
    from oceanwarp.render.scene import FLOAT_ITERATIONS

    cfg_path, out, _ = shots["y"]
    cfg = config.load(cfg_path)
    stage = load(out)
    sphere = UsdGeom.Sphere(stage.GetPrimAtPath(f"{usd.OBJECTS_PATH}/Object0_sphere"))
    box = UsdGeom.Cube(stage.GetPrimAtPath(f"{usd.OBJECTS_PATH}/Object1_box"))
    assert sphere.GetRadiusAttr().Get() == pytest.approx(1.2)
    ocean = make_ocean(cfg)
    for f in (0, 1):
        m = np.array(UsdGeom.Xformable(sphere).ComputeLocalToWorldTransform(f))
        frame = ocean.frame(cfg.frame_time(f))
        h, _ = surface_at(frame, np.array([4.0]), np.array([-30.0]),
                          iterations=FLOAT_ITERATIONS)
        np.testing.assert_allclose(m[3, :3], [4.0, float(h[0]) - 0.4, -30.0], atol=1e-4)
    # The box: its unit cube scaled to the half extents, turned 30 deg about y.
    m = np.array(UsdGeom.Xformable(box).ComputeLocalToWorldTransform(0))
    corner = np.array([1.0, 1.0, 1.0, 1.0]) @ m
    a = math.radians(30)
    rot = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    np.testing.assert_allclose(corner[:3], rot @ [1.0, 2.0, 0.5] + [-10, 1, -45], atol=1e-9)
    binding = UsdShadeMaterial(box.GetPrim())
    assert binding == f"{usd.SHOT_LOOKS_PATH}/Object1_box"


def UsdShadeMaterial(prim) -> str:  # noqa: N802
    from pxr import UsdShade

    mat, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    return str(mat.GetPath())


def test_both_up_axes_give_the_same_shot(shots):
    sy, sz = load(shots["y"][1]), load(shots["z"][1])
    rng = np.random.default_rng(5)
    pts = np.stack([rng.uniform(-30, 30, 50), rng.uniform(0, 5, 50),
                    rng.uniform(-200, -10, 50)], axis=1)
    np.testing.assert_allclose(usd_project(sz, 1, pts), usd_project(sy, 1, pts), atol=1e-6)
    b = basis(sz)
    for path in (usd.SUN_PATH, usd.DOME_PATH):
        my = np.array(UsdGeom.Xformable(sy.GetPrimAtPath(path)).ComputeLocalToWorldTransform(0))
        mz = np.array(UsdGeom.Xformable(sz.GetPrimAtPath(path)).ComputeLocalToWorldTransform(0))
        np.testing.assert_allclose(mz[:3, :3], my[:3, :3] @ b.T, atol=1e-12)
    py = np.array(UsdGeom.Mesh(sy.GetPrimAtPath(usd.MESH_PATH)).GetPointsAttr().Get(1))
    pz = np.array(UsdGeom.Mesh(sz.GetPrimAtPath(usd.MESH_PATH)).GetPointsAttr().Get(1))
    np.testing.assert_allclose(pz, py @ b.T, atol=1e-4)


def test_usd_validation_and_asset_checks(shots):
    for key in ("y", "z"):
        stage = load(shots[key][1])
        validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
        errors = [f"{e.GetName()}: {e.GetMessage()}"
                  for e in UsdValidation.ValidationContext(validators).Validate(stage)
                  if e.GetType() == UsdValidation.ValidationErrorType.Error]
        assert errors == []
        # What the validators do not check: every asset path resolves, lights and camera
        # are what the render settings name, gprims carry extents.
        for prim in stage.Traverse():
            for attr in prim.GetAttributes():
                v = attr.Get()
                if isinstance(v, pxr.Sdf.AssetPath) and v.path:
                    assert v.resolvedPath, f"{prim.GetPath()}.{attr.GetName()}: {v.path}"
            if prim.IsA(UsdGeom.Boundable):
                assert prim.GetAttribute("extent").HasAuthoredValue(), prim.GetPath()
        assert stage.GetPrimAtPath(usd.CAMERA_PATH).IsA(UsdGeom.Camera)


# ----------------------------------------------------------------------------- camera grid


def edges_on_screen(stage, cfg, frame):
    """Projected lengths [px] of the mesh's edges whose ends are both in the image and
    nearer than the coarsening distance, with their end points (simulation frame)."""
    from oceanwarp.render.camera import camera_pose, project

    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(usd.MESH_PATH))
    p = np.array(mesh.GetPointsAttr().Get(frame), dtype=np.float64) @ basis(stage)
    quads = np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 4)
    edges = np.concatenate([quads[:, [0, 1]], quads[:, [1, 2]]])
    px = project(cfg.camera, W, H, p, cfg.frame_time(frame))
    eye = camera_pose(cfg.camera, cfg.frame_time(frame)).position
    dist = np.hypot(p[:, 0] - eye[0], p[:, 2] - eye[2])
    a, b = px[edges[:, 0]], px[edges[:, 1]]
    inside = np.all((a >= 0) & (a <= [W, H]) & (b >= 0) & (b <= [W, H]), axis=1)
    near = (dist[edges[:, 0]] < 2000.0) & (dist[edges[:, 1]] < 2000.0)
    keep = inside & near
    return np.linalg.norm(a - b, axis=1)[keep]


def test_camera_grid_edges_are_the_requested_pixels_apart(shots):
    from oceanwarp.ocean.grid import camera_grid_points
    from oceanwarp.pipeline.usd import camera_view, plan_camera_grid
    from oceanwarp.render.camera import project

    cfg_path, out, report = shots["y"]
    cfg = config.load(cfg_path)
    # The grid itself (undisplaced): every on-screen edge nearer than the coarsening
    # distance within a factor 2 of the requested spacing (measured: 0.98 to 1.68).
    plan = plan_camera_grid(cfg, [0], usd.ExportOptions.from_config(cfg, lod="camera")
                            ).camera_grid
    x0, z0, _ = camera_grid_points(camera_view(cfg, 0.0), plan)
    g = np.stack([x0, np.zeros_like(x0), z0], -1)
    px = project(cfg.camera, W, H, g).reshape(plan.rings, plan.sectors, 2)
    dist = np.hypot(x0, z0).reshape(plan.rings, plan.sectors)
    ok = np.all((px >= 0) & (px <= [W, H]), axis=-1) & (dist < plan.coarsen_distance)
    for axis in (0, 1):
        a = np.linalg.norm(np.diff(px, axis=axis), axis=-1) / PPV
        m = (ok[1:] & ok[:-1]) if axis == 0 else (ok[:, 1:] & ok[:, :-1])
        assert m.sum() > 2000
        assert a[m].min() >= 0.5 and a[m].max() <= 2.0, (axis, a[m].min(), a[m].max())
    # The exported, displaced mesh: the waves tilt near edges toward or away from the eye;
    # 95 % stay within the factor 2 (measured: 97 %), the median near 1.
    stage = load(out)
    ratio = edges_on_screen(stage, cfg, 0) / PPV
    assert ratio.size > 5000
    inside = np.mean((ratio >= 0.5) & (ratio <= 2.0))
    assert inside > 0.95, (inside, np.percentile(ratio, [1, 50, 99]))
    assert 0.8 < np.median(ratio) < 1.4
    # The count and the bytes per frame reach the report.
    vertices = len(UsdGeom.Mesh(stage.GetPrimAtPath(usd.MESH_PATH)).GetPointsAttr().Get(0))
    frame = report["frames"][0]
    assert frame["vertices"] == vertices
    assert frame["mesh_bytes"] == 48 * vertices
    data = stage.GetRootLayer().customLayerData["oceanwarp"]
    assert data["lod"] == "camera" and data["vertices"] == vertices


def test_camera_grid_covers_the_frustum_with_a_margin(shots):
    """The undisplaced border of the grid lies outside the image (or beyond the far
    edge): a wave's displacement never shows the mesh's edge."""
    from oceanwarp.ocean.grid import camera_grid_points
    from oceanwarp.pipeline.usd import camera_view, plan_camera_grid
    from oceanwarp.render.camera import project

    cfg = config.load(shots["y"][0])
    options = plan_camera_grid(cfg, [0], usd.ExportOptions.from_config(cfg, lod="camera"))
    plan = options.camera_grid
    x0, z0, _ = camera_grid_points(camera_view(cfg, 0.0), plan)
    g = np.stack([x0, np.zeros_like(x0), z0], -1).reshape(plan.rings, plan.sectors, 3)
    for border in (g[0], g[:, 0], g[:, -1]):
        px = project(cfg.camera, W, H, border)
        out = ~np.all((px > -4) & (px < [W + 4, H + 4]), axis=1) | np.isnan(px[:, 0])
        assert out.all()


def test_roughness_primvar_holds_the_unresolved_slopes(shots):
    from oceanwarp.ocean import spectrum
    from oceanwarp.ocean.grid import camera_grid_points
    from oceanwarp.pipeline.usd import camera_view, plan_camera_grid

    cfg_path, out, _ = shots["y"]
    cfg = config.load(cfg_path)
    stage = load(out)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(usd.MESH_PATH))
    rough = np.array(UsdGeom.PrimvarsAPI(mesh).GetPrimvar("roughness").Get(0))
    options = plan_camera_grid(cfg, [0], usd.ExportOptions.from_config(cfg, lod="camera"))
    _, _, spacing = camera_grid_points(camera_view(cfg, 0.0), options.camera_grid)
    k_fft = math.pi * cfg.ocean.resolution / (cfg.ocean.patch_size / cfg.ocean.cascade_ratio ** 2)
    k = np.minimum(math.pi / spacing, k_fft)
    sigma2 = np.asarray(spectrum.slope_variance_above(cfg.ocean, k))
    expected = (cfg.water.roughness ** 2 + sigma2) ** 0.25
    # the frame's table is sampled 3 per octave and interpolated in log k
    np.testing.assert_allclose(rough, expected, rtol=0.03)
    rings = rough.reshape(options.camera_grid.rings, -1)[:, options.camera_grid.sectors // 2]
    # coarser vertices far away hold fewer of the slopes: rougher, never smoother
    assert np.all(np.diff(rings) >= -1e-6) and rings[-1] > 1.25 * rings[0]


def test_velocities_follow_the_points(tmp_path):
    """With a moving camera the grid moves too: velocities are the vertices' own, the
    difference of their positions (here over exactly one frame either side, so the two
    agree to float32 rounding; the waves alone would move them by a few m/s)."""
    from oceanwarp.pipeline.usd import export_usd

    fps = 960.0
    cfg_path = tmp_path / "vel.yaml"
    cfg_path.write_text(SHOT_KEYS.replace("fps: 24.0", f"fps: {fps}"))
    cfg = config.load(cfg_path)
    out = tmp_path / "vel.usdc"
    options = usd.ExportOptions.from_config(cfg, lod="camera", velocity_dt=1.0 / fps)
    export_usd(cfg, out, [59, 60, 61], options, threads=2, verbosity=-1)
    stage = load(out)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(usd.MESH_PATH))
    p0, p2 = (np.array(mesh.GetPointsAttr().Get(f), dtype=np.float64) for f in (59, 61))
    v1 = np.array(mesh.GetVelocitiesAttr().Get(60), dtype=np.float64)
    central = (p2 - p0) * fps / 2.0
    near = np.linalg.norm(p0[:, [0, 2]], axis=1) < 300.0
    speed = np.linalg.norm(central, axis=1)[near]
    assert np.median(speed) > 20.0  # the grid moves with the camera
    # float32 points of |x| < 300 m: ~3e-5 m per ulp, x fps / 2 ~ 0.015 m/s
    np.testing.assert_allclose(v1[near], central[near], atol=0.05)


def test_clips_and_workers_give_the_single_files_shot(shots, tmp_path):
    """The shot in value clips (the mesh in clip layers, the shot in the root layer) and
    sampled by two worker processes composes to the same stage as the single file."""
    cfg_path, single, _ = shots["y"]
    out = tmp_path / "clips" / "shot.usd"
    assert cli.main(["export-usd", str(cfg_path), "-o", str(out), "--frames", "0:1",
                     "--shot", "--grid", "camera", "--hdri-width", "256", "--clips",
                     "--workers", "2", "-q"]) == 0
    a, b = load(single), load(out)
    for f in (0, 1):
        for path, attr in ((usd.MESH_PATH, "points"), (usd.MESH_PATH, "primvars:roughness"),
                           (usd.MESH_PATH, "primvars:jacobian"), (usd.MESH_PATH, "velocities")):
            np.testing.assert_array_equal(
                np.array(b.GetPrimAtPath(path).GetAttribute(attr).Get(f)),
                np.array(a.GetPrimAtPath(path).GetAttribute(attr).Get(f)))
        for path in (usd.CAMERA_PATH, f"{usd.OBJECTS_PATH}/Object0_sphere", usd.SUN_PATH):
            ma = UsdGeom.Xformable(a.GetPrimAtPath(path)).ComputeLocalToWorldTransform(f)
            mb = UsdGeom.Xformable(b.GetPrimAtPath(path)).ComputeLocalToWorldTransform(f)
            assert ma == mb, path
    img_a, _ = read_image(single.parent / "shot.sky.exr")
    img_b, _ = read_image(out.parent / "shot.sky.exr")
    np.testing.assert_array_equal(img_a, img_b)


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("args, text, message", [
    (["--pixels-per-vertex", "0"], SHOT, "--pixels-per-vertex: must be > 0"),
    (["--pixels-per-vertex", "nan"], SHOT, "--pixels-per-vertex: must be > 0"),
    ([], SHOT.replace("position: [0.0, 6.0, 0.0]", "position: [0.0, -3.0, 0.0]"),
     "--grid camera needs the eye above the waves"),
    ([], SHOT.replace("look_at: [0.0, 2.5, -100.0]", "look_at: [0.0, -100, -1.0]"),
     "sees the point straight below it"),
    (["--extent", "10", "10"], SHOT, "--extent applies to the uniform grid"),
    (["--lod", "uniform"], SHOT, "--lod uniform contradicts --grid camera"),
    (["--hdri-width", "30"], SHOT, "--hdri-width: must be a multiple of 4"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, args, text, message):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    out = tmp_path / "o" / "shot.usdc"
    code = cli.main(["export-usd", str(cfg), "-o", str(out), "--frames", "0", "--shot",
                     "--grid", "camera", *args])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert message in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_stage_and_hdri_are_published_together(tmp_path, monkeypatch, capsys):
    cfg = tmp_path / "s.yaml"
    cfg.write_text(SHOT)
    out = tmp_path / "o" / "shot.usdc"

    def fail(layer, path):
        raise usd.UsdExportError(f"{path}: cannot write: no space left on device")

    monkeypatch.setattr(usd, "_save", fail)
    code = cli.main(["export-usd", str(cfg), "-o", str(out), "--frames", "0", "--shot",
                     "--grid", "camera", "--hdri-width", "64", "-q"])
    assert code != 0
    assert "no space left on device" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == []  # no HDRI alone

    monkeypatch.undo()
    from oceanwarp.io import images

    def bad_exr(*a, **k):
        raise images.ImageIOError(f"{a[0]}: cannot write: disk quota exceeded")

    monkeypatch.setattr(images, "write_exr", bad_exr)
    code = cli.main(["export-usd", str(cfg), "-o", str(out), "--frames", "0", "--shot",
                     "--grid", "camera", "--hdri-width", "64", "-q"])
    assert code != 0
    err = capsys.readouterr().err
    assert "shot.sky.exr" in err and "disk quota exceeded" in err and ".tmp" not in err
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == []  # no stage alone


# ----------------------------------------------------------------------------- Blender


def blender_python():
    from .test_usd_blender import blender_python as find

    return find()


def run_blender(usd_file, out_exr, samples, tmp_path):
    py = blender_python()
    r = subprocess.run([str(py), str(ROOT / "tools" / "blender_import_shot.py"),
                        str(usd_file), "--render", str(out_exr), "--samples", str(samples)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def luminance(img):
    return img[..., :3] @ np.array([0.2126, 0.7152, 0.0722])


def horizon_rows(img, expected_row, window=8):
    """Per column, the row (between two pixel rows, as a half-integer) of the largest
    luminance step within `window` rows of the expected horizon; the median."""
    lum = luminance(img)
    lo, hi = max(int(expected_row) - window, 1), min(int(expected_row) + window, img.shape[0])
    step = np.abs(np.diff(lum[lo - 1:hi], axis=0))
    return float(np.median(np.argmax(step, axis=0) + lo - 0.5))


def regions(ref, horizon):
    """Masks from the reference image: sky (above the horizon, off the sun's glow),
    glint (the sea brighter than 40 % of the sea's 99.5th percentile) and the sea
    off the glint (the rest of the sea, 3 rows below the horizon and down)."""
    h, w = ref.shape[:2]
    rows = np.arange(h)[:, None] * np.ones((1, w))
    lum = luminance(ref)
    sea = rows > horizon + 3
    sky = rows < horizon - 3
    level = np.percentile(lum[sea], 99.5)
    glint = sea & (lum > 0.4 * level)
    off = sea & (lum < 0.15 * level)
    return {"sky": sky, "sea_off_glint": off, "glint": glint}


def weighted_centroid(lum, mask):
    """(column, row) of the luminance-weighted centre of ``mask``."""
    r, c = np.nonzero(mask)
    w = lum[r, c]
    return np.array([(c * w).sum() / w.sum(), (r * w).sum() / w.sum()])


@pytest.mark.blender
def test_blender_renders_the_same_shot(tmp_path):
    if blender_python() is None:
        pytest.skip("Blender's Python module is not installed: bash tools/setup_blender_venv.sh")
    from oceanwarp.render.camera import camera_params, horizon_pixels

    cfg_path, out, _ = export(tmp_path, "render", SHOT, "--hdri-width", "1024")
    assert cli.main(["render", str(cfg_path), "-o", str(tmp_path / "ow"), "--frames", "0",
                     "--threads", "2", "-q"]) == 0
    ours, _ = read_image(tmp_path / "ow" / "frame.0000.exr")
    report = run_blender(out, tmp_path / "cycles.exr", 32, tmp_path)
    theirs, _ = read_image(tmp_path / "cycles.exr")
    theirs = theirs[..., :3]

    # What Blender found and completed.
    assert report["camera"] == "Camera" and report["resolution"] == [W, H]
    assert report["world_image"].endswith("shot.sky.exr")
    assert report["sun"]["angle_deg"] == pytest.approx(0.53, abs=1e-6)
    assert {"OceanSurface", "Object0_sphere", "Object1_box"} <= set(report["meshes"])
    assert report["water"]["roughness_attribute"] is True

    cfg = config.load(cfg_path)
    hp = horizon_pixels(camera_params(cfg.camera, W, H, 0.0))
    expected = float(np.nonzero(hp[:, W // 2])[0].mean()) if hp[:, W // 2].any() else H / 2
    h_ours, h_theirs = horizon_rows(ours, expected), horizon_rows(theirs, expected)
    assert abs(h_ours - h_theirs) <= 1.0, (h_ours, h_theirs)

    masks = regions(ours, h_ours)
    lum_t = luminance(theirs)
    level_t = np.percentile(lum_t[masks["sea_off_glint"] | masks["glint"]], 99.5)
    glint_t = (masks["sea_off_glint"] | masks["glint"]) & (lum_t > 0.4 * level_t)
    # The sea off the glint is where neither image shows glint light: below 15 % of its
    # own level in each (from ours alone, its edge followed our glint's contrast: a
    # sharper glint in oceanwarp moved Cycles' mean there by 2 %).
    masks["sea_off_glint"] &= lum_t < 0.15 * level_t
    # Where each image's glint light is centred: its luminance-weighted centroid over
    # the pixels either image calls glint (an unweighted mask centroid moves with the
    # threshold's edge in the long, dim tail of the streak: 4 px for a 10 % change there).
    both = masks["glint"] | glint_t
    c_ours = weighted_centroid(luminance(ours), both)
    c_theirs = weighted_centroid(lum_t, both)
    assert np.abs(c_ours - c_theirs).max() <= 2.0, (c_ours, c_theirs)

    measured = {}
    for name, m in masks.items():
        a, b = luminance(ours)[m].mean(), lum_t[m].mean()
        measured[name] = (a, b, b / a)
    print("region: oceanwarp, cycles, ratio", measured)
    for name, (_, _, ratio) in measured.items():
        assert 0.75 <= ratio <= 1.25, (name, measured)

    # The Z-up export renders the same shot in Blender (its world is Z up either way):
    # the same pixels but for float rounding of the rotated geometry and the noise it
    # moves, within 1 % per region.
    _, out_z, _ = export(tmp_path, "render_z", SHOT, "--hdri-width", "1024", "--up-axis", "Z")
    run_blender(out_z, tmp_path / "cycles_z.exr", 32, tmp_path)
    z, _ = read_image(tmp_path / "cycles_z.exr")
    lum_z = luminance(z[..., :3])
    for name, m in masks.items():
        assert lum_z[m].mean() == pytest.approx(lum_t[m].mean(), rel=0.01), name
