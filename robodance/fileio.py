"""Atomic file writes: nothing the user made is ever left half-written.

Write to a temporary file in the same directory, fsync, then ``os.replace``
onto the target (atomic on POSIX and Windows).
"""

from __future__ import annotations

import io
import logging
import json
import os
import tempfile
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


def _write_temp(path: Path, data: bytes) -> str:
    """``data`` in a new temporary file beside ``path`` (its folder made if missing), fsynced;
    returns its name. On failure the temporary file is removed and the error raised."""
    path.parent.mkdir(parents=True, exist_ok=True)   # check_writable leaves missing folders to the write
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; the user's files are world-readable as usual
    except BaseException:
        os.unlink(tmp)
        raise
    return tmp


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    path = Path(path)
    tmp = _write_temp(path, data)
    try:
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
    all renamed onto their targets. When a write or a rename fails (or Ctrl-C comes) the old files
    are put back and new ones removed, so a folder of outputs is never half old, half new; the
    error names the target file, not a temporary one. Each old file stays where it is until its
    new one replaces it; its backup is a hard link, or a copy where links are refused (FAT,
    exFAT, many network mounts)."""
    import shutil

    temps: list[tuple[str, Path]] = []
    backups: dict[Path, str] = {}
    kept: list[str] = []                          # backups a failed put-back leaves for the user
    committed = False
    try:
        for path, data in files.items():
            path = Path(path)
            try:
                tmp = _write_temp(path, data)
                temps.append((tmp, path))
                if path.exists():
                    bak = f"{tmp}.old"
                    backups[path] = bak           # recorded first: a Ctrl-C below leaves nothing unknown
                    try:
                        os.link(path, bak)
                    except OSError:
                        shutil.copy2(path, bak)
            except OSError as e:
                raise OSError(e.errno, e.strerror, str(path)) from None
        done: list[Path] = []
        try:
            for tmp, path in temps:
                done.append(path)                 # before the rename: a Ctrl-C right after it is undone too
                try:
                    os.replace(tmp, path)
                except OSError as e:
                    done.pop()                    # a rename that failed did not happen
                    raise OSError(e.errno, e.strerror, str(path)) from None
        except BaseException:
            for path in done:                     # each put back on its own: one failure stops none
                try:
                    if path in backups:
                        os.replace(backups.pop(path), path)
                    else:
                        path.unlink(missing_ok=True)      # it did not exist before
                except OSError:
                    bak = backups.pop(path, None)
                    if bak is not None:
                        kept.append(bak)
                    log.error("could not put back %s%s", path, f"; its previous content is in {bak}" if bak else "")
            raise
        committed = True
    finally:
        late = None                               # a Ctrl-C during the clean-up: after it, not instead of it
        for tmp in [t for t, _ in temps] + [b for b in backups.values() if b not in kept]:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            except BaseException as e:            # (QA: it left hidden .tmp.old files beside the set)
                late = late or e
                try:
                    os.unlink(tmp)
                except BaseException:
                    log.warning("could not remove the temporary file %s (%s); delete it by hand", tmp, e)
        if late is not None and committed and not isinstance(late, OSError):
            raise late                            # (else the error in flight is the one to raise)


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def json_bytes(obj: object) -> bytes:
    """robodance's JSON file format (one-space indent, a final newline), UTF-8."""
    return (json.dumps(obj, indent=1) + "\n").encode("utf-8")


def atomic_write_json(path: str | Path, obj: object) -> Path:
    return atomic_write_bytes(path, json_bytes(obj))


def atomic_write_npz(path: str | Path, **arrays: np.ndarray) -> Path:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def refuse_inputs(path: str | Path, *, what: str, inputs: dict[str, str | Path | None]) -> None:
    """Raise InputError when ``path`` is one of ``inputs`` (description -> file; the same file
    under any name or link): an output given the path of the song, the profile or the calibration
    replaced it (QA: ``--log`` onto the calibration file play had just read)."""
    from robodance.errors import InputError

    path = Path(path)
    if not path.exists():
        return
    for name, src in inputs.items():
        if src is None:
            continue
        try:
            same = os.path.samefile(path, src)
        except OSError:
            continue
        if same:
            raise InputError(f"{what} {str(path)!r} is {name}; give another path (it would be replaced)")


def poses_digest(positions_m: np.ndarray) -> str:
    """SHA-256 (hex) of a dance's poses as ``play --out`` stores them (float32): the key that ties
    a folder's choreography.json and report.json to its poses.npz."""
    import hashlib

    return hashlib.sha256(np.ascontiguousarray(positions_m, dtype=np.float32).tobytes()).hexdigest()


def json_object(path: str | Path) -> dict | None:
    """The JSON object in ``path``; None when it holds none (unreadable, not JSON, not an object)."""
    try:
        with open(path, "rb") as f:
            doc = json.load(f)
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def json_keys(path: str | Path) -> set[str] | None:
    """The top-level keys of the JSON object in ``path``; None when it holds none."""
    doc = json_object(path)
    return None if doc is None else set(doc)


def refuse_foreign_files(folder: str | Path, *, what: str, ours: dict[str, set[str] | str]) -> None:
    """Raise InputError when ``folder`` holds a file this command would replace that it did not
    write: ``ours`` maps a file name to the JSON keys its own files carry, or to the first line of
    its own Markdown (QA: eval --out replaced the user's report.md; play --out an eval's report.json)."""
    from robodance.errors import InputError

    for name, sign in ours.items():
        path = Path(folder) / name
        if not path.is_file():
            continue
        if name.endswith(".npz"):             # sign: the arrays its own archives hold
            import zipfile

            try:
                with zipfile.ZipFile(path) as z:
                    mine = {f"{k}.npy" for k in sign} <= set(z.namelist())
            except (OSError, zipfile.BadZipFile):
                mine = False
        elif isinstance(sign, str):
            try:
                with open(path, encoding="utf-8-sig", errors="replace") as f:
                    mine = f.readline().rstrip("\r\n") == sign
            except OSError:
                mine = False
        else:
            keys = json_keys(path)
            mine = keys is not None and sign <= keys
        if not mine:
            raise InputError(f"{what} {str(folder)!r} holds a {name} this command did not write; it would be "
                             "replaced: give another folder (or move the file)")


def check_writable(path: str | Path, *, what: str, folder: bool = False) -> None:
    """Fail early, before any work or any motion, when ``path`` cannot be written: raise InputError
    if it is a folder where a file is wanted (or a file where a folder is, with ``folder``), or if
    the folder it would go in cannot be written. Nothing is created: missing folders are made by
    the write itself, so a run refused later leaves no empty folders behind; writability is probed
    (a file created and removed) in the nearest folder that exists."""
    from robodance.errors import InputError

    path = Path(path)
    for p in (path, *path.parents):
        if p.is_symlink() and not p.exists():
            # (QA: "cannot access DIR/choreography.json: File exists", after the whole pipeline)
            raise InputError(f"{what} {str(path)!r}: {str(p)!r} is a link to {os.readlink(p)!r}, which does "
                             "not exist; give another path or make the link's target")
        if p.exists():
            break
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

