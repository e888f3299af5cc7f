"""`oceanwarp export-usd CONFIG -o FILE.usd|.usdc|.usda [--frames SPEC] [--grid N|camera]
[--shot] ...`.

Writes the animated ocean surface as a USD mesh for DCC tools: one file, or with
`--clips` a small root layer plus one clip layer per frame in ``FILE.clips/`` (memory
bounded for any number of frames). See `oceanwarp.io.usd` for the stage layout.
``--grid camera`` meshes the ocean from the render camera (about
``--pixels-per-vertex`` pixels between vertices on screen); ``--shot`` adds the
camera, the sun and sky lights (the sky's HDRI as ``FILE.sky.exr`` beside it), the
scene objects and the render settings (`oceanwarp.pipeline.usd`).

This process authors the stage; by default it also samples every frame (threads across
all cores within a frame). ``--workers N``, ``--cluster local:N`` or ``--scheduler``
sample frames elsewhere and send them back, in order; the file is the same.
"""

from __future__ import annotations

from pathlib import Path

from oceanwarp.commands import common

EXAMPLES = """\
examples:
  oceanwarp export-usd configs/default.yaml -o ocean.usdc
  oceanwarp export-usd configs/calm.yaml -o ocean.usda --frames 0-23 --grid 129 --up-axis Z
  oceanwarp export-usd shot.yaml -o shot.usd --frames 1001-1240 --clips --clip-frames 24
  oceanwarp export-usd shot.yaml -o shot.usdc --workers 2 --report usd.json
  oceanwarp export-usd configs/default.yaml -o shot.usdc --shot --grid camera
  oceanwarp export-usd configs/buoy.yaml -o shot.usdc --shot --grid camera --pixels-per-vertex 4
"""


def _grid(text: str) -> int | str:
    if text.strip().lower() == "camera":
        return "camera"
    return _positive_int(text)


