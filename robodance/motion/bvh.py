"""BVH (Biovision hierarchy) motion files -> canonical PoseSequence.

Parser: the HIERARCHY (ROOT/JOINT/End Site, OFFSET, CHANNELS with position and
rotation channels in any order and any count per joint) and the MOTION block
(``Frames:``, ``Frame Time:``, one line of channel values per frame). Rotations are
Euler angles in degrees applied in the order the channels are listed (``Zrotation
Xrotation Yrotation`` is R = Rz Rx Ry, intrinsic), the usual BVH convention.
Position channels give the joint's local translation in its parent's frame and
replace the OFFSET (as Blender's importer reads them); without them the OFFSET is
used. Forward kinematics: p_j = p_parent + G_parent t_j, G_j = G_parent R_j.

Conversion to the canonical skeleton (:mod:`robodance.motion.skeleton`):

- joint mapping: CMU cgspeed names (Hips, LeftUpLeg, LeftLeg, LeftFoot,
  LeftToeBase, Spine1, Neck1, Head, LeftArm, LeftForeArm, LeftHand, ...) and Bandai
  Namco names (Hips, UpperLeg_L, LowerLeg_L, Foot_L, Toes_L, Chest, Neck, Head,
  UpperArm_L, LowerArm_L, Hand_L, ...) are detected, or pass ``joint_map``;
  pelvis = midpoint of the hips, chest = midpoint of the shoulders; the head centre,
  nose and (if missing) toes are synthesised as rigid offsets in the head/foot frames,
  using the rest-pose forward direction, so their bone lengths stay constant;
- units: ``scale_m`` (metres per file unit) or detected from the rest-pose height
  (m, cm, mm, inch, CMU ASF unit = 1/0.45 inch, ...; closest to a 1.7 m adult);
- up axis: ``up_axis`` ('y' or 'z') or detected from the rest pose; Y up is rotated
  to Z up;
- facing: rotated about Z so the average heading is +X; feet put on z = 0.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robodance.errors import MotionError
from robodance.motion.convert import axis_rotation, canonicalize, choose_unit, local_direction, to_z_up
from robodance.motion.pose import canonical
from robodance.motion.skeleton import JOINT_NAMES
from robodance.types import PoseSequence

log = logging.getLogger(__name__)

__all__ = ["BvhJoint", "BvhClip", "parse_bvh", "read_bvh", "bvh_forward_kinematics", "load_bvh",
           "CMU_MAP", "BANDAI_MAP"]

_VALID_CHANNELS = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"}


@dataclass(frozen=True)
class BvhJoint:
    """One joint of the hierarchy (an End Site is a joint with no channels, ``end=True``)."""

    name: str
    parent: int               # index into BvhClip.joints, -1 for the root
    offset: tuple[float, float, float]
    channels: tuple[str, ...]
    channel_start: int        # first column of this joint in BvhClip.motion
    end: bool = False


@dataclass(frozen=True, eq=False)
class BvhClip:
    """A parsed BVH file. motion: (F, C) float64 channel values (degrees / file units)."""

    joints: tuple[BvhJoint, ...]
    frame_time_s: float
    motion: np.ndarray

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def n_frames(self) -> int:
        return int(self.motion.shape[0])


def parse_bvh(text: str, *, source: str = "<bvh>") -> BvhClip:
    """Parse BVH text. Raises MotionError with the line number of the first problem."""
    lines = text.splitlines()
    tokens: list[tuple[str, int]] = []
    motion_line = None
    for ln, line in enumerate(lines, 1):
        if line.strip().upper().startswith("MOTION"):
            motion_line = ln
            break
        tokens.extend((t, ln) for t in line.replace("{", " { ").replace("}", " } ").split())
    if not tokens or tokens[0][0].upper() != "HIERARCHY":
        raise MotionError(f"{source}: not a BVH file (expected 'HIERARCHY' on the first line)")
    if motion_line is None:
        raise MotionError(f"{source}: no MOTION section; the file is truncated or not BVH")

    pos = 1
    joints: list[BvhJoint] = []
    n_channels = 0

    def expect(what: str) -> tuple[str, int]:
        nonlocal pos
        if pos >= len(tokens):
            raise MotionError(f"{source}: unexpected end of HIERARCHY, expected {what}")
        tok = tokens[pos]
        pos += 1
        return tok

    def fail(msg: str, ln: int):
        raise MotionError(f"{source}, line {ln}: {msg}")

    def number() -> float:
        tok, ln = expect("a number")
        try:
            return float(tok)
        except ValueError:
            fail(f"expected a number, found {tok!r}", ln)

    def parse_joint(parent: int, is_end: bool, name: str, ln0: int) -> None:
        nonlocal n_channels
        tok, ln = expect("'{'")
        if tok != "{":
            fail(f"expected '{{' after joint {name!r}, found {tok!r}", ln)
        offset = None
        channels: tuple[str, ...] = ()
        index = len(joints)
        joints.append(BvhJoint(name, parent, (0.0, 0.0, 0.0), (), n_channels, is_end))  # placeholder
        while True:
            tok, ln = expect("'}'")
            key = tok.upper()
            if tok == "}":
                break
            if key == "OFFSET":
                offset = (number(), number(), number())
            elif key == "CHANNELS":
                if is_end:
                    fail("an End Site cannot have CHANNELS", ln)
                ctok, cln = expect("a channel count")
                try:
                    count = int(ctok)
                except ValueError:
                    fail(f"expected a channel count, found {ctok!r}", cln)
                chans = []
                for _ in range(count):
                    c, cl = expect("a channel name")
                    if c not in _VALID_CHANNELS:
                        fail(f"unknown channel {c!r}; expected one of {sorted(_VALID_CHANNELS)}", cl)
                    chans.append(c)
                channels = tuple(chans)
            elif key in ("JOINT", "ROOT"):
                if is_end:
                    fail("an End Site cannot have children", ln)
                child, cln = expect("a joint name")
                parse_joint(index, False, child, cln)
            elif key == "END":
                site, sln = expect("'Site'")
                parse_joint(index, True, f"{name}_end", sln)
            else:
                fail(f"unexpected {tok!r} inside joint {name!r}", ln)
        if offset is None:
            fail(f"joint {name!r} has no OFFSET", ln0)
        joints[index] = BvhJoint(name, parent, offset, channels, n_channels, is_end)
        n_channels += len(channels)

    tok, ln = expect("ROOT")
    if tok.upper() != "ROOT":
        fail(f"expected ROOT, found {tok!r}", ln)
    root_name, ln = expect("the root name")
    parse_joint(-1, False, root_name, ln)
    if pos != len(tokens):
        tok, ln = tokens[pos]
        fail(f"unexpected {tok!r} after the root joint (only one ROOT is supported)", ln)
    # channel_start must follow file order: recompute (children were numbered after the parent's
    # channels only if CHANNELS came before the children, which BVH requires).
    starts, c = [], 0
    for j in joints:
        starts.append(c)
        c += len(j.channels)
    joints = [BvhJoint(j.name, j.parent, j.offset, j.channels, s, j.end) for j, s in zip(joints, starts)]

    # MOTION block
    body = lines[motion_line:]
    frames = frame_time = None
    k = 0
    while k < len(body) and (frames is None or frame_time is None):
        line = body[k].strip()
        k += 1
        if not line:
            continue
        low = line.lower()
        try:
            if low.startswith("frames:"):
                frames = int(line.split(":", 1)[1])
            elif low.startswith("frame time:"):
                frame_time = float(line.split(":", 1)[1])
            else:
                raise MotionError(
                    f"{source}, line {motion_line + k}: expected 'Frames:' and 'Frame Time:', found {line[:40]!r}"
                )
        except ValueError:
            raise MotionError(f"{source}, line {motion_line + k}: bad header value {line[:40]!r}") from None
    if frames is None or frame_time is None:
        raise MotionError(f"{source}: MOTION section lacks 'Frames:' or 'Frame Time:'")
    if frames < 1:
        raise MotionError(f"{source}: Frames: {frames}; expected at least one frame")
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise MotionError(f"{source}: Frame Time: {frame_time}; expected a positive number of seconds")
    try:
        values = np.array(" ".join(body[k:]).split(), dtype=np.float64)
    except ValueError as exc:
        raise MotionError(f"{source}: non-numeric value in the MOTION data ({exc})") from None
    need = frames * n_channels
    if values.size < need:
        got = values.size // max(n_channels, 1)
        raise MotionError(
            f"{source}: header says {frames} frames of {n_channels} channels but the data holds "
            f"{values.size} values ({got} full frames); the file is truncated"
        )
    if values.size > need:
        log.warning("%s: %d extra values after %d frames ignored", source, values.size - need, frames)
    motion = values[:need].reshape(frames, n_channels) if n_channels else np.zeros((frames, 0))
    if not np.isfinite(motion).all():
        raise MotionError(f"{source}: the MOTION data contains non-finite values")
    return BvhClip(tuple(joints), float(frame_time), motion)


def read_bvh(path: str | os.PathLike) -> BvhClip:
    """Read and parse a BVH file."""
    path = Path(path)
    if not path.is_file():
        raise MotionError(f"BVH file {path} does not exist")
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise MotionError(f"cannot read BVH file {path}: {exc}") from exc
    return parse_bvh(text, source=str(path))


def bvh_forward_kinematics(clip: BvhClip, *, rest: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions (F, N, 3) in file units and rotations (F, N, 3, 3).

    ``rest=True`` gives the rest pose (offsets only, identity rotations) as F = 1.
    End sites are included (named ``<parent>_end``).
    """
    f = 1 if rest else clip.n_frames
    n = len(clip.joints)
    pos = np.zeros((f, n, 3))
    rot = np.zeros((f, n, 3, 3))
    eye = np.broadcast_to(np.eye(3), (f, 3, 3))
    for i, j in enumerate(clip.joints):
        local_t = np.broadcast_to(np.asarray(j.offset, dtype=np.float64), (f, 3)).copy()
        local_r = eye.copy()
        if not rest and j.channels:
            cols = clip.motion[:, j.channel_start:j.channel_start + len(j.channels)]
            has_pos = [c for c in j.channels if c.endswith("position")]
            if has_pos:
                for k, c in enumerate(j.channels):
                    if c.endswith("position"):
                        local_t[:, "XYZ".index(c[0])] = cols[:, k]
            for k, c in enumerate(j.channels):
                if c.endswith("rotation"):
                    local_r = local_r @ axis_rotation(c[0], np.radians(cols[:, k]))
        if j.parent < 0:
            pos[:, i] = local_t
            rot[:, i] = local_r
        else:
            gp = rot[:, j.parent]
            pos[:, i] = pos[:, j.parent] + np.einsum("fij,fj->fi", gp, local_t)
            rot[:, i] = gp @ local_r
    return pos, rot


