"""USD export (`oceanwarp export-usd`): read back with pxr and checked against the ocean.

Positions are compared with independent computations of the displaced grid (the
simulation's float64 `sample_grid` and a numpy bilinear sampler written here), normals
with finite differences of the exported points, velocities with finite differences
over time; the stage is run through every registered UsdValidation validator, plus the
checks those validators do not make.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")
from pxr import Sdf, Usd, UsdGeom, UsdShade, UsdValidation  # noqa: E402

from oceanwarp import cli, config  # noqa: E402
from oceanwarp.io import usd  # noqa: E402
from oceanwarp.pipeline import usd as pipeline_usd  # noqa: E402

from .conftest import files_under  # noqa: E402

MESH = usd.MESH_PATH
SMALL = """\
ocean:
  resolution: 16
  patch_size: 40.0
  cascades: 2
animation:
  fps: 24
  frames: 4
"""
GRID = 17


# ----------------------------------------------------------------------------- helpers


class SineOcean:
    """One travelling sinusoid per cascade with exact analytic fields (a Gerstner wave)."""

    def __init__(self, patches=(20.0, 7.0), n=32, waves=((1, 0), (1, 1)), amps=(0.4, 0.06),
                 chop=0.8):
        self.patches, self.n, self.waves, self.amps, self.chop = patches, n, waves, amps, chop

    def arrays(self, t: float):
        n = self.n
        fields = np.zeros((len(self.patches), n, n, 8))
        foam = np.zeros((len(self.patches), n, n))
        for c, (size, (m, p), a) in enumerate(zip(self.patches, self.waves, self.amps,
                                                  strict=True)):
            x = np.arange(n) * size / n
            xx, zz = np.meshgrid(x, x)  # [iz, ix]
            kx, kz = 2 * np.pi * m / size, 2 * np.pi * p / size
            k = np.hypot(kx, kz)
            th = kx * xx + kz * zz - np.sqrt(9.81 * k) * t
            s, co, lam = np.sin(th), np.cos(th), self.chop
            fields[c] = np.stack([-lam * kx / k * a * s, a * co, -lam * kz / k * a * s,
                                  -a * kx * s, -a * kz * s, -lam * kx * kx / k * a * co,
                                  -lam * kz * kz / k * a * co, -lam * kx * kz / k * a * co],
                                 axis=-1)
            foam[c] = 0.5 * np.clip(co, 0.0, 1.0)
        return fields.astype(np.float32), foam.astype(np.float32)

    def frame(self, t: float, history: bool = True):
        import warp as wp

        from oceanwarp.ocean.frame import OceanFrame, vec8

        fields, foam = self.arrays(t)
        return OceanFrame(time=t, patch_sizes=tuple(self.patches),
                          fields=wp.array(fields, dtype=vec8), foam=wp.array(foam, dtype=float))


def bilinear_points(fields: np.ndarray, patches, xs: np.ndarray, zs: np.ndarray):
    """Displaced grid points (x + Dx, h, z + Dz), float64, by direct numpy bilinear
    sampling of every cascade (texel [iz, ix] at x = ix L / N, wrapping)."""
    x, z = np.meshgrid(xs, zs)  # [j, i]
    total = np.zeros(x.shape + (3,))
    n = fields.shape[1]
    for c, size in enumerate(patches):
        u, v = x * n / size, z * n / size
        i0, j0 = np.floor(u).astype(int), np.floor(v).astype(int)
        au, av = (u - i0)[..., None], (v - j0)[..., None]
        f = fields[c, ..., :3].astype(np.float64)
        i0, j0, i1, j1 = i0 % n, j0 % n, (i0 + 1) % n, (j0 + 1) % n
        top = f[j0, i0] * (1 - au) + f[j0, i1] * au
        bottom = f[j1, i0] * (1 - au) + f[j1, i1] * au
        total += top * (1 - av) + bottom * av
    return np.stack([x + total[..., 0], total[..., 1], z + total[..., 2]], axis=-1)


def grid_xz(n: int, extent):
    return (-0.5 * extent[0] + np.arange(n) * extent[0] / (n - 1),
            -0.5 * extent[1] + np.arange(n) * extent[1] / (n - 1))


def mesh_of(path):
    stage = Usd.Stage.Open(str(path))
    assert stage, path
    return stage, UsdGeom.Mesh(stage.GetPrimAtPath(MESH))


def get(attr, t) -> np.ndarray:
    return np.array(attr.Get(Usd.TimeCode(t)), dtype=np.float64)


def assert_float32_close(actual, expected, atol=1e-6):
    """Within `atol` metres or two float32 ulps of the reference (the points are float32:
    |x| ~ 20 m is already 1.9e-6 per ulp)."""
    expected = np.asarray(expected, dtype=np.float64)
    tol = np.maximum(atol, 2 * np.spacing(np.abs(expected).astype(np.float32)))
    err = np.abs(np.asarray(actual, dtype=np.float64) - expected)
    where = np.unravel_index(err.argmax(), err.shape)
    assert np.all(err <= tol), f"max error {err.max():.3g} m at {where}"


def validation_errors(stage) -> list[str]:
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert len(validators) > 10  # the registry really loaded its plugins
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    return [f"{e.GetName()}: {e.GetMessage()}" for e in errors
            if e.GetType() == UsdValidation.ValidationErrorType.Error]


def export(cfg, path, frames, ocean=None, **kw):
    options = usd.ExportOptions.from_config(cfg, **kw)
    return pipeline_usd.export_usd(cfg, path, frames, options, threads=1, verbosity=-1,
                                   ocean=ocean)


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def small_cfg(tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "small.yaml"
    p.write_text(SMALL)
    return p, config.load(p)


@pytest.fixture(scope="module")
def exported(small_cfg, tmp_path_factory):
    """The small config's frames 1..3, single file and clips, through the CLI."""
    cfg_path, _ = small_cfg
    d = tmp_path_factory.mktemp("export")
    single, clips = d / "ocean.usdc", d / "clipped" / "ocean.usd"
    for out, extra in ((single, []), (clips, ["--clips"])):
        code = cli.main(["export-usd", str(cfg_path), "-o", str(out), "--frames", "1:3",
                         "--grid", str(GRID), "--threads", "1", "-q", *extra])
        assert code == 0
    return single, clips


