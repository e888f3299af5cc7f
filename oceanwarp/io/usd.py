"""USD writer of the animated ocean mesh, for DCC tools (the only module importing pxr).

It authors frames it is handed (`FrameSample`s, numpy) and computes nothing itself:
`oceanwarp.pipeline.usd` samples the ocean and calls `write_stage`.

One stage, Y up (or Z up) in metres, time codes = frame numbers at `animation.fps`:

    /Ocean                       Xform, kind = component, the defaultPrim
        Geom/OceanSurface        Mesh: quads, subdivisionScheme none, rightHanded
        Looks/Water              Material: UsdPreviewSurface (water.ior, water.roughness)

The mesh topology, `primvars:st` (texCoord2f[], vertex) and a constant displayColor
are default values; `points`, `normals` (vertex), `extent`, `velocities` [m/s] and
`primvars:foam` (float, vertex) are time-sampled at every exported frame.

Two layouts:

- single file (`.usd`, `.usdc` or `.usda`): frames are computed one at a time and
  authored into one stage; the layer holds every sample until the final Save.
- value clips (``clips=True``): beside ``NAME.usd`` a folder ``NAME.clips/`` holds
  ``topology.usdc`` (everything that is not time-sampled), one ``frame.####.usdc`` per
  frame (or per chunk of ``clip_frames`` frames, each layer with its own start/end time
  codes), and ``manifest.usda``; ``NAME.usd`` itself is a small root layer that
  sublayers the topology and points the mesh at the clips (`Usd.ClipsAPI`). Memory is
  then bounded by one chunk, whatever the number of frames.

Writes are atomic: a single file is written under a temporary name beside the target
and renamed; clips are written into a temporary folder that replaces ``NAME.clips/``
when complete, and the root layer is written last, under a temporary name, then
renamed. An interrupted export never leaves a file under the final name that looks
complete (an older export it replaces is removed only once the new one is complete).
Every layer is verified before it counts as written: USD's own error (a full disk is
"no space left on device", one line naming the file), then the saved file opened
again (a crate file cut short does not open) and `fsync`. While an export runs it holds
a lock on its temporaries; the next export to the same target removes any temporaries
no live export holds (`remove_stale_temporaries`: what a killed export left).
"""

from __future__ import annotations

import errno
import fcntl
import math
import os
import re
import shutil
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

try:
    from pxr import Gf, Kind, Sdf, Tf, Usd, UsdGeom, UsdLux, UsdRender, UsdShade, Vt
except ImportError as e:  # pragma: no cover - usd-core is a dependency
    raise ImportError("USD export needs usd-core: pip install usd-core") from e

from oceanwarp.io.images import ImageIOError, atomic_path, write_failed
from oceanwarp.util.frames import frame_name
from oceanwarp.version import __version__

ROOT_PATH = "/Ocean"
GEOM_PATH = "/Ocean/Geom"
MESH_PATH = "/Ocean/Geom/OceanSurface"
LOOKS_PATH = "/Ocean/Looks"
MATERIAL_PATH = "/Ocean/Looks/Water"
SHADER_PATH = "/Ocean/Looks/Water/PreviewSurface"

EXTENSIONS = (".usd", ".usdc", ".usda")
"""Output formats: .usd and .usdc are binary (crate), .usda is text (~3x larger)."""

VELOCITY_DT = 1.0 / 256.0
"""Half-step [s] of the central difference that gives `velocities`: small against the
period of the shortest simulated waves (~0.2 s), large against the float32 resolution
of the simulation time."""

OPACITY = 1.0
"""UsdPreviewSurface opacity [1]: the open ocean reads as opaque; below 1 a DCC viewport
blends the mesh like glass, which deep water is not."""

CLIP_FOLDER_SUFFIX = ".clips"
TOPOLOGY_NAME = "topology.usdc"
MANIFEST_NAME = "manifest.usda"
CLIP_STEM = "frame"


class UsdExportError(ImageIOError):
    """The export could not be written; the message names the path."""


