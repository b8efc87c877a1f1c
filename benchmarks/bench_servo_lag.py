"""How far ahead of the music to command each pose: the servos' lag, measured in simulation.

A position servo trails its goal (the simulated XM430 / STS3215 by 60-90 ms on a dance),
so a robot commanded on the beat reaches its poses late, and its motion beats land after
the music's. The profile's ``[bus] command_lead_ms`` makes the live stream and the
simulation command each pose that far ahead. This benchmark plays real songs' dances in
MuJoCo at a range of leads and prints, per lead, the tracking error of the simulated joints
against the planned trajectory *on its own times* (the lag shows up here), and the beat
metrics of the simulated robot (FK of the simulated qpos) next to those of the plan itself
(FK of the trajectory: what a lag-free robot would score). The lead with the smallest
tracking error is what the profile should carry.

    python benchmarks/bench_servo_lag.py [--robots op3 sts_kit] [--songs 6] [--leads 0 10 ... 120]

Songs: the first N of ../shared/data/music/openmsx/ (sorted). Needs that directory.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
MUSIC = ROOT.parent / "shared" / "data" / "music" / "openmsx"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["op3", "sts_kit"])
    ap.add_argument("--songs", type=int, default=6)
    ap.add_argument("--leads", type=int, nargs="+", default=list(range(0, 130, 10)), help="leads to try, ms")
    args = ap.parse_args(argv)

    from robodance.eval.beats import bas_bailando, bas_fact, beat_hit_rate
    from robodance.eval.robot_fk import robot_poses_from_sim, robot_poses_from_trajectory
    from robodance.pipeline import make_dance
    from robodance.sim.simulate import simulate

    songs = sorted(p for p in MUSIC.glob("*") if p.suffix in (".ogg", ".wav", ".mp3", ".flac"))[: args.songs]
    if not songs:
        print(f"no songs in {MUSIC}", file=sys.stderr)
        return 2

    def beat_scores(poses, beats):
        return (bas_bailando(poses.positions_m, beats, fps=poses.fps), bas_fact(poses.positions_m, beats, fps=poses.fps),
                beat_hit_rate(poses.positions_m, beats, fps=poses.fps).hit_rate)

    for robot in args.robots:
        t0 = time.perf_counter()
        rows = {lead: [] for lead in args.leads}
        plan = []
        profile = None
        for song in songs:
            d = make_dance(song, robot=robot)
            profile = d.profile
            beats = np.asarray(d.analysis.beats_s) - d.trajectory.t0_s
            q_plan = d.trajectory.positions_rad
            plan.append(beat_scores(robot_poses_from_trajectory(d.trajectory, d.profile), beats))
            for lead in args.leads:
                r = simulate(d.trajectory, d.profile, settle_s=1.0, lead_s=lead / 1000.0)
                # row k is the state at the end of tick k, i.e. at the time of plan sample k + 1
                err = r.joint_positions_rad[:-1] - q_plan[1:]
                rms = float(np.degrees(np.sqrt(np.mean(err ** 2))))
                rows[lead].append((rms, *beat_scores(robot_poses_from_sim(r), beats), r.verdict != "FAIL"))
        pl = np.nanmean(np.array(plan, float), axis=0)   # BAS and BHR are NaN for a song without beats
        print(f"\n{robot}: {len(songs)} songs, profile command_lead_ms = {1000 * profile.bus.command_lead_s:.0f} "
              f"({time.perf_counter() - t0:.0f} s)")
        print(f"{'lead ms':>8} {'track rms deg':>14} {'BAS Bail':>9} {'BAS FACT':>9} {'BHR':>7} {'sim ok':>7}")
        best = min(args.leads, key=lambda lead: np.mean([x[0] for x in rows[lead]]))
        for lead in args.leads:
            a = np.nanmean(np.array([x[:4] for x in rows[lead]], float), axis=0)
            ok = sum(x[4] for x in rows[lead])
            mark = "  <- least tracking error" if lead == best else ""
            print(f"{lead:8d} {a[0]:14.3f} {a[1]:9.3f} {a[2]:9.3f} {100 * a[3]:6.1f}% {ok:4d}/{len(songs)}{mark}")
        print(f"{'plan FK':>8} {'':14} {pl[0]:9.3f} {pl[1]:9.3f} {100 * pl[2]:6.1f}%   (the trajectory itself: no lag)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
