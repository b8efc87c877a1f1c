"""Simulation speed: a 3-minute arm dance on both built-in robots, as a multiple of real time.

    python benchmarks/bench_sim.py [--duration-s 180] [--rate-hz 100] [--repeat 1]

For each robot it measures, in the same process and on one core:
  * baseline: a bare ``mj_step`` loop over the same number of physics steps (ctrl set
    once per control tick from a precomputed array, nothing recorded);
  * safety only: ``safe_command`` once per control tick, no physics;
  * ``simulate()``: the full run (settle, ramp, playback, every tick through
    safe_command, recording and all checks).
and prints the real-time factors and the ratio simulate / baseline. Target: simulate
at >= 50x real time.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration-s", type=float, default=180.0)
    ap.add_argument("--rate-hz", type=float, default=100.0)
    ap.add_argument("--repeat", type=int, default=1, help="best of N runs")
    ap.add_argument("--robots", default="op3,sts_kit")
    args = ap.parse_args()

    import mujoco

    from robodance.robot.profile import load_profile
    from robodance.robot.safety import JointLimits, safe_command
    from robodance.sim.demo import arm_dance
    from robodance.sim.simulate import load_model, simulate

    settle_s = 1.0
    print(f"arm dance {args.duration_s:g} s at {args.rate_hz:g} Hz, settle {settle_s:g} s, best of {args.repeat}")
    print(f"{'robot':8s} {'timestep':>8s} {'bare mj_step':>13s} {'safety only':>12s} {'simulate':>10s} "
          f"{'sim/bare':>9s} {'verdict':>8s}")
    for name in args.robots.split(","):
        p = load_profile(name)
        traj = arm_dance(p, duration_s=args.duration_s, rate_hz=args.rate_hz)
        model = load_model(p)
        dt = 1.0 / args.rate_hz
        n_sub = int(round(dt / model.opt.timestep))

        sim_best = bare_best = safe_best = np.inf
        res = None
        for _ in range(args.repeat):
            res = simulate(traj, p, settle_s=settle_s)
            sim_best = min(sim_best, res.wall_time_s)
            # baseline: same ticks, same physics, nothing else
            data = mujoco.MjData(model)
            mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
            sched = res.commanded_rad
            act = np.array([model.actuator(j).id for j in p.joint_names])
            n_pre = res.n_preroll
            t = time.perf_counter()
            for k in range(n_pre):
                data.ctrl[act] = sched[0]
                mujoco.mj_step(model, data, nstep=n_sub)
            for k in range(sched.shape[0]):
                data.ctrl[act] = sched[k]
                mujoco.mj_step(model, data, nstep=n_sub)
            bare_best = min(bare_best, time.perf_counter() - t)
            # safety function alone, same number of ticks
            lim = JointLimits.from_profile(p)
            prev = np.array(p.stand_pose_rad)
            v = np.zeros(p.n_joints)
            goals = traj.positions_rad
            t = time.perf_counter()
            for k in range(n_pre + goals.shape[0]):
                sc = safe_command(goals[max(0, k - n_pre)], previous_rad=prev, previous_velocity_rad_s=v, dt_s=dt,
                                  limits=lim)
                prev, v = sc.command_rad, sc.velocity_rad_s
            safe_best = min(safe_best, time.perf_counter() - t)
        sim_s = res.sim_time_s
        print(f"{name:8s} {model.opt.timestep:8.4f} {sim_s / bare_best:12.1f}x {sim_s / safe_best:11.1f}x "
              f"{sim_s / sim_best:9.1f}x {bare_best / sim_best:9.2f} {res.verdict:>8s}")
        print(f"         wall: bare {bare_best:.2f} s, safe_command {safe_best:.2f} s "
              f"({1e6 * safe_best / (res.n_preroll + traj.n_frames):.0f} us/tick), simulate {sim_best:.2f} s "
              f"for {sim_s:.1f} s simulated")


if __name__ == "__main__":
    main()
