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
    ramp_speed_rad_s: float = 0.3          # mean speed of the ramps to the first pose and to the sit pose (capped by the joint limits)
    sit_pose_rad: tuple[tuple[str, float], ...] = ()   # on_stop = "sit": joint -> angle ([bus] sit_pose_deg)
    # each pose is commanded this far ahead of its time in the song, so the servos, which
    # trail their goal, reach it on the music ([bus] command_lead_ms; live and simulation)
    command_lead_s: float = 0.0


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
        raw = tomllib.loads(path.read_text(encoding="utf-8-sig"))     # an editor's byte-order mark is no error
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ProfileError(f"robot profile {path} is not valid TOML: {e}") from None
    except OSError as e:
        raise ProfileError(f"cannot read robot profile {path}: {e.strerror or e}") from None
    profile = parse_profile(raw, source=str(path))
    check_servos(profile)
    mjcf = profile.mjcf_path()
    if not profile.mjcf.strip():
        raise ProfileError(f"robot profile {path}: [robot] mjcf is empty; give the robot's MJCF model file")
    if not mjcf.is_file():
        rel = not Path(profile.mjcf).is_absolute()
        where = f"{path.parent / profile.mjcf}, then {mjcf}" if rel else str(mjcf)
        what = "is a folder" if mjcf.is_dir() else "does not exist"
        raise ProfileError(f"robot profile {path}: its model file {profile.mjcf!r} {what} (looked for {where}); "
                           "set [robot] mjcf to a file next to the profile, in sim/, or an absolute path")
    return profile


def check_servos(profile: RobotProfile) -> None:
    """The profile against its servos' data (robodance.hardware.tables), the same with or without a
    port: known models that speak the bus's protocol, limits inside each servo's position range,
    velocity limits no faster than the servo's no-load speed (a clamp looser than the servo lets
    through moves the servo cannot follow). Raises ProfileError naming the joint."""
    from robodance.hardware import tables
    from robodance.hardware.joint_map import JointMap

    where = profile.source or profile.name
    try:
        JointMap.from_profile(profile)          # models, protocol, limits in the tick range
    except ProfileError as e:
        raise ProfileError(f"robot profile {where}: {e}") from None
    for j in profile.joints:
        top = tables.model(j.servo_model).max_speed_rad_s
        if j.max_velocity_rad_s > top + 1e-9:
            raise ProfileError(f"robot profile {where} joint {j.name!r}: max_velocity_rad_s {j.max_velocity_rad_s:g} "
                               f"is faster than its {j.servo_model} can turn ({top:.2f} rad/s with no load)")


def _req(table: dict, key: str, where: str):
    if key not in table:
        raise ProfileError(f"{where}: missing key {key!r}")
    return table[key]


_MISSING = object()


def _num(table: dict, key: str, where: str, default=_MISSING, *, lo: float = -math.inf, hi: float = math.inf) -> float:
    """A finite number (not a bool) in [lo, hi] from ``table[key]`` (or ``default``)."""
    v = _req(table, key, where) if default is _MISSING else table.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ProfileError(f"{where}: {key} must be a finite number, found {v!r}")
    if not lo <= v <= hi:
        raise ProfileError(f"{where}: {key} must be between {lo:g} and {hi:g}, found {v!r}")
    return float(v)


def _int(table: dict, key: str, where: str, default=_MISSING, *, lo: int, hi: int) -> int:
    v = _req(table, key, where) if default is _MISSING else table.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int):
        raise ProfileError(f"{where}: {key} must be a whole number, found {v!r}")
    if not lo <= v <= hi:
        raise ProfileError(f"{where}: {key} must be between {lo} and {hi}, found {v}")
    return v


def _known(table: dict, keys: set[str], where: str) -> None:
    """Refuse misspelled keys: a silently ignored 'ofset_deg' would map a servo wrongly."""
    import difflib

    for k in table:
        if k not in keys:
            near = difflib.get_close_matches(k, sorted(keys), n=1)
            hint = f"; did you mean {near[0]!r}?" if near else f"; known keys: {', '.join(sorted(keys))}"
            raise ProfileError(f"{where}: unknown key {k!r}{hint}")


ROBOT_KEYS = {"name", "description", "mjcf", "on_stop"}
BUS_KEYS = {"kind", "protocol", "baud", "rate_hz", "return_delay_us", "watchdog_ms", "max_clamp_change_deg",
            "ramp_speed_rad_s", "sit_pose_deg", "command_lead_ms"}
def _servo_model(raw, where: str) -> str:
    """The servo table's own spelling of ``raw`` (matched ignoring case): every later lookup
    (stall torque, watchdog, the bus check) uses it. Written "sts3215", the name used to pass
    the profile check and miss the torque table and the watchdog refusal (QA, session 12)."""
    from robodance.hardware import tables

    try:
        return tables.model(str(raw)).name
    except ProfileError as e:
        raise ProfileError(f"{where}: {e}") from None


JOINT_KEYS = {"name", "group", "id", "model", "sign", "offset_deg", "min_deg", "max_deg", "stand_deg",
              "max_velocity_rad_s", "max_acceleration_rad_s2"}
PROTOCOLS = {"dynamixel": (1.0, 2.0), "feetech": (0.0, 1.0)}


