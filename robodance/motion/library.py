"""The built-in library of authored dance moves (package data ``robodance/data/moves.npz``).

The library is data shipped in the package, generated deterministically by
``python -m robodance.motion.authoring`` from the move definitions there; nothing is
drawn at random at run time. See :func:`robodance.motion.authoring.library_bytes`
for the file layout.
"""

from __future__ import annotations

import functools
import logging
from pathlib import Path

import numpy as np

from robodance.errors import MotionError
from robodance.motion.skeleton import JOINT_NAMES, PARENTS
from robodance.types import Move

log = logging.getLogger(__name__)

__all__ = ["load_library", "get_move", "move_names", "read_library"]

_KEYS = ("names", "energy", "tempo_bpm", "n_beats", "fps", "tags", "frame_offsets", "positions_m",
         "joint_names", "parents")


def read_library(path: str | Path) -> tuple[Move, ...]:
    """Read a move-library .npz file (uncached). Raises MotionError on a bad file."""
    path = Path(path)
    if not path.is_file():
        raise MotionError(
            f"move library {path} is missing; regenerate it with 'python -m robodance.motion.authoring' "
            "or reinstall robodance"
        )
    try:
        with np.load(path, allow_pickle=False) as d:
            missing = [k for k in _KEYS if k not in d.files]
            if missing:
                raise MotionError(f"move library {path}: missing arrays {missing}; regenerate it")
            a = {k: d[k] for k in _KEYS}
    except MotionError:
        raise
    except Exception as exc:
        raise MotionError(f"move library {path}: unreadable ({exc}); regenerate it") from exc
    if tuple(str(n) for n in a["joint_names"]) != JOINT_NAMES or tuple(int(p) for p in a["parents"]) != PARENTS:
        raise MotionError(f"move library {path}: skeleton differs from the canonical one; regenerate it")
    n = a["names"].shape[0]
    off = a["frame_offsets"]
    pos = a["positions_m"]
    if off.shape != (n + 1,) or off[0] != 0 or off[-1] != pos.shape[0] or np.any(np.diff(off) < 2):
        raise MotionError(f"move library {path}: inconsistent frame offsets; regenerate it")
    if pos.ndim != 3 or pos.shape[1:] != (len(JOINT_NAMES), 3) or not np.isfinite(pos).all():
        raise MotionError(f"move library {path}: positions_m has shape {pos.shape} or non-finite values")
    pos = pos.astype(np.float32, copy=False)
    moves = []
    for i in range(n):
        p = pos[off[i]:off[i + 1]].copy()
        p.flags.writeable = False  # shared through the cache
        tags = str(a["tags"][i])
        moves.append(
            Move(
                name=str(a["names"][i]),
                energy=int(a["energy"][i]),
                tempo_bpm=float(a["tempo_bpm"][i]),
                n_beats=int(a["n_beats"][i]),
                fps=float(a["fps"][i]),
                positions_m=p,
                tags=tuple(t for t in tags.split(",") if t),
            )
        )
    return tuple(moves)


@functools.lru_cache(maxsize=1)
def load_library() -> tuple[Move, ...]:
    """All built-in moves, in library order (cached; arrays are read-only)."""
    from robodance.paths import package_data

    moves = read_library(package_data("moves.npz"))
    log.debug("loaded %d moves from the built-in library", len(moves))
    return moves


def move_names() -> tuple[str, ...]:
    """Names of the built-in moves, in library order."""
    return tuple(m.name for m in load_library())


def get_move(name: str) -> Move:
    """The built-in move called ``name``; MotionError listing the valid names otherwise."""
    for m in load_library():
        if m.name == name:
            return m
    raise MotionError(f"no built-in move called {name!r}; available: {', '.join(move_names())}")
