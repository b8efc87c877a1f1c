"""Training audio through more than one General MIDI font (synth_midi.use_soundfont and train_beatnet's
--extra-soundfont): the chosen font reaches every render, beatless sounds included, and is undone after."""

import shutil

import numpy as np
import pytest

pytest.importorskip("pretty_midi", reason="pretty_midi (dev extra) composes the training songs")
pytest.importorskip("tinysoundfont", reason="tinysoundfont (dev extra) renders them")

from robodance.audio import synth_midi as sm  # noqa: E402

_RENDER = sm.render


def test_use_soundfont_sets_the_font_for_the_block_only(tmp_path):
    default = sm.soundfont_path()
    other = tmp_path / "other.sf2"
    shutil.copy(default, other)
    with sm.use_soundfont(other):
        assert sm.soundfont_path() == str(other)
        with sm.use_soundfont(None):
            assert sm.soundfont_path() == default
        assert sm.soundfont_path() == str(other)
    assert sm.soundfont_path() == default
    with pytest.raises(FileNotFoundError, match="missing.sf2"):
        with sm.use_soundfont(tmp_path / "missing.sf2"):
            pass
    assert sm.soundfont_path() == default


def _fonts_used(monkeypatch, **kw):
    """Run a 5-item make_dataset (4 s items; item 4 is beatless) and return the font of every render."""
    from robodance.audio import train_beatnet as tb

    used = []

    def spy(pm, **k):
        used.append(sm.soundfont_path())
        return _RENDER(pm, **k)

    monkeypatch.setattr(sm, "render", spy)
    data = tb.make_dataset(5, seconds=4.0, negative_every=5, **kw)
    assert len(data) == 5
    return used


def test_every_item_beatless_sounds_included_goes_through_the_extra_font(tmp_path, monkeypatch):
    other = tmp_path / "other.sf2"
    shutil.copy(sm.soundfont_path(), other)
    default = sm.soundfont_path()
    assert set(_fonts_used(monkeypatch)) == {default}
    # share 1: every render, the beatless "free" sounds too, uses the other font
    all_other = _fonts_used(monkeypatch, extra_soundfonts=(other,), extra_soundfont_share=1.0)
    assert all_other and set(all_other) == {str(other)}
    assert sm.soundfont_path() == default


def test_extra_font_share_is_drawn_per_item_from_its_seed(tmp_path, monkeypatch):
    from robodance.audio import train_beatnet as tb

    other = tmp_path / "other.sf2"
    shutil.copy(sm.soundfont_path(), other)
    picks = [np.random.default_rng(tb.TRAIN_SEED0 + k + 9_000_000).random() < 0.5 for k in range(5)]
    assert any(picks) and not all(picks), "the seeds chosen for the test should mix both fonts"
    first = _fonts_used(monkeypatch, extra_soundfonts=(other,), extra_soundfont_share=0.5)
    again = _fonts_used(monkeypatch, extra_soundfonts=(other,), extra_soundfont_share=0.5)
    assert first == again and set(first) == {str(other), sm.soundfont_path()}


def test_two_extra_fonts_share_the_items_drawn_for_other_fonts(tmp_path, monkeypatch):
    from robodance.audio import train_beatnet as tb

    a, b = tmp_path / "a.sf2", tmp_path / "b.sf2"
    shutil.copy(sm.soundfont_path(), a)
    shutil.copy(sm.soundfont_path(), b)
    one = _fonts_used(monkeypatch, extra_soundfonts=(a,), extra_soundfont_share=1.0)
    two = _fonts_used(monkeypatch, extra_soundfonts=(a, b), extra_soundfont_share=1.0)
    assert len(one) == len(two) and set(two) == {str(a), str(b)}
    # an item goes through the 1st of n fonts when its draw u < share / n
    picks = [np.random.default_rng(tb.TRAIN_SEED0 + k + 9_000_000).random() < 0.5 for k in range(5)]
    assert any(picks) and not all(picks)
