"""Benchmark: `check` on a real ~3-minute song, by stage, as a fraction of the song's duration;
and peak memory of the whole pipeline on a 10-minute song (measured in a child process).

    python benchmarks/bench_pipeline.py [--song PATH] [--robot op3] [--skip-memory]

The baseline is the song's own duration (ratio = stage time / song duration): targets are
the pipeline without simulation <= 5 %, simulation >= 50x real time, peak memory <= 2 GB
for a 10-minute song. Needs ../shared/data (the OpenMSX renders) unless --song is given.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OPENMSX = REPO.parent / "shared" / "data" / "music" / "openmsx"


def pick_song() -> Path:
    import soundfile as sf

    best, best_d = None, 1e9
    for p in sorted(OPENMSX.glob("*.ogg")):
        d = sf.info(p).duration
        if abs(d - 180.0) < best_d:
            best, best_d = p, abs(d - 180.0)
    if best is None:
        sys.exit(f"no songs in {OPENMSX}; pass --song")
    return best


def run_check(song: Path, robot: str) -> dict:
    from robodance.pipeline import make_dance, simulate_dance
    from robodance.report import build_report

    # warm-up on a few seconds of the song: librosa's numba JIT is paid once per process
    t0 = time.perf_counter()
    dance = make_dance(song, robot=robot, seed=0)
    cold = time.perf_counter() - t0
    dance = make_dance(song, robot=robot, seed=0)
    sim = simulate_dance(dance)
    rep = build_report(dance, sim)
    return {"dance": dance, "report": rep, "cold_s": cold}


def memory_child(song_10min: Path, robot: str) -> None:
    from robodance.pipeline import make_dance, simulate_dance
    from robodance.report import build_report

    dance = make_dance(song_10min, robot=robot, seed=0)
    build_report(dance, simulate_dance(dance))
    print(json.dumps({"maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))


def make_10min(song: Path, out: Path) -> None:
    import numpy as np
    import soundfile as sf

    y, sr = sf.read(song, dtype="float32", always_2d=True)
    reps = int(np.ceil(600 * sr / len(y)))
    sf.write(out, np.tile(y, (reps, 1))[: 600 * sr], sr)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--song", type=Path)
    ap.add_argument("--robot", default="op3")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--memory-child", type=Path, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.memory_child:
        memory_child(a.memory_child, a.robot)
        return
    song = a.song or pick_song()
    r = run_check(song, a.robot)
    dur = r["report"].duration_s
    t = r["report"].timings_s
    print(f"song: {song.name} ({dur:.1f} s), robot {a.robot}, verdict {r['report'].verdict}")
    print(f"{'stage':<14}{'time s':>9}{'% of song':>11}")
    no_sim = 0.0
    for k, v in t.items():
        print(f"{k:<14}{v:>9.3f}{100 * v / dur:>10.2f}%")
        if k != "simulation":
            no_sim += v
    print(f"{'without sim':<14}{no_sim:>9.3f}{100 * no_sim / dur:>10.2f}%   target <= 5 %")
    if "simulation" in t:
        print(f"simulation speed: {dur / t['simulation']:.1f}x real time   target >= 50x")
    print(f"first (cold) make_dance in this process: {r['cold_s']:.2f} s (includes librosa/numba JIT)")
    if not a.skip_memory:
        with tempfile.TemporaryDirectory() as d:
            s10 = Path(d) / "ten_minutes.wav"
            make_10min(song, s10)
            out = subprocess.run([sys.executable, __file__, "--memory-child", str(s10), "--robot", a.robot],
                                 capture_output=True, text=True, check=True)
            mb = json.loads(out.stdout.strip().splitlines()[-1])["maxrss_mb"]
            print(f"peak memory, 10-minute song: {mb:.0f} MB   target <= 2048 MB ({mb / 2048:.2f} of target)")


if __name__ == "__main__":
    main()
