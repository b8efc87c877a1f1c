"""Study (session 9, not shipped): test-time augmentation of the learned tracker's activations.

The learned beat tracker's weak point is timbres it never heard. This runs bench_beats.py with the
network's activations averaged over a few views of its log-mel input (band shifts, spectral tilts)
and the learned tracker with its DSP fallback as "robodance" (analysis.AUTO_TRACKER = "learned"), so
each view set can be scored on the dev sets. Registered rule and results: models/beatnet.md,
"Session 9". The weights (models/beatnet.npz) are unchanged.

    python benchmarks/study_tta.py VARIANT [bench_beats.py arguments]
    e.g. python benchmarks/study_tta.py S --sets devr --devr-soundfont chip --trackers robodance --quiet

VARIANT: base (identity only), S (+-2 mel bands), T (+-12 dB tilt), ST (both), S1 (+-1 band),
Sw (identity weighted 1/2, +-2 bands 1/4 each).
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
}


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
    if len(sys.argv) < 2 or sys.argv[1] not in VIEWS:
        raise SystemExit(f"usage: study_tta.py {{{','.join(VIEWS)}}} [bench_beats.py arguments]")
    views = VIEWS[sys.argv[1]]
    one = beatnet.beat_activations

    def averaged(mel_db, *, model=None):
        acts = [one(view(mel_db, s, t), model=model) for s, t, _ in views]
        if acts[0] is None:
            return None
        w = np.array([w for _, _, w in views])
        return (np.tensordot(w / w.sum(), np.stack(acts), axes=1)).astype(np.float32)

    beatnet.beat_activations = averaged
    analysis.AUTO_TRACKER = "learned"
    here = Path(__file__).resolve().parent
    sys.argv = ["bench_beats.py"] + sys.argv[2:]
    sys.path.insert(0, str(here))
    runpy.run_path(str(here / "bench_beats.py"), run_name="__main__")


if __name__ == "__main__":
    main()
