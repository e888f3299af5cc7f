"""The USD product: the ocean sampled on a mesh grid frame by frame, authored into a stage.

Frames are sampled here (in this process with threads, or in worker processes or on a
Dask cluster through the scheduler) and handed, in frame order, to the writer
`oceanwarp.io.usd`, which alone talks to pxr. The file does not depend on where frames
were sampled.

Two mesh layouts (`ExportOptions.lod`): ``uniform``, the n x n grid over a rectangle,
and ``camera``, a polar grid from the render camera (`oceanwarp.ocean.grid`,
`camera_grid_plan`): about ``pixels_per_vertex`` pixels between vertices on screen out
to ``coarsen_distance``, coarser beyond, a margin around the frustum for the waves'
displacement (`displacement_margin`), the same topology in every frame and each frame's
grid under that frame's camera. Per vertex it also carries

- ``roughness``: the perceptual roughness r = alpha^(1/2) of the water there, with
  alpha^2 = water.roughness^2 + sigma^2 (water.roughness is a Beckmann alpha, as the
  renderer reads it), sigma^2 the total slope variance <sx^2 + sz^2>
  of the waves the mesh cannot hold (above the wavenumber pi / spacing, or the FFT's
  own Nyquist where that is lower; `frame.unresolved_slope_variance`): the renderer's
  widening of its lobe by the unresolved slopes (`brdf.roughness_with_slope_variance`,
  Bruneton, Neyret and Holzschuch 2010) at the mesh's resolution;
- ``jacobian``: J = (1 + Dxx)(1 + Dzz) - Dxz^2 (below 0 at a cusp);
- ``velocities``: the vertex's own motion [m/s] (the waves' and the grid's, which
  follows a moving camera), so motion blur from them matches the time samples;

and its normals are those of the mesh itself (central differences of its points): the
slopes finer than the mesh are in the roughness, not in aliased point-sampled normals.

With ``shot`` (`build_shot`) the stage also holds the camera, the sun (a DistantLight
with the renderer's irradiance), the sky (a DomeLight on a latlong HDRI of
`oceanwarp.render.environment.Environment`, written beside the stage through
`oceanwarp.io.images`), the scene objects and the render settings.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from oceanwarp.io.usd import EXTENSIONS, ExportOptions, FrameSample, MeshTopology, write_stage
from oceanwarp.pipeline.tasks import FrameTask

VERTEX_FRAME_BYTES = 4 * (3 + 3 + 3 + 1 + 2)
"""Time-sampled bytes per vertex per frame: points, normals, velocities (float3 each),
foam, and the camera grid's roughness and jacobian (float each) [B]."""


@dataclass
class ExportResult:
    path: Path
    """The root layer (the file to open)."""
    frames: int
    vertices: int
    files: list[Path] = field(default_factory=list)
    """Every file written, the root layer last."""
    seconds: float = 0.0
    """Wall time of the export [s]."""
    setup_seconds: float = 0.0
    """Of which setting up the ocean and the grid (spectrum, allocations) [s]."""
    mesh_bytes_per_frame: int = 0
    """Raw bytes of the time-sampled mesh arrays per frame [B]."""

    @property
    def bytes(self) -> int:
        return sum(p.stat().st_size for p in self.files)


def grid_topology(n: int) -> MeshTopology:
    """The quads and texture coordinates of the n x n export grid."""
    from oceanwarp.ocean.grid import grid_uvs, quad_topology

    counts, indices = quad_topology(n)
    return MeshTopology(counts=counts, indices=indices, uvs=grid_uvs(n))


def camera_topology(plan) -> MeshTopology:
    """The quads (counter-clockwise seen from above) and texture coordinates (u across
    the sectors, v from near to far) of a camera grid."""
    from oceanwarp.ocean.grid import rect_quad_topology

    rows, cols = plan.rings, plan.sectors
    # Rows run outward and sectors toward +azimuth (from +X toward +Z): seen from +y
    # that is clockwise, so the quads are reversed.
    counts, indices = rect_quad_topology(rows, cols, flip=True)
    u = np.broadcast_to(np.linspace(0.0, 1.0, cols)[None, :], (rows, cols))
    v = np.broadcast_to(np.linspace(0.0, 1.0, rows)[:, None], (rows, cols))
    uvs = np.stack([u, v], axis=-1).reshape(-1, 2).astype(np.float32)
    return MeshTopology(counts=counts, indices=indices, uvs=uvs)


def topology(options: ExportOptions) -> MeshTopology:
    return (camera_topology(options.camera_grid) if options.lod == "camera"
            else grid_topology(options.grid))


