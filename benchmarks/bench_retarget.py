"""Retargeting and limit-enforcement benchmark, with baselines measured in the same run.

A long dance (default 10 minutes at 60 fps) is built by chaining the built-in move
library (robodance.motion.library), each move on its own beat grid. Prints

* retarget throughput (frames/s) of the vectorised ``retarget`` (with and without the
  keypoint low-pass) against a per-frame Python loop over the same code path
  (``retarget_angles`` on one frame at a time, no low-pass), and the ratio;
* ``enforce_limits`` wall time for the whole song (beat strategy), its real-time factor,
  how many segments it shrank, and the naive per-tick clamp baseline
  (``strategy="clamp"``: robodance.robot.safety.safe_command on every tick) for time,
  peak lag and beats missed, in the same run.

    python benchmarks/bench_retarget.py [--minutes 10] [--fps 60] [--rate-hz 100] [--robot op3]
                                        [--loop-frames 3000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def build_dance(minutes: float, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(positions (T, 19, 3) float32, beats (B,) s): library moves chained until `minutes`."""
    from robodance.motion.library import load_library
    from robodance.motion.pose import resample
    from robodance.types import PoseSequence

    lib = load_library()
    total = int(minutes * 60 * fps)
    chunks, beats, t = [], [], 0.0
    n = 0
    k = 0
    while n < total:
        m = lib[k % len(lib)]
        k += 1
        seq = PoseSequence(m.positions_m, m.fps)
        if m.fps != fps:
            seq = resample(seq, fps=fps)
        p = seq.positions_m[:-1]                      # last frame = next move's first beat
        chunks.append(p)
        beats.extend(t + np.arange(m.n_beats) * m.beat_period_s)
        t += p.shape[0] / fps
        n += p.shape[0]
    pos = np.concatenate(chunks)[:total].astype(np.float32)
    b = np.array(beats)
    return pos, b[b < total / fps]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--fps", type=float, default=60.0)
    ap.add_argument("--rate-hz", type=float, default=100.0)
    ap.add_argument("--robot", default="op3")
    ap.add_argument("--loop-frames", type=int, default=3000, help="frames for the per-frame loop baseline")
    args = ap.parse_args()

    from robodance.robot.limits import LimitConfig, enforce_limits, joint_groups_range
    from robodance.robot.profile import load_profile
    from robodance.robot.retarget import RetargetConfig, default_human_reference, retarget, retarget_angles
    from robodance.types import PoseSequence

    prof = load_profile(args.robot)
    pos, beats = build_dance(args.minutes, args.fps)
    seq = PoseSequence(pos, args.fps)
    t_song = pos.shape[0] / args.fps
    print(f"dance: {pos.shape[0]} frames ({t_song / 60:.1f} min at {args.fps:g} fps), {beats.size} beats, "
          f"robot {prof.name} ({prof.n_joints} joints)")
    ref = default_human_reference()

    # --- retarget throughput --------------------------------------------------------
    retarget(PoseSequence(pos[:100], args.fps), prof, reference=ref)       # warm imports
    t = time.perf_counter()
    traj = retarget(seq, prof, reference=ref)
    t_vec = time.perf_counter() - t
    nofilt = RetargetConfig(lowpass_hz=None)
    t = time.perf_counter()
    retarget(seq, prof, config=nofilt, reference=ref)
    t_vec_nf = time.perf_counter() - t

    n_loop = min(args.loop_frames, pos.shape[0])
    stand = dict(zip(prof.joint_names, prof.stand_pose_rad))
    limits = {j.name: (j.min_rad, j.max_rad) for j in prof.joints}
    t = time.perf_counter()
    loop_rows = []
    for i in range(n_loop):
        q = retarget_angles(pos[i:i + 1], fps=args.fps, stand_rad=stand, limits_rad=limits, config=nofilt,
                            reference=ref)
        loop_rows.append([q[n][0] for n in prof.joint_names])
    t_loop = time.perf_counter() - t
    vec_rows = retarget(PoseSequence(pos[:n_loop], args.fps), prof, config=RetargetConfig(
        lowpass_hz=None, clip_to_limits=False), reference=ref).positions_rad
    # the loop holds the shoulder pitch per frame only; compare where both are defined
    agree = float(np.median(np.abs(np.array(loop_rows) - vec_rows)))
    fps_vec, fps_vec_nf, fps_loop = pos.shape[0] / t_vec, pos.shape[0] / t_vec_nf, n_loop / t_loop
    print("\nretarget throughput (frames/s)")
    print(f"  vectorised, low-pass on   {fps_vec:12,.0f}   ({t_vec * 1e3:.1f} ms for the song)")
    print(f"  vectorised, low-pass off  {fps_vec_nf:12,.0f}")
    print(f"  per-frame loop (baseline) {fps_loop:12,.0f}   ({n_loop} frames)")
    print(f"  ratio vectorised / loop   {fps_vec_nf / fps_loop:12.1f} x   (median |difference| {agree:.2e} rad)")

    # --- limits ---------------------------------------------------------------------
    t = time.perf_counter()
    out, rep = enforce_limits(traj, prof, beats_s=beats, rate_hz=args.rate_hz)
    t_lim = time.perf_counter() - t
    t = time.perf_counter()
    out_c, rep_c = enforce_limits(traj, prof, beats_s=beats, rate_hz=args.rate_hz,
                                  config=LimitConfig(strategy="clamp"))
    t_clamp = time.perf_counter() - t
    shrinks = [c for c in rep.changes if c.kind == "shrink"]
    clamps_c = [c for c in rep_c.changes if c.kind != "clamp_position"]
    vmax = np.array([j.max_velocity_rad_s for j in prof.joints])
    amax = np.array([j.max_acceleration_rad_s2 for j in prof.joints])

    def ratios(q: np.ndarray) -> tuple[float, float]:
        v = np.abs(np.diff(q, axis=0)).max(axis=0) * args.rate_hz / vmax
        a = np.abs(np.diff(q, n=2, axis=0)).max(axis=0) * args.rate_hz**2 / amax
        return float(v.max()), float(a.max())

    def tracking_rms(q_out: np.ndarray) -> float:
        tt = out.times_s[: q_out.shape[0]]
        src = traj.positions_rad
        ts = np.arange(src.shape[0]) / args.fps
        ref_q = np.stack([np.interp(tt, ts, src[:, j]) for j in range(src.shape[1])], axis=1)
        return float(np.sqrt(np.mean((q_out[: ref_q.shape[0]] - ref_q) ** 2)))

    vr, ar = ratios(out.positions_rad)
    vr_c, ar_c = ratios(out_c.positions_rad)
    print(f"\nenforce_limits at {args.rate_hz:g} Hz ({out.n_frames} ticks)")
    print(f"  beat strategy   {t_lim:8.3f} s  ({t_song / t_lim:7.0f} x real time)  peak v/limit {vr:.3f}, "
          f"a/limit {ar:.3f}, lag {rep.max_lag_s:.3f} s, {len(shrinks)} shrink runs, "
          f"rms vs input {tracking_rms(out.positions_rad):.3f} rad")
    print(f"  clamp baseline  {t_clamp:8.3f} s  ({t_song / t_clamp:7.0f} x real time)  peak v/limit {vr_c:.3f}, "
          f"a/limit {ar_c:.3f}, lag {rep_c.max_lag_s:.3f} s, {len(clamps_c)} clamp runs, "
          f"rms vs input {tracking_rms(out_c.positions_rad):.3f} rad")
    print(f"  ratio clamp / beat time {t_clamp / t_lim:.2f} x")
    rng = joint_groups_range(out, prof)
    print("  usable range swept: " + ", ".join(f"{g} {v:.2f}" for g, v in rng.items()))


if __name__ == "__main__":
    main()