@dataclass(frozen=True)
class ExportOptions:
    """What to export; `from_config` fills the defaults from a config."""

    grid: int
    """Vertices per side of the mesh [1]."""
    extent: tuple[float, float]
    """Side lengths (X, Z) of the meshed rectangle, centred on the origin [m]."""
    up_axis: str = "Y"
    """Stage up axis, "Y" or "Z" (Z: the geometry is rotated (x, y, z) -> (x, -z, y))."""
    clips: bool = False
    """Write value clips (bounded memory) instead of one file."""
    clip_frames: int = 1
    """Frames per clip layer when `clips` [1]."""
    velocity_dt: float = VELOCITY_DT
    """Half-step of the velocity central difference [s]."""
    lod: str = "uniform"
    """Mesh layout: "uniform" (`grid` x `grid` over `extent`) or "camera" (a polar grid
    from the camera, `oceanwarp.ocean.grid.camera_grid_plan`)."""
    pixels_per_vertex: float = 2.0
    """Camera grid: on-screen vertex spacing [px]."""
    coarsen_distance: float = 2000.0
    """Camera grid: distance past which the rings coarsen [m]."""
    camera_grid: object = None
    """Camera grid: its `CameraGridPlan` (filled in by `oceanwarp.pipeline.usd`)."""
    shot: bool = False
    """Write the shot beside the ocean: camera, sun, sky dome, objects, render settings."""
    hdri_size: tuple[int, int] = (1024, 512)
    """Width and height of the sky dome's latlong HDRI [px]."""

    @property
    def vertices(self) -> int:
        """Vertices of the mesh [1]."""
        if self.lod == "camera" and self.camera_grid is not None:
            return int(self.camera_grid.vertices)
        return int(self.grid) ** 2

    @classmethod
    def from_config(cls, cfg, grid: int | None = None,
                    extent: tuple[float, float] | None = None, **kw) -> ExportOptions:
        size = float(cfg.ocean.patch_size)
        return cls(grid=int(grid if grid is not None else cfg.ocean.resolution),
                   extent=tuple(float(e) for e in (extent or (size, size))), **kw)

    def check(self) -> None:
        if self.grid < 2:
            raise ValueError(f"grid: need at least 2 vertices per side, got {self.grid}")
        if len(self.extent) != 2 or not all(e > 0 and np.isfinite(e) for e in self.extent):
            raise ValueError(f"extent: need two positive lengths, got {self.extent}")
        if self.up_axis not in ("Y", "Z"):
            raise ValueError(f"up axis must be Y or Z, got {self.up_axis!r}")
        if self.clip_frames < 1:
            raise ValueError(f"clip frames must be >= 1, got {self.clip_frames}")
        if not self.velocity_dt > 0:
            raise ValueError(f"velocity dt must be > 0, got {self.velocity_dt}")
        if self.lod not in ("uniform", "camera"):
            raise ValueError(f"--grid: must be a vertex count or 'camera', got {self.lod!r}")
        if not (self.pixels_per_vertex > 0 and np.isfinite(self.pixels_per_vertex)):
            raise ValueError(f"--pixels-per-vertex: must be > 0, got {self.pixels_per_vertex}")
        if not (self.coarsen_distance > 0 and np.isfinite(self.coarsen_distance)):
            raise ValueError(f"--coarsen-distance: must be > 0 m, got {self.coarsen_distance}")
        w, h = self.hdri_size
        if not (w >= 8 and w == 2 * h and w % 4 == 0):
            raise ValueError(f"--hdri-width: must be a multiple of 4 and at least 8 (the "
                             f"HDRI is W x W/2), got {w}")


# ----------------------------------------------------------------------------- frames


@dataclass(frozen=True)
class MeshTopology:
    """What of the mesh is not time-sampled (int32 / float32 numpy)."""

    counts: np.ndarray  # faceVertexCounts (F,)
    indices: np.ndarray  # faceVertexIndices (sum of counts,)
    uvs: np.ndarray  # primvars:st (V, 2), vertex interpolation


@dataclass
class FrameSample:
    """Everything time-sampled for one frame, in stage coordinates (float32 numpy)."""

    frame: int
    points: np.ndarray  # (V, 3) [m]
    normals: np.ndarray  # (V, 3) unit
    velocities: np.ndarray  # (V, 3) [m/s]
    foam: np.ndarray  # (V,) coverage in [0, 1]
    extent: np.ndarray  # (2, 3): min and max corner of the points [m]
    primvars: dict = field(default_factory=dict)
    """More per-vertex float primvars, time-sampled: name -> (V,) float32 (the camera
    grid's ``roughness`` and ``jacobian``)."""
    objects: list | None = None
    """With a shot: each scene object's 4 x 4 local-to-stage matrix (USD row vectors)."""