# Canonical joint -> rule. Rules: ("joint", name); ("mid", a, b) the midpoint;
# ("ext", joint, from_joint, length_m): continue the bone from_joint -> joint by length_m,
#   rigidly in joint's frame; ("fwd_of", canonical, joint, length_m): length_m ahead of an
#   already resolved canonical point along joint's forward; ("toe", ankle_joint): 0.14 m
#   forward and 0.07 m down from the ankle in the foot's frame. "Forward" and "up" in a
#   joint's frame come from the body heading averaged over the clip (local_direction).
CMU_MAP: dict[str, tuple] = {
    "pelvis": ("mid", "LeftUpLeg", "RightUpLeg"),
    "chest": ("mid", "LeftArm", "RightArm"),
    "neck": ("joint", "Neck1"),
    "head": ("mid", "Head", "Head_end"),
    "nose": ("fwd_of", "head", "Head", 0.10),
    "l_shoulder": ("joint", "LeftArm"),
    "l_elbow": ("joint", "LeftForeArm"),
    "l_wrist": ("joint", "LeftHand"),
    "r_shoulder": ("joint", "RightArm"),
    "r_elbow": ("joint", "RightForeArm"),
    "r_wrist": ("joint", "RightHand"),
    "l_hip": ("joint", "LeftUpLeg"),
    "l_knee": ("joint", "LeftLeg"),
    "l_ankle": ("joint", "LeftFoot"),
    "l_toe": ("joint", "LeftToeBase"),
    "r_hip": ("joint", "RightUpLeg"),
    "r_knee": ("joint", "RightLeg"),
    "r_ankle": ("joint", "RightFoot"),
    "r_toe": ("joint", "RightToeBase"),
}

