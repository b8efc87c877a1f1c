"""``load_motion(path)``: load any supported motion file as a canonical PoseSequence.

By extension (and, where an extension is shared, by content):

- ``.bvh``               -> :func:`robodance.motion.bvh.load_bvh`
- ``.npz`` with ``positions_m``        -> :func:`robodance.motion.pose.load_npz` (robodance's own)
- ``.npz`` with ``joint_positions_m``  -> :func:`robodance.motion.cmu_npz.load_cmu_npz` (CMU/AMP)
- ``.json`` / ``.txt`` with ``"Frames"`` -> :func:`robodance.motion.deepmimic.load_deepmimic`
"""

from __future__ import annotations

import os
from pathlib import Path

from robodance.errors import MotionError
from robodance.types import PoseSequence

SUPPORTED = (".bvh", ".npz", ".json", ".txt")


def load_motion(path: str | os.PathLike, **kwargs) -> PoseSequence:
    """Load ``path`` (see the module doc for formats); ``kwargs`` go to the format's loader."""
    path = Path(path)
    if not path.is_file():
        raise MotionError(f"motion file {path} does not exist")
    ext = path.suffix.lower()
    if ext == ".bvh":
        from robodance.motion.bvh import load_bvh

        return load_bvh(path, **kwargs)
    if ext == ".npz":
        import numpy as np

        try:
            with np.load(path, allow_pickle=False) as d:
                keys = set(d.files)
        except Exception as exc:
            raise MotionError(f"{path}: not a readable .npz file ({exc})") from exc
        if "positions_m" in keys:
            from robodance.motion.pose import load_npz

            return load_npz(path, **kwargs)
        if "joint_positions_m" in keys:
            from robodance.motion.cmu_npz import load_cmu_npz

            return load_cmu_npz(path, **kwargs)
        raise MotionError(
            f"{path}: unknown .npz motion layout (arrays {sorted(keys)}); expected robodance's "
            "'positions_m' or the CMU/AMP 'joint_positions_m'"
        )
    if ext in (".json", ".txt"):
        from robodance.motion.deepmimic import load_deepmimic

        return load_deepmimic(path, **kwargs)
    raise MotionError(
        f"{path}: unsupported motion file type {ext or '(none)'!r}; supported: {', '.join(SUPPORTED)}"
    )