@dataclass
class ShotCamera:
    """The render camera, per exported frame (stage frame)."""

    matrices: list  # 4 x 4 camera-to-stage per frame (USD row vectors; looks down -Z)
    focal_lengths: list  # per frame [tenths of a metre], with the apertures below
    horizontal_aperture: float  # [tenths of a metre]
    vertical_aperture: float  # [tenths of a metre]
    clipping: tuple[float, float]  # near, far [m]
    animated: bool = False  # time-sample the transform and focal length


@dataclass
class ShotObject:
    """One scene object (a UsdGeom gprim with its own UsdPreviewSurface)."""

    name: str
    shape: str  # sphere | box | capsule
    size: tuple  # sphere: radius in x; box: half extents; capsule: radius x, half length y
    albedo: tuple
    roughness: float
    metallic: float
    floating: bool  # time-sampled transforms (from the FrameSamples)
    matrix: np.ndarray  # 4 x 4 local-to-stage of a fixed object (USD row vectors)


@dataclass
class Shot:
    """What `export-usd --shot` writes beside the ocean (host data, stage frame)."""

    camera: ShotCamera
    resolution: tuple[int, int]
    sun_matrix: np.ndarray  # 4 x 4: the DistantLight's -Z is the direction light travels
    sun_angle: float  # angular diameter [deg]
    sun_color: tuple  # linear sRGB, luminance 1
    sun_intensity: float  # normal illuminance [E0] (inputs:normalize = true)
    dome_matrix: np.ndarray  # 4 x 4: the dome's +Y pole on the stage's up axis
    hdri: np.ndarray  # H x W x 3 float32 latlong radiance [E0/sr], OpenEXR orientation
    hdri_metadata: dict
    objects: list = field(default_factory=list)
    blender: dict = field(default_factory=dict)
    """Values `tools/blender_import_shot.py` reads back (userProperties on the camera)."""


def hdri_path(path: str | Path) -> Path:
    """The sky dome's HDRI beside stage `path`: ``NAME.sky.exr``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.sky.exr")


# ----------------------------------------------------------------------------- authoring


def _layer_metadata(layer: Sdf.Layer, cfg, start: float, end: float) -> None:
    """Time rates and range on a layer (every layer of an export gets them: a sublayer or
    clip whose timeCodesPerSecond differed from the root's would be rescaled)."""
    fps = float(cfg.animation.fps)
    layer.timeCodesPerSecond = fps
    layer.framesPerSecond = fps
    layer.startTimeCode = float(start)
    layer.endTimeCode = float(end)


def _stage_metadata(stage: Usd.Stage, cfg, options: ExportOptions, frames: list[int]) -> None:
    from oceanwarp.config import config_hash

    layer = stage.GetRootLayer()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if options.up_axis == "Z"
                           else UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.LinearUnits.meters)
    _layer_metadata(layer, cfg, frames[0], frames[-1])
    layer.defaultPrim = ROOT_PATH.lstrip("/")
    layer.documentation = f"FFT ocean exported by oceanwarp {__version__} (export-usd)"
    layer.customLayerData = {
        "oceanwarp": {
            "version": __version__,
            "configHash": config_hash(cfg),
            "seed": int(cfg.seed),
            "grid": int(options.grid),
            "extent": Gf.Vec2d(*options.extent),
        }
    }
    if options.lod == "camera" and options.camera_grid is not None:
        plan = options.camera_grid
        data = dict(layer.customLayerData)
        data["oceanwarp"] = {**data["oceanwarp"], "lod": "camera",
                             "vertices": int(plan.vertices), "rings": int(plan.rings),
                             "sectors": int(plan.sectors),
                             "pixelsPerVertex": float(plan.pixels_per_vertex),
                             "coarsenDistance": float(plan.coarsen_distance)}
        layer.customLayerData = data


