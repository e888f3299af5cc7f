"""Ctrl-C and SIGTERM that are never lost.

Python turns SIGINT into a KeyboardInterrupt raised wherever the main thread happens to
be. Where that is a finalizer or a C callback, Python only prints it ("Exception
ignored") and runs on; a library's cleanup may swallow it too. A command would then
finish its whole job and exit 0 as if nothing had happened.

The handlers that `install` puts in place first *note* the signal, then raise as Python
does (KeyboardInterrupt, or `Terminated` for SIGTERM). Loops over units of work (frames,
cases) call `check` between them, and the command line asks `received` before it reports
success, so a noted signal ends the command with its exit code at the next frame at the
latest; `redeliver_swallowed_interrupts` also sends one that a finalizer swallowed again
at once. Only the standard library is imported here.
"""

from __future__ import annotations

import signal
import sys
import threading


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so cleanup runs as for Ctrl-C."""


_received: list[int] = []
"""Signals noted by the installed handlers, in order of arrival (this process)."""

REDELIVER_DELAY_S = 0.01
"""Delay [s] before a swallowed interrupt is sent again (`redeliver_swallowed_interrupts`):
long after the hook that schedules it has returned."""


def interrupt_for(signum: int) -> KeyboardInterrupt:
    """The exception a signal stands for: `Terminated` for SIGTERM, else KeyboardInterrupt."""
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _on_signal(signum, frame):
    _received.append(signum)
    raise interrupt_for(signum)


def install():
    """Put the note-then-raise handlers in place for SIGTERM, and for SIGINT unless it is
    ignored (a process started with SIGINT ignored keeps ignoring it, as POSIX programs
    do: a shell script starts its background commands, ``... &``, that way), with
    `redeliver_swallowed_interrupts`' hook, and forget any signal noted before.

    Returns the function that puts back what was there (the command line calls it when
    a command ends, so a program or test that calls `oceanwarp.cli.main` keeps its own
    handlers). Only the main thread can install handlers; elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    forget()
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    if old[signal.SIGINT] is signal.default_int_handler:
        signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    hook = redeliver_swallowed_interrupts()

    def restore() -> None:
        sys.unraisablehook = hook
        for s, handler in old.items():
            signal.signal(s, handler)
        forget()

    return restore


def received() -> int | None:
    """The first signal noted in this process, or None."""
    return _received[0] if _received else None


def check() -> None:
    """Raise the interrupt of a signal noted earlier (one that something swallowed): a
    loop calls this between its units of work, so it stops there at the latest."""
    signum = received()
    if signum is not None:
        raise interrupt_for(signum)


def forget() -> None:
    """Clear the noted signals (for a caller that handled them and goes on, e.g. tests)."""
    _received.clear()


def redeliver_swallowed_interrupts():
    """Install a `sys.unraisablehook` that sends again a Ctrl-C (or SIGTERM) whose
    KeyboardInterrupt landed in a finalizer, where Python prints it as "Exception ignored
    in ... __del__" and runs on. The signal is raised again a moment later from a helper
    thread (raised at once, its handler would run inside this hook and be swallowed in
    turn); Python runs the handler in the main thread, outside any finalizer. Returns the
    hook it replaced."""
    previous = sys.unraisablehook

    def hook(unraisable):
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            terminated = isinstance(unraisable.exc_value, Terminated)
            again = threading.Timer(REDELIVER_DELAY_S, signal.raise_signal,
                                    (signal.SIGTERM if terminated else signal.SIGINT,))
            again.daemon = True
            again.start()
            return
        previous(unraisable)

    sys.unraisablehook = hook
    return previous
