"""DeepMimic motion clips (JSON, from the pybullet wheel) -> canonical PoseSequence.

File: ``{"Loop": ..., "Frames": [[dt, root_pos(3), root_rot wxyz(4), then one entry
per non-fixed URDF joint in the DeepMimic order: chest q(4), neck q(4), right hip
q(4), right knee (1), right ankle q(4), right shoulder q(4), right elbow (1), left
hip q(4), left knee (1), left ankle q(4), left shoulder q(4), left elbow (1)], ...]}``,
Y up, metres. Spherical joints take a quaternion (w, x, y, z), revolute joints an
angle (rad) about their URDF axis.

Skeleton: ``humanoid.urdf`` (next to the clips by default). Its joint origins are in
URDF units that pybullet's DeepMimic environment loads with ``globalScaling=0.25``
(``urdf_scale``), while the root position in the clip is already in metres. Forward
kinematics: child frame = parent frame * origin(xyz, rpy) * joint rotation.

The URDF frame is x forward, y up, z right; keypoints: pelvis = root origin
(midpoint of the hips), chest = midpoint of the shoulder joints, neck / head / nose
on the neck link's head sphere (centre 0.7, radius 0.41 URDF units above the neck
joint), toes at the front-bottom of the foot box (0.50, -0.20, 0 in the ankle frame).
"""

from __future__ import annotations

import json
import logging
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robodance.errors import MotionError
from robodance.motion.convert import axis_rotation, canonicalize, quat_wxyz_to_matrix, to_z_up
from robodance.motion.pose import canonical
from robodance.motion.skeleton import JOINT_INDEX, JOINT_NAMES
from robodance.types import PoseSequence

log = logging.getLogger(__name__)

__all__ = ["UrdfJoint", "read_urdf", "load_deepmimic", "DEEPMIMIC_ORDER"]

#: Order of the joint entries in a DeepMimic humanoid frame (after dt, root pos, root rot).
DEEPMIMIC_ORDER = (
    "chest", "neck", "right_hip", "right_knee", "right_ankle", "right_shoulder", "right_elbow",
    "left_hip", "left_knee", "left_ankle", "left_shoulder", "left_elbow",
)

PYBULLET_DEEPMIMIC_SCALE = 0.25


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str                           # "spherical" | "revolute" | "fixed" | ...
    parent: str                         # parent link
    child: str                          # child link
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]


def _floats(text: str | None, n: int, default: tuple[float, ...], what: str) -> tuple[float, ...]:
    if text is None:
        return default
    try:
        vals = tuple(float(v) for v in text.split())
    except ValueError:
        raise MotionError(f"URDF: bad numbers {text!r} in {what}") from None
    if len(vals) != n:
        raise MotionError(f"URDF: expected {n} numbers in {what}, found {text!r}")
    return vals


def read_urdf(path: str | os.PathLike) -> dict[str, UrdfJoint]:
    """Joints of a URDF file by name (origins in URDF units)."""
    path = Path(path)
    if not path.is_file():
        raise MotionError(f"URDF {path} does not exist; pass urdf_path= to the DeepMimic skeleton")
    try:
        root = ET.fromstring(path.read_bytes().replace(b"\x00", b""))
    except ET.ParseError as exc:
        raise MotionError(f"URDF {path} is not valid XML ({exc})") from exc
    joints: dict[str, UrdfJoint] = {}
    for el in root.iter("joint"):
        name = el.get("name", "")
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise MotionError(f"URDF {path}: joint {name!r} lacks <parent> or <child>")
        origin = el.find("origin")
        axis = el.find("axis")
        joints[name] = UrdfJoint(
            name=name,
            kind=el.get("type", "fixed"),
            parent=parent.get("link", ""),
            child=child.get("link", ""),
            xyz=_floats(origin.get("xyz") if origin is not None else None, 3, (0.0, 0.0, 0.0), f"joint {name} xyz"),
            rpy=_floats(origin.get("rpy") if origin is not None else None, 3, (0.0, 0.0, 0.0), f"joint {name} rpy"),
            axis=_floats(axis.get("xyz") if axis is not None else None, 3, (1.0, 0.0, 0.0), f"joint {name} axis"),
        )
    return joints


def _rpy_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    r, p, y = rpy
    return axis_rotation("Z", np.array(y)) @ axis_rotation("Y", np.array(p)) @ axis_rotation("X", np.array(r))