def _define_scene(stage: Usd.Stage, cfg, topology: MeshTopology,
                  primvars: tuple[str, ...] = ()) -> UsdGeom.Mesh:
    """The hierarchy, material and everything of the mesh that is not time-sampled;
    `primvars` names the extra per-vertex float primvars (a ``roughness`` one drives the
    material's roughness through a UsdPrimvarReader_float)."""

    root = UsdGeom.Xform.Define(stage, ROOT_PATH)
    Usd.ModelAPI(root.GetPrim()).SetKind(Kind.Tokens.component)
    UsdGeom.Scope.Define(stage, GEOM_PATH)
    UsdGeom.Scope.Define(stage, LOOKS_PATH)

    water = cfg.water
    color = Gf.Vec3f(*(float(c) for c in water.scatter_color))
    material = UsdShade.Material.Define(stage, MATERIAL_PATH)
    shader = UsdShade.Shader.Define(stage, SHADER_PATH)
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(color)
    # UsdPreviewSurface's roughness is perceptual (alpha = r^2); water.roughness is the
    # Beckmann alpha of the slopes finer than the spectrum.
    perceptual = math.sqrt(float(water.roughness))
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(perceptual)
    shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    shader.CreateInput("ior", Sdf.ValueTypeNames.Float).Set(float(water.ior))
    shader.CreateInput("opacity", Sdf.ValueTypeNames.Float).Set(OPACITY)
    if "roughness" in primvars:
        reader = UsdShade.Shader.Define(stage, f"{MATERIAL_PATH}/RoughnessReader")
        reader.CreateIdAttr("UsdPrimvarReader_float")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("roughness")
        reader.CreateInput("fallback", Sdf.ValueTypeNames.Float).Set(perceptual)
        shader.GetInput("roughness").ConnectToSource(
            reader.CreateOutput("result", Sdf.ValueTypeNames.Float))
    material.CreateSurfaceOutput().ConnectToSource(
        shader.CreateOutput("surface", Sdf.ValueTypeNames.Token))

    mesh = UsdGeom.Mesh.Define(stage, MESH_PATH)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(topology.counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(topology.indices))
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([color]))
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                           UsdGeom.Tokens.vertex).Set(Vt.Vec2fArray.FromNumpy(topology.uvs))
    # Declared here (with their interpolation, which clips cannot carry), sampled later.
    _sampled_attributes(mesh, declare=True, primvars=primvars)
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
    return mesh


def _sampled_attributes(mesh: UsdGeom.Mesh, declare: bool = False,
                        primvars: tuple[str, ...] = ()):
    """(points, normals, velocities, extent, foam, {name: primvar attribute}) attributes
    of `mesh`, created if needed."""
    points = mesh.CreatePointsAttr()
    normals = mesh.CreateNormalsAttr()
    velocities = mesh.CreateVelocitiesAttr()
    extent = mesh.CreateExtentAttr()
    api = UsdGeom.PrimvarsAPI(mesh)
    foam = api.CreatePrimvar("foam", Sdf.ValueTypeNames.FloatArray)
    extra = {name: api.CreatePrimvar(name, Sdf.ValueTypeNames.FloatArray)
             for name in primvars}
    if declare:
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        foam.SetInterpolation(UsdGeom.Tokens.vertex)
        for pv in extra.values():
            pv.SetInterpolation(UsdGeom.Tokens.vertex)
    return (points, normals, velocities, extent, foam.GetAttr(),
            {name: pv.GetAttr() for name, pv in extra.items()})


def author_sample(attrs, sample: FrameSample) -> None:
    """Write one frame's samples at time code = frame number."""
    points, normals, velocities, extent, foam, extra = attrs
    t = Usd.TimeCode(float(sample.frame))
    points.Set(Vt.Vec3fArray.FromNumpy(sample.points), t)
    normals.Set(Vt.Vec3fArray.FromNumpy(sample.normals), t)
    velocities.Set(Vt.Vec3fArray.FromNumpy(sample.velocities), t)
    extent.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(sample.extent,
                                                            dtype=np.float32)), t)
    foam.Set(Vt.FloatArray.FromNumpy(sample.foam), t)
    for name, attr in extra.items():
        attr.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(sample.primvars[name],
                                                              dtype=np.float32)), t)


CAMERA_PATH = "/Shot/Camera"
SUN_PATH = "/Shot/Lights/Sun"
DOME_PATH = "/Shot/Lights/Sky"
OBJECTS_PATH = "/Shot/Objects"
SHOT_LOOKS_PATH = "/Shot/Looks"
RENDER_SETTINGS_PATH = "/Render/Settings"


def _matrix(m) -> Gf.Matrix4d:
    return Gf.Matrix4d(*(float(x) for x in np.asarray(m, dtype=np.float64).reshape(-1)))


def _set_transform(prim, matrices: dict | None = None, matrix=None) -> None:
    """One xformOp:transform: a default `matrix` or time samples {frame: matrix}."""
    op = UsdGeom.Xformable(prim).AddTransformOp()
    if matrices:
        for f, m in matrices.items():
            op.Set(_matrix(m), Usd.TimeCode(float(f)))
    else:
        op.Set(_matrix(matrix))


