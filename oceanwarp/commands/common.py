"""What every command shares: exit codes, errors, console output and the shared flags.

Commands import this module, never `oceanwarp.cli` (which imports the commands), so
the command line has no import cycle. Only the standard library is imported here.
"""

from __future__ import annotations

import argparse
import sys

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_MISSING, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_TERMINATED = 143  # 128 + SIGTERM


class CommandError(Exception):
    """A clean, one-line failure with an exit code."""

    def __init__(self, message: str, code: int = EXIT_USAGE):
        super().__init__(message)
        self.code = code


# --------------------------------------------------------------------------- output


class Console:
    """Messages on stderr, honouring -q/-v; results go to stdout."""

    def __init__(self, verbosity: int = 0):
        self.verbosity = verbosity

    def info(self, msg: str) -> None:
        if self.verbosity >= 0:
            print(msg, file=sys.stderr, flush=True)

    def debug(self, msg: str) -> None:
        if self.verbosity > 0:
            print(msg, file=sys.stderr, flush=True)

    def error(self, msg: str) -> None:
        print(f"oceanwarp: error: {msg}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------- shared flags


def add_config_args(p: argparse.ArgumentParser, many: bool = False) -> None:
    if many:
        p.add_argument("configs", nargs="+", metavar="CONFIG", help="YAML config file(s)")
    else:
        p.add_argument("config", metavar="CONFIG", help="YAML config file")
    add_set_arg(p)


def add_set_arg(p: argparse.ArgumentParser, help_text: str = "override a config field; "
                "VALUE is parsed as YAML (repeatable)") -> None:
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY.PATH=VALUE", help=help_text)


def add_device_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", default="cpu", metavar="cpu|cuda|cuda:N",
                   help="Warp device to compute on (default: cpu)")


FRAMES_HELP = ("frames to process: N, A-B, A-B:S, A-BxS, A:B[:S] (END inclusive) or a "
               "comma list such as 1,3,7-9; any frames >= 0, whatever animation.frames "
               "says (that is only the default: all of it)")


def add_frames_arg(p: argparse.ArgumentParser, slices: bool = False,
                   help_text: str = FRAMES_HELP) -> None:
    """`--frames SPEC`, and with `slices` the farm task slices `--chunk`/`--tasks`/`--task`."""
    if not slices:
        p.add_argument("--frames", metavar="SPEC", help=help_text)
        return
    g = p.add_argument_group("frames (render farms)")
    g.add_argument("--frames", metavar="SPEC", help=FRAMES_HELP)
    g.add_argument("--chunk", type=int, metavar="N",
                   help="with --task I: take frames I*N .. I*N+N-1 of the range (counted "
                        "in the range, from 0); the last chunk stops at the range's end")
    g.add_argument("--tasks", type=int, metavar="N",
                   help="with --task I: cut the range into N contiguous slices of "
                        "near-equal length and take slice I")
    g.add_argument("--task", type=int, metavar="I",
                   help="which slice (from 0) of --chunk or --tasks this run does")
    g.add_argument("--report", metavar="FILE.json",
                   help="write per-frame timings and output paths as JSON for farm tools "
                        "(written atomically at the end of a successful run)")


def add_output_dir_arg(p: argparse.ArgumentParser, default: str, help_text: str) -> None:
    """`-o/--output DIR` (dest ``out``), with `--out` kept as a hidden alias."""
    p.add_argument("-o", "--output", dest="out", default=default, metavar="DIR",
                   help=f"{help_text} (default: %(default)s)")
    p.add_argument("--out", dest="out", default=argparse.SUPPRESS, help=argparse.SUPPRESS)


def add_parallel_args(p: argparse.ArgumentParser, gather: bool = True,
                      default_workers: str = "one per core for sequences, threads within "
                                             "the frame for a still") -> None:
    g = p.add_argument_group("parallelism")
    g.add_argument("--workers", type=int, metavar="N",
                   help=f"worker processes across frames (default: {default_workers})")
    g.add_argument("--threads", type=int, metavar="N",
                   help="CPU threads within each frame (default: cores / workers)")
    g.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="send frames as tasks to an existing Dask distributed scheduler")
    g.add_argument("--cluster", metavar="local:N",
                   help="start a local Dask cluster with N worker processes for this run")
    g.add_argument("--connect-timeout", type=float, default=10.0, metavar="SECONDS",
                   help="with --scheduler: seconds to reach it and check it is a Dask "
                        "scheduler before giving up (default: %(default)g)")
    if gather:
        g.add_argument("--gather", action="store_true",
                       help="with Dask: send results back and write files here, for "
                            "workers without the shared output folder")


