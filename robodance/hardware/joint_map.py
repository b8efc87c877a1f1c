"""Joint angles (MJCF convention) <-> servo angles <-> ticks, per joint of a profile.

``servo_rad = sign * joint_rad + offset_rad + calibration_rad`` (profile.py), and the
servo model turns a servo angle into ticks (tables.ServoModel). Everything outside the
bus drivers works in joint radians; ticks exist only in ``to_ticks``/``from_ticks``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robodance.errors import ProfileError
from robodance.hardware import tables
from robodance.robot.profile import RobotProfile


@dataclass(frozen=True, eq=False)
class JointMap:
    """Per-joint mapping arrays, all (n,) in the profile's joint order."""

    joint_names: tuple[str, ...]
    servo_ids: tuple[int, ...]
    models: tuple[tables.ServoModel, ...]
    sign: np.ndarray            # (n,) float64, +1/-1
    offset_rad: np.ndarray      # (n,) float64, profile offset + calibration offset

    @classmethod
    def from_profile(cls, profile: RobotProfile, *, calibration_rad: dict[str, float] | None = None) -> "JointMap":
        cal = dict(calibration_rad or {})
        unknown = set(cal) - set(profile.joint_names)
        if unknown:
            raise ProfileError(f"calibration names joints {sorted(unknown)} that robot {profile.name!r} does not have")
        models = tuple(tables.model(j.servo_model) for j in profile.joints)
        proto = tables.protocol_of(profile.bus.kind, profile.bus.protocol)
        for j, m in zip(profile.joints, models):
            if m.protocol != proto:
                raise ProfileError(
                    f"joint {j.name!r}: servo model {m.name} speaks {m.protocol}, but the bus of robot "
                    f"{profile.name!r} is {proto}; fix the model or the [bus] section"
                )
        jm = cls(
            joint_names=profile.joint_names,
            servo_ids=tuple(j.servo_id for j in profile.joints),
            models=models,
            sign=np.array([float(j.sign) for j in profile.joints]),
            offset_rad=np.array([j.offset_rad + float(cal.get(j.name, 0.0)) for j in profile.joints]),
        )
        jm.check_limits_reachable(profile)
        return jm

    @property
    def n(self) -> int:
        return len(self.joint_names)

    def joint_to_servo_rad(self, joint_rad: np.ndarray) -> np.ndarray:
        return self.sign * np.asarray(joint_rad, dtype=np.float64) + self.offset_rad

    def servo_rad_to_joint(self, servo_rad: np.ndarray) -> np.ndarray:
        return (np.asarray(servo_rad, dtype=np.float64) - self.offset_rad) * self.sign

    def to_ticks(self, joint_rad: np.ndarray) -> np.ndarray:
        """(n,) joint rad -> (n,) int64 ticks."""
        s = self.joint_to_servo_rad(joint_rad)
        return np.array([m.rad_to_ticks(v) for m, v in zip(self.models, s)], dtype=np.int64)

    def from_ticks(self, ticks: np.ndarray) -> np.ndarray:
        """(n,) ticks -> (n,) joint rad (float64)."""
        s = np.array([m.ticks_to_rad(t) for m, t in zip(self.models, np.asarray(ticks))], dtype=np.float64)
        return self.servo_rad_to_joint(s)

    def check_limits_reachable(self, profile: RobotProfile) -> None:
        """Every joint's [min, max] must map inside its servo's tick range (position mode)."""
        for k, j in enumerate(profile.joints):
            lo_s, hi_s = sorted(self.joint_to_servo_rad_one(k, v) for v in (j.min_rad, j.max_rad))
            rlo, rhi = self.models[k].tick_range_rad()
            if lo_s < rlo - 1e-9 or hi_s > rhi + 1e-9:
                raise ProfileError(
                    f"joint {j.name!r}: its limits map to servo angles {np.degrees(lo_s):.1f}..{np.degrees(hi_s):.1f} deg, "
                    f"outside the {self.models[k].name} range {np.degrees(rlo):.1f}..{np.degrees(rhi):.1f} deg; "
                    "check offset_deg, the calibration and the limits"
                )

    def joint_to_servo_rad_one(self, k: int, joint_rad: float) -> float:
        return float(self.sign[k] * joint_rad + self.offset_rad[k])
