"""Atomic file writes (temp file in the same folder + fsync + os.replace) and backups.

A run log or a calibration file is either the old complete file or the new complete
file, never a torn one, whatever happens to the process while it is written.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

from robodance.fileio import atomic_write_text  # noqa: F401  (re-exported: the one atomic writer)


def backup_existing(path: str | os.PathLike) -> Path | None:
    """Copy an existing ``path`` to ``path.bak-YYYYmmdd-HHMMSS[-N]`` (never overwriting a
    backup); returns the backup path, or None when there was nothing to back up."""
    path = Path(path)
    if not path.exists():
        return None
    stamp = time.strftime("%Y%m%d-%H%M%S")
    k = 0
    while True:
        cand = path.with_name(f"{path.name}.bak-{stamp}" + (f"-{k}" if k else ""))
        if not cand.exists():
            break
        k += 1
    # written as a file is (a temporary beside it, fsynced, renamed): a full disk left a 0-byte or
    # truncated backup that later messages told the user to restore (QA, session 13)
    # A hard link first: no space and no time for a run log of hundreds of MB, and the callers replace
    # the original by a rename, so the link keeps the old content (review); else a copy streamed to a
    # temporary beside it
    import tempfile

    try:
        try:
            os.link(path, cand)
            return cand
        except OSError:
            pass
        fd, tmp = tempfile.mkstemp(prefix=f".{cand.name}.", suffix=".tmp", dir=cand.parent)
        try:
            with os.fdopen(fd, "wb") as f, open(path, "rb") as src:
                shutil.copyfileobj(src, f, 1 << 20)
                f.flush()
                os.fsync(f.fileno())
            shutil.copystat(path, tmp)
            os.replace(tmp, cand)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError as e:
        raise OSError(e.errno, f"{e.strerror or e} (while backing up {path.name}, which is unchanged)",
                      str(cand)) from None
    return cand
