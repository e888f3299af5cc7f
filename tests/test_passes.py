"""Render passes: the light passes sum to the beauty, the beauty is bit-identical with
and without passes, each data pass agrees with an independent computation, and the EXR
carries the layers under the channel names Nuke and Blender read."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from oceanwarp.util.warp_runtime import init

init()

from oceanwarp.config import load  # noqa: E402
from oceanwarp.io import images  # noqa: E402
from oceanwarp.ocean import sampling  # noqa: E402
from oceanwarp.pipeline.render import FrameRenderer, render_sequence  # noqa: E402
from oceanwarp.render import camera, march, scene  # noqa: E402
from oceanwarp.render.passes import LIGHT_PASSES, NO_HIT_DEPTH, PASSES, PassRenderer  # noqa: E402
from oceanwarp.render.renderer import Renderer  # noqa: E402
from oceanwarp.schema import (  # noqa: E402
    Camera,
    CameraKey,
    Config,
    Ocean,
    Render,
    RenderPass,
    Scene,
    SceneObject,
    Sky,
)
from oceanwarp.util.frames import FrameRange  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ALL = list(PASSES)
WAVES = [(0.35, 3, 1, 0.2), (0.12, -5, 7, 1.1), (0.05, 11, -6, 2.0)]
CAM = Camera(position=(0.0, 4.0, 0.0), look_at=(0.0, 1.0, -40.0), fov=50.0)


def sea(phase: float = 0.0, scale: float = 1.0, foam: float = 0.95):
    waves = [(a * scale, mx, mz, p + phase * (1 + i)) for i, (a, mx, mz, p) in enumerate(WAVES)]
    return sampling.analytic_frame(waves, patch_size=48.0, n=128, choppiness=1.0,
                                   foam_threshold=foam)


def config(w=48, h=32, passes=ALL, **kw) -> Config:
    cam = kw.pop("camera", CAM)
    render = Render(width=w, height=h, passes=passes, **kw.pop("render", {}))
    return Config(camera=cam, render=render, **kw)


BALL = SceneObject(shape="sphere", position=(1.0, 0.0, -14.0), size=(1.5, 1.5, 1.5),
                   draft=0.5, float=True, material={"albedo": (0.9, 0.2, 0.1)})
POST = SceneObject(shape="capsule", position=(-3.0, 1.0, -20.0), size=(0.4, 2.0, 0.4),
                   material={"albedo": (0.8, 0.8, 0.8), "metallic": 1.0})
CASES = {
    "plain": {},
    "objects_and_shadows": {"scene": Scene(objects=[BALL, POST])},
    "foam": {"frame": "foam"},
    "fog": {"sky": Sky(aerosol=2.0)},
    "fog_preetham": {"sky": Sky(model="preetham", fog_density=0.01)},
    "shallow": {"ocean": Ocean(depth=2.0)},
    "under_water": {"camera": Camera(position=(0.0, -2.0, 0.0), look_at=(0.0, 4.0, -10.0))},
    "gaussian_4spp": {"render": {"samples": 4, "filter": "gaussian", "filter_width": 0.7},
                      "scene": Scene(objects=[BALL])},
    "box_3spp_fog": {"render": {"samples": 3}, "sky": Sky(aerosol=3.0)},
}


def case(name):
    kw = dict(CASES[name])
    frame = sea(scale=2.0, foam=0.98) if kw.pop("frame", None) == "foam" else sea()
    return config(**kw), frame


@pytest.mark.parametrize("name", sorted(CASES))
def test_light_passes_sum_to_the_beauty_and_the_beauty_is_unchanged(name):
    cfg, frame = case(name)
    beauty = Renderer(cfg, threads=2).render(frame, 0.0)
    pr = PassRenderer(cfg, threads=2)
    img = pr.render(frame, 0.0)
    np.testing.assert_array_equal(img, beauty)  # bit-identical with passes
    pr.motion(frame, 1.0 / 24.0)
    passes = pr.passes()
    total = sum(passes[n].astype(np.float64) for n in LIGHT_PASSES)
    # Float rounding of a few terms: a few ulps of the beauty.
    np.testing.assert_allclose(total, img, rtol=2e-6, atol=1e-9)
    for n in LIGHT_PASSES:
        assert np.isfinite(passes[n]).all() and (passes[n] >= 0).all(), n


def test_each_light_pass_holds_its_own_light():
    cfg, frame = case("objects_and_shadows")
    cfg = cfg.model_copy(update={"sky": Sky(aerosol=5.0)})
    pr, _img, p = _data(cfg, frame)
    status = pr.hits()[..., 3]
    oid = pr.object_hits()[..., 1]
    t_obj = pr.object_hits()[..., 0]
    on_object = (oid >= 0) & ((status == march.HIT_NONE) | (t_obj < pr.hits()[..., 0]))
    # Pixels that straddle the horizon hold the far sea and the sky by their coverage.
    both = camera.horizon_pixels(camera.camera_params(cfg.camera, cfg.render.width,
                                                      cfg.render.height)) & ~on_object
    sky = (status == march.HIT_NONE) & ~on_object & ~both
    water = ((status == march.HIT_SURFACE) & ~on_object) | both
    assert sky.any() and water.any() and on_object.any() and both.any()
    lum = {n: p[n].sum(-1) for n in LIGHT_PASSES}
    assert np.all(lum["sky"][sky | both] > 0) and np.all(lum["sky"][~(sky | both)] == 0)
    assert np.all(lum["objects"][on_object] > 0) and np.all(lum["objects"][~on_object] == 0)
    for n in ("reflection", "transmission"):
        assert np.all(lum[n][water] > 0) and np.all(lum[n][~water] == 0), n
    assert lum["specular"][water].max() > 0 and np.all(lum["specular"][~water] == 0)
    assert np.all(lum["fog"][sky] == 0) and lum["fog"][water].min() > 0


def test_passes_are_compiled_in_only_when_requested():
    cfg = config(passes=[])
    fr = FrameRenderer(cfg)
    assert type(fr.renderer) is Renderer and fr.passes(0) is None
    fr = FrameRenderer(config(passes=["depth"]))
    assert isinstance(fr.renderer, PassRenderer)
    fr.render(0)
    assert list(fr.passes(0)) == ["depth"]


def _data(cfg, frame, next_frame=None, t_next=1.0 / 24.0):
    pr = PassRenderer(cfg)
    img = pr.render(frame, 0.0)
    pr.motion(frame if next_frame is None else next_frame, t_next)
    return pr, img, pr.passes()


def test_position_projects_to_its_pixel_and_depth_is_along_the_camera_axis():
    cfg, frame = case("objects_and_shadows")
    pr, _img, p = _data(cfg, frame)
    P = p["position"].astype(np.float64)
    Z = p["depth"][..., 0].astype(np.float64)
    hit = pr.hits()[..., 3] != march.HIT_NONE
    hit |= pr.object_hits()[..., 1] >= 0
    assert hit.mean() > 0.3 and (~hit).any()
    px = camera.project(cfg.camera, cfg.render.width, cfg.render.height, P[hit])
    jj, ii = np.nonzero(hit)
    np.testing.assert_allclose(px[:, 0], ii + 0.5, atol=2e-3)
    np.testing.assert_allclose(px[:, 1], jj + 0.5, atol=2e-3)
    pose = camera.camera_pose(cfg.camera, 0.0)
    along = (P[hit] - pose.position) @ pose.forward
    np.testing.assert_allclose(Z[hit], along, rtol=1e-5)
    assert np.all(Z[~hit] == NO_HIT_DEPTH) and np.all(P[~hit] == 0.0)


def test_normals_are_unit_and_face_the_camera():
    for name in ("objects_and_shadows", "under_water"):
        cfg, frame = case(name)
        pr, _img, p = _data(cfg, frame)
        N = p["normal"].astype(np.float64)
        P = p["position"].astype(np.float64)
        hit = p["depth"][..., 0] < NO_HIT_DEPTH
        assert hit.mean() > 0.3
        np.testing.assert_allclose(np.linalg.norm(N[hit], axis=-1), 1.0, atol=1e-5)
        to_eye = np.asarray(cfg.camera.position) - P[hit]
        assert np.all(np.sum(N[hit] * to_eye, axis=-1) > 0), name
        assert np.all(N[~hit] == 0.0)
        # Above the sea the water's normals point up; from below, down.
        water = hit & (p["object_id"][..., 0] == 0)
        sign = 1.0 if cfg.camera.position[1] > 0 else -1.0
        assert np.median(sign * N[water][:, 1]) > 0.5, name


def test_motion_of_a_static_sea_under_a_camera_pan_is_the_pan():
    # The camera turns 2 degrees to the left over one frame (yaw keys), the sea stands still.
    fps = 24.0
    base = Camera(position=(0.0, 4.0, 0.0), yaw=-90.0, pitch=-8.0, fov=40.0,
                  interpolation="linear",
                  keys=[CameraKey(time=0.0, look_at=(0.0, 4.0 - 100 * math.tan(math.radians(8)),
                                                     -100.0)),
                        CameraKey(time=1.0 / fps,
                                  look_at=(-100 * math.sin(math.radians(2)),
                                           4.0 - 100 * math.tan(math.radians(8)),
                                           -100 * math.cos(math.radians(2))))])
    cfg = config(w=64, h=40, camera=base, passes=["motion", "position"])
    frame = sea()
    pr, _img, p = _data(cfg, frame, frame, 1.0 / fps)
    uv = p["motion"].astype(np.float64)
    P = p["position"].astype(np.float64)
    w, h = cfg.render.width, cfg.render.height
    water = pr.hits()[..., 3] == march.HIT_SURFACE
    sky = ~water
    assert water.mean() > 0.3 and sky.mean() > 0.1
    now = camera.project(base, w, h, P[water], t=0.0)
    nxt = camera.project(base, w, h, P[water], t=1.0 / fps)
    np.testing.assert_allclose(uv[water][:, 0], nxt[:, 0] - now[:, 0], atol=2e-3)
    np.testing.assert_allclose(uv[water][:, 1], -(nxt[:, 1] - now[:, 1]), atol=2e-3)
    # The sky (at infinity) moves with the rotation alone.
    dirs, _ = camera.ray_directions(base, cfg.render)
    far = np.asarray(base.position) + 1e7 * dirs[sky].astype(np.float64)
    now = camera.project(base, w, h, far, t=0.0)
    nxt = camera.project(base, w, h, far, t=1.0 / fps)
    np.testing.assert_allclose(uv[sky][:, 0], nxt[:, 0] - now[:, 0], atol=2e-3)
    # A pan to the left moves the image to the right: about 2 deg / pixel angle near
    # the centre.
    px_per_deg = h / (2 * math.tan(math.radians(20))) * math.radians(1)
    centre = uv[h // 2 - 2:h // 2 + 2, w // 2 - 2:w // 2 + 2, 0]
    np.testing.assert_allclose(centre, 2 * px_per_deg, rtol=0.05)


def test_motion_of_the_water_and_a_floating_object_under_a_still_camera():
    cfg = config(w=64, h=40, passes=["motion", "position", "object_id"],
                 scene=Scene(objects=[BALL]))
    now_frame, next_frame = sea(phase=0.0), sea(phase=0.15)
    pr, _img, p = _data(cfg, now_frame, next_frame)
    uv = p["motion"].astype(np.float64)
    P = p["position"].astype(np.float64)
    oid = p["object_id"][..., 0]
    w, h = cfg.render.width, cfg.render.height
    water = (pr.hits()[..., 3] == march.HIT_SURFACE) & (oid == 0)
    # Water: the point moves with its grid point's displacement (host sampler).
    hits = pr.hits()[water]
    x0, z0 = hits[:, 1].astype(np.float64), hits[:, 2].astype(np.float64)
    moved = (sampling.displaced_at(next_frame, x0, z0)
             - sampling.displaced_at(now_frame, x0, z0))
    now = camera.project(cfg.camera, w, h, P[water])
    nxt = camera.project(cfg.camera, w, h, P[water] + moved)
    np.testing.assert_allclose(uv[water][:, 0], nxt[:, 0] - now[:, 0], atol=5e-3)
    np.testing.assert_allclose(uv[water][:, 1], now[:, 1] - nxt[:, 1], atol=5e-3)
    assert np.abs(uv[water]).max() > 0.1  # the sea does move
    # The floating ball: its points ride with the ball's pose (host placement).
    ball = oid == 1
    assert ball.sum() > 20
    a = scene.place_objects([BALL], now_frame)[0]
    b = scene.place_objects([BALL], next_frame)[0]
    local = (P[ball] - a.center) @ a.rotation  # R^T (p - c), row vectors
    moved = local @ b.rotation.T + b.center
    nxt = camera.project(cfg.camera, w, h, moved)
    now = camera.project(cfg.camera, w, h, P[ball])
    np.testing.assert_allclose(uv[ball][:, 0], nxt[:, 0] - now[:, 0], atol=5e-3)
    np.testing.assert_allclose(uv[ball][:, 1], now[:, 1] - nxt[:, 1], atol=5e-3)
    assert np.abs(uv[ball][:, 1]).mean() > 0.05
    # Nothing moves when neither the camera nor the sea does.
    _pr, _img, still = _data(cfg, now_frame, now_frame)
    assert np.abs(still["motion"]).max() < 1e-3


def test_object_id_on_the_floating_case():
    cfg = load(ROOT / "configs/ci/floating.yaml", overrides=[
        "render.width=128", "render.height=72", "render.passes=[object_id, foam_coverage]"])
    fr = FrameRenderer(cfg)
    fr.render(0)
    p = fr.passes(0)
    ids = p["object_id"][..., 0]
    assert set(np.unique(ids)) <= {0.0, 1.0, 2.0, 3.0}
    placed = scene.place_objects(cfg.scene.objects, fr.ocean.frame(cfg.frame_time(0)))
    w, h = cfg.render.width, cfg.render.height
    for i, obj in enumerate(placed):
        col, row = camera.project(cfg.camera, w, h, obj.center)
        # The pixel where each object's centre projects (centres of the floating ones are
        # under water by their draft: look a little above them).
        top = camera.project(cfg.camera, w, h, obj.center + [0.0, 0.3, 0.0])
        assert ids[int(top[1]), int(top[0])] == i + 1, (i, col, row)
    oh = fr.renderer.object_hits()
    on_object = (oh[..., 1] >= 0) & ((fr.renderer.hits()[..., 3] == march.HIT_NONE)
                                      | (oh[..., 0] < fr.renderer.hits()[..., 0]))
    np.testing.assert_array_equal(ids, np.where(on_object, oh[..., 1] + 1, 0))
    cov = p["foam_coverage"][..., 0]
    assert (cov >= 0).all() and (cov <= 1).all() and np.all(cov[on_object] == 0)


def test_foam_coverage_is_where_the_foam_light_is():
    cfg, frame = case("foam")
    _pr, _img, p = _data(cfg, frame)
    cov = p["foam_coverage"][..., 0]
    foam = p["foam"].sum(-1)
    assert cov.max() > 0.2
    np.testing.assert_array_equal(foam > 0, cov > 1e-3)


def _exr_channels(path: Path) -> str:
    out = subprocess.run([str(Path(sys.executable).parent / "oiiotool"), "--info", "-v",
                          str(path)], capture_output=True, text=True, check=True)
    return out.stdout


def test_the_exr_lists_every_layer_and_keeps_the_beauty(tmp_path):
    cfg = load(ROOT / "configs/ci/floating.yaml", overrides=[
        "render.width=64", "render.height=36", "output.exr=true", "output.png=false",
        f"render.passes=[{', '.join(ALL)}]"])
    plain = cfg.model_copy(update={"render": cfg.render.model_copy(update={"passes": []})})
    render_sequence(cfg, FrameRange(0, 0), tmp_path / "passes", plan=_serial())
    render_sequence(plain, FrameRange(0, 0), tmp_path / "plain", plan=_serial())
    layered = tmp_path / "passes" / "frame.0000.exr"
    info = _exr_channels(layered)
    line = next(x for x in info.splitlines() if "channel list" in x)
    names = [c.split(" (")[0].strip() for c in line.split(":", 1)[1].split(",")]
    expected = ["R", "G", "B"] + [c for n in ALL for c in PASSES[n].channels]
    assert sorted(names) == sorted(expected)
    assert names[:3] == ["R", "G", "B"]
    for want in ("Z (float)", "P.X (float)", "N.Z (float)", "forward.u (float)",
                 "sky.R (half)", "objects.B (half)", "object_id.X (float)"):
        assert want in line, want
    # The beauty of the layered file is the plain file's, bit for bit.
    a, _ = images.read_image(layered)
    b, _ = images.read_image(tmp_path / "plain" / "frame.0000.exr")
    assert b.shape[-1] == 3
    np.testing.assert_array_equal(a[..., :3], b)
    # The light layers, read back (half float), add up to the beauty.
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(layered))
    spec = buf.spec()
    px = buf.get_pixels(oiio.FLOAT)
    total = 0.0
    for n in LIGHT_PASSES:
        idx = [spec.channelindex(c) for c in PASSES[n].channels]
        total = total + px[..., idx]
    np.testing.assert_allclose(total, a[..., :3], rtol=4e-3, atol=1e-6)


def _serial():
    from oceanwarp import scheduler

    return scheduler.Plan(workers=1)


def test_unknown_pass_names_are_one_line_config_errors(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("render:\n  passes: [depth, albedo]\n")
    proc = subprocess.run([sys.executable, "-m", "oceanwarp", "validate", str(cfg)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines() + proc.stdout.strip().splitlines()
    err = [x for x in lines if "render.passes" in x]
    assert len(err) == 1 and "Traceback" not in proc.stderr
    assert f"{cfg}:2:" in err[0] and "'albedo'" in err[0]
    for name in RenderPass:
        assert f"'{name.value}'" in err[0]
    with pytest.raises(ValueError, match="valid: sky, reflection"):
        PassRenderer(config(passes=[]), passes=["albedo"])


def test_every_schema_pass_has_channels():
    assert [p.value for p in RenderPass] == list(PASSES)


def test_no_passes_hash_as_before_passes_existed_and_passes_change_the_hash():
    from oceanwarp.config import config_hash, hashed_config

    plain = config(passes=[])
    assert "passes" not in hashed_config(plain)["render"]
    assert config_hash(config(passes=["depth"])) != config_hash(plain)
    assert config_hash(config(passes=["depth"])) != config_hash(config(passes=["normal"]))


def test_bytes_per_pixel_counts_the_buffers():
    from oceanwarp.render.passes import bytes_per_pixel

    pr = PassRenderer(config(w=8, h=4, render={"samples": 2}))
    arrays = [pr._light, pr._weights, pr._data, pr._nearest, pr._anchor, pr._anchor_vec]
    assert sum(a.capacity for a in arrays) == 8 * 4 * bytes_per_pixel(ALL, samples=2)
    assert bytes_per_pixel([]) == 0
