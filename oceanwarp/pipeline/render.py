"""The render product: config -> ocean -> render -> EXR and PNG files, frame by frame.

Every frame is computed on its own from its time (the ocean is closed-form in t
and the foam depends only on t), so frames can be rendered in any order, skipped
with `--resume`, or split across machines.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oceanwarp.config import config_hash
from oceanwarp.pipeline.tasks import FrameTask, frame_threads, run_frames
from oceanwarp.schema import Config
from oceanwarp.util.frames import FrameRange, frame_name
from oceanwarp.version import __version__


@dataclass(frozen=True)
class FrameOutput:
    """One kind of file a rendered frame is written as: `NAME.####.<key>`, switched on
    by the config's ``output.<key>``; `write(cfg, path, linear, display, metadata,
    passes)`, ``passes`` the render passes (pass name -> H x W x C) or None."""

    key: str
    write: Callable[[Config, Path, np.ndarray, np.ndarray, dict, dict | None], None]


def _write_exr(cfg: Config, path: Path, linear, display, meta, passes=None) -> None:
    from oceanwarp.io import images
    from oceanwarp.render.passes import PASSES

    # Light passes in half float like the beauty, data passes (depth, P, ids) in float.
    layers = {name: (PASSES[name].channels, pixels, "half" if PASSES[name].light else "float")
              for name, pixels in (passes or {}).items()}
    images.write_exr(path, linear, meta, layers=layers,
                     compression=cfg.render.exr_compression.value)


def _write_png(cfg: Config, path: Path, linear, display, meta, passes=None) -> None:
    from oceanwarp.io import images

    images.write_png(path, display, bits=cfg.render.png_bits, metadata=meta,
                     compression=cfg.render.png_compression)


FRAME_OUTPUTS = (FrameOutput("exr", _write_exr), FrameOutput("png", _write_png))
"""Every file format of a frame; a new one is an entry here and an ``output.<key>``
switch in the schema."""


def enabled_outputs(cfg: Config) -> tuple[FrameOutput, ...]:
    """The outputs the config switches on."""
    return tuple(o for o in FRAME_OUTPUTS if getattr(cfg.output, o.key))


REC709_CHROMATICITIES = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)
"""CIE xy of the red, green and blue primaries and the white point of the frames'
scene-linear RGB: ITU-R BT.709 (= sRGB) with D65 white, OpenEXR's ``chromaticities``."""


@dataclass
class FrameResult:
    frame: int
    time: float
    files: dict[str, Path]
    """Output key ("exr", "png") -> the file written (or found complete)."""
    skipped: bool = False
    replaced: bool = False
    """Re-rendered by a resume because its files were made with another config."""

    @property
    def exr(self) -> Path | None:
        return self.files.get("exr")

    @property
    def png(self) -> Path | None:
        return self.files.get("png")


# Warp compiles or loads a module on its first launch, and two threads doing that for
# the same module at once can crash the process (seen with `regress -j 2`). Every
# FrameRenderer is built, and renders its first frame, under this lock; later frames
# run concurrently.
_LOAD_LOCK = threading.RLock()


class FrameRenderer:
    """Renders frames of one config on one device: owns its ocean and its renderer.

    This is `oceanwarp.Renderer`: ``render(frame)`` gives the scene-linear image,
    ``display(image)`` the display-referred one, ``metadata(frame)`` what the files carry.
    """

    def __init__(self, cfg: Config, device: str = "cpu", threads: int | None = None):
        from oceanwarp.ocean.simulate import make_ocean
        from oceanwarp.render.renderer import Renderer

        self.cfg = cfg
        self.device = device
        with _LOAD_LOCK:
            self.ocean = make_ocean(cfg, device=device, threads=threads)
            kind = Renderer
            if cfg.render.passes:  # the same beauty, and its passes (render/passes.py)
                from oceanwarp.render.passes import PassRenderer as kind
            if cfg.render.integrator == "reference":  # path-traced (render/reference.py)
                from oceanwarp.render.reference import ReferenceRenderer as kind
            self.renderer = kind(cfg, device=device, threads=threads)
        self.hash = config_hash(cfg)
        self._warm = False

    def linear(self, frame: int) -> np.ndarray:
        """Scene-linear RGB (H x W x 3 float32) of a frame."""
        t = self.cfg.frame_time(frame)
        if not self._warm:
            with _LOAD_LOCK:
                image = self.renderer.render(self.ocean.frame(t), t)
                self.display(image)  # loads the tonemap kernels too
            self._warm = True
            return image
        return self.renderer.render(self.ocean.frame(t), t)

    def render(self, frame: int) -> np.ndarray:
        """Scene-linear RGB (H x W x 3 float32, owned by the caller) of frame number
        `frame`, at time ``animation.start + frame / animation.fps``."""
        return self.linear(frame)

    def display(self, linear: np.ndarray) -> np.ndarray:
        """Display-referred RGB in [0, 1]: exposure, tonemap, sRGB encoding."""
        return self.renderer.display(linear)

    def passes(self, frame: int) -> dict[str, np.ndarray] | None:
        """The ``render.passes`` of `frame` (pass name -> H x W x C float32), which must
        be the frame `linear` rendered last; None without passes. The motion pass
        simulates the ocean at the next frame time, t + 1 / fps."""
        if not self.cfg.render.passes:
            return None
        if "motion" in self.renderer.pass_names:
            t_next = self.cfg.frame_time(frame) + 1.0 / self.cfg.animation.fps
            self.renderer.motion(self.ocean.frame(t_next, history=False), t_next)
        return self.renderer.passes()

    def metadata(self, frame: int) -> dict:
        """What the files of `frame` carry: the config hash, the frame's time, and the
        camera of that frame as the renderer evaluated it (keys interpolated): position,
        view direction, up [m, unit vectors], vertical fov [deg], OpenEXR's
        ``worldToCamera`` / ``worldToNDC`` matrices and ``chromaticities``, and the
        display transform that made the PNG from the EXR (``oiio:ColorSpace``, the
        exposure in EV and the OCIO config, display, view and look: README, Colour)."""
        from oceanwarp.render import camera

        t = self.cfg.frame_time(frame)
        pose = camera.camera_pose(self.cfg.camera, t)
        width, height = self.cfg.render.width, self.cfg.render.height
        return {
            "version": __version__,
            "config_hash": self.hash,
            "frame": frame,
            "time": t,
            "fps": self.cfg.animation.fps,
            "camera_position": tuple(float(x) for x in pose.position),
            "camera_direction": tuple(float(x) for x in pose.forward),
            "camera_up": tuple(float(x) for x in pose.up),
            "camera_fov": float(pose.fov),
            "device": self.device,
            "chromaticities": REC709_CHROMATICITIES,
            "worldToCamera": camera.world_to_camera(pose),
            "worldToNDC": camera.world_to_ndc(pose, width, height),
            **self.renderer.display_metadata(),
        }


def frame_paths(cfg: Config, out_dir: Path, frame: int) -> dict[str, Path]:
    """Output key -> the file of `frame` in `out_dir`, for every enabled output."""
    return {o.key: Path(out_dir) / frame_name(cfg.output.name, frame, o.key)
            for o in enabled_outputs(cfg)}


def frame_is_done(paths: dict[str, Path]) -> bool:
    from oceanwarp.io.images import image_is_complete

    return all(image_is_complete(p) for p in paths.values())


DONE, MISSING, OTHER_CONFIG = "done", "missing", "other config"
"""What `frame_state` finds: every file whole and of this config; a file absent or
unreadable; every file whole but one of them made with another config (or carrying
no config hash)."""


def frame_state(paths: dict[str, Path], chash: str) -> str:
    """DONE, MISSING or OTHER_CONFIG for a frame's files and this run's config hash,
    read back from each file's ``oceanwarp:config_hash`` (every pixel is read too)."""
    from oceanwarp.io.images import ImageIOError, read_image

    hashes = []
    for p in paths.values():
        try:
            _, meta = read_image(p)
        except (ImageIOError, OSError, ValueError):
            return MISSING
        hashes.append(meta.get("config_hash"))
    return DONE if all(h == chash for h in hashes) else OTHER_CONFIG


class ResumeMismatch(ValueError):
    """``--resume=strict`` found frames made with another config; nothing was written."""


def _frame_list(frames: list[int]) -> str:
    """0-11,14: runs of consecutive frames."""
    runs: list[list[int]] = []
    for f in frames:
        if runs and f == runs[-1][1] + 1:
            runs[-1][1] = f
        else:
            runs.append([f, f])
    return ",".join(str(a) if a == b else f"{a}-{b}" for a, b in runs)


@dataclass(frozen=True)
class RenderTask(FrameTask):
    """Render one frame into `out_dir` (or, with `gather`, return its pixels)."""

    out_dir: str = "."
    gather: bool = False  # return pixels to the caller instead of writing files

    slot = "renderer"

    def cache_key(self, cfg) -> tuple:
        return (*super().cache_key(cfg), cfg.render.width, cfg.render.height)

    def build(self, cfg) -> FrameRenderer:
        return FrameRenderer(cfg, device=self.device, threads=self.threads)

    def compute(self, fr: FrameRenderer, cfg, frame: int):
        return self.finish((cfg, self.pixels(fr, frame)))

    @staticmethod
    def pixels(fr: FrameRenderer, frame: int) -> tuple:
        """(frame, linear, display, metadata, passes): every array owned by the caller
        (nothing the renderer reuses), so they may be written while the next renders."""
        linear = fr.linear(frame)
        passes = fr.passes(frame)
        display = fr.display(linear)
        return frame, linear, display, fr.metadata(frame), passes

    # The two stages of `scheduler.Staged`: in this process the scheduler writes frame i
    # on a writer thread while frame i + 1 renders (identical files, see tests/
    # test_sequence.py); a worker process or a Dask task calls the task whole.
    def produce(self, frame: int) -> tuple:
        """The frame's pixels and metadata, and the config to write them with."""
        cfg, fr = self.state()
        return cfg, self.pixels(fr, frame)

    def finish(self, produced: tuple):
        """The frame's files (a `FrameResult`), or with `gather` its pixels."""
        cfg, pixels = produced
        if self.gather:
            return pixels
        return write_frame(cfg, Path(self.out_dir), *pixels)


def write_frame(cfg: Config, out_dir: Path, frame: int, linear, display, meta,
                passes: dict | None = None) -> FrameResult:
    paths = frame_paths(cfg, out_dir, frame)
    for output in enabled_outputs(cfg):
        output.write(cfg, paths[output.key], linear, display, meta, passes)
    return FrameResult(frame, cfg.frame_time(frame), paths)


def remove_stale_temporaries(paths: dict[str, Path]) -> None:
    """Delete temporary files a killed run left for these frames (see images.atomic_path)."""
    for p in paths.values():
        if p.parent.is_dir():
            for tmp in p.parent.glob(f".{p.name}.*.tmp*"):
                tmp.unlink(missing_ok=True)


def render_sequence(cfg: Config, frames: FrameRange, out_dir: Path, device: str = "cpu",
                    resume: bool | str = False, verbosity: int = 0, plan=None,
                    gather: bool = False) -> list[FrameResult]:
    """Render `frames` into `out_dir` as NAME.####.exr / .png; returns what was done.

    `resume` skips the frames whose files are whole and carry this config's hash; frames
    made with another config are rendered again (``FrameResult.replaced``), or with
    ``resume="strict"`` the run is refused (`ResumeMismatch`) before anything is written.
    `plan` (a `scheduler.Plan`) says where frames run; by default this process, every
    core within each frame, with each frame written on the scheduler's writer thread
    while the next renders. With `gather`, workers send pixels back and this process
    writes.
    """
    from oceanwarp import scheduler
    from oceanwarp.config import config_hash, to_dict

    if resume not in (False, True, "strict"):
        raise ValueError(f"resume must be False, True or 'strict', got {resume!r}")
    out_dir = Path(out_dir)
    chash = config_hash(cfg)
    todo, results, other = [], [], []
    for f in frames:
        paths = frame_paths(cfg, out_dir, f)
        state = frame_state(paths, chash) if resume else MISSING
        if state == DONE:
            results.append(FrameResult(f, cfg.frame_time(f), paths, skipped=True))
        else:
            todo.append((f, paths))
            if state == OTHER_CONFIG:
                other.append(f)
    if resume == "strict" and other:
        raise ResumeMismatch(
            f"--resume=strict: {len(other)} frame(s) in {out_dir} were rendered with "
            f"another config (not config hash {chash}): {_frame_list(other)}; render "
            "them again with --resume, or into another folder")
    if resume:
        for _, paths in todo:
            remove_stale_temporaries(paths)
    replaced = set(other)
    todo = [f for f, _ in todo]
    if not todo:
        return results
    plan = plan or scheduler.default_plan(len(todo), workers=1)
    task = RenderTask(to_dict(cfg), device, frame_threads(plan), out_dir=str(out_dir),
                      gather=gather)

    def take(r) -> int:
        if gather:
            frame, linear, display, meta, passes = r
            # arrays that crossed the network can be read-only views; own them
            linear = np.array(linear, dtype=np.float32, order="C", copy=True)
            display = np.array(display, dtype=np.float32, order="C", copy=True)
            r = write_frame(cfg, out_dir, frame, linear, display, meta, passes)
        r.replaced = r.frame in replaced
        results.append(r)
        return r.frame

    run_frames(task, todo, plan, "render", verbosity, take)
    results.sort(key=lambda r: r.frame)
    return results