def parse_profile(raw: dict, *, source: str = "") -> RobotProfile:
    """Build and validate a RobotProfile from a parsed TOML dict (angles in degrees).

    Every number must be finite and in range, every key known (a misspelling is refused
    with a suggestion), the protocol must fit the bus kind.
    """
    where = source or "robot profile"
    try:
        _known(raw, {"robot", "bus", "joints"}, where)
        robot = _req(raw, "robot", where)
        bus_t = _req(raw, "bus", where)
        # unknown keys first: 'joints = ...' under [robot] or [bus] is a misplaced key, not a missing one
        for t, keys, w in ((robot, ROBOT_KEYS, f"{where} [robot]"), (bus_t, BUS_KEYS, f"{where} [bus]")):
            if isinstance(t, dict):
                _known(t, keys, w)
        joints_t = _req(raw, "joints", where)
        if not isinstance(joints_t, list) or not joints_t:
            raise ProfileError(f"{where}: [[joints]] must list at least one joint")
        _known(robot, ROBOT_KEYS, f"{where} [robot]")
        bw = f"{where} [bus]"
        _known(bus_t, BUS_KEYS, bw)
        kind = str(_req(bus_t, "kind", bw))
        if kind not in PROTOCOLS:
            raise ProfileError(f"{where}: bus kind must be 'dynamixel' or 'feetech', found {kind!r}")
        protocol = _num(bus_t, "protocol", bw)
        if protocol not in PROTOCOLS[kind]:
            raise ProfileError(f"{bw}: protocol for {kind} must be one of {PROTOCOLS[kind]}, found {protocol:g}")
        sit = bus_t.get("sit_pose_deg", {})
        if not isinstance(sit, dict):
            raise ProfileError(f"{bw}: sit_pose_deg must be a table of joint = degrees")
        bus = BusSpec(
            kind=kind,
            protocol=protocol,
            baud=_int(bus_t, "baud", bw, lo=1200, hi=10_500_000),
            rate_hz=_num(bus_t, "rate_hz", bw, 100.0, lo=1.0, hi=1000.0),
            return_delay_us=_int(bus_t, "return_delay_us", bw, 0, lo=0, hi=508),
            watchdog_ms=_int(bus_t, "watchdog_ms", bw, 100, lo=0, hi=2540),
            max_clamp_change_rad=math.radians(_num(bus_t, "max_clamp_change_deg", bw, 10.0, lo=0.01, hi=180.0)),
            ramp_speed_rad_s=_num(bus_t, "ramp_speed_rad_s", bw, 0.3, lo=0.01, hi=10.0),
            command_lead_s=_num(bus_t, "command_lead_ms", bw, 0.0, lo=0.0, hi=500.0) / 1000.0,
            sit_pose_rad=tuple((str(k), math.radians(_num(sit, k, f"{bw} sit_pose_deg", lo=-360, hi=360)))
                               for k in sit),
        )
        joints = []
        stand = []
        for k, jt in enumerate(joints_t):
            jw = f"{where} joint #{k + 1}"
            if not isinstance(jt, dict):
                raise ProfileError(f"{jw}: each [[joints]] entry must be a table")
            name = str(_req(jt, "name", jw))
            jw = f"{where} joint {name!r}"
            _known(jt, JOINT_KEYS, jw)
            lo = math.radians(_num(jt, "min_deg", jw, lo=-360.0, hi=360.0))
            hi = math.radians(_num(jt, "max_deg", jw, lo=-360.0, hi=360.0))
            if not lo < hi:
                raise ProfileError(
                    f"{jw}: min_deg ({math.degrees(lo):g}) must be below max_deg ({math.degrees(hi):g}); "
                    "the limits are inverted or equal"
                )
            vmax = _num(jt, "max_velocity_rad_s", jw)
            amax = _num(jt, "max_acceleration_rad_s2", jw)
            if not (vmax > 0 and amax > 0):
                raise ProfileError(f"{jw}: velocity and acceleration limits must be positive and finite")
            sign = jt.get("sign", 1)
            if isinstance(sign, bool) or sign not in (1, -1):
                raise ProfileError(f"{jw}: sign must be 1 or -1, found {sign!r}")
            group = str(_req(jt, "group", jw))
            if group not in GROUPS:
                raise ProfileError(f"{jw}: group must be one of {GROUPS}, found {group!r}")
            sid = _req(jt, "id", jw)
            if isinstance(sid, bool) or not isinstance(sid, int) or not 0 <= sid <= 252:
                raise ProfileError(f"{jw}: servo id must be a whole number 0-252, found {sid!r}")
            st = math.radians(_num(jt, "stand_deg", jw, 0.0, lo=-360.0, hi=360.0))
            if not lo <= st <= hi:
                raise ProfileError(f"{jw}: stand_deg {math.degrees(st):g} lies outside its limits")
            joints.append(
                JointSpec(
                    name=name, group=group, servo_id=sid, servo_model=_servo_model(_req(jt, "model", jw), jw),
                    sign=int(sign), offset_rad=math.radians(_num(jt, "offset_deg", jw, 0.0, lo=-180.0, hi=180.0)),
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
        spec = {j.name: j for j in joints}
        for k, v in bus.sit_pose_rad:
            if not spec[k].min_rad <= v <= spec[k].max_rad:
                raise ProfileError(f"{where} [bus] sit_pose_deg: {k} = {math.degrees(v):g} lies outside its limits")
        if on_stop == "sit" and not bus.sit_pose_rad:
            raise ProfileError(f"{where}: on_stop = 'sit' needs a [bus] sit_pose_deg table (joint = degrees)")
        if bus_t.get("watchdog_ms"):
            from robodance.hardware import tables

            known = [tables.MODELS[j.servo_model] for j in joints if j.servo_model in tables.MODELS]
            if known and not any(m.has_watchdog for m in known):
                # set and silently ignored, the user would count on a stop the servos never make
                raise ProfileError(f"{bw}: watchdog_ms: {', '.join(sorted({m.name for m in known}))} servos have no "
                                   "bus watchdog; remove the key (the safe stop still ends the dance)")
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
