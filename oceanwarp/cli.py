"""The `oceanwarp` command line: subcommands, shared flags, errors -> exit codes.

Exit codes: 0 success, 1 a check or regression failed, 2 bad usage or bad config,
3 missing input (e.g. a golden), 130 interrupted (SIGINT),
143 terminated (SIGTERM). Errors are one line on stderr,
with no traceback unless `--debug` is given.

Only the standard library and the config layer are imported at start-up, so
`oceanwarp --help` is instant; each command imports what it needs.
"""

from __future__ import annotations

import argparse
import sys

from oceanwarp import __version__

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_MISSING, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_TERMINATED = 143  # 128 + SIGTERM


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so cleanup runs as for Ctrl-C."""


def _on_sigterm(signum, frame):
    raise Terminated()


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
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY.PATH=VALUE",
                   help="override a config field; VALUE is parsed as YAML (repeatable)")


def add_device_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", default="cpu", metavar="cpu|cuda|cuda:N",
                   help="Warp device to compute on (default: cpu)")


def add_frames_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frames", metavar="START:END[:STEP]",
                   help="frames to process, END inclusive (default: all of animation.frames)")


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
    if gather:
        g.add_argument("--gather", action="store_true",
                       help="with Dask: send results back and write files here, for "
                            "workers without the shared output folder")


def parallel_plan(args, frames: int):
    from oceanwarp import scheduler

    if args.threads is not None and args.threads < 1:
        raise CommandError(f"--threads must be >= 1, got {args.threads}")
    try:
        return scheduler.default_plan(frames, workers=args.workers, threads=args.threads,
                                      scheduler=args.scheduler, cluster=args.cluster)
    except scheduler.SchedulerError as e:
        raise CommandError(str(e)) from None


def check_device(name: str) -> str:
    import re

    if not re.fullmatch(r"cpu|cuda(:\d+)?", name):
        raise CommandError(f"--device: expected cpu, cuda or cuda:N, got {name!r}")
    return name


def load_config(path: str, overrides: list[str]):
    from oceanwarp import config

    return config.load(path, overrides)


def frame_range(args, cfg):
    from oceanwarp.frames import FrameRange, FrameRangeError

    try:
        if getattr(args, "frames", None):
            return FrameRange.parse(args.frames, cfg.animation.frames)
        return FrameRange.all(cfg.animation.frames)
    except FrameRangeError as e:
        raise CommandError(str(e)) from None


# --------------------------------------------------------------------------- commands


def cmd_validate(args, console: Console) -> int:
    from oceanwarp import config

    bad = 0
    for path in args.configs:
        try:
            config.load(path, args.overrides)
        except config.ConfigError as e:
            bad += 1
            for issue in e.issues:
                print(str(issue), file=sys.stderr)
        else:
            console.info(f"{path}: ok")
    return EXIT_USAGE if bad else EXIT_OK


def cmd_config(args, console: Console) -> int:
    from oceanwarp import config

    cfg = load_config(args.config, args.overrides)
    if args.json:
        import json

        sys.stdout.write(json.dumps(config.to_dict(cfg), indent=2, default=str) + "\n")
    else:
        sys.stdout.write(config.to_yaml(cfg))
    return EXIT_OK


def cmd_info(args, console: Console) -> int:
    from importlib import metadata

    print(f"oceanwarp {__version__}")
    print(f"python {sys.version.split()[0]}")
    for dist in ("warp-lang", "numpy", "OpenImageIO", "colour-science", "scikit-image",
                 "usd-core", "PyYAML", "pydantic", "rich"):
        try:
            v = metadata.version(dist)
        except metadata.PackageNotFoundError:
            v = "not installed"
        print(f"{dist} {v}")
    from oceanwarp import warp_runtime

    wp = warp_runtime.init(quiet=True)
    print("warp devices:")
    for d in wp.get_devices():
        extra = f" ({d.name})" if d.is_cuda else ""
        print(f"  {d.alias}{extra}")
    print(f"kernel cache: {wp.config.kernel_cache_dir}")
    return EXIT_OK


def _setup_validate(p):
    add_config_args(p, many=True)


def _setup_config(p):
    add_config_args(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of YAML")


def _setup_info(p):
    pass


# name -> module in oceanwarp.commands (with setup(parser) and run(args, console)), help.
# A command whose module does not exist yet is simply absent.
COMMANDS = [
    ("render", "render", "render frames of a config to EXR and PNG"),
    ("bake", "bake", "bake displacement, normal and foam maps to EXR"),
    ("spectrum", "spectrum", "report the sea state of a config's spectrum"),
    ("export-usd", "export_usd", "export the animated ocean mesh to USD"),
    ("regress", "regress", "render regression cases and compare them with golden frames"),
    ("bless", "bless", "accept reviewed frames from the last regress run as goldens"),
]


def _commands():
    import importlib

    out = []
    for name, module, help_text in COMMANDS:
        try:
            mod = importlib.import_module(f"oceanwarp.commands.{module}")
        except ModuleNotFoundError as e:
            if e.name != f"oceanwarp.commands.{module}":
                raise
            continue
        out.append((name, mod.setup, mod.run, help_text))
    out += [
        ("validate", _setup_validate, cmd_validate, "check config files and list every error"),
        ("config", _setup_config, cmd_config, "print the fully resolved config as YAML"),
        ("info", _setup_info, cmd_info, "versions, Warp devices and the kernel cache"),
    ]
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="oceanwarp",
        description="Offline FFT ocean renderer, USD exporter and image regression on "
                    "NVIDIA Warp.",
    )
    parser.add_argument("--version", action="version", version=f"oceanwarp {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-q", "--quiet", action="store_const", const=-1, dest="verbosity",
                        default=0, help="only print errors")
    common.add_argument("-v", "--verbose", action="store_const", const=1, dest="verbosity",
                        help="print more detail")
    common.add_argument("--debug", action="store_true",
                        help="show a traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, setup, run, help_text in _commands():
        p = sub.add_parser(name, help=help_text, description=help_text, parents=[common])
        setup(p)
        p.set_defaults(run=run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse: --help exits 0, usage errors exit 2
        return int(e.code or 0)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_USAGE
    console = Console(args.verbosity)
    import signal
    import threading

    from oceanwarp.config import ConfigError

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _on_sigterm)

    try:
        if hasattr(args, "device"):
            check_device(args.device)
        return int(args.run(args, console) or 0)
    except ConfigError as e:
        for issue in e.issues:
            print(str(issue), file=sys.stderr)
        if args.debug:
            raise
        return EXIT_USAGE
    except CommandError as e:
        console.error(str(e))
        if args.debug:
            raise
        return e.code
    except Terminated:
        console.error("terminated; finished frames are intact, no partial file was left")
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        console.error("interrupted; finished frames are intact, no partial file was left")
        return EXIT_INTERRUPTED
    except OSError as e:
        console.error(str(e) if not e.filename else f"{e.filename}: {e.strerror}")
        if args.debug:
            raise
        return EXIT_FAILED
    finally:
        sys.stdout.flush()


def entry() -> None:
    """Console-script entry point.

    After an interrupt, exit at once: finished files are already whole (writes are
    atomic), and waiting for worker threads at interpreter shutdown could hang.
    """
    code = main()
    if code in (EXIT_INTERRUPTED, EXIT_TERMINATED):
        import os

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    entry()
