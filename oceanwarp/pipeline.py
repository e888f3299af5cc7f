"""Frame scheduling: config -> ocean -> render -> files, one frame at a time.

Every frame is computed on its own from its time (the ocean is closed-form in t
and the foam depends only on t), so frames can be rendered in any order, skipped
with `--resume`, or split across machines.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oceanwarp import __version__
from oceanwarp.config import config_hash
from oceanwarp.frames import FrameRange, frame_name
from oceanwarp.schema import Config


@dataclass
class FrameResult:
    frame: int
    time: float
    exr: Path | None
    png: Path | None
    skipped: bool = False


class FrameRenderer:
    """Owns the ocean simulation and the renderer for one config on one device."""

    def __init__(self, cfg: Config, device: str = "cpu", threads: int | None = None):
        from oceanwarp.ocean.simulate import make_ocean
        from oceanwarp.render.renderer import Renderer

        self.cfg = cfg
        self.device = device
        self.ocean = make_ocean(cfg, device=device, threads=threads)
        self.renderer = Renderer(cfg, device=device, threads=threads)
        self.hash = config_hash(cfg)

    def linear(self, frame: int) -> np.ndarray:
        """Scene-linear RGB (H x W x 3 float32) of a frame."""
        t = self.cfg.frame_time(frame)
        return self.renderer.render(self.ocean.frame(t), t)

    def display(self, linear: np.ndarray) -> np.ndarray:
        """Display-referred RGB in [0, 1]: exposure, tonemap, sRGB encoding."""
        return self.renderer.display(linear)

    def metadata(self, frame: int) -> dict:
        cam = self.cfg.camera
        return {
            "version": __version__,
            "config_hash": self.hash,
            "frame": frame,
            "time": self.cfg.frame_time(frame),
            "fps": self.cfg.animation.fps,
            "camera_position": list(cam.position),
            "camera_look_at": list(cam.look_at) if cam.look_at is not None else "",
            "camera_fov": cam.fov,
            "device": self.device,
        }


def frame_paths(cfg: Config, out_dir: Path, frame: int) -> tuple[Path | None, Path | None]:
    name = cfg.output.name
    exr = out_dir / frame_name(name, frame, "exr") if cfg.output.exr else None
    png = out_dir / frame_name(name, frame, "png") if cfg.output.png else None
    return exr, png


def frame_is_done(paths: tuple[Path | None, Path | None]) -> bool:
    from oceanwarp.io.images import image_is_complete

    return all(p is None or image_is_complete(p) for p in paths)


def render_sequence(cfg: Config, frames: FrameRange, out_dir: Path, device: str = "cpu",
                    resume: bool = False, verbosity: int = 0,
                    threads: int | None = None) -> list[FrameResult]:
    """Render `frames` into `out_dir` as NAME.####.exr / .png; returns what was done."""
    from oceanwarp.io import images
    from oceanwarp.progress import progress

    out_dir = Path(out_dir)
    todo, results = [], []
    for f in frames:
        paths = frame_paths(cfg, out_dir, f)
        if resume and frame_is_done(paths):
            results.append(FrameResult(f, cfg.frame_time(f), *paths, skipped=True))
        else:
            todo.append((f, paths))
    if not todo:
        return results
    fr = FrameRenderer(cfg, device=device, threads=threads)
    with progress(len(todo), "render", verbosity) as bar:
        for f, (exr, png) in todo:
            linear = fr.linear(f)
            meta = fr.metadata(f)
            if exr is not None:
                images.write_exr(exr, linear, meta)
            if png is not None:
                images.write_png(png, fr.display(linear), bits=cfg.render.png_bits,
                                 metadata=meta)
            results.append(FrameResult(f, cfg.frame_time(f), exr, png))
            bar.advance(f"frame {f}")
    results.sort(key=lambda r: r.frame)
    return results
