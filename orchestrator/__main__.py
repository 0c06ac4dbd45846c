"""The entry point of ``swdelay`` and ``python -m orchestrator``.

:func:`main` imports :mod:`orchestrator.cli` (NumPy, pandas, every command: about a
second) under its own SIGINT handler, so that Ctrl-C while the command line is still
loading ends with one line and exit status 130, as it does once a command runs.
"""

import os
import signal
import sys

#: Exit status after Ctrl-C (128 + SIGINT), as shells report it.
RC_INTERRUPTED = 130


def _interrupted_while_loading(signum, frame) -> None:
    """SIGINT before any command has started: nothing to clean up, so stop at once.

    Exiting here, rather than raising KeyboardInterrupt, also covers an interrupt that
    lands in a finaliser or a library's import, where the exception would be swallowed
    or printed as a traceback.
    """
    sys.stderr.write("swdelay: interrupted\n")
    sys.stderr.flush()
    os._exit(RC_INTERRUPTED)


def main(argv: list[str] | None = None) -> int:
    """Run the ``swdelay`` command line; 130 on Ctrl-C, even while it is being imported."""
    previous = signal.signal(signal.SIGINT, _interrupted_while_loading)
    try:
        from orchestrator.cli import main as cli_main
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        return cli_main(argv)
    except KeyboardInterrupt:
        print("swdelay: interrupted", file=sys.stderr)
        return RC_INTERRUPTED


if __name__ == "__main__":
    status = main()
    # CPython remembers a KeyboardInterrupt that passed through source run by exec()
    # (dataclasses and namedtuple build their methods so) and, under ``python -m``, exits
    # by SIGINT once the module returns, although the command handled it; an empty exec()
    # clears that flag, so the status is the one the command chose.
    exec("")
    sys.exit(status)