@pytest.fixture(scope="module")
def sine(tmp_path_factory):
    """The analytic ocean on a fine grid (Y up and Z up), frames 0..2."""
    cfg = config.from_dict({"animation": {"fps": 24, "frames": 3}})
    d = tmp_path_factory.mktemp("sine")
    ocean = SineOcean()
    kw = dict(grid=81, extent=(20.0, 20.0))
    y = export(cfg, d / "y.usda", range(3), ocean=ocean, **kw).path
    z = export(cfg, d / "z.usdc", range(3), ocean=ocean, up_axis="Z", **kw).path
    return ocean, cfg, y, z


# ----------------------------------------------------------------------------- geometry


def test_points_equal_the_simulated_displaced_grid(exported, small_cfg):
    from oceanwarp.ocean.simulate import make_ocean, sample_grid

    _, cfg = small_cfg
    stage, mesh = mesh_of(exported[0])
    assert mesh.GetPointsAttr().GetTimeSamples() == [1.0, 2.0, 3.0]
    xs, zs = grid_xz(GRID, (40.0, 40.0))
    ocean = make_ocean(cfg, threads=1)
    for f in (1, 3):
        frame = ocean.frame(cfg.frame_time(f))
        pts = get(mesh.GetPointsAttr(), f).reshape(GRID, GRID, 3)
        assert_float32_close(pts, sample_grid(frame, xs[None, :], zs[:, None]))
        assert_float32_close(pts, bilinear_points(frame.fields.numpy(), frame.patch_sizes,
                                                  xs, zs))
    # The two frames differ: the samples really are per time.
    assert np.abs(get(mesh.GetPointsAttr(), 1) - get(mesh.GetPointsAttr(), 3)).max() > 1e-3


def test_sine_points_match_numpy_bilinear(sine):
    ocean, cfg, y, _ = sine
    stage, mesh = mesh_of(y)
    xs, zs = grid_xz(81, (20.0, 20.0))
    for f in (0, 2):
        fields, _ = ocean.arrays(cfg.frame_time(f))
        ref = bilinear_points(fields, ocean.patches, xs, zs)
        assert_float32_close(get(mesh.GetPointsAttr(), f).reshape(81, 81, 3), ref)