def _preview_material(stage, path: str, albedo, roughness: float, metallic: float):
    material = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, f"{path}/PreviewSurface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(
        Gf.Vec3f(*(float(c) for c in albedo)))
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(float(roughness))
    shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(float(metallic))
    material.CreateSurfaceOutput().ConnectToSource(
        shader.CreateOutput("surface", Sdf.ValueTypeNames.Token))
    return material


def _author_shot(stage: Usd.Stage, shot: Shot, frames: list[int], object_samples: dict,
                 hdri_asset: str) -> None:
    """Camera, lights, objects and render settings of `shot`; `object_samples` maps a
    floating object's index to {frame: matrix}."""
    UsdGeom.Xform.Define(stage, "/Shot")
    UsdGeom.Scope.Define(stage, "/Shot/Lights")
    cam = shot.camera
    camera = UsdGeom.Camera.Define(stage, CAMERA_PATH)
    camera.CreateProjectionAttr(UsdGeom.Tokens.perspective)
    camera.CreateHorizontalApertureAttr(float(cam.horizontal_aperture))
    camera.CreateVerticalApertureAttr(float(cam.vertical_aperture))
    camera.CreateClippingRangeAttr(Gf.Vec2f(*(float(c) for c in cam.clipping)))
    focal = camera.CreateFocalLengthAttr()
    if cam.animated:
        _set_transform(camera.GetPrim(), dict(zip(frames, cam.matrices, strict=True)))
        for f, fl in zip(frames, cam.focal_lengths, strict=True):
            focal.Set(float(fl), Usd.TimeCode(float(f)))
    else:
        _set_transform(camera.GetPrim(), matrix=cam.matrices[0])
        focal.Set(float(cam.focal_lengths[0]))
    prim = camera.GetPrim()
    for key, value in shot.blender.items():
        if isinstance(value, bool | int):
            prim.CreateAttribute(f"userProperties:oceanwarp:{key}", Sdf.ValueTypeNames.Int,
                                 custom=True).Set(int(value))
        elif isinstance(value, float):
            prim.CreateAttribute(f"userProperties:oceanwarp:{key}",
                                 Sdf.ValueTypeNames.Double, custom=True).Set(value)
        elif isinstance(value, str):
            prim.CreateAttribute(f"userProperties:oceanwarp:{key}",
                                 Sdf.ValueTypeNames.String, custom=True).Set(value)
        else:  # Blender 4.2 imports scalar user properties only: one per component
            for i, x in enumerate(value):
                prim.CreateAttribute(f"userProperties:oceanwarp:{key}_{i}",
                                     Sdf.ValueTypeNames.Double, custom=True).Set(float(x))

    sun = UsdLux.DistantLight.Define(stage, SUN_PATH)
    sun.CreateAngleAttr(float(shot.sun_angle))
    sun.CreateIntensityAttr(float(shot.sun_intensity))
    sun.CreateExposureAttr(0.0)
    sun.CreateNormalizeAttr(True)
    sun.CreateColorAttr(Gf.Vec3f(*(float(c) for c in shot.sun_color)))
    _set_transform(sun.GetPrim(), matrix=shot.sun_matrix)

    dome = UsdLux.DomeLight.Define(stage, DOME_PATH)
    dome.CreateTextureFileAttr(Sdf.AssetPath(hdri_asset))
    dome.CreateTextureFormatAttr(UsdLux.Tokens.latlong)
    dome.CreateIntensityAttr(1.0)
    dome.CreateExposureAttr(0.0)
    _set_transform(dome.GetPrim(), matrix=shot.dome_matrix)

    if shot.objects:
        UsdGeom.Scope.Define(stage, OBJECTS_PATH)
        UsdGeom.Scope.Define(stage, SHOT_LOOKS_PATH)
    for i, obj in enumerate(shot.objects):
        path = f"{OBJECTS_PATH}/{obj.name}"
        size = [float(x) for x in obj.size]
        if obj.shape == "box":
            gprim = UsdGeom.Cube.Define(stage, path)
            gprim.CreateSizeAttr(2.0)  # the transform scales it to the half extents
            gprim.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(-1.0), Gf.Vec3f(1.0)]))
        elif obj.shape == "capsule":
            gprim = UsdGeom.Capsule.Define(stage, path)
            gprim.CreateRadiusAttr(size[0])
            gprim.CreateHeightAttr(2.0 * size[1])
            gprim.CreateAxisAttr(UsdGeom.Tokens.y)
            gprim.CreateExtentAttr(Vt.Vec3fArray([
                Gf.Vec3f(-size[0], -size[0] - size[1], -size[0]),
                Gf.Vec3f(size[0], size[0] + size[1], size[0])]))
        else:
            gprim = UsdGeom.Sphere.Define(stage, path)
            gprim.CreateRadiusAttr(size[0])
            gprim.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(-size[0]), Gf.Vec3f(size[0])]))
        gprim.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(
            Vt.Vec3fArray([Gf.Vec3f(*(float(c) for c in obj.albedo))]))
        samples = object_samples.get(i) if obj.floating else None
        _set_transform(gprim.GetPrim(), samples, obj.matrix)
        material = _preview_material(stage, f"{SHOT_LOOKS_PATH}/{obj.name}", obj.albedo,
                                     obj.roughness, obj.metallic)
        UsdShade.MaterialBindingAPI.Apply(gprim.GetPrim()).Bind(material)

    settings = UsdRender.Settings.Define(stage, RENDER_SETTINGS_PATH)
    settings.CreateResolutionAttr(Gf.Vec2i(*(int(r) for r in shot.resolution)))
    settings.CreatePixelAspectRatioAttr(1.0)
    settings.CreateCameraRel().SetTargets([Sdf.Path(CAMERA_PATH)])
    UsdGeom.Scope.Define(stage, "/Render")
    stage.SetMetadata("renderSettingsPrimPath", RENDER_SETTINGS_PATH)


