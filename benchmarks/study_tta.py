"""Study (session 9, not shipped): test-time augmentation of the learned tracker's activations.

The learned beat tracker's weak point is timbres it never heard. This runs bench_beats.py with the
network's activations averaged over a few views of its log-mel input (band shifts, spectral tilts)
and the learned tracker with its DSP fallback as "robodance" (analysis.AUTO_TRACKER = "learned"), so
each view set can be scored on the dev sets. Registered rule and results: models/beatnet.md,
"Session 9". The weights (models/beatnet.npz) are unchanged.

    python benchmarks/study_tta.py VARIANT [bench_beats.py arguments]
    e.g. python benchmarks/study_tta.py S --sets devr --devr-soundfont chip --trackers robodance --quiet

VARIANT: base (identity only), S (+-2 mel bands), T (+-12 dB tilt), ST (both), S1 (+-1 band),
Sw (identity weighted 1/2, +-2 bands 1/4 each); session 10: G (S only where the views disagree:
d = 1 - the mean Pearson correlation of the shifted views' beat activation with the identity's,
S when d > GATE_TAU, else the identity alone) and probe (identity only, prints each song's d and
their percentiles: how GATE_TAU was set, on the composed dev set). Registered rule and results:
models/beatnet.md, "Session 10".
"""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import numpy as np

from robodance.audio import analysis, beatnet

#: (mel-band shift, tilt in dB across the bands, weight) per view
VIEWS = {
    "base": [(0, 0.0, 1.0)],
    "S": [(0, 0.0, 1.0), (2, 0.0, 1.0), (-2, 0.0, 1.0)],
    "T": [(0, 0.0, 1.0), (0, 12.0, 1.0), (0, -12.0, 1.0)],
    "ST": [(0, 0.0, 1.0), (2, 0.0, 1.0), (-2, 0.0, 1.0), (0, 12.0, 1.0), (0, -12.0, 1.0)],
    "S1": [(0, 0.0, 1.0), (1, 0.0, 1.0), (-1, 0.0, 1.0)],
    "Sw": [(0, 0.0, 2.0), (2, 0.0, 1.0), (-2, 0.0, 1.0)],
    "G": [(0, 0.0, 1.0), (2, 0.0, 1.0), (-2, 0.0, 1.0)],
    "probe": [(0, 0.0, 1.0), (2, 0.0, 1.0), (-2, 0.0, 1.0)],
}

#: G's threshold on d: the 75th percentile of d over the composed dev set (``probe --sets dev``),
#: fixed before G was scored (session 10)
GATE_TAU = 0.0386


def disagreement(acts: list[np.ndarray]) -> float:
    """1 - the mean Pearson correlation of the other views' beat activation with the first's."""
    a0 = acts[0][0].astype(np.float64)
    rs = [np.corrcoef(a0, a[0].astype(np.float64))[0, 1] for a in acts[1:]]
    return float(1.0 - np.mean(np.nan_to_num(rs, nan=0.0)))


def view(mel_db: np.ndarray, shift: int, tilt_db: float) -> np.ndarray:
    """The log-mel spectrogram moved ``shift`` bands up (down if negative; the vacated bands at
    its floor) and tilted by ``tilt_db`` from its lowest to its highest band."""
    m = np.asarray(mel_db, dtype=np.float64)
    if shift:
        out = np.full_like(m, m.min())
        if shift > 0:
            out[shift:] = m[:-shift]
        else:
            out[:shift] = m[-shift:]
        m = out
    if tilt_db:
        m = m + np.linspace(-tilt_db / 2, tilt_db / 2, m.shape[0])[:, None]
    return m


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] in ("-h", "--help"):
        print(__doc__)
        return
    if len(sys.argv) < 2 or sys.argv[1] not in VIEWS:
        raise SystemExit(f"usage: study_tta.py {{{','.join(VIEWS)}}} [bench_beats.py arguments]")
    variant = sys.argv[1]
    views = VIEWS[variant]
    one = beatnet.beat_activations
    if variant == "G" and GATE_TAU is None:
        raise SystemExit("set GATE_TAU from a probe run of the composed dev set first")
    ds: list[float] = []

    def averaged(mel_db, *, model=None):
        acts = [one(view(mel_db, s, t), model=model) for s, t, _ in views]
        if acts[0] is None:
            return None
        if variant in ("G", "probe"):
            d = disagreement(acts)
            ds.append(d)
            if variant == "probe" or d <= GATE_TAU:
                return acts[0]
        w = np.array([w for _, _, w in views])
        return (np.tensordot(w / w.sum(), np.stack(acts), axes=1)).astype(np.float32)

    beatnet.beat_activations = averaged
    analysis.AUTO_TRACKER = "learned"
    here = Path(__file__).resolve().parent
    sys.argv = ["bench_beats.py"] + sys.argv[2:]
    sys.path.insert(0, str(here))
    try:
        runpy.run_path(str(here / "bench_beats.py"), run_name="__main__")
    finally:
        if ds:
            q = np.percentile(ds, [25, 50, 75, 90])
            opened = sum(d > GATE_TAU for d in ds) if GATE_TAU is not None else "-"
            print(f"\nviews' disagreement d over {len(ds)} activations: p25 {q[0]:.4f} p50 {q[1]:.4f} "
                  f"p75 {q[2]:.4f} p90 {q[3]:.4f}; gate (d > {GATE_TAU}) opened on {opened}")
            if variant == "probe":
                print("d per activation, in order (the first may be a warm-up):", " ".join(f"{d:.4f}" for d in ds))


if __name__ == "__main__":
    main()