def test_extent_is_authored_at_every_sample_and_bounds_the_points(exported, sine):
    for path in (*exported, sine[2], sine[3]):
        stage, mesh = mesh_of(path)
        times = mesh.GetPointsAttr().GetTimeSamples()
        assert times and mesh.GetExtentAttr().GetTimeSamples() == times
        for t in times:
            pts = get(mesh.GetPointsAttr(), t)
            lo, hi = get(mesh.GetExtentAttr(), t)
            assert np.all(pts >= lo) and np.all(pts <= hi)
            np.testing.assert_array_equal([lo, hi], [pts.min(0), pts.max(0)])  # tight


def _fd_normals(pts: np.ndarray) -> np.ndarray:
    """Unit normals cross(dP/dz, dP/dx) by central differences, interior vertices."""
    tx = pts[1:-1, 2:] - pts[1:-1, :-2]
    tz = pts[2:, 1:-1] - pts[:-2, 1:-1]
    n = np.cross(tz, tx)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def test_normals_are_unit_and_match_the_slope_of_the_points(sine, exported):
    _, _, y, _ = sine
    stage, mesh = mesh_of(y)
    assert mesh.GetNormalsInterpolation() == UsdGeom.Tokens.vertex
    assert mesh.GetNormalsAttr().GetTimeSamples() == [0.0, 1.0, 2.0]
    for f in (0, 2):
        pts = get(mesh.GetPointsAttr(), f).reshape(81, 81, 3)
        nrm = get(mesh.GetNormalsAttr(), f).reshape(81, 81, 3)
        np.testing.assert_allclose(np.linalg.norm(nrm, axis=-1), 1.0, atol=1e-6)
        cos = np.sum(_fd_normals(pts) * nrm[1:-1, 1:-1], axis=-1)
        assert np.degrees(np.arccos(np.clip(cos.min(), -1, 1))) < 1.0
        assert np.degrees(np.arccos(nrm[..., 1].min())) > 5.0  # the surface really tilts
    # The simulated ocean: unit normals pointing up, close to the mesh's own slopes.
    stage, mesh = mesh_of(exported[0])
    nrm = get(mesh.GetNormalsAttr(), 2)
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=-1), 1.0, atol=1e-6)
    assert nrm[:, 1].min() > 0.0


def test_faces_wind_counter_clockwise_seen_from_above(exported, sine):
    for path, up in ((exported[0], 1), (sine[3], 2)):
        stage, mesh = mesh_of(path)
        assert mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.rightHanded
        counts = np.array(mesh.GetFaceVertexCountsAttr().Get())
        idx = np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 4)
        assert np.all(counts == 4)
        t = mesh.GetPointsAttr().GetTimeSamples()[0]
        p = get(mesh.GetPointsAttr(), t)
        n = math.isqrt(len(p))
        expected = [[j * n + i, (j + 1) * n + i, (j + 1) * n + i + 1, j * n + i + 1]
                    for j in range(n - 1) for i in range(n - 1)]
        np.testing.assert_array_equal(idx, expected)  # vertex v = j * n + i, x along i
        n = np.cross(p[idx[:, 2]] - p[idx[:, 0]], p[idx[:, 3]] - p[idx[:, 1]])
        assert np.all(n[:, up] > 0)  # right-handed face normals point up
        vn = get(mesh.GetNormalsAttr(), t)[idx[:, 0]]
        assert np.all(np.sum(n * vn, axis=-1) > 0)


def test_velocities_are_metres_per_second(tmp_path, small_cfg):
    _, cfg = small_cfg
    fast = config.from_dict({**config.to_dict(cfg), "animation": {"fps": 1000.0, "frames": 3}})
    stage, mesh = mesh_of(export(fast, tmp_path / "v.usdc", range(3), grid=GRID).path)
    vel = get(mesh.GetVelocitiesAttr(), 1)
    fd = (get(mesh.GetPointsAttr(), 2) - get(mesh.GetPointsAttr(), 0)) / (2 / 1000.0)
    assert np.abs(vel).max() > 0.05
    np.testing.assert_allclose(vel, fd, atol=3e-3)


def test_tiles_where_the_extent_exceeds_the_patch(tmp_path, small_cfg):
    # One cascade, so that the sum has the patch's period (cascade ratios are not integer).
    d = config.to_dict(small_cfg[1])
    d["ocean"]["cascades"] = 1
    cfg = config.from_dict(d)
    path = export(cfg, tmp_path / "t.usdc", [0], grid=33, extent=(80.0, 40.0)).path
    stage, mesh = mesh_of(path)
    p = get(mesh.GetPointsAttr(), 0).reshape(33, 33, 3)
    # x spacing 2.5 m: vertices 16 apart are one 40 m patch apart, displaced alike.
    np.testing.assert_allclose(p[:, 16:] - p[:, :-16],
                               np.broadcast_to([40.0, 0, 0], (33, 17, 3)), atol=2e-5)
    assert np.ptp(p[..., 1]) > 0.01


