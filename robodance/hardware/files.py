"""Atomic file writes (temp file in the same folder + fsync + os.replace) and backups.

A run log or a calibration file is either the old complete file or the new complete
file, never a torn one, whatever happens to the process while it is written.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically. The folder must exist."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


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
    shutil.copy2(path, cand)
    return cand
