"""Study (session 11, study 5): the network chooses the DSP beat grid's metrical level.

Runs bench_beats.py with analysis.DSP_LEVEL set to MODE, so the default (DSP) tracker's grid is kept ("off")
or thinned / doubled where the learned beat activation marks another level ("net",
beats.level_from_activation); "empty" asks the learned tracker when the DSP one finds no beat (study 6,
analysis.DSP_EMPTY_FALLBACK). Registered rules and results: models/beatnet.md, "Session 11".

    python benchmarks/study_level.py MODE [bench_beats.py arguments]
    e.g. python benchmarks/study_level.py net --sets devg --game-midi FOLDER --trackers robodance --quiet
"""

from __future__ import annotations

import sys
from pathlib import Path

from robodance.audio import analysis


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] in ("-h", "--help"):
        print(__doc__)
        return
    if len(sys.argv) < 2 or sys.argv[1] not in ("off", "net", "empty"):
        raise SystemExit("usage: study_level.py {off,net,empty} [bench_beats.py arguments]")
    # "off" is the default before session 11 (the base of studies 5 and 6); each variant changes one thing
    analysis.DSP_EMPTY_FALLBACK = sys.argv[1] == "empty"
    analysis.DSP_LEVEL = "net" if sys.argv[1] == "net" else "off"
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from study_downbeats import run_bench_beats

    run_bench_beats(sys.argv[2:])


if __name__ == "__main__":
    main()
