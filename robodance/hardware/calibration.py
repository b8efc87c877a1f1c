"""Per-robot calibration files: each joint's measured zero offset.

``servo_rad = sign * joint_rad + offset_rad + calibration_rad`` — the calibration is
recorded with torque off while the user holds the robot in its zero pose (every joint
angle 0 in the MJCF convention): ``calibration_rad = measured_servo_rad - offset_rad``.

File (JSON, format 1)::

    {"format": 1, "robot": "op3", "created": "...", "port": "/dev/ttyUSB0",
     "joints": {"l_knee": {"servo_id": 14, "offset_rad": 0.0123, "present_ticks": 2056}, ...}}

Default location: ``$ROBODANCE_CALIBRATION_DIR/<robot>.json``, else
``$XDG_CONFIG_HOME/robodance/calibration/<robot>.json`` (``~/.config`` by default).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robodance.errors import HardwareError, ProfileError
from robodance.hardware.files import atomic_write_text, backup_existing
from robodance.robot.profile import RobotProfile

FORMAT = 1
MAX_OFFSET_RAD = math.radians(30.0)


def calibration_dir() -> Path:
    env = os.environ.get("ROBODANCE_CALIBRATION_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "robodance" / "calibration"


def default_path(robot_name: str) -> Path:
    """The robot's calibration file in the calibration folder. The name comes from a user's
    profile: path separators, a leading dot (``../x``) and control characters are replaced, so the
    file always lands in that folder."""
    # only what could leave the folder or hide the file: names that worked before keep their file
    safe = "".join("_" if (c in "/\\" or ord(c) < 32) else c for c in robot_name).lstrip(".") or "robot"
    return calibration_dir() / f"{safe}.json"


def _legacy_path(robot_name: str) -> Path | None:
    """Where releases before the name check wrote the file ('lab/bot1' -> a subfolder), when that
    is inside the calibration folder; None otherwise."""
    # ('..' in a name can reach another robot's file here; load() then refuses it by its robot name)
    root = calibration_dir().resolve()
    p = (calibration_dir() / f"{robot_name}.json").resolve()
    return p if root in p.parents else None


@dataclass(frozen=True)
class Calibration:
    robot: str
    offsets_rad: dict[str, float]
    source: str = ""


def compute_offsets(profile: RobotProfile, measured_servo_rad: np.ndarray) -> dict[str, float]:
    """Calibration offsets from servo angles measured in the zero pose ((n,) rad).

    Raises HardwareError when a reading is missing or an offset exceeds 30 deg (a wrong
    pose, a wrong sign or a servo mounted a horn-tooth off)."""
    out = {}
    bad = []
    for j, v in zip(profile.joints, np.asarray(measured_servo_rad, dtype=np.float64)):
        if not math.isfinite(v):
            raise HardwareError(f"no position reading for joint {j.name!r} (servo {j.servo_id}); check the servo and retry")
        off = float(v - j.offset_rad)
        if abs(off) > MAX_OFFSET_RAD:
            bad.append(f"{j.name} (servo {j.servo_id}): {math.degrees(off):+.1f} deg")
        out[j.name] = off
    if bad:
        raise HardwareError(
            "calibration offsets above 30 deg: " + "; ".join(bad)
            + ". Check that the robot is in its zero pose, the joint signs and offset_deg in the profile"
        )
    return out


def save(path: str | os.PathLike, profile: RobotProfile, offsets_rad: dict[str, float], *,
         present_ticks: dict[str, int] | None = None, port: str = "") -> Path | None:
    """Write the calibration atomically; an existing file is first copied to a timestamped
    backup, whose path is returned (None when there was none). The folder must exist."""
    path = Path(path)
    doc = {
        "format": FORMAT,
        "robot": profile.name,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "port": port,
        "joints": {
            # the profile's own offset and sign too: the offset measured is relative to them
            j.name: {"servo_id": j.servo_id, "offset_rad": round(float(offsets_rad[j.name]), 9),
                     "profile_offset_rad": round(float(j.offset_rad), 9), "sign": int(j.sign),
                     **({"present_ticks": int(present_ticks[j.name])} if present_ticks and j.name in present_ticks else {})}
            for j in profile.joints if j.name in offsets_rad
        },
    }
    backup = backup_existing(path)
    atomic_write_text(path, json.dumps(doc, indent=2) + "\n")
    return backup


def load(path: str | os.PathLike, profile: RobotProfile) -> Calibration:
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ProfileError(f"calibration file {path} cannot be read ({e}); re-run 'robodance calibrate' "
                           "or restore its backup") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(doc.get("joints"), dict):
        raise ProfileError(f"calibration file {path} is not a robodance calibration (format {FORMAT})")
    if doc.get("robot") != profile.name:
        raise ProfileError(f"calibration file {path} is for robot {doc.get('robot')!r}, not {profile.name!r}")
    offsets = {}
    ids = {j.name: j.servo_id for j in profile.joints}
    for name, entry in doc["joints"].items():
        if name not in profile.joint_names:
            raise ProfileError(f"calibration file {path} names joint {name!r}, which robot {profile.name!r} lacks")
        v = entry.get("offset_rad") if isinstance(entry, dict) else None
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ProfileError(f"calibration file {path}: joint {name!r} has no valid offset_rad (a number of "
                               f"radians), found {v!r}")
        try:
            v = float(v)
        except OverflowError:                 # a JSON integer too large for a float
            v = math.inf
        if not math.isfinite(v) or abs(v) > MAX_OFFSET_RAD:
            raise ProfileError(f"calibration file {path}: joint {name!r} offset {v} rad is not plausible")
        sid = entry.get("servo_id")
        if isinstance(sid, bool) or not isinstance(sid, int):
            # every calibration robodance wrote records it; a hand edit that drops it or makes it a
            # string ("14") could not be checked against the wiring
            raise ProfileError(f"calibration file {path}: joint {name!r} has no valid servo_id (the servo's ID as "
                               f"an integer), found {sid!r}; re-run 'robodance calibrate'")
        if sid != ids[name]:
            # recorded on another wiring: that offset belongs to another servo
            raise ProfileError(f"calibration file {path}: joint {name!r} was calibrated as servo {sid!r}, but robot "
                               f"{profile.name!r} drives it with servo {ids[name]}; re-run 'robodance calibrate'")
        j = profile.joint(name)
        was_off, was_sign = entry.get("profile_offset_rad"), entry.get("sign")
        if isinstance(was_off, int) and not isinstance(was_off, bool):
            was_off = float(was_off) if abs(was_off) < 1e300 else math.inf    # a JSON integer too large for a float
        if (was_sign is not None and (isinstance(was_sign, bool) or was_sign not in (1, -1))) or (
                was_off is not None and (isinstance(was_off, bool) or not isinstance(was_off, (int, float))
                                         or not math.isfinite(was_off))):
            raise ProfileError(f"calibration file {path}: joint {name!r} records sign {was_sign!r} and "
                               f"profile_offset_rad {was_off!r}; they must be 1 or -1 and a number of radians "
                               "(older files may leave both out); re-run 'robodance calibrate'")
        if (isinstance(was_off, (int, float)) and not isinstance(was_off, bool) and abs(was_off - j.offset_rad) > 1e-6) \
                or (was_sign is not None and was_sign != j.sign):
            # the offset was measured against the profile's offset and sign of that day; applied on
            # top of changed ones it would move that joint's zero by the change
            was_deg = f"{math.degrees(was_off):g}" if isinstance(was_off, (int, float)) else "?"
            raise ProfileError(f"calibration file {path}: joint {name!r} was calibrated with offset_deg {was_deg} "
                               f"and sign {was_sign}; the profile now has {math.degrees(j.offset_rad):g} and "
                               f"{j.sign}; re-run 'robodance calibrate'")
        offsets[name] = v
    missing = [n for n in profile.joint_names if n not in offsets]
    if missing:
        # a joint without its offset would be driven off by however far its horn sits from zero
        raise ProfileError(f"calibration file {path} has no offset for joints {missing} of robot {profile.name!r}; "
                           "re-run 'robodance calibrate'")
    return Calibration(profile.name, offsets, str(path))


def load_for(profile: RobotProfile, path: str | os.PathLike | None = None) -> Calibration | None:
    """The calibration at ``path``, or at the default location when it exists, else None."""
    if path is not None:
        return load(path, profile)
    p = default_path(profile.name)
    if not p.exists():
        old = _legacy_path(profile.name)
        if old is not None and old.exists() and old != p:
            p = old                               # written before the name check: still this robot's
    return load(p, profile) if p.exists() else None