def camera_view(cfg, t: float):
    """The render camera at time `t` as `oceanwarp.ocean.grid.CameraView`."""
    from oceanwarp.ocean.grid import CameraView
    from oceanwarp.render.camera import camera_pose

    pose = camera_pose(cfg.camera, t)
    r = cfg.render
    return CameraView(eye=tuple(float(x) for x in pose.position),
                      forward=tuple(float(x) for x in pose.forward),
                      right=tuple(float(x) for x in pose.right),
                      up=tuple(float(x) for x in pose.up),
                      tan_half_fov=math.tan(math.radians(pose.fov) * 0.5),
                      aspect=r.width / r.height, height_px=int(r.height))


def displacement_margin(cfg) -> float:
    """How far the waves may move a point from its grid position, up or sideways [m]:
    1.5 significant wave heights (Hs = 4 sqrt(m0)) times max(1, choppiness), plus 0.5 m;
    for the noise model the sum of its layers' amplitudes."""
    o = cfg.ocean
    model = getattr(o.model, "value", o.model)
    if model == "noise":
        n = o.noise
        height = sum(n.amplitude * n.gain ** i for i in range(int(n.octaves)))
    else:
        from oceanwarp.ocean.spectrum import continuous_m0

        height = 4.0 * math.sqrt(max(continuous_m0(o), 0.0))
    return 1.5 * height * max(1.0, float(o.choppiness)) + 0.5


def plan_camera_grid(cfg, frames, options: ExportOptions) -> ExportOptions:
    """`options` with the camera grid that every frame's camera can carry (raises
    `CameraGridError`, a ValueError with a one-line message, for a camera that cannot)."""
    import dataclasses

    from oceanwarp.ocean.grid import camera_grid_plan

    views = [camera_view(cfg, cfg.frame_time(f)) for f in frames]
    plan = camera_grid_plan(views, options.pixels_per_vertex, options.coarsen_distance,
                            float(cfg.render.max_distance),
                            margin_m=displacement_margin(cfg))
    return dataclasses.replace(options, camera_grid=plan)


class FrameSource:
    """The ocean sampled on the mesh grid, one frame at a time (all on one device).

    `ocean` is anything with ``frame(t, history=True) -> OceanFrame`` (default:
    `make_ocean(cfg)`); velocities are differences of frames with ``history=False``.
    """

    def __init__(self, cfg, options: ExportOptions, device: str = "cpu",
                 threads: int | None = None, ocean=None):
        from oceanwarp.ocean import grid
        from oceanwarp.util.warp_runtime import init

        init()
        if ocean is None:
            from oceanwarp.ocean.simulate import make_ocean

            ocean = make_ocean(cfg, device=device, threads=threads)
        self.cfg = cfg
        self.ocean = ocean
        self.options = options
        basis = grid.Z_UP if options.up_axis == "Z" else grid.Y_UP
        self.basis = np.asarray(basis, dtype=np.float64)
        self.objects = list(cfg.scene.objects) if options.shot else []
        if options.lod == "camera":
            if options.camera_grid is None:
                raise ValueError("a camera grid export needs its plan (plan_camera_grid)")
            self.grid = None
            self.points = grid.PointsSampler(options.camera_grid.vertices, device)
        else:
            self.grid = grid.GridSampler(options.grid, options.extent, basis, device,
                                         threads=threads)

    def _object_matrices(self, frame) -> list | None:
        if not self.objects:
            return None
        from oceanwarp.render.scene import place_objects

        return [object_matrix(o, p, self.basis)
                for o, p in zip(self.objects, place_objects(self.objects, frame), strict=True)]

    def _camera_sample(self, frame: int) -> FrameSample:
        from oceanwarp.ocean.grid import camera_grid_points, grid_vertex_normals

        cfg, plan, dt = self.cfg, self.options.camera_grid, self.options.velocity_dt
        t = cfg.frame_time(frame)
        ends = []
        for tt in (t - dt, t + dt):
            x0, z0, _ = camera_grid_points(camera_view(cfg, tt), plan)
            self.points.set_points(x0, z0)
            disp = self.points.displacement(self.ocean.frame(tt, history=False))
            ends.append(np.stack([x0, np.zeros_like(x0), z0], axis=-1) + disp)
        x0, z0, spacing = camera_grid_points(camera_view(cfg, t), plan)
        self.points.set_points(x0, z0)
        ocean_frame = self.ocean.frame(t)
        s = self.points.surface(ocean_frame)
        # float64 positions, differenced before the float32 cast (grid motion included)
        sim = np.stack([x0, np.zeros_like(x0), z0], axis=-1) + (
            s.points.astype(np.float64) - np.stack([x0, np.zeros_like(x0), z0], axis=-1)
            .astype(np.float32).astype(np.float64))
        normals = grid_vertex_normals(sim, plan.rings, plan.sectors).astype(np.float64)
        velocities = (ends[1] - ends[0]) / (2.0 * dt)
        b = self.basis
        points = (sim @ b.T).astype(np.float32)
        rough = vertex_roughness(cfg, ocean_frame, spacing)
        return FrameSample(frame=frame, points=points,
                           normals=(normals @ b.T).astype(np.float32),
                           velocities=(velocities @ b.T).astype(np.float32), foam=s.foam,
                           extent=np.stack([points.min(axis=0), points.max(axis=0)]),
                           primvars={"roughness": rough, "jacobian": s.jacobian},
                           objects=self._object_matrices(ocean_frame))

    def sample(self, frame: int) -> FrameSample:
        if self.grid is None:
            return self._camera_sample(frame)
        t = self.cfg.frame_time(frame)
        dt = self.options.velocity_dt
        # Each ocean.frame() may overwrite the previous frame's buffers: sample at once.
        self.grid.hold_displacement(self.ocean.frame(t - dt, history=False))
        velocities = self.grid.velocity_since_held(self.ocean.frame(t + dt, history=False),
                                                   2.0 * dt)
        ocean_frame = self.ocean.frame(t)
        surface = self.grid.surface(ocean_frame)
        points = surface.points
        return FrameSample(frame=frame, points=points, normals=surface.normals,
                           velocities=velocities, foam=surface.foam,
                           extent=np.stack([points.min(axis=0), points.max(axis=0)]),
                           objects=self._object_matrices(ocean_frame))