def cap_workers(n: int, flag: str, console: Console | None = None) -> int:
    """`n` workers, at most one per CPU core, with a one-line warning when capped."""
    import os

    cores = os.cpu_count() or 1
    if n > cores:
        (console or Console()).info(f"warning: {flag} {n} is more than the {cores} CPU "
                                    f"core(s) of this machine; using {cores}")
        return cores
    return n


def parallel_plan(args, frames: int):
    """The `scheduler.Plan` of the parallelism flags; worker counts past the CPU cores
    are capped (one warning line); with -v the plan is printed."""
    from oceanwarp import scheduler

    console = Console(getattr(args, "verbosity", 0) or 0)
    if args.threads is not None and args.threads < 1:
        raise CommandError(f"--threads must be >= 1, got {args.threads}")
    if args.workers is not None and args.workers >= 1:
        args.workers = cap_workers(args.workers, "--workers", console)
    cluster = args.cluster
    if cluster and cluster.startswith("local:") and cluster[6:].isdigit() \
            and int(cluster[6:]) >= 1:
        cluster = f"local:{cap_workers(int(cluster[6:]), '--cluster local:N', console)}"
    try:
        plan = scheduler.default_plan(
            frames, workers=args.workers, threads=args.threads, scheduler=args.scheduler,
            cluster=cluster,
            connect_timeout=getattr(args, "connect_timeout", scheduler.DEFAULT_CONNECT_TIMEOUT))
    except scheduler.SchedulerError as e:
        raise CommandError(str(e)) from None
    where = {"serial": "this process", "threads": f"{plan.workers} thread(s)",
             "processes": f"{plan.workers} worker process(es)",
             "dask": (f"Dask scheduler {plan.scheduler}" if plan.scheduler
                      else f"a local Dask cluster of {plan.cluster} worker(s)")}[plan.backend]
    per_frame = plan.threads_per_worker() if plan.backend != "serial" else (
        plan.threads or "all")
    console.debug(f"plan: {where}, {per_frame} thread(s) per frame")
    return plan


def check_device(name: str) -> str:
    import re

    if not re.fullmatch(r"cpu|cuda(:\d+)?", name):
        raise CommandError(f"--device: expected cpu, cuda or cuda:N, got {name!r}")
    return name


def load_config(path: str, overrides: list[str]):
    from oceanwarp import config

    return config.load(path, overrides)


def describe_config(path: str, overrides: list[str], cfg) -> str:
    """For -v: the files a config was merged from, its overrides and its config hash."""
    from oceanwarp import config

    doc = config.load_document(path, overrides)
    files = list(dict.fromkeys(loc.file for loc in doc.values.values()
                               if not loc.file.startswith("<")))
    return (f"{path}: merged from {', '.join(files) or path}"
            + (f", --set {' '.join(overrides)}" if overrides else "")
            + f"; config hash {config.config_hash(cfg)}")


def resolve_device(name: str):
    """The Warp device `name`, or a CommandError naming the devices this machine has."""
    from oceanwarp.util import warp_runtime

    try:
        return warp_runtime.check_device(name)
    except ValueError as e:
        raise CommandError(str(e)) from None


def frame_range(args, cfg):
    """The frames of this run: `--frames` (default: all of ``animation.frames``), then
    the slice `--chunk N --task I` or `--tasks N --task I` of it."""
    from oceanwarp.util.frames import FrameRange, FrameRangeError

    chunk, tasks, task = (getattr(args, k, None) for k in ("chunk", "tasks", "task"))
    try:
        if getattr(args, "frames", None):
            frames = FrameRange.parse(args.frames)
        else:
            frames = FrameRange.all(cfg.animation.frames)
        if chunk is not None and tasks is not None:
            raise CommandError("--chunk and --tasks: give one of them, not both")
        if (chunk is not None or tasks is not None) and task is None:
            raise CommandError(f"{'--chunk' if chunk is not None else '--tasks'} needs "
                               "--task I (which slice this run does, from 0)")
        if task is not None and chunk is None and tasks is None:
            raise CommandError("--task needs --chunk N or --tasks N")
        if chunk is not None:
            frames = frames.chunk(chunk, task)
        elif tasks is not None:
            frames = frames.task(task, tasks)
    except FrameRangeError as e:
        raise CommandError(str(e)) from None
    Console(getattr(args, "verbosity", 0) or 0).debug(
        f"frames: {frames.spec()} ({len(frames)} frame(s)), times "
        f"{cfg.frame_time(frames.start):g} .. {cfg.frame_time(frames.end):g} s at "
        f"{cfg.animation.fps:g} fps")
    return frames