_SYSTEM_REASONS = tuple(os.strerror(n) for n in (
    errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO, errno.EROFS, errno.EACCES))
"""The system's reasons USD quotes inside its errors ("No space left on device")."""


def _usd_reason(e: Exception) -> str:
    """One line for a `Tf.ErrorException` (dozens of lines): the system's reason it
    quotes (a full disk: "no space left on device"), else its last quoted message."""
    text = str(e)
    for reason in _SYSTEM_REASONS:
        if reason in text:
            return reason[:1].lower() + reason[1:]
    said = re.findall(r"'([^'\n]+)'\s*$", text, flags=re.MULTILINE)
    return (said[-1] if said else (text.strip().splitlines() or ["USD error"])[-1]).strip()


def _save(layer: Sdf.Layer, path: Path) -> None:
    """Save `layer` (its file a temporary that becomes `path`) and verify it whole:
    USD's error as one line (the system's reason where a probe finds one), the file read
    back, `fsync`."""
    file = Path(layer.realPath)
    try:
        ok = layer.Save()
    except Tf.ErrorException as e:
        raise _failed(path, file, _usd_reason(e)) from None
    if not ok:
        raise _failed(path, file, "cannot write the USD layer")
    _verify_layer(file, path)


def _failed(path: Path, file: Path, detail: str) -> UsdExportError:
    return UsdExportError(str(write_failed(path, file, detail)))


