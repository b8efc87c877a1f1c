"""The evaluation's controls and seam-ablation variants (robodance.eval.run)."""

from __future__ import annotations

import pytest

from robodance.choreography import ChoreographyOptions
from robodance.errors import InputError
from robodance.eval.run import CONTROLS, VARIANTS, control_options, run_eval


def test_random_controls_are_what_their_names_say():
    aligned = control_options("random_aligned")
    assert aligned.method == "random" and aligned.beat_align is True
    assert control_options("random") == aligned          # the older name
    lit = control_options("random_unaligned")
    assert lit.method == "random" and lit.beat_align is False   # chosen at random AND not aligned
    # everything else is the pipeline's
    base = ChoreographyOptions(seam="none", temperature=0.3)
    assert control_options("random_unaligned", base).seam == "none"
    assert control_options("random_unaligned", base).temperature == 0.3


def test_seam_ablation_variants():
    for seam in ("none", "blend", "srm"):
        o = control_options(f"seam_{seam}")
        assert o.seam == seam and o.srm_all_seams is False and o.method == ChoreographyOptions().method
    o = control_options("seam_srm_all")
    assert o.seam == "srm" and o.srm_all_seams is True
    assert control_options("half_beat") is None
    assert set(VARIANTS) == {"pipeline", *CONTROLS}


def test_unknown_or_impossible_controls(tmp_path):
    with pytest.raises(InputError, match="unknown control"):
        control_options("shuffled")
    with pytest.raises(InputError, match="unknown control"):
        run_eval(["song.wav"], controls=["shuffled"])
    with pytest.raises(InputError, match="give songs"):
        run_eval(dance_dirs=[tmp_path], controls=["random_unaligned"])