def test_up_axis_z_rotates_the_geometry(sine):
    _, _, y, z = sine
    ys, ym = mesh_of(y)
    zs, zm = mesh_of(z)
    assert UsdGeom.GetStageUpAxis(ys) == "Y" and UsdGeom.GetStageUpAxis(zs) == "Z"

    def to_z(a):
        return np.stack([a[:, 0], -a[:, 2], a[:, 1]], axis=-1)

    for f in (0, 2):
        for name in ("points", "normals", "velocities"):
            a, b = ym.GetPrim().GetAttribute(name), zm.GetPrim().GetAttribute(name)
            np.testing.assert_allclose(get(b, f), to_z(get(a, f)), atol=1e-6)
        assert get(zm.GetNormalsAttr(), f)[:, 2].min() > 0.5
    assert validation_errors(zs) == []


# ----------------------------------------------------------------------------- stage


def test_usd_validation_reports_no_errors(exported, sine):
    for path in (*exported, sine[2]):
        stage, _ = mesh_of(path)
        assert validation_errors(stage) == [], path


def test_validation_would_catch_a_broken_stage(exported):
    stage, mesh = mesh_of(exported[0])
    stage.GetRootLayer().ClearDefaultPrim()
    mesh.GetPrim().RemoveAPI(UsdShade.MaterialBindingAPI)
    names = " ".join(validation_errors(stage))
    assert "MissingDefaultPrim" in names and "MissingMaterialBindingAPI" in names


def test_stage_and_mesh_metadata_the_validators_miss(exported, small_cfg):
    _, cfg = small_cfg
    for path in exported:
        stage, mesh = mesh_of(path)
        assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/Ocean")
        assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
        assert stage.GetTimeCodesPerSecond() == stage.GetFramesPerSecond() == 24.0
        layer = stage.GetRootLayer()
        assert layer.HasTimeCodesPerSecond() and layer.HasFramesPerSecond()
        assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1.0, 3.0)
        assert Usd.ModelAPI(stage.GetPrimAtPath("/Ocean")).GetKind() == "component"
        assert stage.GetPrimAtPath("/Ocean").IsA(UsdGeom.Xform)
        assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
        # Topology and UVs: defaults only, never time-sampled.
        n = GRID * GRID
        for attr in (mesh.GetFaceVertexCountsAttr(), mesh.GetFaceVertexIndicesAttr()):
            assert attr.GetNumTimeSamples() == 0 and attr.HasAuthoredValue()
        st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
        assert st.GetTypeName() == Sdf.ValueTypeNames.TexCoord2fArray
        assert st.GetInterpolation() == UsdGeom.Tokens.vertex
        assert st.GetAttr().GetNumTimeSamples() == 0 and len(st.Get()) == n
        uv = np.array(st.Get())
        assert uv.min() == 0.0 and uv.max() == 1.0
        # Everything that moves: sampled at every frame.
        foam = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("foam")
        assert foam.GetInterpolation() == UsdGeom.Tokens.vertex
        assert foam.GetTypeName() == Sdf.ValueTypeNames.FloatArray
        for attr in (mesh.GetPointsAttr(), mesh.GetNormalsAttr(), mesh.GetVelocitiesAttr(),
                     mesh.GetExtentAttr(), foam.GetAttr()):
            assert attr.GetTimeSamples() == [1.0, 2.0, 3.0], attr.GetName()
            assert len(attr.Get(2)) == (2 if attr.GetName() == "extent" else n)
        f = np.array(foam.Get(2))
        assert f.min() >= 0.0 and f.max() <= 1.0
        color = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("displayColor")
        assert color.GetInterpolation() == UsdGeom.Tokens.constant and len(color.Get()) == 1
        # Material: UsdPreviewSurface from the config, bound through the applied API.
        assert mesh.GetPrim().HasAPI(UsdShade.MaterialBindingAPI)
        material, _ = UsdShade.MaterialBindingAPI(mesh.GetPrim()).ComputeBoundMaterial()
        assert material.GetPath() == Sdf.Path("/Ocean/Looks/Water")
        shader = material.ComputeSurfaceSource()[0]
        assert shader.GetIdAttr().Get() == "UsdPreviewSurface"
        inputs = {i.GetBaseName(): i.Get() for i in shader.GetInputs()}
        assert inputs["ior"] == pytest.approx(cfg.water.ior)
        assert inputs["roughness"] == pytest.approx(math.sqrt(cfg.water.roughness))
        assert inputs["metallic"] == 0.0 and 0.0 < inputs["opacity"] <= 1.0
        assert 0.0 < max(inputs["diffuseColor"]) < 0.5  # dark sea green-blue