def _verify_layer(file: Path, path: Path | None = None) -> None:
    """Raise `UsdExportError` naming `path` unless `file` opens as a layer again (crate
    files open lazily: the table of contents is checked, the arrays are not read) and
    its data reached the disk."""
    path = path or file
    try:
        back = Sdf.Layer.OpenAsAnonymous(str(file))
    except Tf.ErrorException as e:
        raise _failed(path, file, f"the saved layer does not read back: {_usd_reason(e)}") \
            from None
    if back is None:
        raise _failed(path, file, "the saved layer does not read back")
    del back
    fd = os.open(file, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError as e:
        raise _failed(path, file, e.strerror or str(e)) from None
    finally:
        os.close(fd)


# ----------------------------------------------------------------------------- temporaries


@contextmanager
def _held(tmp: Path):
    """Hold an advisory lock on temporary `tmp` (a file or folder) while the export
    writes it, so `remove_stale_temporaries` of another export leaves it alone."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        yield
    finally:
        os.close(fd)


def stale_temporaries(path: str | Path) -> list[Path]:
    """Temporaries of exports to `path` (``.NAME.*.tmp*`` files and folders, and
    ``.NAME.clips.*.old`` folders) beside it."""
    path = Path(path)
    if not path.parent.is_dir():
        return []
    found = []
    for stem in (path.name, clip_folder(path).name):
        found += path.parent.glob(f".{stem}.*.tmp*")
        found += path.parent.glob(f".{stem}.*.old")
    return sorted(set(found))


def remove_stale_temporaries(path: str | Path) -> list[Path]:
    """Remove what killed exports to `path` left (temporaries no live export holds a
    lock on); returns what was removed."""
    removed = []
    for tmp in stale_temporaries(path):
        try:
            fd = os.open(tmp, os.O_RDONLY)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue  # a running export holds it
        finally:
            os.close(fd)
        if tmp.is_dir() and not tmp.is_symlink():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp.unlink(missing_ok=True)
        removed.append(tmp)
    return removed


def _umask() -> int:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    return 0o022


def _publish_mode(path: Path) -> None:
    """Give a temporary file or folder (created 0600 / 0700) the usual permissions."""
    base = 0o777 if path.is_dir() else 0o666
    os.chmod(path, base & ~_umask())


# ----------------------------------------------------------------------------- writers


def primvar_names(options: ExportOptions) -> tuple[str, ...]:
    """The extra per-vertex primvars of a layout: the camera grid's roughness (the
    unresolved slopes as a perceptual roughness) and Jacobian."""
    return ("roughness", "jacobian") if options.lod == "camera" else ()


def write_stage(path: Path, samples, frames: list[int], cfg, options: ExportOptions,
                topology: MeshTopology, bar, shot: Shot | None = None) -> list[Path]:
    """Author `samples` (FrameSamples in the order of `frames`) of a mesh of `topology`
    into `path`, atomically, as one file or as value clips per `options`, with `shot`
    beside it (its HDRI published with the stage, or neither); returns every file
    written, the root layer last."""
    write = _write_clips if options.clips else _write_single
    remove_stale_temporaries(path)
    return write(Path(path), samples, frames, cfg, options, topology, bar, shot)


class _ObjectSamples:
    """Collects the floating objects' matrices of the streamed FrameSamples."""

    def __init__(self, shot: Shot | None):
        self.floating = [i for i, o in enumerate(shot.objects) if o.floating] if shot else []
        self.samples: dict = {i: {} for i in self.floating}

    def add(self, sample: FrameSample) -> FrameSample:
        for i in self.floating:
            self.samples[i][sample.frame] = sample.objects[i]
        return sample


@contextmanager
def _pending_hdri(path: Path, shot: Shot | None):
    """Write the shot's HDRI under a temporary name beside `path` (locked, so no other
    export removes it); yields a function that publishes it under its final name (call
    it just before the stage is renamed). Removed if the block fails."""
    if shot is None:
        yield lambda: None, []
        return
    from oceanwarp.io.images import write_exr

    final = hdri_path(path)
    pending = path.with_name(f".{path.name}.sky-{os.getpid()}.tmp.exr")
    meta = {k.split(":", 1)[-1]: v for k, v in shot.hdri_metadata.items()}
    try:
        write_exr(pending, shot.hdri, meta)
    except ImageIOError as e:
        pending.unlink(missing_ok=True)
        raise UsdExportError(str(e).replace(str(pending), str(final))) from None
    try:
        with _held(pending):
            yield lambda: os.replace(pending, final), [final]
    finally:
        pending.unlink(missing_ok=True)


def _write_single(path: Path, samples, frames: list[int], cfg, options: ExportOptions,
                  topology: MeshTopology, bar, shot: Shot | None = None) -> list[Path]:
    objects = _ObjectSamples(shot)
    with _pending_hdri(path, shot) as (publish_hdri, extra):
        with _published(path) as tmp, _held(tmp):
            stage = Usd.Stage.CreateNew(str(tmp))
            _stage_metadata(stage, cfg, options, frames)
            attrs = _sampled_attributes(_define_scene(stage, cfg, topology,
                                                      primvar_names(options)),
                                        primvars=primvar_names(options))
            for f in frames:
                author_sample(attrs, objects.add(next(samples)))
                bar.advance(f"frame {f}")
            if shot is not None:
                _author_shot(stage, shot, frames, objects.samples,
                             f"./{hdri_path(path).name}")
            _save(stage.GetRootLayer(), path)
            del attrs, stage
            _publish_mode(tmp)
            publish_hdri()
    return [*extra, path]


@contextmanager
def _published(path: Path):
    """`atomic_path` for a layer (verified by `_save`), its errors as `UsdExportError`."""
    try:
        with atomic_path(path, verify=None) as tmp:
            yield tmp
    except ImageIOError as e:
        if isinstance(e, UsdExportError):
            raise
        raise UsdExportError(str(e)) from None


def clip_folder(path: str | Path) -> Path:
    """The folder of the clip layers of root layer `path`: ``NAME.clips`` beside it."""
    path = Path(path)
    return path.with_name(path.stem + CLIP_FOLDER_SUFFIX)


