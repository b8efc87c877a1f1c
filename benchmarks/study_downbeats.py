"""Study (session 10): the DSP tracker's downbeats from the network's downbeat activation.

The default (DSP) tracker takes its downbeats from beat-synchronous bass chroma and low-band onsets
(beats.estimate_downbeats); the learned tracker from its network's downbeat activation through a
bar-pointer HMM. This runs bench_beats.py with analysis.DSP_DOWNBEATS set to SOURCE, so the same DSP
beats get either downbeat estimate and each can be scored on the dev sets (bench_beats' downbeat F
column; beats and tempo are identical). Registered rule and results: models/beatnet.md, "Session 10".

    python benchmarks/study_downbeats.py SOURCE [bench_beats.py arguments]
    e.g. python benchmarks/study_downbeats.py learned --sets devg --game-midi FOLDER --trackers robodance --quiet

SOURCE: dsp (the bass-chroma estimate), learned (the network's downbeat activation through its HMM) or
combined (both accents z-scored and added, in the bass-chroma estimate's meter and phase rules) or
combined_hmm (session 11, study 4: the same accent and meter, the bar phase per beat by a bar-pointer HMM).
"""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

from robodance.audio import analysis


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] in ("-h", "--help"):
        print(__doc__)
        return
    if len(sys.argv) < 2 or sys.argv[1] not in ("dsp", "learned", "combined", "combined_hmm"):
        raise SystemExit("usage: study_downbeats.py {dsp,learned,combined,combined_hmm} [bench_beats.py arguments]")
    analysis.DSP_DOWNBEATS = sys.argv[1]
    run_bench_beats(sys.argv[2:])


def run_bench_beats(args: list[str]) -> None:
    """bench_beats.py with ``args``, in this process (so the analysis switches set here apply)."""
    here = Path(__file__).resolve().parent
    sys.argv = ["bench_beats.py"] + list(args)
    sys.path.insert(0, str(here))
    runpy.run_path(str(here / "bench_beats.py"), run_name="__main__")


if __name__ == "__main__":
    main()
