"""Generator of the built-in robot models ``sim/op3.xml`` and ``sim/sts_kit.xml``.

The two humanoids share one kinematic layout (the ROBOTIS OP3 joint list and axis
table, retargeting-and-safety.md section 7) built from primitive geoms only (boxes,
capsules, cylinders), with masses given per geom so that MuJoCo computes every
inertia from the geometry. Joint ranges, the stand keyframe and the joint order come
from the robot's profile TOML (``hardware/<name>.toml``), so model and profile cannot
drift apart; ``tests/test_sim_models.py`` checks that the committed XML is exactly
what this module writes.

At qpos = 0 the torso is upright facing +X (left +Y), the upper arms point sideways
(+/-Y) and the legs hang straight down (-Z). Every body frame is aligned with the
torso frame at qpos = 0 and sits on its joint axis.

Regenerate after editing the specs or the profiles::

    python -m robodance.sim.build_mjcf

Geometry written for this project (dimensions after the published OP3 link lengths:
thigh and shin 0.110 m, bent-knee stand torso height about 0.244 m); no meshes and no
third-party model files are used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from robodance.paths import asset_dir
from robodance.robot.profile import RobotProfile, load_profile

# Joint axes, the OP3 table (section 7). Same for both robots (sts_kit lacks hip_yaw).
AXES: dict[str, tuple[int, int, int]] = {
    "head_pan": (0, 0, 1), "head_tilt": (0, -1, 0),
    "l_sho_pitch": (0, 1, 0), "l_sho_roll": (-1, 0, 0), "l_el": (1, 0, 0),
    "r_sho_pitch": (0, -1, 0), "r_sho_roll": (-1, 0, 0), "r_el": (1, 0, 0),
    "l_hip_yaw": (0, 0, -1), "l_hip_roll": (-1, 0, 0), "l_hip_pitch": (0, 1, 0),
    "l_knee": (0, 1, 0), "l_ank_pitch": (0, -1, 0), "l_ank_roll": (1, 0, 0),
    "r_hip_yaw": (0, 0, -1), "r_hip_roll": (-1, 0, 0), "r_hip_pitch": (0, -1, 0),
    "r_knee": (0, -1, 0), "r_ank_pitch": (0, 1, 0), "r_ank_roll": (1, 0, 0),
}


@dataclass(frozen=True)
class HumanoidSpec:
    """Dimensions (m), masses (kg) and servo model of one humanoid."""

    name: str                    # profile name, also the file stem
    title: str
    hip_yaw: bool
    # torso: collision box centre / half sizes, pelvis block (no collision)
    torso_pos: tuple[float, float, float]
    torso_half: tuple[float, float, float]
    torso_mass: float
    pelvis_half: tuple[float, float, float]
    pelvis_mass: float
    # head
    neck_z: float                # head_pan axis height above the torso origin
    tilt_z: float                # head_tilt axis above head_pan
    neck_mass: float
    head_pos: tuple[float, float, float]
    head_half: tuple[float, float, float]
    head_mass: float
    # arms (left side; the right side mirrors y)
    shoulder_pos: tuple[float, float, float]   # sho_pitch axis in the torso frame
    sho_roll_dy: float           # sho_roll axis outboard of sho_pitch
    sho_link_mass: float
    upper_arm: float             # sho_roll axis to elbow axis
    upper_arm_r: float
    upper_arm_mass: float
    forearm: float               # elbow axis to the hand tip (capsule end)
    forearm_r: float
    forearm_mass: float
    # legs
    hip_dy: float                # hip axes at (0, +/-hip_dy, 0) ...
    hip_dz: float                # ... hip_roll/pitch axes hip_dz below the torso origin
    hip_yaw_mass: float
    hip_block_half: tuple[float, float, float]
    hip_block_mass: float
    thigh: float
    thigh_r: float
    thigh_mass: float
    shin: float
    shin_r: float
    shin_mass: float
    ankle_block_half: tuple[float, float, float]
    ankle_block_mass: float
    sole_dz: float               # ankle axis to sole
    foot_half: tuple[float, float, float]
    foot_dx: float               # foot centre forward of the ankle axis
    foot_dy: float               # foot centre outboard of the ankle axis
    foot_mass: float
    # servo / actuator model
    servo: str
    kp: float                    # N*m/rad
    kv: float                    # N*m*s/rad (actuator damping, inside forcerange)
    forcerange: float            # N*m, stall torque
    damping: float               # joint damping N*m*s/rad
    armature: float              # kg*m^2 reflected rotor inertia
    frictionloss: float          # N*m
    timestep: float              # s; 1/300 (implicitfast): 3 steps per 100 Hz tick, ~85x real time


OP3 = HumanoidSpec(
    name="op3",
    title="ROBOTIS OP3-class humanoid, 20 DOF, Dynamixel XM430-W350 position servos",
    hip_yaw=True,
    torso_pos=(-0.005, 0.0, 0.075), torso_half=(0.045, 0.05, 0.065), torso_mass=1.05,
    pelvis_half=(0.03, 0.05, 0.012), pelvis_mass=0.25,
    neck_z=0.150, tilt_z=0.025, neck_mass=0.012,
    head_pos=(0.0, 0.0, 0.045), head_half=(0.04, 0.045, 0.04), head_mass=0.136,
    shoulder_pos=(0.0, 0.055, 0.12), sho_roll_dy=0.025, sho_link_mass=0.012,
    upper_arm=0.09, upper_arm_r=0.019, upper_arm_mass=0.178,
    forearm=0.115, forearm_r=0.017, forearm_mass=0.06,
    hip_dy=0.035, hip_dz=0.028, hip_yaw_mass=0.012,
    hip_block_half=(0.025, 0.02, 0.018), hip_block_mass=0.18,
    thigh=0.110, thigh_r=0.022, thigh_mass=0.115,
    shin=0.110, shin_r=0.021, shin_mass=0.04,
    ankle_block_half=(0.02, 0.025, 0.018), ankle_block_mass=0.18,
    sole_dz=0.030, foot_half=(0.0635, 0.028, 0.006), foot_dx=0.0, foot_dy=0.005, foot_mass=0.07,
    # XM430-W350: stall 4.1 N*m at 12 V; kp, damping, armature, frictionloss as the
    # menagerie OP3 (retargeting-and-safety.md section 5).
    servo="XM430-W350", kp=21.1, kv=0.0, forcerange=4.1,
    damping=1.084, armature=0.045, frictionloss=0.03,
    timestep=1.0 / 300.0,
)

STS_KIT = HumanoidSpec(
    name="sts_kit",
    title="Feetech STS3215 kit humanoid, 18 DOF (no hip yaw), STS position servos",
    hip_yaw=False,
    torso_pos=(-0.005, 0.0, 0.072), torso_half=(0.042, 0.055, 0.062), torso_mass=0.80,
    pelvis_half=(0.03, 0.055, 0.012), pelvis_mass=0.15,
    neck_z=0.142, tilt_z=0.022, neck_mass=0.06,
    head_pos=(0.0, 0.0, 0.038), head_half=(0.035, 0.04, 0.035), head_mass=0.09,
    shoulder_pos=(0.0, 0.06, 0.115), sho_roll_dy=0.025, sho_link_mass=0.06,
    upper_arm=0.085, upper_arm_r=0.018, upper_arm_mass=0.10,
    forearm=0.105, forearm_r=0.016, forearm_mass=0.05,
    hip_dy=0.040, hip_dz=0.030, hip_yaw_mass=0.0,
    hip_block_half=(0.022, 0.02, 0.018), hip_block_mass=0.07,
    thigh=0.100, thigh_r=0.021, thigh_mass=0.10,
    shin=0.100, shin_r=0.020, shin_mass=0.08,
    ankle_block_half=(0.02, 0.022, 0.016), ankle_block_mass=0.09,
    sole_dz=0.030, foot_half=(0.06, 0.03, 0.006), foot_dx=0.0, foot_dy=0.005, foot_mass=0.07,
    # STS3215 at 12 V: stall about 2.94 N*m; damping and frictionloss as menagerie
    # SO-101, armature as identified by mujoco_playground SO-101 (~0.1); kp/kv chosen
    # so the 2.94 N*m limit is reached at ~4 deg error (section 5).
    servo="STS3215", kp=40.0, kv=1.0, forcerange=2.94,
    damping=0.6, armature=0.1, frictionloss=0.052,
    timestep=1.0 / 300.0,
)

SPECS: dict[str, HumanoidSpec] = {OP3.name: OP3, STS_KIT.name: STS_KIT}


def _f(x: float) -> str:
    """Compact, exact-enough number formatting (1e-9 m / rad)."""
    s = f"{x:.9f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _look_xyaxes(pos: tuple[float, float, float], target: tuple[float, float, float]) -> str:
    """Camera xyaxes looking from ``pos`` to ``target`` with world Z up."""
    f = [t - p for p, t in zip(pos, target)]
    n = math.sqrt(sum(c * c for c in f))
    f = [c / n for c in f]
    right = [f[1] * 1 - f[2] * 0, f[2] * 0 - f[0] * 1, 0.0]   # f x z
    rn = math.sqrt(sum(c * c for c in right))
    right = [c / rn for c in right]
    up = [right[1] * f[2] - right[2] * f[1], right[2] * f[0] - right[0] * f[2], right[0] * f[1] - right[1] * f[0]]
    return _v(*(round(c, 4) for c in right + up))


class _W:
    """Tiny indented line writer."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.depth = 0

    def __call__(self, s: str) -> None:
        self.lines.append("  " * self.depth + s if s else "")

    def open(self, s: str) -> None:
        self(s)
        self.depth += 1

    def close(self, s: str) -> None:
        self.depth -= 1
        self(s)


