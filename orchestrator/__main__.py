"""The entry point of ``swdelay`` and ``python -m orchestrator``.

Ctrl-C at any moment ends with one line and exit status 130:

- while :mod:`orchestrator.cli` is being imported (NumPy, pandas, every command: about a
  second), and after the command, :func:`_exit_interrupted` exits at once, as nothing
  needs cleaning up;
- while a command runs, :func:`run_interruptible` raises KeyboardInterrupt, which the
  command catches to clean up, and makes sure that Python does not lose it inside an
  import or a finaliser.
"""

import os
import signal
import sys
import threading
import time

#: Exit status after Ctrl-C (128 + SIGINT), as shells report it.
RC_INTERRUPTED = 130

#: Exit status when the reader of standard output went away (128 + SIGPIPE), as a
#: command killed by SIGPIPE reports it: ``swdelay ... | head -1``.
RC_BROKEN_PIPE = 141

#: Seconds after which an interrupt that would have been lost is delivered again.
RETRY_S = 0.01
#: Seconds an interrupt waits at most for an import to end (an import that hangs must
#: not make Ctrl-C useless; SciPy's slowest take about 1.5 s on a loaded machine).
MAX_DEFER_S = 5.0


def _flush(stream) -> None:
    """Write out what ``stream`` holds, if it can: it may be None, closed, a broken pipe,
    or in the middle of a write that the signal being handled interrupted (a reentrant
    call raises RuntimeError)."""
    try:
        if stream is not None:
            stream.flush()
    except Exception:  # noqa: BLE001 - any of those: the line below must still go out
        pass


def _say_interrupted() -> None:
    """One line on file descriptor 2, which may be closed or a broken pipe."""
    _flush(sys.stderr)
    try:
        os.write(2, b"swdelay: interrupted\n")
    except OSError:
        pass


def _standard_streams() -> None:
    """Open /dev/null on any of file descriptors 0, 1 and 2 that is closed (``2>&-``).

    Otherwise the next file opened takes that number, and a message meant for stderr
    (or a print) would be written into it; with fd 2 closed Python also sets
    ``sys.stderr`` to None, and ``print(..., file=sys.stderr)`` then writes to stdout.
    """
    for fd, name, mode in ((0, "stdin", "r"), (1, "stdout", "w"), (2, "stderr", "w")):
        try:
            os.fstat(fd)
            continue
        except OSError:
            pass
        null = os.open(os.devnull, os.O_RDWR)
        if null != fd:
            os.dup2(null, fd)
            os.close(null)
        if getattr(sys, name) is None:
            setattr(sys, name, open(fd, mode, closefd=False))


def _exit_interrupted(signum, frame) -> None:
    """SIGINT while no command runs (the CLI loading, or the interpreter ending after
    the command): nothing to clean up, so stop at once, with what stdout holds written.

    Exiting here, rather than raising KeyboardInterrupt, also covers an interrupt that
    lands in a finaliser, a library's import or the join of threads at exit, where the
    exception would be swallowed or printed as a traceback.
    """
    _flush(sys.stdout)
    _say_interrupted()
    os._exit(RC_INTERRUPTED)


#: The import system's functions that run a module's import (loading, executing it) and
#: the module lock's weakref callback; not importlib.util.find_spec, importlib.resources,
#: ..., through which an interrupt passes unharmed.
_IMPORTING = {("<frozen importlib._bootstrap>", name)
              for name in ("_find_and_load", "_load_unlocked", "_exec", "cb")}


def _importing(frame) -> bool:
    """Whether ``frame`` runs inside an import: one of :data:`_IMPORTING` is in its chain."""
    while frame is not None:
        code = frame.f_code
        if (code.co_filename, code.co_name) in _IMPORTING:
            return True
        frame = frame.f_back
    return False


