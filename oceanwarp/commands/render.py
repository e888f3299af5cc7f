"""`oceanwarp render CONFIG [-o DIR] [--frames SPEC] [--chunk N --task I] [--resume]`."""

from __future__ import annotations

from pathlib import Path

from oceanwarp.commands import common

EXAMPLES = """\
examples:
  oceanwarp render configs/default.yaml -o out/shot
  oceanwarp render configs/storm.yaml --frames 0-47 --set render.width=640 --set render.height=360
  oceanwarp render shot.yaml --frames 1001-1100 --chunk 10 --task 3 --report task3.json
  oceanwarp render shot.yaml --frames 0-99 --tasks 4 --task 0 --resume
  oceanwarp render shot.yaml --frames 1,3,7-9 --scheduler tcp://farm:8786 --connect-timeout 5
"""


def setup(p) -> None:
    common.add_config_args(p)
    p.add_argument("-o", "--output", metavar="DIR",
                   help="output folder (default: output.dir of the config)")
    common.add_frames_arg(p, slices=True)
    common.add_device_arg(p)
    # `--resume` takes no value (so `--resume CONFIG` still reads CONFIG as the config);
    # cli.main spells `--resume=strict` as --resume-strict before parsing.
    p.add_argument("--resume", action="store_const", const=True, default=False,
                   help="skip frames whose files read back complete and carry this "
                   "config's hash; frames made with another config are rendered again, "
                   "or with --resume=strict the run is refused (exit 2) listing them")
    p.add_argument("--resume-strict", dest="resume", action="store_const", const="strict",
                   help="the same as --resume=strict")
    common.add_parallel_args(p, default_workers=(
        "1: frames in turn in this process, every core within each frame, each frame "
        "written while the next renders"))


def run(args, console: common.Console) -> int:
    cfg = common.load_config(args.config, args.overrides)
    frames = common.frame_range(args, cfg)
    out = Path(args.output or cfg.output.dir)
    from oceanwarp.pipeline import render

    if not render.enabled_outputs(cfg):
        keys = [f"output.{o.key}" for o in render.FRAME_OUTPUTS]
        every = "both" if len(keys) == 2 else "all"
        raise common.CommandError(f"{' and '.join(keys)} are {every} false: nothing to write")
    if cfg.render.passes and not cfg.output.exr:
        raise common.CommandError("render.passes are layers of the EXR, but output.exr is "
                                  "false: set output.exr: true or drop the passes")

    common.resolve_device(args.device)
    from oceanwarp.scheduler import SchedulerError

    if args.workers is None and not args.scheduler and not args.cluster:
        # One process: one start-up (imports, sky and LUT tables, kernels) for the whole
        # sequence, the frame's rows on every core and its files written by the
        # scheduler's writer thread while the next frame renders (README, Benchmarks).
        args.workers = 1
    plan = common.parallel_plan(args, len(frames))
    from oceanwarp.pipeline import resources

    resources.check(resources.render_estimate(cfg, plan),
                    "lower render.width/height, ocean.resolution or --workers")
    record = common.RunRecord(args, console, "render", cfg)
    console.debug(f"render: {cfg.render.width}x{cfg.render.height}, "
                  f"{cfg.render.samples} sample(s)/px, device {args.device}, into {out}")
    try:
        with record.timing():
            results = render.render_sequence(cfg, frames, out, device=args.device,
                                             resume=args.resume, verbosity=args.verbosity,
                                             plan=plan, gather=args.gather)
    except SchedulerError as e:
        raise common.CommandError(str(e), common.EXIT_FAILED) from None
    except render.ResumeMismatch as e:
        raise common.CommandError(str(e), common.EXIT_USAGE) from None
    replaced = sum(r.replaced for r in results)
    if replaced:
        console.info(f"{replaced} frame(s) in {out} were made with another config and "
                     "were rendered again")
    done = sum(not r.skipped for r in results)
    skipped = len(results) - done
    items = [{"frame": r.frame, "skipped": r.skipped,
              "outputs": {k: str(v) for k, v in r.files.items()}} for r in results]
    record.finish(items, done, f"rendered {done} frame(s) into {out}",
                  f"; {skipped} already complete" if skipped else "")
    return common.EXIT_OK
