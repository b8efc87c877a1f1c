"""The dry-run report: trajectory checks, motion range, simulation checks -> verdict.

A dance is streamed only when the verdict is PASS or WARN (DESIGN.md §4). The
report's JSON form is what ``robodance check --json`` prints and ``play --out``
writes as report.json.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from robodance.robot.profile import RobotProfile
from robodance.types import Check, JointTrajectory, LimitReport, worst_status

#: A dance must sweep at least this fraction of each arm joint's usable range (mean over the arm joints).
MIN_ARM_RANGE_FRACTION = 0.5
#: Below this song length a dance rarely sweeps MIN_ARM_RANGE_FRACTION (2-6 s songs fail it), s.
SHORT_SONG_S = 10.0
#: A bar "moves" when some joint travels at least this far (rad, peak-to-peak) within it.
MIN_BAR_MOTION_RAD = 0.15
#: Beat lag above which the limit enforcement is a warning (s).
MAX_BEAT_LAG_WARN_S = 0.05
#: A motion accent (a minimum of the joints' summed speed, 50 ms Gaussian smoothing) is "on" a beat within this (s).
ACCENT_TOLERANCE_S = 0.05
#: Summed joint speeds closer than this (rad/s) are equal when finding accents (a still hold is one plateau).
ACCENT_SPEED_NOISE_RAD_S = 1e-5
#: The streamed dance must keep at least this share of the planned dance's accents on beats (WARN below).
#: Session 11, cc-recordings, both robots: 0.63-0.86 once shrunk moves stopped on their beats; 0.20-0.59
#: before, when the robot's stops came 40-60 ms late and the report still said the beat times were kept.
MIN_ACCENTS_KEPT = 0.5


def accents_on_beats(traj: JointTrajectory, beats_s: np.ndarray, *, tolerance_s: float = ACCENT_TOLERANCE_S
                     ) -> np.ndarray:
    """(B,) bool: beats with a motion accent of ``traj`` within ``tolerance_s``.

    A motion accent is a local minimum of the summed |joint velocity| smoothed by a 50 ms Gaussian:
    where the dance stops or turns (the kinematic beat of the eval's Bailando BAS, in joint space). A
    still stretch is one plateau, as the eval's kinematic beats take it (speed steps below
    ACCENT_SPEED_NOISE_RAD_S are no change: rounding noise in a hold made hundreds of "accents": review).
    """
    from scipy.ndimage import gaussian_filter1d

    from robodance.eval.beats import plateau_minima

    beats = np.asarray(beats_s, dtype=np.float64)
    q = np.asarray(traj.positions_rad, dtype=np.float64)
    if q.shape[0] < 4 or beats.size == 0:
        return np.zeros(beats.size, dtype=bool)
    r = float(traj.rate_hz)
    speed = gaussian_filter1d(np.abs(np.diff(q, axis=0)).sum(axis=1) * r, 0.05 * r)
    i = plateau_minima(speed, atol=ACCENT_SPEED_NOISE_RAD_S)
    if i.size == 0:
        return np.zeros(beats.size, dtype=bool)
    t = (i + 0.5) / r + float(traj.t0_s)
    return np.abs(beats[:, None] - t[None, :]).min(axis=1) <= tolerance_s


@dataclass(frozen=True, eq=False)
class CheckReport:
    verdict: str
    checks: tuple[Check, ...]
    timings_s: dict[str, float]
    duration_s: float
    motion_range: dict[str, float] = field(default_factory=dict)
    extra: dict[str, object] = field(default_factory=dict)

    def to_json(self) -> dict:
        def num(v):
            if isinstance(v, float) and not math.isfinite(v):
                return str(v)
            return v

        return {
            "verdict": self.verdict,
            "checks": [
                {"name": c.name, "status": c.status, "value": num(c.value), "limit": num(c.limit),
                 "bound": c.bound, **({"detail": c.detail} if c.detail else {})}
                for c in self.checks
            ],
            "timings_s": {k: round(v, 4) for k, v in self.timings_s.items()},
            "duration_s": round(self.duration_s, 3),
            "motion_range": {k: round(v, 3) for k, v in self.motion_range.items()},
            **self.extra,
        }


def verdict(checks: list[Check] | tuple[Check, ...]) -> str:
    return worst_status(checks)


def motion_range(traj: JointTrajectory, profile: RobotProfile) -> dict[str, float]:
    """{group: mean fraction of the usable range swept over the song}; the usable range
    is each joint's range less the margin the limits stage keeps (robot.limits)."""
    from robodance.robot.limits import LimitConfig, joint_groups_range

    return joint_groups_range(traj, profile, margin_rad=LimitConfig().margin_rad)


