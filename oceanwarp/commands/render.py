"""`oceanwarp render CONFIG [-o DIR] [--frames A:B[:S]] [--resume]`."""

from __future__ import annotations

from pathlib import Path

from oceanwarp import cli


def setup(p) -> None:
    cli.add_config_args(p)
    p.add_argument("-o", "--output", metavar="DIR",
                   help="output folder (default: output.dir of the config)")
    cli.add_frames_arg(p)
    cli.add_device_arg(p)
    p.add_argument("--resume", action="store_true",
                   help="skip frames whose files already exist and read back complete")
    cli.add_parallel_args(p)


def run(args, console: cli.Console) -> int:
    cfg = cli.load_config(args.config, args.overrides)
    frames = cli.frame_range(args, cfg)
    out = Path(args.output or cfg.output.dir)
    if not (cfg.output.exr or cfg.output.png):
        raise cli.CommandError("output.exr and output.png are both false: nothing to write")
    from oceanwarp import pipeline, warp_runtime

    try:
        warp_runtime.check_device(args.device)
    except ValueError as e:
        raise cli.CommandError(str(e)) from None
    from oceanwarp.scheduler import SchedulerError

    plan = cli.parallel_plan(args, len(frames))
    try:
        results = pipeline.render_sequence(cfg, frames, out, device=args.device,
                                           resume=args.resume, verbosity=args.verbosity,
                                           plan=plan, gather=args.gather)
    except SchedulerError as e:
        raise cli.CommandError(str(e), cli.EXIT_FAILED) from None
    done = sum(not r.skipped for r in results)
    skipped = len(results) - done
    console.info(f"rendered {done} frame(s) into {out}" +
                 (f", {skipped} already complete" if skipped else ""))
    return cli.EXIT_OK