class _Interrupts:
    """SIGINT while one command runs (see :func:`run_interruptible`).

    ``deferred_since`` is the time of an interrupt not yet raised (None: none). It is
    set when an interrupt is put off (inside an import, or swallowed by a finaliser) and
    cleared when KeyboardInterrupt is raised, so that a re-delivery still on its way
    then does nothing. Once the command has returned (``closing``), an interrupt is only
    recorded, and turns the exit status into 130.
    """

    def __init__(self, previous_hook):
        self.deferred_since: float | None = None
        self.closing = False
        self.previous_hook = previous_hook
        self.main_thread = threading.main_thread().ident

    def handler(self, signum, frame) -> None:
        """The SIGINT handler: KeyboardInterrupt, unless an import is under way (for at
        most :data:`MAX_DEFER_S`), in which case the interrupt waits for its end."""
        if self.closing:
            self._defer()
            return
        if _importing(frame) and (self.deferred_since is None
                                  or time.monotonic() - self.deferred_since < MAX_DEFER_S):
            self._defer()
            self._deliver_again()
            return
        self.deferred_since = None
        raise KeyboardInterrupt

    def unraisable(self, hook_args) -> None:
        """:data:`sys.unraisablehook`: a KeyboardInterrupt that a finaliser swallowed is
        delivered again; anything else goes to the hook in place before."""
        if issubclass(hook_args.exc_type, KeyboardInterrupt):
            self._defer()
            if not self.closing:
                self._deliver_again()
            return
        self.previous_hook(hook_args)

    def _defer(self) -> None:
        if self.deferred_since is None:
            self.deferred_since = time.monotonic()

    def _deliver_again(self) -> None:
        """SIGINT to the main thread :data:`RETRY_S` from now, if still not raised (a real
        signal, so that a blocking system call is interrupted too)."""
        retry = threading.Timer(RETRY_S, self._resend)
        retry.daemon = True
        retry.start()

    def _resend(self) -> None:
        if self.deferred_since is not None and not self.closing:
            signal.pthread_kill(self.main_thread, signal.SIGINT)


def run_interruptible(command, argv: list[str] | None, sigint_after=None) -> int:
    """``command(argv)`` with Ctrl-C that is never lost; 130 after it.

    While the command runs, SIGINT raises KeyboardInterrupt, which the command may catch
    to clean up, except where Python would lose it:

    - inside an import, where a C extension turns it into ``ImportError:
      initialization failed`` and importlib's module-lock callback drops it: there it
      waits for the import to end (delivered again every :data:`RETRY_S`);
    - inside a finaliser, which drops every exception (``Exception ignored in ...``):
      it is delivered again :data:`RETRY_S` later.

    An interrupt still waiting when the command returns makes the status 130. The
    SIGINT handler in place is replaced in one step, so that no interrupt falls between
    two handlers; afterwards SIGINT goes to ``sigint_after`` (by default the handler
    found) and :data:`sys.unraisablehook` is the one found.
    """
    state = _Interrupts(sys.unraisablehook)
    found = signal.signal(signal.SIGINT, state.handler)
    sys.unraisablehook = state.unraisable
    try:
        try:
            status = command(argv)
        finally:
            # from here on an interrupt is only recorded: a second Ctrl-C can no longer
            # raise, neither into the message below nor into the restoring
            state.closing = True
    except KeyboardInterrupt:
        status = RC_INTERRUPTED
        _say_interrupted()
    finally:
        signal.signal(signal.SIGINT, found if sigint_after is None else sigint_after)
        sys.unraisablehook = state.previous_hook
    if state.deferred_since is not None and status != RC_INTERRUPTED:
        _say_interrupted()
        status = RC_INTERRUPTED
    return status


def _quiet_broken_pipe() -> int:
    """The reader of stdout is gone: point fd 1 at /dev/null, so that Python's last
    flush at exit cannot raise again, and exit quietly with :data:`RC_BROKEN_PIPE`."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)
    except OSError:
        pass
    return RC_BROKEN_PIPE


def main(argv: list[str] | None = None) -> int:
    """Run the ``swdelay`` command line; 130 on Ctrl-C, even while it is being imported.

    It owns the process (the ``swdelay`` script, ``python -m orchestrator``): closed
    standard streams are opened on /dev/null, and once the command has returned, Ctrl-C
    (while Python joins threads at exit, say) exits at once with 130. A process started
    with SIGINT ignored (``swdelay ... &`` in a script) keeps ignoring it. Output into a
    pipe whose reader has gone (``swdelay ... | head -1``) ends the command quietly with
    141, as a command killed by SIGPIPE (what it wrote before is all the reader wanted).
    """
    try:
        return _main(argv)
    except BrokenPipeError:
        return _quiet_broken_pipe()


def _main(argv: list[str] | None) -> int:
    _standard_streams()
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        from orchestrator.cli import main as cli_main

        return cli_main(argv)
    previous = signal.signal(signal.SIGINT, _exit_interrupted)
    try:
        from orchestrator.cli import main as cli_main
    except BaseException:
        signal.signal(signal.SIGINT, previous)
        raise
    return run_interruptible(cli_main, argv, sigint_after=_exit_interrupted)


if __name__ == "__main__":
    status = main()
    # CPython remembers a KeyboardInterrupt that passed through source run by exec()
    # (dataclasses and namedtuple build their methods so) and, under ``python -m``, exits
    # by SIGINT once the module returns, although the command handled it; an empty exec()
    # clears that flag, so the status is the one the command chose.
    exec("")
    sys.exit(status)