def vertex_roughness(cfg, frame, spacing: np.ndarray) -> np.ndarray:
    """(V,) float32 perceptual roughness of the water at vertices `spacing` metres apart
    (module docstring): the resolved roughness widened by the slopes the mesh misses."""
    from oceanwarp.ocean.grid import unresolved_slope_variance_at

    k_fft = math.pi * frame.resolution / float(frame.patch_sizes[-1])
    k_cut = np.minimum(math.pi / np.maximum(spacing, 1e-9), k_fft)
    sigma2 = unresolved_slope_variance_at(frame.unresolved_slope_variance, k_cut)
    alpha0 = float(cfg.water.roughness)  # a Beckmann alpha, as the renderer reads it
    alpha = np.sqrt(alpha0 * alpha0 + np.maximum(sigma2, 0.0))
    return np.sqrt(alpha).astype(np.float32)


def to_stage(matrix_sim: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """A 4 x 4 local-to-simulation matrix (USD row vectors) as local-to-stage."""
    b4 = np.eye(4)
    b4[:3, :3] = basis
    return np.asarray(matrix_sim, dtype=np.float64) @ b4.T


def row_matrix(rotation: np.ndarray, translation, scale=(1.0, 1.0, 1.0)) -> np.ndarray:
    """USD's 4 x 4 (row vectors: p' = p M) of p' = R (S p) + t, R a column-vector
    rotation."""
    m = np.eye(4)
    m[:3, :3] = (np.asarray(rotation, dtype=np.float64) * np.asarray(scale)[None, :]).T
    m[3, :3] = np.asarray(translation, dtype=np.float64)
    return m


def object_matrix(obj, placed, basis) -> np.ndarray:
    """Local-to-stage matrix of a scene object at its placed pose; a box's unit cube
    (size 2) is scaled to its half extents."""
    scale = tuple(obj.size) if getattr(obj.shape, "value", obj.shape) == "box" else (1, 1, 1)
    return to_stage(row_matrix(placed.rotation, placed.center, scale), basis)


CAMERA_FILM_WIDTH = 0.36
"""Horizontal aperture of the exported camera [tenths of a metre]: 36 mm, a full-frame
film back (UsdGeomCamera's apertures and focal length are in tenths of a scene unit;
with metersPerUnit = 1 that is 100 mm, so Blender reads 36 mm)."""

CLIP_NEAR = 0.05
"""Near clipping distance of the exported camera [m]."""


def _rec709_luminance(rgb) -> float:
    return float(np.dot([0.2126, 0.7152, 0.0722], np.asarray(rgb, dtype=np.float64)))


def usd_latlong(env, width: int, height: int) -> np.ndarray:
    """The sky (no sun disk) as a latlong image in OpenEXR's orientation, which USD's
    DomeLight follows: column 0's left edge looks toward longitude +pi, i.e. -Z, the
    centre toward +Z (longitude 0), +X at longitude pi / 2; row 0 the zenith (+Y). In
    the renderer's azimuth (from +X toward +Z) the left edge is at -90 deg and the
    azimuth grows to the right. `Environment.latlong` starts at its own column-0
    azimuth (`hdri_metadata`), so the image is rolled by a whole number of columns."""
    image = env.latlong(width, height, include_sun=False)
    meta = {k.split(":", 1)[-1]: v for k, v in env.hdri_metadata().items()}
    az0 = float(meta["column0_azimuth_deg"])
    shift = (-90.0 - az0) / 360.0 * width
    if abs(shift - round(shift)) > 1e-6:
        raise ValueError(f"HDRI width {width}: cannot roll the sky by {shift:g} columns")
    return np.ascontiguousarray(np.roll(image, -int(round(shift)) % width, axis=1))


def _water_medium(cfg) -> tuple[list[float], list[float]]:
    """(absorption, scattering) [1/m] per linear-sRGB channel of the water body."""
    from oceanwarp.render import optics

    if hasattr(optics, "water_medium"):
        m = optics.water_medium(cfg.water)
        return [float(x) for x in m.absorption], [float(x) for x in m.scattering]
    a = cfg.water.absorption
    a = optics.effective_absorption_rgb() if a is None else a
    return [float(x) for x in a], [0.0, 0.0, 0.0]


def build_shot(cfg, frames: list[int], options: ExportOptions, device: str = "cpu"):
    """The `io.usd.Shot` of `cfg` over `frames`: camera per frame, sun, sky HDRI,
    objects, and what `tools/blender_import_shot.py` needs."""
    from oceanwarp.io.usd import Shot, ShotCamera, ShotObject
    from oceanwarp.ocean import grid
    from oceanwarp.render.camera import camera_pose
    from oceanwarp.render.environment import Environment
    from oceanwarp.render.scene import place_objects
    from oceanwarp.render.sky import SOLAR_ILLUMINANCE_LUX

    basis = np.asarray(grid.Z_UP if options.up_axis == "Z" else grid.Y_UP, dtype=np.float64)
    r = cfg.render
    aspect = r.width / r.height
    matrices, focals = [], []
    for f in frames:
        pose = camera_pose(cfg.camera, cfg.frame_time(f))
        rot = np.stack([pose.right, pose.up, -pose.forward], axis=1)  # USD looks down -Z
        matrices.append(to_stage(row_matrix(rot, pose.position), basis))
        v_aperture = CAMERA_FILM_WIDTH / aspect
        focals.append(0.5 * v_aperture / math.tan(math.radians(pose.fov) * 0.5))
    camera = ShotCamera(matrices=matrices, focal_lengths=focals,
                        horizontal_aperture=CAMERA_FILM_WIDTH,
                        vertical_aperture=CAMERA_FILM_WIDTH / aspect,
                        clipping=(CLIP_NEAR, 2.0 * float(r.max_distance)),
                        animated=bool(cfg.camera.keys))

    env = Environment.from_config(cfg, device)
    sun_dir = np.asarray(env.sun_dir, dtype=np.float64)
    helper = np.array([0.0, 1.0, 0.0]) if abs(sun_dir[1]) < 0.9 else np.array([1.0, 0, 0])
    x = np.cross(helper, sun_dir)
    x /= np.linalg.norm(x)
    y = np.cross(sun_dir, x)
    sun_matrix = to_stage(row_matrix(np.stack([x, y, sun_dir], axis=1), (0, 0, 0)), basis)
    e_sun = np.asarray(env.sun_irradiance, dtype=np.float64)
    lum = _rec709_luminance(e_sun)
    color = tuple(float(c) for c in (e_sun / lum if lum > 0 else np.ones(3)))
    width, height = options.hdri_size
    hdri = usd_latlong(env, width, height)
    meta = {k.split(":", 1)[-1]: v for k, v in env.hdri_metadata().items()}
    meta.update({"layout": "OpenEXR latlong as USD's DomeLight reads it: column 0's left "
                 "edge toward -Z (azimuth -90 deg), the centre toward +Z, row 0 the zenith",
                 "column0_azimuth_deg": -90.0, "column0_direction": [0.0, 0.0, -1.0]})

    placed = place_objects(list(cfg.scene.objects), None)
    objects = []
    for i, (o, p) in enumerate(zip(cfg.scene.objects, placed, strict=True)):
        shape = getattr(o.shape, "value", o.shape)
        objects.append(ShotObject(
            name=f"Object{i}_{shape}", shape=shape, size=tuple(o.size),
            albedo=tuple(o.material.albedo), roughness=float(o.material.roughness),
            metallic=float(o.material.metallic), floating=bool(o.float),
            matrix=object_matrix(o, p, basis)))

    absorption, scattering = _water_medium(cfg)
    blender = {
        "resolution": [int(r.width), int(r.height)],
        "fps": float(cfg.animation.fps),
        "frame_range": [int(frames[0]), int(frames[-1])],
        "sun_irradiance": [float(c) for c in e_sun],
        "sun_angle_deg": float(cfg.sun.angular_diameter),
        "hdri": "",  # the file name, set by export_usd
        "water_ior": float(cfg.water.ior),
        "water_roughness": float(cfg.water.roughness),
        "water_absorption": absorption,
        "water_scattering": scattering,
        "units_lux": SOLAR_ILLUMINANCE_LUX,
    }
    return Shot(camera=camera, resolution=(int(r.width), int(r.height)),
                sun_matrix=sun_matrix, sun_angle=float(cfg.sun.angular_diameter),
                sun_color=color, sun_intensity=lum, dome_matrix=to_stage(np.eye(4), basis),
                hdri=hdri, hdri_metadata=meta, objects=objects, blender=blender)


@dataclass(frozen=True)
class SampleTask(FrameTask):
    """Sample one frame on the mesh grid. The stage itself is always authored by the
    calling process."""

    options: ExportOptions | None = None

    slot = "usd"

    def cache_key(self, cfg) -> tuple:
        return (*super().cache_key(cfg), self.options)

    def build(self, cfg) -> FrameSource:
        return FrameSource(cfg, self.options, self.device, self.threads)

    def compute(self, source: FrameSource, cfg, frame: int) -> FrameSample:
        return source.sample(frame)


def _in_order(results, frames: list[int]):
    """Yield FrameSamples in the order of `frames` from results arriving in any order
    (at most the frames in flight wait here)."""
    waiting = {}
    it = iter(results)
    try:
        for f in frames:
            while f not in waiting:
                sample = next(it)
                waiting[sample.frame] = sample
            yield waiting.pop(f)
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            close()


def export_usd(cfg, path: str | Path, frames, options: ExportOptions, device: str = "cpu",
               threads: int | None = None, verbosity: int = 0, ocean=None,
               plan=None) -> ExportResult:
    """Export `frames` (an iterable of frame numbers, e.g. a `FrameRange`) of `cfg`'s ocean.

    `ocean` overrides the wave source (anything with ``frame(t, history=True)``).
    `plan` (a `scheduler.Plan`) samples frames in worker processes or on a Dask cluster
    while this process authors the stage; by default (and with `ocean`) this process
    does both, with `threads` threads within each frame. The file does not depend on it.
    """
    from oceanwarp import scheduler
    from oceanwarp.util.progress import progress

    path = Path(path)
    if path.suffix.lower() not in EXTENSIONS:
        raise ValueError(f"{path}: the output must end in {', '.join(EXTENSIONS)}")
    options.check()
    frames = [int(f) for f in frames]
    if not frames:
        raise ValueError("no frames to export")
    t0 = time.perf_counter()
    path.parent.mkdir(parents=True, exist_ok=True)
    if options.lod == "camera" and options.camera_grid is None:
        options = plan_camera_grid(cfg, frames, options)
    shot = None
    if options.shot:
        from oceanwarp.io.usd import hdri_path

        shot = build_shot(cfg, frames, options, device)
        shot.blender["hdri"] = hdri_path(path).name
    if plan is None or plan.backend == "serial" or ocean is not None:
        source = FrameSource(cfg, options, device=device, threads=threads, ocean=ocean)
        # in this process, in order; through scheduler.run so per-frame timings reach
        # a --report (scheduler.observe)
        samples = scheduler.run(source.sample, frames, scheduler.Plan())
    else:
        from oceanwarp.config import to_dict

        task = SampleTask(to_dict(cfg), device, plan.threads_per_worker(), options=options)
        samples = _in_order(scheduler.run(task, frames, plan), frames)
    setup = time.perf_counter() - t0
    try:
        with progress(len(frames), "export-usd", verbosity) as bar:
            files = write_stage(path, samples, frames, cfg, options, topology(options), bar,
                                shot)
    finally:
        samples.close()  # stop the workers of an export that failed half way
    return ExportResult(path=path, frames=len(frames), vertices=options.vertices,
                        files=files, seconds=time.perf_counter() - t0, setup_seconds=setup,
                        mesh_bytes_per_frame=options.vertices * VERTEX_FRAME_BYTES)