BANDAI_MAP: dict[str, tuple] = {
    "pelvis": ("mid", "UpperLeg_L", "UpperLeg_R"),
    "chest": ("mid", "UpperArm_L", "UpperArm_R"),
    "neck": ("mid", "Neck", "Head"),
    "head": ("ext", "Head", "Neck", 0.10),
    "nose": ("fwd_of", "head", "Head", 0.10),
    "l_shoulder": ("joint", "UpperArm_L"),
    "l_elbow": ("joint", "LowerArm_L"),
    "l_wrist": ("joint", "Hand_L"),
    "r_shoulder": ("joint", "UpperArm_R"),
    "r_elbow": ("joint", "LowerArm_R"),
    "r_wrist": ("joint", "Hand_R"),
    "l_hip": ("joint", "UpperLeg_L"),
    "l_knee": ("joint", "LowerLeg_L"),
    "l_ankle": ("joint", "Foot_L"),
    "l_toe": ("joint", "Toes_L"),
    "r_hip": ("joint", "UpperLeg_R"),
    "r_knee": ("joint", "LowerLeg_R"),
    "r_ankle": ("joint", "Foot_R"),
    "r_toe": ("joint", "Toes_R"),
}

_KNOWN_MAPS = {"cmu": CMU_MAP, "bandai": BANDAI_MAP}


