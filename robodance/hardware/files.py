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
    shutil.copy2(path, cand)
    return cand