def _positive_int(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a whole number or 'camera', got {text!r}") from None
    if value < 2:
        raise argparse.ArgumentTypeError(f"must be at least 2, got {value}")
    return value


def _length(text: str) -> float:
    import argparse
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a length in metres, got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive length, got {text!r}")
    return value


def setup(p) -> None:
    common.add_config_args(p)
    p.add_argument("-o", "--output", required=True, metavar="FILE.usd",
                   help="output file: .usd or .usdc (binary) or .usda (text)")
    common.add_frames_arg(p, slices=True)
    p.add_argument("--grid", type=_grid, metavar="N|camera",
                   help="mesh vertices per side (default: ocean.resolution), or 'camera': "
                        "a grid from the render camera, --pixels-per-vertex apart on screen")
    p.add_argument("--lod", choices=("uniform", "camera"), default=None,
                   help="same as --grid camera (camera) or the N x N grid (uniform)")
    p.add_argument("--pixels-per-vertex", type=float, default=2.0, metavar="P",
                   help="camera grid: vertex spacing on screen in pixels (default: 2)")
    p.add_argument("--coarsen-distance", type=float, default=2000.0, metavar="M",
                   help="camera grid: distance in metres past which the rings grow "
                        "coarser (default: 2000)")
    p.add_argument("--shot", action="store_true",
                   help="also write the camera, the sun (DistantLight), the sky (DomeLight "
                        "on FILE.sky.exr beside it), the scene objects and render settings")
    p.add_argument("--hdri-width", type=int, default=1024, metavar="W",
                   help="with --shot: width of the sky's latlong HDRI, W x W/2 (default: "
                        "1024)")
    p.add_argument("--extent", type=_length, nargs=2, metavar=("X", "Z"),
                   help="meshed area in metres, centred on the origin "
                        "(default: one patch, ocean.patch_size square)")
    p.add_argument("--up-axis", choices=("Y", "Z"), default="Y", type=str.upper,
                   help="stage up axis; Z rotates the geometry (x, y, z) -> (x, -z, y) "
                        "for Z-up tools (default: Y)")
    p.add_argument("--clips", action="store_true",
                   help="write value clips: FILE.clips/ with one layer per frame, and "
                        "FILE as a small root layer (bounded memory for long sequences)")
    p.add_argument("--clip-frames", type=int, default=1, metavar="N",
                   help="with --clips: frames per clip layer (default: 1)")
    common.add_device_arg(p)
    common.add_parallel_args(p, gather=False, default_workers="1: this process samples "
                          "every frame with threads across all cores")


def run(args, console: common.Console) -> int:
    cfg = common.load_config(args.config, args.overrides)
    frames = common.frame_range(args, cfg)
    out = Path(args.output)
    if out.suffix.lower() not in (".usd", ".usdc", ".usda"):
        raise common.CommandError(f"-o {out}: the output must end in .usd, .usdc or .usda")
    if args.clip_frames < 1:
        raise common.CommandError(f"--clip-frames: must be >= 1, got {args.clip_frames}")
    if args.clip_frames != 1 and not args.clips:
        raise common.CommandError("--clip-frames needs --clips")
    lod = "camera" if args.grid == "camera" or args.lod == "camera" else "uniform"
    if args.lod == "uniform" and args.grid == "camera":
        raise common.CommandError("--lod uniform contradicts --grid camera")
    if args.lod == "camera" and isinstance(args.grid, int):
        raise common.CommandError(f"--lod camera contradicts --grid {args.grid}")
    if lod == "camera" and args.extent:
        raise common.CommandError("--extent applies to the uniform grid, not --grid camera")
    if not (args.pixels_per_vertex > 0 and args.pixels_per_vertex < float("inf")):
        raise common.CommandError(
            f"--pixels-per-vertex: must be > 0, got {args.pixels_per_vertex:g}")
    common.resolve_device(args.device)
    from oceanwarp.io import usd
    from oceanwarp.pipeline.usd import export_usd, plan_camera_grid

    grid = args.grid if isinstance(args.grid, int) else None
    options = usd.ExportOptions.from_config(
        cfg, grid=grid, extent=tuple(args.extent) if args.extent else None,
        up_axis=args.up_axis, clips=args.clips, clip_frames=args.clip_frames, lod=lod,
        pixels_per_vertex=args.pixels_per_vertex, coarsen_distance=args.coarsen_distance,
        shot=args.shot, hdri_size=(args.hdri_width, args.hdri_width // 2))
    try:
        options.check()
        if lod == "camera":
            options = plan_camera_grid(cfg, frames, options)
    except ValueError as e:
        raise common.CommandError(str(e)) from None
    if args.workers is None and args.scheduler is None and args.cluster is None:
        args.workers = 1  # the stage is authored here; frame workers are opt-in
    plan = common.parallel_plan(args, len(frames))
    import dataclasses
    import math

    from oceanwarp.pipeline import resources

    sized = dataclasses.replace(options, grid=math.isqrt(options.vertices - 1) + 1)
    resources.check(resources.usd_estimate(cfg, sized, len(frames), plan),
                    "lower --grid" if args.clips else
                    "lower --grid, export fewer frames, or use --clips")
    from oceanwarp.scheduler import SchedulerError

    record = common.RunRecord(args, console, "export-usd", cfg)
    layout = _layout(options)
    console.debug(f"export-usd: {layout}, up axis {options.up_axis}, device "
                  f"{args.device}, into {out}")
    try:
        with record.timing():
            result = export_usd(cfg, out, frames, options, device=args.device,
                                threads=args.threads, verbosity=args.verbosity, plan=plan)
    except SchedulerError as e:
        raise common.CommandError(str(e), common.EXIT_FAILED) from None
    mb = result.bytes / 1e6
    folder = f" + {usd.clip_folder(out).name}/" if args.clips else ""
    outputs = {"usd": str(out)}
    if options.shot:
        outputs["hdri"] = str(usd.hdri_path(out))
        folder += f" + {usd.hdri_path(out).name}"
    items = [{"frame": f, "outputs": dict(outputs), "vertices": result.vertices,
              "mesh_bytes": result.mesh_bytes_per_frame} for f in frames]
    record.finish(items, result.frames,
                  f"wrote {out}{folder}: {result.frames} frame(s), {layout}, "
                  f"{result.mesh_bytes_per_frame / 1e6:.2f} MB of mesh per frame, "
                  f"{mb:.1f} MB")
    return common.EXIT_OK


def _layout(options) -> str:
    if options.lod == "camera":
        p = options.camera_grid
        return (f"camera grid {p.rings} rings x {p.sectors} sectors = {p.vertices} "
                f"vertices at {p.pixels_per_vertex:g} px")
    return (f"{options.grid}x{options.grid} vertices over {options.extent[0]:g} x "
            f"{options.extent[1]:g} m")
