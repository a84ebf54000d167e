"""The command's signal handling from its first instant to its exit (standard library only: imported first).

* :func:`install_early`: while the command imports its modules (a second or more, before any file
  is written), SIGINT, SIGTERM and SIGHUP end it with one line and the status ``128 + signal``;
  installed by ``chainedform/__init__.py`` before its heavy imports, in the ``chainedform``
  command only (never when a program imports the library).
* :class:`Signals`: the handlers while a command runs (installed by :func:`chainedform.cli.main`
  before it builds its parser): the first SIGTERM or SIGHUP takes the way of Ctrl-C (whatever
  handles Ctrl-C then, Python's ``KeyboardInterrupt`` or Ray Tune's, stops the work, every
  writer's clean-up runs and the message says what was kept); a second signal during the clean-up
  waits for it. After the command has ended its handlers stay: a signal then ends the process
  with the command's own status, the work being done.
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path
from typing import Any

__all__ = ["ENDING", "Signals", "install_early", "is_command"]

ENDING = ("SIGTERM", "SIGHUP")
"""The signals that end a command the way Ctrl-C does."""

PROG = "chainedform"


def is_command() -> bool:
    """Whether this process is the ``chainedform`` command (the console script or ``python -m chainedform``)."""
    argv = list(getattr(sys, "orig_argv", []) or [])
    if "-m" in argv[:-1] and argv[argv.index("-m") + 1] == PROG:
        return True
    return bool(sys.argv) and Path(sys.argv[0]).name == PROG


def _signals(names: tuple[str, ...]) -> list[int]:
    return [getattr(signal, n) for n in names if hasattr(signal, n)]


def _end_starting(signum: int) -> None:
    """End a command that has written nothing yet: its one line and ``128 + signum``, at once."""
    what = "interrupted" if signum == signal.SIGINT else "terminated"
    os.write(2, f"{PROG}: error: {what}: while starting; nothing was written\n".encode())
    os._exit(128 + signum)


def install_early() -> None:
    """While the command starts: SIGINT (unless ignored), SIGTERM or SIGHUP end it with one line, nothing written."""

    def end(signum: int, frame: Any) -> None:
        _end_starting(signum)

    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, end)  # first: SIGTERM caught means SIGINT is too
    for signum in _signals(ENDING):
        signal.signal(signum, end)


class Signals:
    """The handlers of a running command (see the module docstring); use as a context manager.

    Args:
        keep: leave the handlers in place on exit (the process is the command: they stay until it
            ends); False restores the earlier ones (a caller in the same process, a test).
    """

    def __init__(self, keep: bool = False) -> None:
        self.keep = keep
        self._interrupting = False
        self.received: list[int] = []
        self.status: int | None = None
        self.starting = False
        """Set while the command imports and parses (nothing written yet): a signal ends it at once, as
        :func:`install_early`'s, since a ``KeyboardInterrupt`` raised inside a library's import can be
        swallowed by its ``except:`` (the command would go on as if no signal had come)."""
        self._previous: dict[int, Any] = {}

    @property
    def terminated(self) -> bool:
        """Whether a SIGTERM or SIGHUP (not Ctrl-C) was received."""
        return any(s != signal.SIGINT for s in self.received)

    def _on_ending(self, signum: int, frame: Any) -> None:
        if self.starting:
            _end_starting(signum)
        if self.status is not None:  # the command has ended: its status stands
            sys.stderr.flush()
            os._exit(self.status)
        if self.received:  # a clean-up is running: it is not cut
            return
        self.received.append(signum)
        if signal.getsignal(signal.SIGINT) in (signal.SIG_IGN, signal.SIG_DFL, None):
            # started with Ctrl-C ignored (nohup, a background job of a script): no handler would see it
            raise KeyboardInterrupt
        signal.raise_signal(signal.SIGINT)  # whoever handles Ctrl-C now (Ray Tune during a sweep) handles it

    def _on_interrupt(self, signum: int, frame: Any) -> None:
        if self.starting:
            _end_starting(signum)
        if self.status is not None:
            sys.stderr.flush()
            os._exit(self.status)
        if self._interrupting:
            return  # a second Ctrl-C (or a SIGTERM turned into one) during the clean-up: it waits
        self._interrupting = True
        if not self.received:
            self.received.append(signum)
        raise KeyboardInterrupt

    def __enter__(self) -> Signals:
        import threading

        self._interrupting = False
        if threading.current_thread() is not threading.main_thread():
            return self
        for signum in _signals(ENDING):
            self._previous[signum] = signal.signal(signum, self._on_ending)
        current = signal.getsignal(signal.SIGINT)
        if current is not signal.SIG_IGN:  # Ctrl-C ignored stays ignored
            self._previous[signal.SIGINT] = signal.signal(signal.SIGINT, self._on_interrupt)
        return self

    def ended(self, status: int) -> int:
        """Record the command's exit status (a signal from now on ends the process with it); returns it."""
        self.status = status
        return status

    def __exit__(self, *exc: object) -> None:
        if self.keep:
            return
        for signum, handler in self._previous.items():
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)
        self.status = None
