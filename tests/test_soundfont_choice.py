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


def _item_fonts(monkeypatch, n, **kw):
    """The font in force when each of n items (4 s; every 5th beatless) was made, in item order."""
    from robodance.audio import train_beatnet as tb

    fonts = []
    for name in ("make_song", "make_beatless"):
        real = getattr(sm, name)

        def spy(*a, _real=real, **k):
            fonts.append(sm.soundfont_path())
            return _real(*a, **k)

        monkeypatch.setattr(sm, name, spy)
    assert len(tb.make_dataset(n, seconds=4.0, negative_every=5, **kw)) == n
    return fonts


def test_each_item_goes_through_the_font_its_seed_draws(tmp_path, monkeypatch):
    from robodance.audio import train_beatnet as tb

    a, b = tmp_path / "a.sf2", tmp_path / "b.sf2"
    shutil.copy(sm.soundfont_path(), a)
    shutil.copy(sm.soundfont_path(), b)
    default, n = sm.soundfont_path(), 10
    u = [np.random.default_rng(tb.TRAIN_SEED0 + k + 9_000_000).random() for k in range(n)]
    for fonts, share in (((a,), 0.5), ((a, b), 0.7)):
        want = [str(fonts[min(int(x / share * len(fonts)), len(fonts) - 1)]) if x < share else default for x in u]
        assert len(set(want)) == len(fonts) + 1, "the seeds chosen for the test should draw every font"
        assert _item_fonts(monkeypatch, n, extra_soundfonts=fonts, extra_soundfont_share=share) == want


def test_cli_refuses_a_missing_font_and_a_share_without_fonts(tmp_path, capsys):
    from robodance.audio import train_beatnet as tb

    for argv, msg in ((["--extra-soundfont", str(tmp_path / "none.sf2")], "no such file"),
                      (["--extra-soundfont-share", "0.3"], "needs --extra-soundfont"),
                      (["--extra-soundfont", sm.soundfont_path(), "--extra-soundfont-share", "0"], "must be in")):
        with pytest.raises(SystemExit) as e:
            tb.main(["--out", str(tmp_path / "x.npz"), *argv])
        assert e.value.code == 2 and msg in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()