# --------------------------------------------------------------------------- argv


class Parser(argparse.ArgumentParser):
    """argparse, reading `--frames -1:3` as the value of --frames (so the frame spec
    gets its own one-line error) instead of as an unknown option."""

    VALUE_FLAGS = ("--frames",)

    def parse_known_args(self, args=None, namespace=None):
        if args is None:
            args = sys.argv[1:]
        args = list(args)
        joined = []
        i = 0
        while i < len(args):
            a = args[i]
            if a in self.VALUE_FLAGS and i + 1 < len(args) and args[i + 1].startswith("-") \
                    and args[i + 1][1:2].isdigit():
                joined.append(f"{a}={args[i + 1]}")
                i += 2
                continue
            joined.append(a)
            i += 1
        return super().parse_known_args(joined, namespace)


# --------------------------------------------------------------------------- run records


class RunRecord:
    """Times a run of frames: the per-run summary line and the `--report FILE.json`.

        rec = RunRecord(args, console, "render")
        with rec.timing():
            ...  # scheduler.run reports every frame's seconds here
        rec.finish(items)  # [{"frame": f, "outputs": {...}, ...}], summary + report
    """

    def __init__(self, args, console: Console, tool: str, cfg=None):
        import time

        self.args, self.console, self.tool, self.cfg = args, console, tool, cfg
        self.seconds: dict[int, float] = {}
        self.t0 = time.perf_counter()
        self.wall = 0.0
        report = getattr(args, "report", None)
        if report:
            from pathlib import Path

            p = Path(report)
            if p.suffix.lower() != ".json":
                raise CommandError(f"--report {report}: the report must end in .json")
            if p.is_dir():
                raise CommandError(f"--report {report}: is a folder; give a FILE.json")

    def _frame_done(self, item, seconds: float) -> None:
        self.seconds[int(item)] = seconds
        self.console.debug(f"frame {int(item)}: {seconds:.3f} s")

    def timing(self):
        import time

        from oceanwarp import scheduler

        self.t0 = time.perf_counter()
        return scheduler.observe(self._frame_done)

    def finish(self, items: list[dict], done: int, what: str, extra: str = "") -> None:
        """The summary line, `what` in S s (R frames/s)`extra`, from the frames done and
        the wall time since `timing()`; the report too, when --report was given."""
        import time

        self.wall = time.perf_counter() - self.t0
        rate = done / self.wall if self.wall > 0 else 0.0
        self.console.info(f"{what} in {self.wall:.1f} s ({rate:.2f} frames/s){extra}")
        if getattr(self.args, "report", None):
            self.write_report(items, done, rate)

    def write_report(self, items: list[dict], done: int, rate: float) -> None:
        import os
        import platform

        from oceanwarp.version import __version__

        for it in items:
            it.setdefault("seconds", self.seconds.get(it["frame"]))
            if self.cfg is not None:
                it.setdefault("time", self.cfg.frame_time(it["frame"]))
        frames = [it["frame"] for it in items]
        doc = {
            "schema": 1,
            "tool": f"oceanwarp {self.tool}",
            "version": __version__,
            "argv": list(sys.argv),
            "host": platform.node(),
            "pid": os.getpid(),
            "config": getattr(self.args, "config", None),
            "frames_spec": _spec(frames),
            "frame_count": len(frames),
            "frames_done": done,
            "wall_s": round(self.wall, 6),
            "frames_per_s": round(rate, 6),
            "frames": items,
        }
        write_json_atomic(self.args.report, doc)
        self.console.debug(f"wrote {self.args.report}")


def _spec(frames: list[int]) -> str:
    from oceanwarp.util.frames import FrameRange

    return FrameRange.of(frames).spec() if frames else ""


def write_json_atomic(path, doc) -> None:
    """`doc` as JSON at `path`: a temporary file beside it, renamed into place whole."""
    import json
    from pathlib import Path

    from oceanwarp.io.images import atomic_path

    path = Path(path)
    text = json.dumps(doc, indent=2, default=str, allow_nan=False) + "\n"
    try:
        with atomic_path(path) as tmp:
            Path(tmp).write_text(text)
    except OSError as e:
        raise CommandError(f"--report {path}: cannot write: {e.strerror or e}",
                           EXIT_FAILED) from None
