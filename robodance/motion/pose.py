"""Helpers on :class:`robodance.types.PoseSequence`: validation, resampling, npz I/O
and the canonical neutral pose.

All positions are (T, J, 3) float32 metres in the canonical world frame (Z up, facing
+X, left +Y, feet on z = 0); see :mod:`robodance.motion.skeleton`.
"""

from __future__ import annotations

import io
import logging
import os
from pathlib import Path

import numpy as np

from robodance.errors import MotionError
from robodance.fileio import atomic_write_bytes
from robodance.motion.skeleton import JOINT_NAMES, PARENTS
from robodance.types import PoseSequence

log = logging.getLogger(__name__)

__all__ = [
    "validate",
    "resample",
    "save_npz",
    "load_npz",
    "neutral_pose",
    "bone_lengths",
    "restore_bone_lengths",
]


def validate(poses: PoseSequence, *, what: str = "pose sequence") -> PoseSequence:
    """Check a PoseSequence and return it unchanged.

    Checks: ``positions_m`` is a (T, J, 3) array with T >= 1, J == len(joint_names) ==
    len(parents), every value finite; ``fps`` finite and > 0; every parent index is -1
    (one root, first) or an earlier joint. Raises MotionError naming what is wrong.
    """
    pos = np.asarray(poses.positions_m)
    if pos.ndim != 3 or pos.shape[-1] != 3:
        raise MotionError(f"{what}: positions_m must have shape (T, J, 3); found {pos.shape}")
    t, j, _ = pos.shape
    if t < 1:
        raise MotionError(f"{what}: has no frames (T = 0); expected at least one")
    names, parents = tuple(poses.joint_names), tuple(poses.parents)
    if len(names) != j or len(parents) != j:
        raise MotionError(
            f"{what}: {j} joints in positions_m but {len(names)} joint_names and {len(parents)} parents; "
            "they must match"
        )
    if len(set(names)) != len(names):
        raise MotionError(f"{what}: duplicate joint names in {names}")
    for i, p in enumerate(parents):
        if (i == 0 and p != -1) or (i > 0 and not 0 <= p < i):
            raise MotionError(
                f"{what}: parent of joint {i} ({names[i]!r}) is {p}; expected -1 for joint 0 and an "
                "earlier joint index otherwise (parents first)"
            )
    fps = float(poses.fps)
    if not np.isfinite(fps) or fps <= 0:
        raise MotionError(f"{what}: fps must be a finite number > 0; found {poses.fps!r}")
    bad = ~np.isfinite(pos)
    if bad.any():
        frame, joint = np.argwhere(bad)[0][:2]
        raise MotionError(
            f"{what}: {int(bad.any(axis=-1).sum())} non-finite joint positions, first at frame {frame} "
            f"joint {names[joint]!r}; fix or drop those frames"
        )
    return poses


def bone_lengths(positions_m: np.ndarray, parents: tuple[int, ...] = PARENTS) -> np.ndarray:
    """(T, J) float64 distance of each joint to its parent (0 for the root), metres."""
    pos = np.asarray(positions_m, dtype=np.float64)
    par = np.asarray(parents)
    out = np.zeros(pos.shape[:2])
    child = np.nonzero(par >= 0)[0]
    out[:, child] = np.linalg.norm(pos[:, child] - pos[:, par[child]], axis=-1)
    return out


def restore_bone_lengths(
    positions_m: np.ndarray, lengths_m: np.ndarray, parents: tuple[int, ...] = PARENTS
) -> np.ndarray:
    """Rescale every bone to ``lengths_m`` keeping its direction (parents first).

    positions_m: (T, J, 3) metres; lengths_m: (J,) metres (root entry ignored).
    Returns (T, J, 3) float64. Zero-length bones keep the parent's position.
    """
    pos = np.asarray(positions_m, dtype=np.float64)
    out = pos.copy()
    for i, p in enumerate(parents):
        if p < 0:
            continue
        v = pos[:, i] - pos[:, p]
        n = np.linalg.norm(v, axis=-1, keepdims=True)
        unit = np.divide(v, n, out=np.zeros_like(v), where=n > 1e-12)
        out[:, i] = out[:, p] + float(lengths_m[i]) * unit
    return out


