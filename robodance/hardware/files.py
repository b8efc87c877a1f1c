"""Atomic file writes (temp file in the same folder + fsync + os.replace) and backups.

A run log or a calibration file is either the old complete file or the new complete
file, never a torn one, whatever happens to the process while it is written.
"""

from __future__ import annotations

import errno
import itertools
import os
import shutil
import tempfile
import time
from pathlib import Path

from robodance.fileio import atomic_write_text  # noqa: F401  (re-exported: the one atomic writer)


def backup_existing(path: str | os.PathLike, *, link: bool = False) -> Path | None:
    """Keep the content of an existing ``path`` as ``path.bak-YYYYmmdd-HHMMSS[-N]`` (never replacing
    a backup); returns the backup path, or None when there was nothing to back up.

    link: make the backup a hard link where the filesystem allows (no space, no time: for a run
    log of hundreds of MB, which the caller then replaces by a rename); a file a user may edit in
    place (a calibration) gets a copy, which such an edit cannot reach."""
    path = Path(path)
    if not path.exists():
        return None
    src = os.path.realpath(path)             # a symlinked file's content, not the link (review)
    stamp = time.strftime("%Y%m%d-%H%M%S")

    def names():
        for k in itertools.count():
            cand = path.with_name(f"{path.name}.bak-{stamp}" + (f"-{k}" if k else ""))
            if not (cand.exists() or cand.is_symlink()):
                yield cand

    cand = None
    try:
        # With link, a hard link first: no space and no time for a run log of hundreds of MB; the caller
        # renames over the original, so the link keeps the old content (review). link() never
        # replaces: a name another run took meanwhile gets the next one.
        for cand in names() if link else ():
            try:
                os.link(src, cand)
                return cand
            except FileExistsError:
                continue
            except OSError as e:
                if e.errno not in _NO_LINK:
                    raise
                break
        # else a copy, written as a file is (a temporary beside it, fsynced, renamed): a full disk
        # left a 0-byte or truncated backup that later messages told the user to restore (QA, session 13)
        cand = next(names())                 # (named in an error)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.bak.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f, open(src, "rb") as s:
                shutil.copyfileobj(s, f, 1 << 20)
                f.flush()
                os.fsync(f.fileno())
            shutil.copystat(src, tmp)
            if cand.exists() or cand.is_symlink():
                cand = next(names())         # taken while the copy was written
            os.replace(tmp, cand)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError as e:
        raise OSError(e.errno, f"{e.strerror or e} (while backing up {path.name}, which is unchanged)",
                      str(cand or path)) from None
    return cand


#: link() errors that mean "this filesystem or this file takes no hard link": then a copy is made.
_NO_LINK = {errno.EXDEV, errno.EPERM, errno.EACCES, errno.EMLINK, errno.ENOTSUP, errno.EOPNOTSUPP, errno.ENOSYS}
