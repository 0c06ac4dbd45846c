"""The entry point of ``swdelay`` and ``python -m orchestrator``.

Ctrl-C at any moment ends with one line and exit status 130:

- while :mod:`orchestrator.cli` is being imported (NumPy, pandas, every command: about a
  second), :func:`_interrupted_while_loading` exits at once, as nothing needs cleaning up;
- while a command runs, :func:`_interrupt` raises KeyboardInterrupt, which the command
  catches to clean up, except where Python would lose it: inside an import, where a C
  extension turns it into ``ImportError: initialization failed`` and importlib's
  module-lock callback drops it, and inside a finaliser, which drops every exception.
  There it is delivered again :data:`RETRY_S` later, once out of the import or finaliser.
"""

import os
import signal
import sys

#: Exit status after Ctrl-C (128 + SIGINT), as shells report it.
RC_INTERRUPTED = 130

#: Seconds after which an interrupt that would have been lost is delivered again.
RETRY_S = 0.01


def _interrupted_while_loading(signum, frame) -> None:
    """SIGINT before any command has started: nothing to clean up, so stop at once.

    Exiting here, rather than raising KeyboardInterrupt, also covers an interrupt that
    lands in a finaliser or a library's import, where the exception would be swallowed
    or printed as a traceback.
    """
    sys.stderr.write("swdelay: interrupted\n")
    sys.stderr.flush()
    os._exit(RC_INTERRUPTED)


def _importing(frame) -> bool:
    """Whether ``frame`` runs inside an import: one of importlib's frames is in its chain."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib."):
            return True
        frame = frame.f_back
    return False


def _deliver_again() -> None:
    """Raise SIGALRM, handled as SIGINT, :data:`RETRY_S` from now."""
    signal.setitimer(signal.ITIMER_REAL, RETRY_S)


def _interrupt(signum, frame) -> None:
    """SIGINT (or its re-delivery) while a command runs: KeyboardInterrupt, unless an
    import is under way, in which case the interrupt waits for the import to end."""
    if _importing(frame):
        _deliver_again()
        return
    raise KeyboardInterrupt


def _unraisable(hook_args) -> None:
    """:data:`sys.unraisablehook` while a command runs: a KeyboardInterrupt that a
    finaliser swallowed is delivered again; anything else is reported as Python does."""
    if issubclass(hook_args.exc_type, KeyboardInterrupt):
        _deliver_again()
        return
    sys.__unraisablehook__(hook_args)


def run_interruptible(command, argv: list[str] | None, sigint_after=None) -> int:
    """``command(argv)`` under :func:`_interrupt` and :func:`_unraisable`; 130 on Ctrl-C.

    The SIGINT handler in place is replaced in one step, so that no interrupt falls
    between two handlers; afterwards SIGINT goes to ``sigint_after`` (by default the one
    found) and SIGALRM and :data:`sys.unraisablehook` are as they were.
    """
    found = signal.signal(signal.SIGINT, _interrupt)
    previous_alarm = signal.signal(signal.SIGALRM, _interrupt)
    previous_hook, sys.unraisablehook = sys.unraisablehook, _unraisable
    try:
        return command(argv)
    except KeyboardInterrupt:
        print("swdelay: interrupted", file=sys.stderr)
        return RC_INTERRUPTED
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous_alarm)
        signal.signal(signal.SIGINT, found if sigint_after is None else sigint_after)
        sys.unraisablehook = previous_hook


def main(argv: list[str] | None = None) -> int:
    """Run the ``swdelay`` command line; 130 on Ctrl-C, even while it is being imported."""
    previous = signal.signal(signal.SIGINT, _interrupted_while_loading)
    try:
        from orchestrator.cli import main as cli_main
    except BaseException:
        signal.signal(signal.SIGINT, previous)
        raise
    return run_interruptible(cli_main, argv, sigint_after=previous)


if __name__ == "__main__":
    status = main()
    # CPython remembers a KeyboardInterrupt that passed through source run by exec()
    # (dataclasses and namedtuple build their methods so) and, under ``python -m``, exits
    # by SIGINT once the module returns, although the command handled it; an empty exec()
    # clears that flag, so the status is the one the command chose.
    exec("")
    sys.exit(status)
