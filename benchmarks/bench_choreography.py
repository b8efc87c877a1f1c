"""Benchmark: choreograph() on a ~3-minute song, as a fraction of the song's duration.

    python benchmarks/bench_choreography.py [--fps 50] [--repeats 5] [--quality]

Beats: the exact beat/downbeat annotations of the OpenMSX song closest to 180 s when
../shared/data is present (real tempo maps), else a synthetic 180 s song whose tempo
drifts 100 -> 140 bpm. Moves: robodance.motion.library.load_library() when it exists,
else 24 synthetic moves. Baselines measured in the same run: the song's duration
(target: choreography well under 1 % of it) and the bare cost of sampling one move
over every output frame (how much the planning/warping/blending adds on top).

--quality also prints the Beat Hit Rate (robodance.eval.beats, +-0.1 s) over all 31
OpenMSX tempo maps for beat_align on/off, and against the music beats shifted by half a
beat (the control: a dance that ignores the beat scores about the same on both).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from robodance.choreography import ChoreographyOptions, choreograph
from robodance.choreography.warp import sample_move
from robodance.motion.skeleton import N_JOINTS
from robodance.types import Move, MusicAnalysis

REPO = Path(__file__).resolve().parents[1]
OPENMSX = REPO.parent / "shared" / "data" / "music" / "openmsx"
FRAME_RATE_HZ = 43.066  # librosa's 22.05 kHz / hop 512


def song_beats() -> tuple[str, float, np.ndarray, np.ndarray]:
    files = sorted(OPENMSX.glob("*.beats.txt")) if OPENMSX.is_dir() else []
    best = None
    for f in files:
        b = np.loadtxt(f, ndmin=1)
        if b.size > 8 and (best is None or abs(b[-1] - 180) < abs(best[1][-1] - 180)):
            best = (f, b)
    if best is not None:
        f, b = best
        d = np.loadtxt(str(f).replace(".beats.txt", ".downbeats.txt"), ndmin=1)
        return f.name.replace(".beats.txt", ""), float(b[-1] + 1.0), b, d
    beats, t = [], 0.5
    while t < 180.0:
        beats.append(t)
        t += 60.0 / (100.0 + 40.0 * t / 180.0)
    b = np.asarray(beats)
    return "synthetic-drift", 180.5, b, b[::4]


def analysis_for(beats: np.ndarray, downbeats: np.ndarray, duration_s: float) -> MusicAnalysis:
    f = int(math.ceil(duration_s * FRAME_RATE_HZ))
    t = np.arange(f) / FRAME_RATE_HZ
    rng = np.random.default_rng(0)
    loud = 0.5 + 0.4 * np.sin(2 * np.pi * t / 60.0)
    onset = (rng.random(f) * 0.2 + np.interp(t, beats, np.ones_like(beats))) * loud
    z = lambda *s: np.zeros(s, dtype=np.float32)  # noqa: E731
    return MusicAnalysis(duration_s=duration_s, sample_rate_hz=22050, tempo_bpm=120.0, beats_s=beats,
                         downbeats_s=downbeats, beats_per_bar=4, frame_rate_hz=FRAME_RATE_HZ,
                         onset_strength=onset.astype(np.float32), spectral_flux=z(f),
                         rms=(0.1 * loud).astype(np.float32), mfcc=z(13, f), mel=z(64, f), chroma=z(12, f))


def library() -> tuple[str, list[Move]]:
    try:
        from robodance.motion.library import load_library
        return "built-in", list(load_library())
    except ImportError:
        pass
    rng = np.random.default_rng(1)
    base = rng.normal(scale=0.3, size=(N_JOINTS, 3)).astype(np.float32)
    moves = []
    for i in range(24):
        tempo, n_beats, fps = (90.0, 100.0, 120.0, 128.0)[i % 4], (2, 4, 8)[i % 3], 60.0
        n = round(n_beats * 60.0 / tempo * fps) + 1
        env = np.sin(np.linspace(0, np.pi, n))[:, None, None]
        pos = base + 0.1 * env * np.sin(np.linspace(0, 2 * np.pi * n_beats, n))[:, None, None] * rng.normal(size=(1, N_JOINTS, 3))
        moves.append(Move(f"m{i}", 1 + i % 3, tempo, n_beats, fps, pos.astype(np.float32)))
    return "synthetic", moves


def best_of(fn, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def quality(lib: list[Move], fps: float) -> None:
    from robodance.eval.beats import beat_hit_rate, shift_beats

    files = sorted(OPENMSX.glob("*.beats.txt")) if OPENMSX.is_dir() else []
    if not files:
        print(f"--quality needs the OpenMSX annotations in {OPENMSX}; skipped")
        return
    rows = {"aligned, blend": [], "aligned, no seams": [], "unaligned": [], "aligned vs half-beat shift": []}
    for f in files:
        b = np.loadtxt(f, ndmin=1)
        d = np.loadtxt(str(f).replace(".beats.txt", ".downbeats.txt"), ndmin=1)
        song = analysis_for(b, d, float(b[-1] + 1.0))
        for key, opts in (("aligned, blend", ChoreographyOptions()), ("aligned, no seams", ChoreographyOptions(seam="none")),
                          ("unaligned", ChoreographyOptions(beat_align=False))):
            ch = choreograph(song, lib, seed=0, fps=fps, options=opts)
            rows[key].append(beat_hit_rate(ch.poses.positions_m, b, fps=fps).hit_rate)
            if key == "aligned, blend":
                rows["aligned vs half-beat shift"].append(
                    beat_hit_rate(ch.poses.positions_m, shift_beats(b), fps=fps).hit_rate)
    for key, v in rows.items():
        print(f"beat hit rate (+-0.1 s) {key:28s} {np.nanmean(v):.3f}  (mean of {len(v)} songs)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fps", type=float, default=50.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quality", action="store_true", help="also measure beat hit rate on the OpenMSX tempo maps")
    args = ap.parse_args()
    name, dur, beats, down = song_beats()
    song = analysis_for(beats, down, dur)
    lib_name, lib = library()
    n_frames = math.ceil(dur * args.fps)
    print(f"song {name}: {dur:.1f} s, {beats.size} beats; library {lib_name}: {len(lib)} moves; "
          f"{n_frames} frames at {args.fps:g} fps")

    tau = (np.arange(n_frames) / args.fps) % ((lib[0].positions_m.shape[0] - 1) / lib[0].fps)
    base = best_of(lambda: sample_move(lib[0], tau), args.repeats)
    print(f"baseline: sample one move at every frame  {base * 1e3:8.2f} ms")
    for label, opts in [("rule, blend, aligned", ChoreographyOptions()),
                        ("rule, no seams", ChoreographyOptions(seam="none")),
                        ("rule, unaligned", ChoreographyOptions(beat_align=False))]:
        el = best_of(lambda: choreograph(song, lib, seed=0, fps=args.fps, options=opts), args.repeats)
        print(f"{label:22s} {el * 1e3:8.2f} ms   {el / dur:.2e} x song duration   "
              f"{el / base:6.1f} x baseline")
    ch = choreograph(song, lib, seed=0, fps=args.fps)
    kinds = [s.kind for s in ch.segments]
    warps = np.asarray([s.time_warp for s in ch.segments if s.kind == "move"])
    print(f"segments: {kinds.count('move')} moves, {kinds.count('hold')} holds; "
          f"time_warp median {np.median(warps):.3f}, range {warps.min():.3f}-{warps.max():.3f}")
    if args.quality:
        quality(lib, args.fps)


if __name__ == "__main__":
    main()