def _detect_map(names: set[str]) -> tuple[str, dict[str, tuple]]:
    for label, m in _KNOWN_MAPS.items():
        needed = {r[1] for r in m.values() if r[0] == "joint"}
        if needed <= names:
            return label, m
    raise MotionError(
        "unknown BVH skeleton: its joint names match neither the CMU cgspeed (LeftUpLeg, LeftArm, ...) "
        f"nor the Bandai Namco (UpperLeg_L, UpperArm_L, ...) naming; found {sorted(names)[:40]}; "
        "pass joint_map={canonical_name: bvh_joint_name} (pelvis may be omitted, nose/toes are synthesised)"
    )


def _map_from_user(joint_map: Mapping[str, str], names: set[str]) -> dict[str, tuple]:
    bad = sorted(set(joint_map) - set(JOINT_NAMES))
    if bad:
        raise MotionError(f"joint_map has unknown canonical joints {bad}; valid: {', '.join(JOINT_NAMES)}")
    missing = sorted(v for v in joint_map.values() if v not in names)
    if missing:
        raise MotionError(f"joint_map names BVH joints {missing} that the file does not have")
    rules: dict[str, tuple] = {k: ("joint", v) for k, v in joint_map.items()}
    rules.setdefault("pelvis", ("mid", joint_map.get("l_hip", ""), joint_map.get("r_hip", "")))
    rules.setdefault("chest", ("mid", joint_map.get("l_shoulder", ""), joint_map.get("r_shoulder", "")))
    head_joint = joint_map.get("head")
    if head_joint is not None:
        rules.setdefault("nose", ("fwd_of", "head", head_joint, 0.10))
    for s in ("l", "r"):
        if f"{s}_ankle" in joint_map:
            rules.setdefault(f"{s}_toe", ("toe", joint_map[f"{s}_ankle"]))
    required = sorted(set(JOINT_NAMES) - set(rules))
    if required:
        raise MotionError(f"joint_map lacks canonical joints {required}")
    return rules