def test_clips_compose_to_the_single_file(exported, tmp_path, small_cfg):
    single, clips = exported
    sa, a = mesh_of(single)
    stage, b = mesh_of(clips)
    root = stage.GetRootLayer()
    # A small root layer with the clips API, the samples in one layer per frame.
    assert os.path.getsize(clips) < 16_000
    api = Usd.ClipsAPI(stage.GetPrimAtPath(MESH))
    assert [p.path for p in api.GetClipAssetPaths()] == [
        f"./ocean.clips/frame.{f:04d}.usdc" for f in (1, 2, 3)]
    assert api.GetClipManifestAssetPath().path == "./ocean.clips/manifest.usda"
    assert [tuple(x) for x in api.GetClipActive()] == [(1, 0), (2, 1), (3, 2)]
    assert api.GetClipPrimPath() == MESH
    assert b.GetPointsAttr().GetTimeSamples() == [1.0, 2.0, 3.0]
    assert not any(root.ListTimeSamplesForPath(Sdf.Path(f"{MESH}.{n}"))
                   for n in ("points", "normals"))
    folder = clips.parent / "ocean.clips"
    assert sorted(p.name for p in folder.iterdir()) == [
        "frame.0001.usdc", "frame.0002.usdc", "frame.0003.usdc", "manifest.usda",
        "topology.usdc"]
    for f in (1, 2, 3):
        clip = Sdf.Layer.FindOrOpen(str(folder / f"frame.{f:04d}.usdc"))
        assert (clip.startTimeCode, clip.endTimeCode) == (f, f)
        assert clip.timeCodesPerSecond == 24.0
    for t in (1, 2, 2.5, 3):
        for name in ("points", "normals", "velocities", "extent", "primvars:foam"):
            np.testing.assert_array_equal(get(b.GetPrim().GetAttribute(name), t),
                                          get(a.GetPrim().GetAttribute(name), t), err_msg=name)
    # Chunks of frames per clip compose the same.
    _, cfg = small_cfg
    chunked = export(cfg, tmp_path / "c.usda", [1, 2, 3], grid=GRID, clips=True,
                     clip_frames=2).path
    cstage, c = mesh_of(chunked)
    assert len(Usd.ClipsAPI(cstage.GetPrimAtPath(MESH)).GetClipAssetPaths()) == 2
    for t in (1, 2, 3):
        np.testing.assert_array_equal(get(c.GetPointsAttr(), t), get(a.GetPointsAttr(), t))
    assert validation_errors(cstage) == []


@pytest.mark.parametrize("clips", [False, True], ids=["single", "clips"])
def test_interrupted_export_leaves_no_file_under_the_final_name(tmp_path, small_cfg,
                                                                 monkeypatch, clips):
    _, cfg = small_cfg
    out = tmp_path / "ocean.usd"
    calls = []
    real = pipeline_usd.FrameSource.sample

    def failing(self, frame):
        calls.append(frame)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(self, frame)

    monkeypatch.setattr(pipeline_usd.FrameSource, "sample", failing)
    with pytest.raises(KeyboardInterrupt):
        export(cfg, out, [0, 1, 2], grid=9, clips=clips)
    assert calls == [0, 1]
    assert files_under(tmp_path) == [] and list(tmp_path.iterdir()) == []

    # An earlier, complete export survives an interrupted one untouched.
    monkeypatch.setattr(pipeline_usd.FrameSource, "sample", real)
    export(cfg, out, [0, 1], grid=9, clips=clips)
    before = {p: p.read_bytes() for p in files_under(tmp_path)}
    calls.clear()
    monkeypatch.setattr(pipeline_usd.FrameSource, "sample", failing)
    with pytest.raises(KeyboardInterrupt):
        export(cfg, out, [0, 1, 2], grid=9, clips=clips)
    assert {p: p.read_bytes() for p in files_under(tmp_path)} == before
    stage, mesh = mesh_of(out)
    assert mesh.GetPointsAttr().GetTimeSamples() == [0.0, 1.0]
    del stage, mesh