def _joint(w: _W, profile: RobotProfile, name: str) -> None:
    j = profile.joint(name)
    w(f'<joint name="{name}" axis="{_v(*AXES[name])}" range="{_f(j.min_rad)} {_f(j.max_rad)}"/>')


def build_xml(spec: HumanoidSpec, profile: RobotProfile) -> str:
    """Return the MJCF text of ``spec`` with ranges and stand keyframe from ``profile``."""
    names = set(profile.joint_names)
    expected = {n for n in AXES if spec.hip_yaw or "hip_yaw" not in n}
    if names != expected:
        raise ValueError(f"profile {profile.name!r} joints {sorted(names)} do not match the {spec.name} layout "
                         f"{sorted(expected)}")
    s = spec
    w = _W()
    w(f"<!-- {s.title}.")
    w("     Generated by robodance/sim/build_mjcf.py from hardware/" + s.name + ".toml; do not edit by hand:")
    w("     edit the spec or the profile and run `python -m robodance.sim.build_mjcf`.")
    w("     World frame: Z up, the robot faces +X, its left is +Y. Primitive geoms only; inertias")
    w("     are computed from the geoms (per-geom masses). Joint axes follow the ROBOTIS OP3 table.")
    w(f"     Actuators: position servos {s.servo}, kp {_f(s.kp)} N*m/rad, kv {_f(s.kv)} N*m*s/rad,")
    w(f"     forcerange +-{_f(s.forcerange)} N*m (stall torque). -->")
    w.open(f'<mujoco model="{s.name}">')
    w('<compiler angle="radian" autolimits="true"/>')
    w(f'<option timestep="{_f(s.timestep)}" integrator="implicitfast" cone="elliptic" solver="Newton" '
      'iterations="50" ls_iterations="20" gravity="0 0 -9.81"/>')
    w('<size memory="4M"/>')
    w.open("<visual>")
    w('<global offwidth="1920" offheight="1080" azimuth="150" elevation="-20"/>')
    w('<headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>')
    # the horizon's haze (white by default) was a bright band at shoulder height that arms held out
    # sideways vanished into (visual QA, session 13): the sky's own colour near the horizon
    w('<rgba haze="0.12 0.16 0.24 1"/>')
    w.close("</visual>")
    w.open("<asset>")
    w('<texture name="sky" type="skybox" builtin="gradient" rgb1="0.35 0.45 0.6" rgb2="0.05 0.05 0.1" '
      'width="256" height="256"/>')
    w('<texture name="grid" type="2d" builtin="checker" rgb1="0.22 0.24 0.27" rgb2="0.30 0.32 0.35" '
      'width="256" height="256" mark="edge" markrgb="0.5 0.5 0.5"/>')
    w('<material name="grid" texture="grid" texrepeat="8 8" texuniform="true" reflectance="0"/>')
    w('<material name="shell" rgba="0.85 0.86 0.88 1"/>')
    w('<material name="servo" rgba="0.12 0.12 0.13 1"/>')
    w('<material name="accent" rgba="0.95 0.45 0.1 1"/>')
    w('<material name="sole" rgba="0.2 0.2 0.22 1"/>')
    w.close("</asset>")
    w.open("<default>")
    w.open('<default class="robot">')
    w(f'<joint damping="{_f(s.damping)}" armature="{_f(s.armature)}" frictionloss="{_f(s.frictionloss)}"/>')
    kv = f' kv="{_f(s.kv)}"' if s.kv > 0 else ""
    w(f'<position kp="{_f(s.kp)}"{kv} forcerange="{_f(-s.forcerange)} {_f(s.forcerange)}" inheritrange="1"/>')
    w.open('<default class="collision">')
    w('<geom contype="1" conaffinity="1" condim="3" friction="1 0.005 0.0001" material="shell" group="0"/>')
    w.close("</default>")
    w.open('<default class="mass">')
    w('<geom contype="0" conaffinity="0" material="servo" group="1"/>')
    w.close("</default>")
    w.close("</default>")
    w.close("</default>")

    w.open("<worldbody>")
    w('<light name="sun" pos="0 0 3" dir="0.3 0.2 -1" directional="true" diffuse="0.6 0.6 0.6" castshadow="false"/>')
    w('<geom name="floor" type="plane" size="0 0 0.05" material="grid" friction="1 0.005 0.0001"/>')
    w('<camera name="overview" pos="1.4 -1.4 0.8" xyaxes="'
      + _look_xyaxes((1.4, -1.4, 0.8), (0.0, 0.0, 0.25)) + '"/>')
    w.open('<body name="body_link" childclass="robot" pos="0 0 0.4">')
    w('<freejoint name="root"/>')
    w('<site name="imu" pos="0 0 0.05" size="0.005"/>')
    # 20 deg off the robot's front (it was 37: a three-quarter view hid symmetric arm moves; visual QA)
    cam_pos = (1.005, -0.366, 0.12)
    w(f'<camera name="track" mode="trackcom" pos="{_v(*cam_pos)}" xyaxes="'
      + _look_xyaxes(cam_pos, (0.0, 0.0, 0.0)) + '"/>')
    w('<camera name="front" mode="trackcom" pos="1.0 0 0.05" xyaxes="0 1 0 0 0 1"/>')
    w('<light name="spot" mode="trackcom" pos="0 -0.3 1.2" dir="0 0.25 -1" diffuse="0.5 0.5 0.5" '
      'castshadow="false"/>')
    w(f'<geom name="torso" class="collision" type="box" pos="{_v(*s.torso_pos)}" size="{_v(*s.torso_half)}" '
      f'mass="{_f(s.torso_mass)}"/>')
    w(f'<geom name="chest_badge" class="mass" type="box" pos="{_v(s.torso_pos[0] + s.torso_half[0], 0, s.torso_pos[2] + 0.02)}" '
      f'size="0.002 0.025 0.02" mass="0.0001" material="accent"/>')
    w(f'<geom name="pelvis" class="mass" type="box" pos="0 0 -0.005" size="{_v(*s.pelvis_half)}" '
      f'mass="{_f(s.pelvis_mass)}"/>')

    # head
    w.open(f'<body name="head_pan_link" pos="0 0 {_f(s.neck_z)}">')
    _joint(w, profile, "head_pan")
    w(f'<geom name="neck" class="mass" type="cylinder" fromto="0 0 0 0 0 {_f(s.tilt_z)}" size="0.012" '
      f'mass="{_f(s.neck_mass)}"/>')
    w.open(f'<body name="head_tilt_link" pos="0 0 {_f(s.tilt_z)}">')
    _joint(w, profile, "head_tilt")
    w(f'<geom name="head" class="collision" type="box" pos="{_v(*s.head_pos)}" size="{_v(*s.head_half)}" '
      f'mass="{_f(s.head_mass)}"/>')
    hx = s.head_pos[0] + s.head_half[0]
    w(f'<geom name="visor" class="mass" type="box" pos="{_v(hx, 0, s.head_pos[2] + 0.008)}" '
      f'size="0.002 {_f(s.head_half[1] * 0.75)} 0.012" mass="0.0001" material="accent"/>')
    w.close("</body>")
    w.close("</body>")

    # arms
    for side, sy in (("l", 1.0), ("r", -1.0)):
        sx, _, sz = s.shoulder_pos
        w.open(f'<body name="{side}_sho_pitch_link" pos="{_v(sx, sy * s.shoulder_pos[1], sz)}">')
        _joint(w, profile, f"{side}_sho_pitch")
        w(f'<geom name="{side}_sho_servo" class="mass" type="cylinder" fromto="0 0 0 0 {_f(sy * s.sho_roll_dy)} 0" '
          f'size="0.014" mass="{_f(s.sho_link_mass)}"/>')
        w.open(f'<body name="{side}_sho_roll_link" pos="0 {_f(sy * s.sho_roll_dy)} 0">')
        _joint(w, profile, f"{side}_sho_roll")
        a0, a1 = 0.015, s.upper_arm - 0.015
        w(f'<geom name="{side}_upper_arm" class="collision" type="capsule" '
          f'fromto="0 {_f(sy * a0)} 0 0 {_f(sy * a1)} 0" size="{_f(s.upper_arm_r)}" mass="{_f(s.upper_arm_mass)}"/>')
        w.open(f'<body name="{side}_el_link" pos="0 {_f(sy * s.upper_arm)} 0">')
        _joint(w, profile, f"{side}_el")
        f0, f1 = 0.012, s.forearm
        w(f'<geom name="{side}_forearm" class="collision" type="capsule" '
          f'fromto="0 {_f(sy * f0)} 0 0 {_f(sy * f1)} 0" size="{_f(s.forearm_r)}" mass="{_f(s.forearm_mass)}"/>')
        w(f'<site name="{side}_hand" pos="0 {_f(sy * f1)} 0" size="0.005"/>')
        w.close("</body>")
        w.close("</body>")
        w.close("</body>")

    # legs
    for side, sy in (("l", 1.0), ("r", -1.0)):
        depth = 0
        if spec.hip_yaw:
            w.open(f'<body name="{side}_hip_yaw_link" pos="0 {_f(sy * s.hip_dy)} 0">')
            depth += 1
            _joint(w, profile, f"{side}_hip_yaw")
            w(f'<geom name="{side}_hip_yaw_servo" class="mass" type="cylinder" fromto="0 0 0 0 0 {_f(-s.hip_dz * 0.5)}" '
              f'size="0.015" mass="{_f(s.hip_yaw_mass)}"/>')
            w.open(f'<body name="{side}_hip_roll_link" pos="0 0 {_f(-s.hip_dz)}">')
        else:
            w.open(f'<body name="{side}_hip_roll_link" pos="0 {_f(sy * s.hip_dy)} {_f(-s.hip_dz)}">')
        depth += 1
        _joint(w, profile, f"{side}_hip_roll")
        w(f'<geom name="{side}_hip_servo" class="mass" type="box" size="{_v(*s.hip_block_half)}" '
          f'mass="{_f(s.hip_block_mass)}"/>')
        w.open(f'<body name="{side}_hip_pitch_link" pos="0 0 0">')
        depth += 1
        _joint(w, profile, f"{side}_hip_pitch")
        w(f'<geom name="{side}_thigh" class="collision" type="capsule" fromto="0 0 -0.02 0 0 {_f(-s.thigh + 0.02)}" '
          f'size="{_f(s.thigh_r)}" mass="{_f(s.thigh_mass)}"/>')
        w.open(f'<body name="{side}_knee_link" pos="0 0 {_f(-s.thigh)}">')
        depth += 1
        _joint(w, profile, f"{side}_knee")
        w(f'<geom name="{side}_shin" class="collision" type="capsule" fromto="0 0 -0.02 0 0 {_f(-s.shin + 0.025)}" '
          f'size="{_f(s.shin_r)}" mass="{_f(s.shin_mass)}"/>')
        w.open(f'<body name="{side}_ank_pitch_link" pos="0 0 {_f(-s.shin)}">')
        depth += 1
        _joint(w, profile, f"{side}_ank_pitch")
        w(f'<geom name="{side}_ankle_servo" class="mass" type="box" size="{_v(*s.ankle_block_half)}" '
          f'mass="{_f(s.ankle_block_mass)}"/>')
        w.open(f'<body name="{side}_ank_roll_link" pos="0 0 0">')
        depth += 1
        _joint(w, profile, f"{side}_ank_roll")
        fz = -s.sole_dz + s.foot_half[2]
        w(f'<geom name="{side}_foot" class="collision" type="box" pos="{_v(s.foot_dx, sy * s.foot_dy, fz)}" '
          f'size="{_v(*s.foot_half)}" mass="{_f(s.foot_mass)}" material="sole"/>')
        w(f'<site name="{side}_sole" pos="{_v(s.foot_dx, sy * s.foot_dy, -s.sole_dz)}" size="0.005"/>')
        for _ in range(depth):
            w.close("</body>")
    w.close("</body>")
    w.close("</worldbody>")

    w.open("<actuator>")
    for name in profile.joint_names:
        w(f'<position name="{name}" joint="{name}" class="robot"/>')
    w.close("</actuator>")

    w.open("<sensor>")
    w('<framequat name="torso_quat" objtype="site" objname="imu"/>')
    w('<gyro name="torso_gyro" site="imu"/>')
    w.close("</sensor>")

    stand = " ".join(_f(q) for q in profile.stand_pose_rad)
    w.open("<keyframe>")
    w('<!-- the profile stand pose; the base height is set by robodance.sim at load -->')
    w(f'<key name="stand" qpos="0 0 {_f(stand_height(spec, profile))} 1 0 0 0 {stand}" ctrl="{stand}"/>')
    w.close("</keyframe>")
    w.close("</mujoco>")
    return "\n".join(w.lines) + "\n"


def stand_height(spec: HumanoidSpec, profile: RobotProfile) -> float:
    """Torso-origin height (m) with the feet flat on z = 0 in the stand pose (sagittal legs)."""
    hp = abs(profile.stand_pose_rad[profile.joint_names.index("l_hip_pitch")])
    kn = abs(profile.stand_pose_rad[profile.joint_names.index("l_knee")])
    shin_angle = abs(kn - hp)
    return round(spec.hip_dz + spec.thigh * math.cos(hp) + spec.shin * math.cos(shin_angle) + spec.sole_dz, 6)


def model_path(name: str) -> Path:
    return asset_dir("sim") / f"{name}.xml"


def generate(name: str) -> str:
    """MJCF text of built-in robot ``name`` from its spec and its built-in profile."""
    return build_xml(SPECS[name], load_profile(name))


def main() -> None:
    for name in SPECS:
        model_path(name).write_text(generate(name), encoding="utf-8")


if __name__ == "__main__":  # pragma: no cover - developer tool
    main()