def load_bvh(
    path: str | os.PathLike,
    *,
    scale_m: float | None = None,
    up_axis: str | None = None,
    joint_map: Mapping[str, str] | None = None,
    center_xy: bool = True,
) -> PoseSequence:
    """Load a BVH file as a canonical PoseSequence (Z up, facing +X on average, metres, feet on z=0).

    scale_m: metres per file unit (default: detected from the rest-pose height).
    up_axis: 'y' or 'z' (default: the rest-pose axis from the feet to the head).
    joint_map: canonical name -> BVH joint name (default: CMU cgspeed or Bandai Namco naming).
    fps = 1 / Frame Time. Returns float32 positions (T, 19, 3).
    """
    clip = read_bvh(path)
    src = str(path)
    names = set(clip.names)
    if joint_map is None:
        label, rules = _detect_map(names)
        log.info("%s: %s skeleton", src, label)
    else:
        rules = _map_from_user(joint_map, names)
    idx = {n: i for i, n in enumerate(clip.names)}
    for r in rules.values():
        for n in r[1:]:
            if isinstance(n, str) and n not in idx and n not in JOINT_NAMES:
                raise MotionError(f"{src}: the joint mapping needs BVH joint {n!r}, which the file lacks")

    pos, rot = bvh_forward_kinematics(clip)

    def raw(rule: tuple) -> np.ndarray:
        if rule[0] == "joint":
            return pos[:, idx[rule[1]]]
        if rule[0] == "mid":
            return 0.5 * (pos[:, idx[rule[1]]] + pos[:, idx[rule[2]]])
        raise MotionError(f"joint rule {rule!r} cannot be used for a body landmark")

    feet = 0.5 * (raw(rules["l_ankle"]) + raw(rules["r_ankle"]))
    head_joint = pos[:, idx[rules["head"][1]]]
    if up_axis is None:
        # The head is above the feet in (most frames of) any motion: the animated pose,
        # not the bind pose, which may lie along x (Bandai).
        d = np.median(head_joint - feet, axis=0)
        k = int(np.argmax(np.abs(d)))
        if k == 0 or d[k] <= 0:
            raise MotionError(
                f"{src}: cannot detect the up axis (median head-feet vector {d.round(3).tolist()}); "
                "pass up_axis='y' or 'z'"
            )
        up_axis = "y" if k == 1 else "z"
    up_axis = up_axis.lower()
    if up_axis not in ("y", "z"):
        raise MotionError(f"up_axis must be 'y' or 'z'; found {up_axis!r}")
    up_vec = np.array([0.0, 1.0, 0.0]) if up_axis == "y" else np.array([0.0, 0.0, 1.0])

    if scale_m is None:
        # Head joint (base of the skull / top of the neck) over the ankles: ~1.45 m for a 1.7 m adult.
        head_over_feet = float(np.median((head_joint - feet) @ up_vec))
        unit, scale_m = choose_unit(head_over_feet, target_m=1.45)
        log.info("%s: head %.3g units above the ankles -> unit %s (%.5g m/unit)", src, head_over_feet, unit, scale_m)
    if not np.isfinite(scale_m) or scale_m <= 0:
        raise MotionError(f"scale_m must be a positive number of metres per file unit; found {scale_m!r}")

    left = (raw(rules["l_hip"]) - raw(rules["r_hip"])) + (raw(rules["l_shoulder"]) - raw(rules["r_shoulder"]))
    body_fwd = np.cross(left, up_vec)
    body_fwd /= np.maximum(np.linalg.norm(body_fwd, axis=-1, keepdims=True), 1e-12)
    out = np.zeros((clip.n_frames, len(JOINT_NAMES), 3))
    done: dict[str, np.ndarray] = {}

    def resolve(name: str) -> np.ndarray:
        if name in done:
            return done[name]
        rule = rules[name]
        kind = rule[0]
        if kind in ("joint", "mid"):
            v = raw(rule)
        elif kind == "ext":
            # Continue the bone from_joint -> joint by length_m, rigidly in joint's frame.
            j, frm, length = idx[rule[1]], idx[rule[2]], rule[3] / scale_m
            bone = pos[:, j] - pos[:, frm]
            d = local_direction(rot[:, j], bone / np.linalg.norm(bone, axis=-1, keepdims=True))
            v = pos[:, j] + length * np.einsum("fij,j->fi", rot[:, j], d)
        elif kind == "fwd_of":
            base = resolve(rule[1])
            j, length = idx[rule[2]], rule[3] / scale_m
            d = local_direction(rot[:, j], body_fwd)
            v = base + length * np.einsum("fij,j->fi", rot[:, j], d)
        elif kind == "toe":
            j = idx[rule[1]]
            f_loc = local_direction(rot[:, j], body_fwd)
            u_loc = local_direction(rot[:, j], up_vec)
            u_loc = u_loc - np.dot(u_loc, f_loc) * f_loc
            u_loc /= np.linalg.norm(u_loc)
            off = (0.14 * f_loc - 0.07 * u_loc) / scale_m
            v = pos[:, j] + np.einsum("fij,j->fi", rot[:, j], off)
        else:
            raise MotionError(f"unknown joint rule {rule!r}")
        done[name] = v
        return v

    for i, name in enumerate(JOINT_NAMES):
        out[:, i] = resolve(name)
    out = to_z_up(out * scale_m, up_axis)
    out = canonicalize(out, center_xy=center_xy)
    return canonical(out, fps=1.0 / clip.frame_time_s)
