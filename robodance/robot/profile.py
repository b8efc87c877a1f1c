"""Robot profiles: joints, servos, limits and bus settings, loaded from TOML.

Built-in profiles live in the ``hardware/`` asset folder (``hardware/<name>.toml``);
``--robot`` takes a built-in name or a path to a TOML file. Angles in the file are
in **degrees** (the user-facing edge); everything in the dataclasses is SI.

Joint angle convention: the joint's angle in the robot's MJCF (``sim/``), which
follows the ROBOTIS OP3 axis table (retargeting-and-safety.md §7). The servo's
``sign`` and ``offset`` map that angle to the servo's own zero and direction:
``servo_angle_rad = sign * joint_rad + offset_rad``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from robodance.errors import ProfileError
from robodance.paths import asset_dir

GROUPS = ("head", "arms", "torso", "legs")


@dataclass(frozen=True)
class JointSpec:
    name: str                    # MJCF joint name, e.g. "l_sho_pitch"
    group: str                   # one of GROUPS
    servo_id: int
    servo_model: str             # e.g. "XM430-W350", "STS3215"
    sign: int                    # +1 or -1
    offset_rad: float
    min_rad: float
    max_rad: float
    max_velocity_rad_s: float
    max_acceleration_rad_s2: float


@dataclass(frozen=True)
class BusSpec:
    kind: str                    # "dynamixel" | "feetech"
    protocol: float              # 2.0 / 1.0 for Dynamixel; 0 (STS, LE) / 1 (SCS, BE) for Feetech
    baud: int
    rate_hz: float               # default streaming rate
    # live streaming (robodance.hardware); all optional in the TOML [bus] table
    return_delay_us: int = 0     # servo Return Delay Time written before streaming (0 = reply at once)
    watchdog_ms: int = 100       # X-series Bus Watchdog while streaming (0 = off; other models have none)
    max_clamp_change_rad: float = 0.1745   # safe stop when the clamp must move a command more (max_clamp_change_deg)
    ramp_speed_rad_s: float = 0.3          # speed of the ramp to the first pose and to the sit pose
    sit_pose_rad: tuple[tuple[str, float], ...] = ()   # on_stop = "sit": joint -> angle ([bus] sit_pose_deg)


@dataclass(frozen=True)
class RobotProfile:
    name: str
    description: str
    mjcf: str                    # file name inside sim/ (or absolute path)
    bus: BusSpec
    joints: tuple[JointSpec, ...]
    stand_pose_rad: tuple[float, ...]   # per joint, the pose the dance is built around
    on_stop: str                 # "hold" (keep torque, hold safe pose) | "sit" | "torque_off"
    source: str = ""             # where the profile was loaded from

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    def joint(self, name: str) -> JointSpec:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f"robot {self.name!r} has no joint {name!r}")

    def mjcf_path(self) -> Path:
        p = Path(self.mjcf)
        if p.is_absolute():
            return p
        if self.source:
            local = Path(self.source).parent / p
            if local.is_file():
                return local
        return asset_dir("sim") / p


def builtin_profiles() -> list[str]:
    """Names of the built-in profiles, sorted."""
    return sorted(p.stem for p in asset_dir("hardware").glob("*.toml"))


def load_profile(name_or_path: str | Path) -> RobotProfile:
    """Load a built-in profile by name, or a TOML file by path.

    Raises ProfileError naming the problem (unknown name, bad TOML, inverted or
    out-of-range limits, duplicate IDs or names).
    """
    s = str(name_or_path)
    path = Path(s)
    if not (s.endswith(".toml") or path.is_file()):
        path = asset_dir("hardware") / f"{s}.toml"
        if not path.is_file():
            raise ProfileError(
                f"unknown robot {s!r}; built-in robots: {', '.join(builtin_profiles())} "
                "(or give the path of a profile .toml)"
            )
    if not path.is_file():
        raise ProfileError(f"robot profile {s!r} not found")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ProfileError(f"robot profile {path} is not valid TOML: {e}") from None
    return parse_profile(raw, source=str(path))


def _req(table: dict, key: str, where: str):
    if key not in table:
        raise ProfileError(f"{where}: missing key {key!r}")
    return table[key]


def parse_profile(raw: dict, *, source: str = "") -> RobotProfile:
    """Build and validate a RobotProfile from a parsed TOML dict (angles in degrees)."""
    where = source or "robot profile"
    try:
        robot = _req(raw, "robot", where)
        bus_t = _req(raw, "bus", where)
        joints_t = _req(raw, "joints", where)
        if not isinstance(joints_t, list) or not joints_t:
            raise ProfileError(f"{where}: [[joints]] must list at least one joint")
        bus = BusSpec(
            kind=str(_req(bus_t, "kind", f"{where} [bus]")),
            protocol=float(_req(bus_t, "protocol", f"{where} [bus]")),
            baud=int(_req(bus_t, "baud", f"{where} [bus]")),
            rate_hz=float(bus_t.get("rate_hz", 100.0)),
            return_delay_us=int(bus_t.get("return_delay_us", 0)),
            watchdog_ms=int(bus_t.get("watchdog_ms", 100)),
            max_clamp_change_rad=math.radians(float(bus_t.get("max_clamp_change_deg", 10.0))),
            ramp_speed_rad_s=float(bus_t.get("ramp_speed_rad_s", 0.3)),
            sit_pose_rad=tuple((str(k), math.radians(float(v))) for k, v in dict(bus_t.get("sit_pose_deg", {})).items()),
        )
        if not (0 <= bus.return_delay_us <= 508 and 0 <= bus.watchdog_ms <= 2540
                and bus.max_clamp_change_rad > 0 and bus.ramp_speed_rad_s > 0):
            raise ProfileError(f"{where} [bus]: return_delay_us must be 0-508, watchdog_ms 0-2540, "
                               "max_clamp_change_deg and ramp_speed_rad_s positive")
        if bus.kind not in ("dynamixel", "feetech"):
            raise ProfileError(f"{where}: bus kind must be 'dynamixel' or 'feetech', found {bus.kind!r}")
        joints = []
        stand = []
        for k, jt in enumerate(joints_t):
            jw = f"{where} joint #{k + 1}"
            name = str(_req(jt, "name", jw))
            jw = f"{where} joint {name!r}"
            lo = math.radians(float(_req(jt, "min_deg", jw)))
            hi = math.radians(float(_req(jt, "max_deg", jw)))
            if not lo < hi:
                raise ProfileError(
                    f"{jw}: min_deg ({math.degrees(lo):g}) must be below max_deg ({math.degrees(hi):g}); "
                    "the limits are inverted or equal"
                )
            vmax = float(_req(jt, "max_velocity_rad_s", jw))
            amax = float(_req(jt, "max_acceleration_rad_s2", jw))
            if not (vmax > 0 and amax > 0 and math.isfinite(vmax) and math.isfinite(amax)):
                raise ProfileError(f"{jw}: velocity and acceleration limits must be positive and finite")
            sign = int(jt.get("sign", 1))
            if sign not in (1, -1):
                raise ProfileError(f"{jw}: sign must be 1 or -1, found {sign}")
            group = str(_req(jt, "group", jw))
            if group not in GROUPS:
                raise ProfileError(f"{jw}: group must be one of {GROUPS}, found {group!r}")
            sid = int(_req(jt, "id", jw))
            if not 0 <= sid <= 252:
                raise ProfileError(f"{jw}: servo id must be 0-252, found {sid}")
            st = math.radians(float(jt.get("stand_deg", 0.0)))
            if not lo <= st <= hi:
                raise ProfileError(f"{jw}: stand_deg {math.degrees(st):g} lies outside its limits")
            joints.append(
                JointSpec(
                    name=name, group=group, servo_id=sid, servo_model=str(_req(jt, "model", jw)),
                    sign=sign, offset_rad=math.radians(float(jt.get("offset_deg", 0.0))),
                    min_rad=lo, max_rad=hi, max_velocity_rad_s=vmax, max_acceleration_rad_s2=amax,
                )
            )
            stand.append(st)
        names = [j.name for j in joints]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ProfileError(f"{where}: duplicate joint names {sorted(dup)}")
        ids = [j.servo_id for j in joints]
        dup_ids = {i for i in ids if ids.count(i) > 1}
        if dup_ids:
            raise ProfileError(f"{where}: duplicate servo ids {sorted(dup_ids)}")
        on_stop = str(robot.get("on_stop", "hold"))
        if on_stop not in ("hold", "sit", "torque_off"):
            raise ProfileError(f"{where}: on_stop must be 'hold', 'sit' or 'torque_off', found {on_stop!r}")
        unknown_sit = {k for k, _ in bus.sit_pose_rad} - set(names)
        if unknown_sit:
            raise ProfileError(f"{where} [bus] sit_pose_deg: unknown joints {sorted(unknown_sit)}")
        if on_stop == "sit" and not bus.sit_pose_rad:
            raise ProfileError(f"{where}: on_stop = 'sit' needs a [bus] sit_pose_deg table (joint = degrees)")
        return RobotProfile(
            name=str(_req(robot, "name", f"{where} [robot]")),
            description=str(robot.get("description", "")),
            mjcf=str(_req(robot, "mjcf", f"{where} [robot]")),
            bus=bus,
            joints=tuple(joints),
            stand_pose_rad=tuple(stand),
            on_stop=on_stop,
            source=source,
        )
    except ProfileError:
        raise
    except (TypeError, ValueError, AttributeError) as e:
        raise ProfileError(f"{where}: malformed value ({e})") from None
