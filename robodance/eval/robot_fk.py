"""The robot's motion as canonical-skeleton keypoints, by MuJoCo forward kinematics.

Every metric is computed twice: on the human-skeleton dance and on what the robot
does. The robot side is the forward kinematics (``mj_kinematics``) of either

* the **simulated** qpos history (free base included, so drift, wobble and falls
  show), :func:`robot_poses_from_sim`, or
* a joint trajectory with the base fixed in the stand pose (retargeting + limits
  only, no physics), :func:`robot_poses_from_trajectory`.

Keypoints are read from the robot's MJCF by name (OP3 naming, as the built-in
profiles' models in ``sim/``): joint anchors for hips, knees, ankles, shoulders,
elbows and the head; the ``l_hand``/``r_hand`` sites for the wrists; the front edge
of the foot box for the toes. See :data:`KEYPOINTS`. A model without one of these
names raises :class:`SimulationError` naming it.

The robot is about 0.45 m tall, the human dance 1.7 m. Scale-dependent metrics
(FID features, PFC, foot skating) are therefore computed on the robot keypoints
scaled uniformly by ``human standing height / robot standing height``
(:func:`scale_to_height`); the report says so.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from robodance.errors import SimulationError
from robodance.motion.skeleton import JOINT_NAMES

log = logging.getLogger(__name__)

#: canonical joint -> how to read it from the model:
#: ("anchor", joint) | ("mid_anchor", joint_a, joint_b) | ("site", site) |
#: ("toe", body) front-bottom edge of the body's largest box geom |
#: ("body_up", body, dz) body origin + dz along its z axis | ("ahead", canonical, body, dx)
KEYPOINTS: dict[str, tuple] = {
    "pelvis": ("mid_anchor", "l_hip_pitch", "r_hip_pitch"),
    "chest": ("mid_anchor", "l_sho_pitch", "r_sho_pitch"),
    "neck": ("anchor", "head_pan"),
    "head": ("body_up", "head_tilt_link", 0.035),
    "nose": ("ahead", "head", "head_tilt_link", 0.04),
    "l_shoulder": ("anchor", "l_sho_roll"),
    "l_elbow": ("anchor", "l_el"),
    "l_wrist": ("site", "l_hand"),
    "r_shoulder": ("anchor", "r_sho_roll"),
    "r_elbow": ("anchor", "r_el"),
    "r_wrist": ("site", "r_hand"),
    "l_hip": ("anchor", "l_hip_pitch"),
    "l_knee": ("anchor", "l_knee"),
    "l_ankle": ("anchor", "l_ank_pitch"),
    "l_toe": ("toe", "l_ank_roll_link"),
    "r_hip": ("anchor", "r_hip_pitch"),
    "r_knee": ("anchor", "r_knee"),
    "r_ankle": ("anchor", "r_ank_pitch"),
    "r_toe": ("toe", "r_ank_roll_link"),
}


@dataclass(frozen=True, eq=False)
class RobotPoses:
    """Robot keypoints on the canonical skeleton. positions_m: (T, 19, 3) float32, world
    frame (Z up), metres, robot scale; frame t at t / fps s of the dance."""

    positions_m: np.ndarray
    fps: float
    source: str          # "sim" | "trajectory"


def _load_model(mjcf_path):
    import mujoco

    try:
        return mujoco.MjModel.from_xml_path(str(mjcf_path))
    except Exception as e:  # noqa: BLE001 - mujoco raises ValueError with the parser message
        raise SimulationError(f"cannot load the robot model {mjcf_path}: {e}; check the profile's mjcf") from None


class _Reader:
    def __init__(self, model):
        import mujoco

        self.mj = mujoco
        self.m = model
        self.d = mujoco.MjData(model)
        self.ops = []
        for name in JOINT_NAMES:
            self.ops.append(self._compile(name, KEYPOINTS[name]))

    def _id(self, objtype, name: str) -> int:
        i = self.mj.mj_name2id(self.m, objtype, name)
        if i < 0:
            kind = {self.mj.mjtObj.mjOBJ_JOINT: "joint", self.mj.mjtObj.mjOBJ_SITE: "site",
                    self.mj.mjtObj.mjOBJ_BODY: "body"}[objtype]
            raise SimulationError(
                f"robot model has no {kind} {name!r}, needed for the evaluation keypoints "
                f"(robodance.eval.robot_fk.KEYPOINTS); name it so in the MJCF or extend KEYPOINTS")
        return i

    def _compile(self, name: str, spec: tuple):
        J, S, Bo = self.mj.mjtObj.mjOBJ_JOINT, self.mj.mjtObj.mjOBJ_SITE, self.mj.mjtObj.mjOBJ_BODY
        kind = spec[0]
        if kind == "anchor":
            j = self._id(J, spec[1])
            return lambda d: d.xanchor[j].copy()
        if kind == "mid_anchor":
            a, b = self._id(J, spec[1]), self._id(J, spec[2])
            return lambda d: 0.5 * (d.xanchor[a] + d.xanchor[b])
        if kind == "site":
            s = self._id(S, spec[1])
            return lambda d: d.site_xpos[s].copy()
        if kind == "body_up":
            bid, dz = self._id(Bo, spec[1]), float(spec[2])
            return lambda d: d.xpos[bid] + d.xmat[bid].reshape(3, 3)[:, 2] * dz
        if kind == "ahead":
            src = JOINT_NAMES.index(spec[1])
            bid, dx = self._id(Bo, spec[2]), float(spec[3])
            return lambda d, _s=src: ("ahead", _s, bid, dx)
        if kind == "toe":
            bid = self._id(Bo, spec[1])
            geoms = [g for g in range(self.m.ngeom)
                     if self.m.geom_bodyid[g] == bid and self.m.geom_type[g] == self.mj.mjtGeom.mjGEOM_BOX]
            if not geoms:
                raise SimulationError(f"body {spec[1]!r} has no box geom to place the toe keypoint on")
            g = max(geoms, key=lambda k: self.m.geom_size[k][0])
            local = self.m.geom_pos[g] + np.array([self.m.geom_size[g][0], 0.0, -self.m.geom_size[g][2]])
            return lambda d: d.xpos[bid] + d.xmat[bid].reshape(3, 3) @ local
        raise SimulationError(f"unknown keypoint rule {kind!r} for {name}")

    def keypoints(self, qpos: np.ndarray) -> np.ndarray:
        """(K, nq) qpos rows -> (K, 19, 3) keypoints."""
        out = np.zeros((qpos.shape[0], len(JOINT_NAMES), 3))
        for k in range(qpos.shape[0]):
            self.d.qpos[:] = qpos[k]
            self.mj.mj_kinematics(self.m, self.d)
            deferred = []
            for i, op in enumerate(self.ops):
                v = op(self.d)
                if isinstance(v, tuple):
                    deferred.append((i, v))
                else:
                    out[k, i] = v
            for i, (_, src, bid, dx) in deferred:
                out[k, i] = out[k, src] + self.d.xmat[bid].reshape(3, 3)[:, 0] * dx
        return out


def _qpos_addresses(model, joint_names) -> np.ndarray:
    import mujoco

    adr = []
    for n in joint_names:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)
        if j < 0:
            raise SimulationError(f"robot model has no joint {n!r} from the trajectory; profile and MJCF disagree")
        adr.append(int(model.jnt_qposadr[j]))
    return np.asarray(adr)


def robot_poses_from_qpos(qpos: np.ndarray, *, mjcf_path, fps: float, source: str = "sim") -> RobotPoses:
    """FK keypoints of a (K, nq) qpos history sampled at ``fps``."""
    model = _load_model(mjcf_path)
    q = np.asarray(qpos, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != model.nq:
        raise SimulationError(f"qpos history must be (K, {model.nq}) for {mjcf_path}, got {q.shape}")
    return RobotPoses(_Reader(model).keypoints(q).astype(np.float32), float(fps), source)


def robot_poses_from_sim(sim, *, max_frames: int | None = None) -> RobotPoses:
    """FK keypoints of a SimResult's playback (the rows after the settle/ramp pre-roll).

    sim: robodance.sim.simulate.SimResult. Frame t is the state at the end of control
    tick t of the dance, at ``sim.rate_hz``.
    """
    n = int(sim.times_s.shape[0])
    q = np.asarray(sim.qpos)[int(sim.n_preroll): int(sim.n_preroll) + n]
    if max_frames is not None:
        q = q[:max_frames]
    if q.shape[0] < 2:
        raise SimulationError(f"simulation recorded {q.shape[0]} playback states; nothing to evaluate")
    return robot_poses_from_qpos(q, mjcf_path=sim.mjcf_path, fps=float(sim.rate_hz), source="sim")


def robot_poses_from_trajectory(traj, profile) -> RobotPoses:
    """FK keypoints of a JointTrajectory with the base held in the model's stand pose.

    traj: robodance.types.JointTrajectory; profile: RobotProfile (for the MJCF). The
    base pose is the "stand" keyframe's when the model has one, else qpos0; the
    keypoints are shifted so the lowest first-frame toe/ankle sits at z = 0.
    """
    import mujoco

    model = _load_model(profile.mjcf_path())
    base = model.qpos0.copy()
    k = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "stand")
    if k >= 0:
        base = model.key_qpos[k].copy()
    adr = _qpos_addresses(model, traj.joint_names)
    q = np.repeat(base[None], traj.n_frames, axis=0)
    q[:, adr] = np.asarray(traj.positions_rad, dtype=np.float64)
    kp = _Reader(model).keypoints(q)
    feet = [JOINT_NAMES.index(n) for n in ("l_ankle", "l_toe", "r_ankle", "r_toe")]
    kp[..., 2] -= kp[0, feet, 2].min()
    return RobotPoses(kp.astype(np.float32), float(traj.rate_hz), "trajectory")


def standing_height_m(positions_m: np.ndarray) -> float:
    """Height of the first frame: highest keypoint minus lowest, metres."""
    p = np.asarray(positions_m)
    return float(p[0, :, 2].max() - p[0, :, 2].min())


def scale_to_height(positions_m: np.ndarray, *, height_m: float) -> np.ndarray:
    """(T, J, 3) scaled uniformly about the first-frame floor point under the pelvis so
    the first frame stands ``height_m`` tall. Returns float64."""
    p = np.asarray(positions_m, dtype=np.float64)
    h = standing_height_m(p)
    if not h > 1e-6:
        raise SimulationError("robot keypoints have zero height; cannot scale them to the human")
    origin = np.array([p[0, 0, 0], p[0, 0, 1], p[0, :, 2].min()])
    return (p - origin) * (height_m / h) + origin
