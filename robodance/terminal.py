"""The terminal robodance was started on: which standard streams are on it, and a hang-up.

When the terminal closes (SIGHUP: the window is closed, an ssh session drops) Linux disables the
open files first: writes fail with EIO and ``isatty()`` already says False. A print during the safe
stop, or of its message, then replaced the exit code (1, "cannot access") and could cut the stop
short. So the standard file descriptors that were on a terminal at start are recorded, and on a
hang-up pointed at the null device (``os.dup2``: every writer, rich and logging included, keeps its
file object). Output redirected to files is kept.
"""

from __future__ import annotations

import os
import signal

_TTY_FDS: set[int] | None = None


def _isatty(fd: int) -> bool:
    try:
        return os.isatty(fd)
    except OSError:
        return False


def record() -> None:
    """Note which of stdin, stdout and stderr are on a terminal (call at start, before a hang-up)."""
    global _TTY_FDS
    _TTY_FDS = {fd for fd in (0, 1, 2) if _isatty(fd)}


def hang_up() -> None:
    """The terminal is gone: point the standard descriptors that were on it at the null device."""
    fds = _TTY_FDS if _TTY_FDS is not None else {fd for fd in (0, 1, 2) if _isatty(fd)}
    if not fds:
        return
    null = os.open(os.devnull, os.O_RDWR)
    try:
        for fd in sorted(fds):
            try:
                os.dup2(null, fd)
            except OSError:
                pass
    finally:
        os.close(null)


def handles_hangup() -> bool:
    """Whether robodance should catch SIGHUP: it exists here and is not ignored (``nohup``: then the
    run must go on when the session drops, as it did before robodance caught it)."""
    return hasattr(signal, "SIGHUP") and signal.getsignal(signal.SIGHUP) is not signal.SIG_IGN