def _axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(F, 3, 3) rotation about unit ``axis`` by ``angle`` (F,) rad (Rodrigues)."""
    a = axis / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def load_deepmimic(
    path: str | os.PathLike,
    *,
    urdf_path: str | os.PathLike | None = None,
    urdf_scale: float = PYBULLET_DEEPMIMIC_SCALE,
    center_xy: bool = True,
) -> PoseSequence:
    """Load a DeepMimic humanoid clip as a canonical PoseSequence (float32, (T, 19, 3)).

    urdf_path: the humanoid.urdf (default: ``humanoid.urdf`` beside the clip).
    urdf_scale: metres per URDF unit (pybullet's DeepMimic uses 0.25).
    fps: 1 / the first frame's dt (DeepMimic clips are uniformly sampled).
    """
    path = Path(path)
    if not path.is_file():
        raise MotionError(f"motion file {path} does not exist")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        frames = np.asarray(doc["Frames"], dtype=np.float64)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise MotionError(f"{path}: not a DeepMimic JSON clip ({exc})") from exc
    except (KeyError, TypeError):
        raise MotionError(f"{path}: not a DeepMimic clip: expected a JSON object with a 'Frames' list") from None
    except ValueError as exc:
        raise MotionError(f"{path}: 'Frames' rows have different lengths or non-numbers ({exc})") from exc
    urdf = Path(urdf_path) if urdf_path is not None else path.with_name("humanoid.urdf")
    joints = read_urdf(urdf)
    missing = [n for n in DEEPMIMIC_ORDER if n not in joints]
    if missing:
        raise MotionError(f"URDF {urdf}: joints {missing} missing; not the DeepMimic humanoid")
    sizes = {n: 4 if joints[n].kind == "spherical" else 1 for n in DEEPMIMIC_ORDER}
    width = 1 + 3 + 4 + sum(sizes.values())
    if frames.ndim != 2 or frames.shape[0] < 1 or frames.shape[1] != width:
        raise MotionError(
            f"{path}: frames have shape {frames.shape}; expected (T, {width}) for the humanoid in {urdf.name}"
        )
    if not np.isfinite(frames).all():
        raise MotionError(f"{path}: non-finite values in 'Frames'")
    dt = float(frames[0, 0])
    if dt <= 0:
        raise MotionError(f"{path}: frame duration {dt} s must be > 0")
    if not np.isfinite(urdf_scale) or urdf_scale <= 0:
        raise MotionError(f"urdf_scale must be > 0 metres per URDF unit; found {urdf_scale}")
    t = frames.shape[0]

    # Per-link global frames (rotation, position), root first; URDF units scaled to metres.
    link_rot: dict[str, np.ndarray] = {"root": quat_wxyz_to_matrix(frames[:, 4:8])}
    link_pos: dict[str, np.ndarray] = {"root": frames[:, 1:4].copy()}
    col = 8
    values: dict[str, np.ndarray] = {}
    for n in DEEPMIMIC_ORDER:
        values[n] = frames[:, col:col + sizes[n]]
        col += sizes[n]
    pending = [j for j in joints.values() if j.child != "root"]
    while pending:
        progressed = False
        for j in list(pending):
            if j.parent not in link_rot:
                continue
            pr, pp = link_rot[j.parent], link_pos[j.parent]
            origin_r = _rpy_matrix(j.rpy)
            pos = pp + np.einsum("fij,j->fi", pr, np.asarray(j.xyz) * urdf_scale)
            if j.name in values and j.kind == "spherical":
                jr = quat_wxyz_to_matrix(values[j.name])
            elif j.name in values:
                jr = _axis_angle(np.asarray(j.axis), values[j.name][:, 0])
            else:
                jr = np.broadcast_to(np.eye(3), (t, 3, 3))
            link_rot[j.child] = pr @ origin_r @ jr
            link_pos[j.child] = pos
            pending.remove(j)
            progressed = True
        if not progressed:
            if all(j.parent == "base" for j in pending):
                break
            raise MotionError(f"URDF {urdf}: links {[j.child for j in pending]} are not connected to 'root'")

    s = urdf_scale

    def rigid(link: str, offset_units: tuple[float, float, float]) -> np.ndarray:
        return link_pos[link] + np.einsum("fij,j->fi", link_rot[link], np.asarray(offset_units) * s)

    jn = {j.name: j.child for j in joints.values()}
    out = np.zeros((t, len(JOINT_NAMES), 3))
    k = JOINT_INDEX
    out[:, k["pelvis"]] = link_pos["root"]
    out[:, k["chest"]] = 0.5 * (link_pos[jn["left_shoulder"]] + link_pos[jn["right_shoulder"]])
    neck = jn["neck"]
    out[:, k["neck"]] = rigid(neck, (0.0, 0.29, 0.0))
    out[:, k["head"]] = rigid(neck, (0.0, 0.70, 0.0))
    out[:, k["nose"]] = rigid(neck, (0.41, 0.70, 0.0))
    for side, urdf_side in (("l", "left"), ("r", "right")):
        out[:, k[f"{side}_shoulder"]] = link_pos[jn[f"{urdf_side}_shoulder"]]
        out[:, k[f"{side}_elbow"]] = link_pos[jn[f"{urdf_side}_elbow"]]
        wrist = jn.get(f"{urdf_side}_wrist")
        if wrist is None or wrist not in link_pos:
            raise MotionError(f"URDF {urdf}: no {urdf_side}_wrist joint")
        out[:, k[f"{side}_wrist"]] = link_pos[wrist]
        out[:, k[f"{side}_hip"]] = link_pos[jn[f"{urdf_side}_hip"]]
        out[:, k[f"{side}_knee"]] = link_pos[jn[f"{urdf_side}_knee"]]
        out[:, k[f"{side}_ankle"]] = link_pos[jn[f"{urdf_side}_ankle"]]
        out[:, k[f"{side}_toe"]] = rigid(jn[f"{urdf_side}_ankle"], (0.50, -0.20, 0.0))
    out = to_z_up(out, "y")
    out = canonicalize(out, center_xy=center_xy)
    return canonical(out, fps=1.0 / dt)
