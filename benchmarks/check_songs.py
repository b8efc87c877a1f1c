"""Run the dry run (`check`) on real songs for every built-in robot and tabulate verdicts.

    python benchmarks/check_songs.py [--robots op3 sts_kit] [--limit N] [--seed 0]

Uses ../shared/data/music/{openmsx,cc-recordings}. Prints one row per song and robot:
verdict, the non-PASS checks, arm range swept, and the stage times as a fraction of the
song's duration; then the PASS/WARN/FAIL counts.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MUSIC = REPO.parent / "shared" / "data" / "music"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=None)
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    songs = sorted((MUSIC / "openmsx").glob("*.ogg")) + sorted((MUSIC / "cc-recordings").glob("*.ogg"))
    if not songs:
        print(f"skipped: no songs under {MUSIC}")
        return
    songs = songs[: a.limit] if a.limit else songs
    from robodance.errors import RobodanceError
    from robodance.pipeline import analyze_song, make_dance, simulate_dance
    from robodance.report import build_report
    from robodance.robot.profile import builtin_profiles

    robots = a.robots or builtin_profiles()
    counts: Counter = Counter()
    for song in songs:
        try:
            _, _, analysis = analyze_song(song)
        except RobodanceError as e:
            print(f"{song.stem[:28]:<28} analysis refused: {e}")
            counts["refused"] += 1
            continue
        for robot in robots:
            t0 = time.perf_counter()
            dance = make_dance(song, robot=robot, seed=a.seed, analysis=analysis)
            rep = build_report(dance, simulate_dance(dance))
            wall = time.perf_counter() - t0
            bad = [f"{c.name}={c.value}" for c in rep.checks if c.status != "PASS"]
            counts[rep.verdict] += 1
            print(f"{song.stem[:28]:<28} {robot:<8} {rep.verdict:<5} arms {rep.motion_range.get('arms', 0):.2f} "
                  f"{rep.duration_s:6.1f}s wall {wall / rep.duration_s:6.1%}  {' '.join(bad)}", flush=True)
    print(dict(counts))
    sys.exit(0)


if __name__ == "__main__":
    main()