def resample(poses: PoseSequence, *, fps: float, keep_bone_lengths: bool = True) -> PoseSequence:
    """Resample a PoseSequence to ``fps`` frames per second.

    Frame i of the result is at time i / fps, for every time inside the source span
    [0, (T - 1) / poses.fps]. Positions are linearly interpolated; with
    ``keep_bone_lengths`` every bone is then rescaled to its median source length
    (linear interpolation of a rotating bone shortens it). Returns float32 positions.
    """
    validate(poses)
    if not np.isfinite(fps) or fps <= 0:
        raise MotionError(f"resample: target fps must be a finite number > 0; found {fps!r}")
    src = np.asarray(poses.positions_m, dtype=np.float64)
    t = src.shape[0]
    if t == 1:
        return PoseSequence(src.astype(np.float32), float(fps), tuple(poses.joint_names), tuple(poses.parents))
    span_s = (t - 1) / float(poses.fps)
    n_new = int(np.floor(span_s * fps + 1e-9)) + 1
    x = np.arange(n_new) / float(fps) * float(poses.fps)  # fractional source frame
    i0 = np.clip(np.floor(x).astype(int), 0, t - 2)
    w = (x - i0)[:, None, None]
    out = (1.0 - w) * src[i0] + w * src[i0 + 1]
    if keep_bone_lengths:
        lengths = np.median(bone_lengths(src, tuple(poses.parents)), axis=0)
        out = restore_bone_lengths(out, lengths, tuple(poses.parents))
    return PoseSequence(out.astype(np.float32), float(fps), tuple(poses.joint_names), tuple(poses.parents))


def save_npz(path: str | os.PathLike, poses: PoseSequence) -> Path:
    """Write ``poses`` to ``path`` atomically (temp file in the same folder + os.replace).

    Keys: ``positions_m`` (T, J, 3) float32, ``fps`` () float64, ``joint_names`` (J,) str,
    ``parents`` (J,) int64. The file is written exactly at ``path`` (no ``.npz`` added).
    """
    validate(poses)
    path = Path(path)
    if not path.parent.is_dir():
        raise MotionError(f"cannot write {path}: folder {path.parent} does not exist")
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        positions_m=np.asarray(poses.positions_m, dtype=np.float32),
        fps=np.float64(poses.fps),
        joint_names=np.array(poses.joint_names, dtype=str),
        parents=np.asarray(poses.parents, dtype=np.int64),
    )
    atomic_write_bytes(path, buf.getvalue())
    log.info("wrote %d frames at %g fps to %s", poses.n_frames, poses.fps, path)
    return path


def load_npz(path: str | os.PathLike) -> PoseSequence:
    """Read a PoseSequence written by :func:`save_npz` (validated)."""
    path = Path(path)
    if not path.is_file():
        raise MotionError(f"pose file {path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as d:
            missing = {"positions_m", "fps", "joint_names", "parents"} - set(d.files)
            if missing:
                raise MotionError(
                    f"{path}: not a robodance pose file; missing keys {sorted(missing)} "
                    f"(found {sorted(d.files)})"
                )
            poses = PoseSequence(
                positions_m=np.asarray(d["positions_m"], dtype=np.float32),
                fps=float(d["fps"]),
                joint_names=tuple(str(n) for n in d["joint_names"]),
                parents=tuple(int(p) for p in d["parents"]),
            )
    except MotionError:
        raise
    except Exception as exc:  # zipfile.BadZipFile, ValueError, OSError ...
        raise MotionError(f"{path}: cannot read as a pose .npz file ({exc})") from exc
    return validate(poses, what=str(path))


def neutral_pose() -> np.ndarray:
    """(19, 3) float32 canonical standing pose, metres.

    Knees bent 20 deg, feet planted on z = 0 (toes on the floor, ankles at 0.07 m),
    pelvis at 0.907 m, arms hanging ~45 deg out to the sides with the elbows bent
    30 deg (the OP3 "bent stand" look), head level, facing +X. Bone lengths are
    those of :data:`robodance.motion.kinematics.BODY` (a ~1.7 m adult).
    """
    from robodance.motion.kinematics import NEUTRAL, forward_kinematics

    return forward_kinematics({k: np.array([v]) for k, v in NEUTRAL.items()})[0].astype(np.float32)


def canonical(positions_m: np.ndarray, *, fps: float) -> PoseSequence:
    """Wrap (T, 19, 3) positions as a validated canonical PoseSequence (float32)."""
    return validate(
        PoseSequence(np.asarray(positions_m, dtype=np.float32), float(fps), JOINT_NAMES, PARENTS)
    )