@pytest.mark.parametrize("clips", [False, True], ids=["single", "clips"])
def test_export_interrupted_while_saving_leaves_no_file(tmp_path, small_cfg, monkeypatch,
                                                        clips):
    """A layer fully written under its temporary name, then the interrupt: still nothing."""
    _, cfg = small_cfg
    real = usd._save

    def save_then_interrupt(layer, path):
        real(layer, path)
        if path.name == "ocean.usd":
            raise KeyboardInterrupt

    monkeypatch.setattr(usd, "_save", save_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        export(cfg, tmp_path / "ocean.usd", [0, 1], grid=9, clips=clips)
    assert not (tmp_path / "ocean.usd").exists()
    assert not [p for p in files_under(tmp_path) if p.suffix in usd.EXTENSIONS
                and not p.parent.name.endswith(".clips")]


def test_cli_errors_and_permissions(tmp_path, small_cfg, capsys):
    cfg_path, _ = small_cfg
    assert cli.main(["export-usd", str(cfg_path), "-o", str(tmp_path / "x.obj")]) == 2
    assert "must end in .usd" in capsys.readouterr().err
    assert cli.main(["export-usd", str(cfg_path), "-o", str(tmp_path / "x.usd"),
                     "--frames", "-1:3"]) == 2
    assert cli.main(["export-usd", str(cfg_path), "-o", str(tmp_path / "x.usd"),
                     "--grid", "1"]) == 2
    assert not (tmp_path / "x.usd").exists()
    # --frames is the job's range: frames past animation.frames (4) are exported too
    late = tmp_path / "late.usda"
    assert cli.main(["export-usd", str(cfg_path), "-o", str(late), "--frames", "6-7",
                     "--grid", "3", "-q"]) == 0
    stage, _ = mesh_of(late)
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (6.0, 7.0)
    out = tmp_path / "ok.usda"
    assert cli.main(["export-usd", str(cfg_path), "-o", str(out), "--frames", "2",
                     "--grid", "5", "--extent", "30", "10", "--up-axis", "z"]) == 0
    assert "wrote" in capsys.readouterr().err
    assert out.stat().st_mode & 0o044 == 0o044  # readable by others, not mkstemp's 0600
    stage, mesh = mesh_of(out)
    p = get(mesh.GetPointsAttr(), 2)
    assert UsdGeom.GetStageUpAxis(stage) == "Z"
    assert np.ptp(p[:, 0]) == pytest.approx(30.0, abs=2.0)
    assert np.ptp(p[:, 1]) == pytest.approx(10.0, abs=2.0)  # Z up: -z went to y


def test_threads_split_rows_without_changing_a_bit(tmp_path, small_cfg):
    _, cfg = small_cfg
    out = {}
    for threads in (1, 3):
        options = usd.ExportOptions.from_config(cfg, grid=97)
        path = pipeline_usd.export_usd(cfg, tmp_path / f"t{threads}.usdc", [1], options,
                                       threads=threads, verbosity=-1).path
        stage, mesh = mesh_of(path)
        out[threads] = [get(mesh.GetPrim().GetAttribute(n), 1)
                        for n in ("points", "normals", "velocities", "primvars:foam")]
    for a, b in zip(out[1], out[3], strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("clips", [False, True], ids=["single", "clips"])
def test_frame_workers_write_the_same_file(exported, tmp_path, small_cfg, clips):
    """Frames sampled by 2 worker processes (arriving in any order) are authored in frame
    order and equal the single-process export sample for sample."""
    cfg_path, _ = small_cfg
    out = tmp_path / ("pool.usd" if clips else "pool.usdc")
    extra = ["--clips"] if clips else []
    code = cli.main(["export-usd", str(cfg_path), "-o", str(out), "--frames", "1:3",
                     "--grid", str(GRID), "--workers", "2", "-q", *extra])
    assert code == 0
    _sa, a = mesh_of(exported[1] if clips else exported[0])
    _sb, b = mesh_of(out)
    assert b.GetPointsAttr().GetTimeSamples() == [1.0, 2.0, 3.0]
    for t in (1, 2, 3):
        for name in ("points", "normals", "velocities", "extent", "primvars:foam"):
            np.testing.assert_array_equal(get(b.GetPrim().GetAttribute(name), t),
                                          get(a.GetPrim().GetAttribute(name), t),
                                          err_msg=name)
