"""Motion: the canonical skeleton, pose-sequence helpers, the authored move library
and importers (BVH, CMU/AMP npz, DeepMimic JSON) into the canonical frame.

Submodules are imported on demand; nothing heavy happens at ``import robodance.motion``.

- :mod:`robodance.motion.skeleton`  joint names and parents (fixed)
- :mod:`robodance.motion.pose`      ``validate``, ``resample``, ``save_npz``/``load_npz``, ``neutral_pose``
- :mod:`robodance.motion.authoring` forward-kinematics authoring and the move definitions
- :mod:`robodance.motion.library`   ``load_library()``, ``get_move(name)``
- :mod:`robodance.motion.importers` ``load_motion(path)`` dispatcher; ``bvh``, ``cmu_npz``, ``deepmimic``
"""

from __future__ import annotations

__all__ = ["load_motion"]


def load_motion(path, **kwargs):
    """Load any supported motion file into a canonical PoseSequence (see importers.load_motion)."""
    from robodance.motion.importers import load_motion as _load_motion

    return _load_motion(path, **kwargs)
