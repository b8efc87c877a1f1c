"""Atomic file writes: nothing the user made is ever left half-written.

Write to a temporary file in the same directory, fsync, then ``os.replace``
onto the target (atomic on POSIX and Windows).
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)   # check_writable leaves missing folders to the write
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; the user's files are world-readable as usual
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def atomic_write_files(files: dict[Path, bytes]) -> None:
    """Write several files as a set: every one to a temporary file beside it (fsync) first, then
    all renamed onto their targets. When a write fails nothing is replaced (a folder of outputs is
    never half old, half new) and the error names the target file, not the temporary one."""
    temps: list[tuple[str, Path]] = []
    backups: list[tuple[str, Path]] = []
    try:
        for path, data in files.items():
            path = Path(path)
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
                temps.append((tmp, path))
                with os.fdopen(fd, "wb") as f:
                    f.write(data)
                    f.flush()
                    os.fsync(f.fileno())
                os.chmod(tmp, 0o644)
            except OSError as e:
                raise OSError(e.errno, e.strerror, str(path)) from None
        # keep each old file (a hard link) until every new one is in place, to put them back if a
        # rename fails half way (a file that cannot be replaced, e.g. immutable, fails here already)
        moved: list[Path] = []                   # old files renamed aside (no hard links there)
        done: list[Path] = []
        try:
            for tmp, path in temps:
                if path.exists():
                    bak = f"{tmp}.old"
                    try:
                        os.link(path, bak)
                    except OSError:
                        # FAT, exFAT and many network mounts have no hard links: rename it aside
                        try:
                            os.replace(path, bak)
                        except OSError as e:
                            raise OSError(e.errno, e.strerror, str(path)) from None
                        moved.append(path)
                    backups.append((bak, path))
            for tmp, path in temps:
                try:
                    os.replace(tmp, path)
                except OSError as e:
                    raise OSError(e.errno, e.strerror, str(path)) from None
                done.append(path)
        except BaseException:
            old = {path: bak for bak, path in backups}
            for path in done:
                if path in old:
                    os.replace(old[path], path)
                else:
                    os.unlink(path)              # it did not exist before
            for path in moved:
                if path not in done:
                    os.replace(old[path], path)  # renamed aside, its new file never came
            raise
    finally:
        for tmp in [t for t, _ in temps] + [b for b, _ in backups]:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, obj: object) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=1) + "\n")


def atomic_write_npz(path: str | Path, **arrays: np.ndarray) -> Path:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def check_writable(path: str | Path, *, what: str, folder: bool = False) -> None:
    """Fail early, before any work or any motion, when ``path`` cannot be written: raise InputError
    if it is a folder where a file is wanted (or a file where a folder is, with ``folder``), or if
    the folder it would go in cannot be written. Nothing is created: missing folders are made by
    the write itself, so a run refused later leaves no empty folders behind; writability is probed
    (a file created and removed) in the nearest folder that exists."""
    from robodance.errors import InputError

    path = Path(path)
    if folder:
        if path.exists() and not path.is_dir():
            raise InputError(f"{what} {str(path)!r} is a file; give a folder (it is created if missing)")
        target_dir = path
    else:
        if path.is_dir():
            raise InputError(f"{what} {str(path)!r} is a folder; give a file path")
        if path.exists() and not path.is_file():
            # the atomic replace would swap a device node or a pipe for a regular file
            raise InputError(f"{what} {str(path)!r} is not a regular file; give a file path")
        target_dir = path.parent
    existing = target_dir.absolute()
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"cannot write {what} {str(path)!r}: {str(existing)!r} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".robodance-probe.", dir=existing)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise InputError(f"cannot write {what} {str(path)!r}: {e.strerror or e}") from None