def bar_motion(traj: JointTrajectory, downbeats_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((n_bars,) bar start times s, (n_bars,) peak-to-peak travel (rad) of the most-moving joint in
    each bar), over the bars with at least two samples."""
    t = traj.times_s
    q = traj.positions_rad
    edges = np.asarray(downbeats_s, dtype=np.float64)
    starts, out = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (t >= a) & (t < b)
        if m.sum() < 2:
            continue
        starts.append(float(a))
        out.append(float((q[m].max(axis=0) - q[m].min(axis=0)).max()))
    return np.array(starts), np.array(out)


def trajectory_checks(traj: JointTrajectory, profile: RobotProfile, *, limit_report: LimitReport,
                      downbeats_s: np.ndarray, ranges: dict[str, float] | None = None) -> list[Check]:
    """Static and kinematic checks of the trajectory that would be streamed
    (``ranges``: :func:`motion_range` of ``traj`` when the caller has it already)."""
    q = traj.positions_rad
    checks: list[Check] = []
    finite = bool(np.all(np.isfinite(q)))
    checks.append(Check("finite", "PASS" if finite else "FAIL", int(np.count_nonzero(~np.isfinite(q))), 0,
                        "NaN/Inf samples in the joint trajectory"))
    if not finite:
        return checks
    lo = np.array([j.min_rad for j in profile.joints])
    hi = np.array([j.max_rad for j in profile.joints])
    over = float(max(0.0, (q - hi).max(), (lo - q).max()))
    checks.append(Check.measured("position_limits", "PASS" if over <= 1e-9 else "FAIL", over, 0.0,
                                 "largest excursion beyond a joint's range (rad)", digits=6))
    dt = 1.0 / traj.rate_hz
    v = np.diff(q, axis=0) / dt
    a = np.diff(q, n=2, axis=0) / dt**2
    vmax = np.array([j.max_velocity_rad_s for j in profile.joints])
    amax = np.array([j.max_acceleration_rad_s2 for j in profile.joints])
    vr = float((np.abs(v) / vmax).max()) if len(v) else 0.0
    ar = float((np.abs(a) / amax).max()) if len(a) else 0.0
    checks.append(Check.measured("velocity_limits", "PASS" if vr <= 1.0 + 1e-6 else "FAIL", vr, 1.0,
                                 "peak |joint velocity| / limit", digits=3))
    checks.append(Check.measured("acceleration_limits",
                                 "PASS" if ar <= 1.0 + 1e-6 else ("WARN" if ar <= 1.25 else "FAIL"), ar, 1.0,
                                 "peak |joint acceleration| / limit", digits=3))
    # last-resort clamps add lag; clamp_position only pulls a keyframe inside the margin
    n_clamp = sum(1 for c in limit_report.changes if c.kind in ("clamp_velocity", "clamp_acceleration"))
    n_shrink = sum(1 for c in limit_report.changes if c.kind == "shrink")
    n_retime = sum(1 for c in limit_report.changes if c.kind == "retime")
    lag = float(limit_report.max_lag_s)
    checks.append(Check.measured("beat_lag_s", "PASS" if lag <= MAX_BEAT_LAG_WARN_S else "WARN", lag,
                                 MAX_BEAT_LAG_WARN_S,
                                 f"limits: {n_shrink} segments shrunk, {n_retime} retimed, {n_clamp} last-resort "
                                 "clamps"))
    rng = motion_range(traj, profile) if ranges is None else ranges
    if "arms" in rng:
        ok = rng["arms"] >= MIN_ARM_RANGE_FRACTION
        detail = "mean fraction of the arm joints' usable range swept over the song"
        song_s = (traj.n_frames - 1) / traj.rate_hz
        if not ok and song_s < SHORT_SONG_S:
            detail += f"; the song is only {song_s:.1f} s, too short for the arms to sweep half their range"
        checks.append(Check.measured("arm_range_fraction", "PASS" if ok else "FAIL", rng["arms"],
                                     MIN_ARM_RANGE_FRACTION, detail, bound="min", digits=3))
    bar_starts, bars = bar_motion(traj, downbeats_s)
    if bars.size:
        still = bars < MIN_BAR_MOTION_RAD
        where = (f"; the first starts at t = {bar_starts[np.argmax(still)]:.2f} s" if still.any() else "")
        checks.append(Check("bars_without_motion", "PASS" if not still.any() else "FAIL", int(still.sum()), 0,
                            f"bars (of {bars.size}) where no joint travels {MIN_BAR_MOTION_RAD} rad{where}"))
    return checks


def build_report(dance, sim_result=None) -> CheckReport:
    """Combine trajectory checks and (optionally) simulation checks into a CheckReport."""
    ranges = motion_range(dance.trajectory, dance.profile)
    checks = trajectory_checks(dance.trajectory, dance.profile, limit_report=dance.limit_report,
                               downbeats_s=dance.choreography.downbeats_s, ranges=ranges)
    beats = np.asarray(dance.choreography.beats_s, dtype=np.float64)
    lag = next((i for i, c in enumerate(checks) if c.name == "beat_lag_s"), None)
    planned = accents_on_beats(dance.raw_trajectory, beats) if lag is not None else np.zeros(0, dtype=bool)
    if planned.sum() >= 4:          # (no beat_lag_s: a non-finite trajectory, which fails on its own)
        # the limits may keep every beat's time and still move the robot's stops off it
        kept = float((planned & accents_on_beats(dance.trajectory, beats)).sum() / planned.sum())
        checks.insert(lag + 1, Check.measured(
            "beat_accents_kept", "PASS" if kept >= MIN_ACCENTS_KEPT else "WARN", kept, MIN_ACCENTS_KEPT,
            f"share of the retargeted dance's motion accents on beats ({int(planned.sum())} of {beats.size} beats, "
            f"within {ACCENT_TOLERANCE_S * 1000:.0f} ms) that the streamed trajectory keeps (after the collision "
            "repair and the limits)", bound="min", digits=3))
    extra: dict[str, object] = {
        "robot": dance.profile.name,
        "seed": dance.seed,
        "song": str(dance.song_path) if dance.song_path else "built-in demo song",
        "tempo_bpm": round(float(dance.analysis.tempo_bpm), 2),
        "n_beats": int(len(dance.analysis.beats_s)),
    }
    src = getattr(dance.choreography, "beat_source", "analysis")
    if src != "analysis":
        # the song gave no beat grid: say so where the user looks (it was only a log line, and a
        # constant hum danced a full routine on a made-up grid with every check PASS)
        grid = dance.choreography.beats_s
        what = (f"a steady grid at the song's tempo estimate ({60.0 / np.median(np.diff(grid)):.0f} bpm)"
                if src == "tempo" and len(grid) >= 2 else "no grid: the robot only sways")
        # no numeric limit: the grid decides on the beats left after cleaning, not on this count
        checks.insert(0, Check("beats_found", "WARN", int(len(dance.analysis.beats_s)), None,
                               f"the song has no steady beat; the dance follows {what}"))
        # without a beat the idle sway (or a fallback grid with no beats in the song's silences) is what
        # the robot should do, not a dance that failed to move: the range check warns, beside beats_found
        why = ("the robot only sways (no beat grid), which is not meant to sweep the arms" if src == "none" else
               "a fallback dance on a made-up grid, without beats in the song's quiet passages")
        checks = [replace(c, status="WARN", detail=f"{c.detail}; {why}")
                  if c.name == "arm_range_fraction" and c.status == "FAIL" else c for c in checks]
    extra["beat_source"] = src
    extra["choreography"] = dance.choreography.options.ablation()
    srm_said = [n for n in dance.choreography.notes if n.startswith("seam srm:")]
    if srm_said:
        extra["choreography"]["srm"] = srm_said[0].removeprefix("seam srm: ")   # what the SRM did
    extra["profile"] = dance.profile.source
    extra["model"] = str(dance.profile.mjcf_path())     # which MJCF was simulated (a user's, or a built-in)
    if sim_result is not None:
        checks.extend(sim_result.checks)
        rtf = getattr(sim_result, "realtime_factor", None)
        if rtf is not None:
            extra["sim_realtime_factor"] = round(float(rtf), 1)
        if getattr(sim_result, "torque_note", ""):
            extra["torque_limits"] = sim_result.torque_note   # the servos' stall torque against the model's
    return CheckReport(
        verdict=verdict(checks), checks=tuple(checks), timings_s=dict(dance.timings_s),
        duration_s=float(dance.analysis.duration_s), motion_range=ranges,
        extra=extra,
    )
