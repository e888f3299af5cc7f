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

from oceanwarp.commands.common import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_MISSING,
    EXIT_OK,
    EXIT_TERMINATED,
    EXIT_USAGE,
    CommandError,
    Console,
    Parser,
    check_device,
)
from oceanwarp.util.interrupts import Terminated

# The exit codes are part of the command line's contract; scripts read them from here.
__all__ = ["EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_MISSING", "EXIT_OK", "EXIT_TERMINATED",
           "EXIT_USAGE", "build_parser", "entry", "main"]
from oceanwarp.version import __version__

EPILOG = """\
examples:
  oceanwarp render configs/default.yaml -o out/default
  oceanwarp render shot.yaml --frames 1001-1100 --chunk 10 --task 0 --report t0.json
  oceanwarp spectrum configs/storm.yaml --plot storm.png
  oceanwarp regress -j 2
  oceanwarp COMMAND --help                  the flags and examples of one command

exit codes: 0 success, 1 a check or regression failed, 2 bad usage or bad config,
3 missing input (e.g. a golden), 130 interrupted (SIGINT), 143 terminated (SIGTERM)
"""


# name -> module in oceanwarp.commands (with setup(parser) and run(args, console)), help.
COMMANDS = [
    ("render", "render", "render frames of a config to EXR and PNG"),
    ("bake", "bake", "bake displacement, normal and foam maps to EXR"),
    ("spectrum", "spectrum", "report the sea state of a config's spectrum"),
    ("export-usd", "export_usd", "export the animated ocean mesh to USD"),
    ("sky", "sky", "write the sky of a config as a latitude-longitude HDRI (EXR)"),
    ("regress", "regress", "render regression cases and compare them with golden frames"),
    ("bless", "bless", "accept reviewed frames from the last regress run as goldens"),
    ("validate", "validate", "check config files and list every error"),
    ("config", "print_config", "print the fully resolved config as YAML"),
    ("info", "info", "versions, Warp devices and the kernel cache"),
]


def _commands():
    import importlib

    for name, module, help_text in COMMANDS:
        mod = importlib.import_module(f"oceanwarp.commands.{module}")
        yield name, mod.setup, mod.run, help_text, getattr(mod, "EXAMPLES", None)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="oceanwarp",
        description="Offline FFT ocean renderer, USD exporter and image regression on "
                    "NVIDIA Warp.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"oceanwarp {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-q", "--quiet", action="store_const", const=-1, dest="verbosity",
                        default=0, help="only print errors")
    common.add_argument("-v", "--verbose", action="store_const", const=1, dest="verbosity",
                        help="print more detail: the resolved plan, device and frames, "
                             "and each frame's time")
    common.add_argument("--debug", action="store_true",
                        help="show a traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, setup, run, help_text, examples in _commands():
        p = sub.add_parser(name, help=help_text, description=help_text, parents=[common],
                           epilog=examples, formatter_class=argparse.RawDescriptionHelpFormatter)
        setup(p)
        p.set_defaults(run=run)
    return parser


# Flags whose `=value` form stands for a flag of its own (argparse cannot give a flag an
# optional value without swallowing the positional argument that follows it).
_SPELLED = {"--resume=strict": "--resume-strict"}


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = [_SPELLED.get(a, a) for a in (sys.argv[1:] if argv is None else argv)]
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse: --help exits 0, usage errors exit 2
        return int(e.code or 0)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_USAGE
    console = Console(args.verbosity)
    from oceanwarp.config import ConfigError
    from oceanwarp.util import interrupts

    restore_signals = interrupts.install()
    try:
        if hasattr(args, "device"):
            check_device(args.device)
        code = int(args.run(args, console) or 0)
        interrupts.check()  # a signal that something swallowed still ends the command
        return code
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
    except (MemoryError, RuntimeError) as e:  # resources: the job does not fit
        from oceanwarp.pipeline.resources import ResourceError, allocation_failure

        message = str(e) if isinstance(e, ResourceError) else allocation_failure(e)
        if message is None or args.debug:
            raise
        console.error(message)
        return EXIT_USAGE if isinstance(e, ResourceError) else EXIT_FAILED
    finally:
        sys.stdout.flush()
        restore_signals()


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
