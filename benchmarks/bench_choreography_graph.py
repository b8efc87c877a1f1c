"""Benchmark: the "graph" choreography method (seed 002 §3.2.2) against "rule" on a 3-minute song.

    python benchmarks/bench_choreography_graph.py [--repeats 3] [--minutes 3]

Synthetic 120 bpm 4/4 song with onset pulses on the beats and a loudness ramp, the built-in
move library (46 moves), 60 fps output. Prints each method's wall time (planning, warping
and blending) and graph / rule as a ratio measured in the same run, plus the graph
planner's first (cold: per-move features computed) and later (cached) calls.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from robodance.choreography import ChoreographyOptions, choreograph
from robodance.choreography import graph as graph_mod
from robodance.motion.library import load_library
from robodance.types import MusicAnalysis

FRAME_RATE_HZ = 43.066


def song(minutes: float) -> MusicAnalysis:
    dur = 60.0 * minutes
    beats = np.arange(0.5, dur - 0.1, 0.5)
    f = int(np.ceil(dur * FRAME_RATE_HZ))
    t = np.arange(f) / FRAME_RATE_HZ
    loud = 0.3 + 0.7 * t / dur
    onset = np.full(f, 0.05)
    for b in beats:
        i = int(round(b * FRAME_RATE_HZ))
        onset[max(i - 2, 0):i + 3] += 1.0
    onset *= loud
    z = lambda *s: np.zeros(s, dtype=np.float32)
    return MusicAnalysis(duration_s=dur, sample_rate_hz=22050, tempo_bpm=120.0, beats_s=beats,
                         downbeats_s=beats[::4], beats_per_bar=4, frame_rate_hz=FRAME_RATE_HZ,
                         onset_strength=onset.astype(np.float32), spectral_flux=z(f),
                         rms=(0.1 * loud).astype(np.float32), mfcc=z(13, f), mel=z(64, f), chroma=z(12, f))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--minutes", type=float, default=3.0)
    args = ap.parse_args()
    lib = load_library()
    a = song(args.minutes)
    graph_mod._CACHE.clear()
    t0 = time.perf_counter()
    choreograph(a, lib, seed=0, fps=60.0, options=ChoreographyOptions(method="graph"))
    cold = time.perf_counter() - t0
    res = {}
    for method in ("rule", "graph"):
        ts = []
        for r in range(args.repeats):
            t0 = time.perf_counter()
            ch = choreograph(a, lib, seed=r, fps=60.0, options=ChoreographyOptions(method=method))
            ts.append(time.perf_counter() - t0)
        res[method] = min(ts)
        n = sum(s.kind == "move" for s in ch.segments)
        print(f"{method:5s}: {min(ts):.3f} s (best of {args.repeats}) for a {a.duration_s:.0f} s song, {n} moves")
    print(f"graph cold (features computed): {cold:.3f} s")
    print(f"ratio graph / rule: {res['graph'] / res['rule']:.2f}x; graph / song duration: "
          f"{res['graph'] / a.duration_s:.4f}")


if __name__ == "__main__":
    main()
