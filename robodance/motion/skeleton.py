"""The canonical 3-D skeleton every motion in robodance is expressed on.

World frame (stated once, used everywhere): **Z up, the dancer/robot facing +X,
its left +Y**, metres, feet on z = 0 at rest. Every importer converts into it.

Joints are keypoints (positions), 19 of them, parent-first. ``nose`` is a point
in front of the head so head yaw is observable; ``*_toe`` gives the foot heading.
"""

from __future__ import annotations

JOINT_NAMES: tuple[str, ...] = (
    "pelvis",      # 0  root, midpoint of the hips
    "chest",       # 1  top of the spine, between the shoulders
    "neck",        # 2
    "head",        # 3  centre of the head
    "nose",        # 4  in front of the head (head heading)
    "l_shoulder",  # 5
    "l_elbow",     # 6
    "l_wrist",     # 7
    "r_shoulder",  # 8
    "r_elbow",     # 9
    "r_wrist",     # 10
    "l_hip",       # 11
    "l_knee",      # 12
    "l_ankle",     # 13
    "l_toe",       # 14
    "r_hip",       # 15
    "r_knee",      # 16
    "r_ankle",     # 17
    "r_toe",       # 18
)

PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 3, 1, 5, 6, 1, 8, 9, 0, 11, 12, 13, 0, 15, 16, 17)

JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}
N_JOINTS = len(JOINT_NAMES)


def index(name: str) -> int:
    """Index of canonical joint ``name``; raises KeyError with the valid names."""
    try:
        return JOINT_INDEX[name]
    except KeyError:
        raise KeyError(f"unknown canonical joint {name!r}; valid: {', '.join(JOINT_NAMES)}") from None