def _write_clips(path: Path, samples, frames: list[int], cfg, options: ExportOptions,
                 topology: MeshTopology, bar, shot: Shot | None = None) -> list[Path]:
    with _pending_hdri(path, shot) as (publish_hdri, extra):
        return _write_clips_with(path, samples, frames, cfg, options, topology, bar, shot,
                                 publish_hdri, extra)


def _write_clips_with(path: Path, samples, frames: list[int], cfg, options: ExportOptions,
                      topology: MeshTopology, bar, shot, publish_hdri, extra) -> list[Path]:
    objects = _ObjectSamples(shot)
    samples = (objects.add(s) for s in samples)
    folder = clip_folder(path)
    rel = f"./{folder.name}"
    work = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".tmp", dir=path.parent))
    old = None
    try:
        with _held(work):
            names, chunks = _author_clips(work, folder, samples, frames, cfg, options,
                                          topology, bar)
        # Complete: retire the old export (root first, so it stops looking complete),
        # move the folder into place, then write the root layer last.
        if path.exists():
            path.unlink()
        if folder.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".old",
                                        dir=path.parent))
            os.replace(folder, old / folder.name)
        _publish_mode(work)
        os.replace(work, folder)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    finally:
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    with _published(path) as tmp, _held(tmp):
        root = Usd.Stage.CreateNew(str(tmp))
        root.GetRootLayer().subLayerPaths.append(f"{rel}/{TOPOLOGY_NAME}")
        _stage_metadata(root, cfg, options, frames)
        clips = Usd.ClipsAPI(root.OverridePrim(MESH_PATH))
        clips.SetClipPrimPath(MESH_PATH)
        clips.SetClipAssetPaths(Sdf.AssetPathArray([f"{rel}/{n}" for n in names]))
        clips.SetClipActive(Vt.Vec2dArray([Gf.Vec2d(c[0], i) for i, c in enumerate(chunks)]))
        clips.SetClipTimes(Vt.Vec2dArray([Gf.Vec2d(f, f) for f in frames]))
        clips.SetClipManifestAssetPath(Sdf.AssetPath(f"{rel}/{MANIFEST_NAME}"))
        if shot is not None:
            _author_shot(root, shot, frames, objects.samples, f"./{hdri_path(path).name}")
        _save(root.GetRootLayer(), path)
        del clips, root
        _publish_mode(tmp)
        publish_hdri()
    files = [folder / TOPOLOGY_NAME, *(folder / n for n in names), folder / MANIFEST_NAME]
    return [*extra, *files, path]


def _author_clips(work: Path, folder: Path, samples, frames: list[int], cfg,
                  options: ExportOptions, topology: MeshTopology, bar):
    """Write the topology, clip and manifest layers into folder `work` (to become
    `folder`); returns the clip file names and the frame chunks."""
    stage = Usd.Stage.CreateNew(str(work / TOPOLOGY_NAME))
    _stage_metadata(stage, cfg, options, frames)
    _define_scene(stage, cfg, topology, primvar_names(options))
    _save(stage.GetRootLayer(), folder / TOPOLOGY_NAME)
    del stage

    k = options.clip_frames
    chunks = [frames[i:i + k] for i in range(0, len(frames), k)]
    names = []
    for chunk in chunks:
        name = frame_name(CLIP_STEM, chunk[0], "usdc")
        clip = Usd.Stage.CreateNew(str(work / name))
        _layer_metadata(clip.GetRootLayer(), cfg, chunk[0], chunk[-1])
        attrs = _sampled_attributes(UsdGeom.Mesh(clip.OverridePrim(MESH_PATH)),
                                    primvars=primvar_names(options))
        for f in chunk:
            author_sample(attrs, next(samples))
            bar.advance(f"frame {f}")
        _save(clip.GetRootLayer(), folder / name)
        del attrs, clip
        names.append(name)

    first = Sdf.Layer.FindOrOpen(str(work / names[0]))
    manifest = Usd.ClipsAPI.GenerateClipManifestFromLayers([first], Sdf.Path(MESH_PATH))
    del first
    _layer_metadata(manifest, cfg, frames[0], frames[-1])
    try:
        ok = manifest.Export(str(work / MANIFEST_NAME))
    except Tf.ErrorException as e:
        raise _failed(folder / MANIFEST_NAME, work / MANIFEST_NAME, _usd_reason(e)) \
            from None
    if not ok:
        raise UsdExportError(f"{folder / MANIFEST_NAME}: cannot write the manifest")
    _verify_layer(work / MANIFEST_NAME, folder / MANIFEST_NAME)
    return names, chunks
