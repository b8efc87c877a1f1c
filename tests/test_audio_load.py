"""load_audio: formats, rates, channel counts and every user-caused failure as one AudioError line."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from robodance.audio.load import MIN_DURATION_S, load_audio, validate_samples
from robodance.errors import AudioError, InputError


def _tone(sr: int, seconds: float, *, freq: float = 440.0, amp: float = 0.5) -> np.ndarray:
    t = np.arange(int(sr * seconds)) / sr
    return (amp * np.sin(2 * np.pi * freq * t)).astype(np.float32)


def test_six_channel_96k_wav_loads_as_mono_at_requested_rate(tmp_path):
    sr_in, secs = 96000, 2.5
    tone = _tone(sr_in, secs)
    # Channel c carries the tone scaled by c / 5 (c = 0..5): the channel mean is 0.5 * tone.
    data = np.stack([tone * (c / 5.0) for c in range(6)], axis=1)
    path = tmp_path / "six.wav"
    sf.write(path, data, sr_in, subtype="FLOAT")
    y, sr = load_audio(path, sample_rate_hz=22050)
    assert sr == 22050
    assert y.dtype == np.float32 and y.ndim == 1
    assert abs(y.size - secs * 22050) <= 2
    expected = 0.5 * _tone(22050, secs)
    n = min(y.size, expected.size)
    # Resampling is band-limited; compare away from the edges.
    assert np.max(np.abs(y[200:n - 200] - expected[200:n - 200])) < 0.01


@pytest.mark.parametrize("ext,fmt,subtype", [("flac", "FLAC", "PCM_16"), ("ogg", "OGG", "VORBIS"), ("wav", "WAV", "PCM_16")])
def test_common_formats_load(tmp_path, ext, fmt, subtype):
    sr_in = 44100
    stereo = np.stack([_tone(sr_in, 3.0), _tone(sr_in, 3.0)], axis=1)
    path = tmp_path / f"song.{ext}"
    sf.write(path, stereo, sr_in, format=fmt, subtype=subtype)
    y, sr = load_audio(path, sample_rate_hz=22050)
    assert sr == 22050 and abs(y.size - 3.0 * 22050) < 0.01 * 22050
    assert 0.4 < np.max(np.abs(y)) < 0.6


def test_mp3_loads(tmp_path):
    if "MP3" not in sf.available_formats():
        pytest.skip("this libsndfile has no MP3 support")
    path = tmp_path / "song.mp3"
    sf.write(path, _tone(44100, 3.0), 44100, format="MP3", subtype="MPEG_LAYER_III")
    y, sr = load_audio(path, sample_rate_hz=22050)
    assert sr == 22050 and abs(y.size / sr - 3.0) < 0.1


def _msg(excinfo) -> str:
    msg = str(excinfo.value)
    assert "\n" not in msg, "AudioError messages are one line"
    return msg


def test_missing_file(tmp_path):
    with pytest.raises(AudioError) as e:
        load_audio(tmp_path / "nope.wav", sample_rate_hz=22050)
    assert "does not exist" in _msg(e)


def test_directory(tmp_path):
    with pytest.raises(AudioError) as e:
        load_audio(tmp_path, sample_rate_hz=22050)
    assert "is a directory" in _msg(e)


def test_text_file_named_wav(tmp_path):
    path = tmp_path / "notes.wav"
    path.write_text("this is not audio, just some text\n" * 20)
    with pytest.raises(AudioError) as e:
        load_audio(path, sample_rate_hz=22050)
    assert "is not an audio file soundfile can read" in _msg(e)
    assert isinstance(e.value, InputError)


def test_empty_file(tmp_path):
    path = tmp_path / "empty.wav"
    path.write_bytes(b"")
    with pytest.raises(AudioError) as e:
        load_audio(path, sample_rate_hz=22050)
    assert "empty" in _msg(e)


def test_wav_with_zero_samples(tmp_path):
    path = tmp_path / "zero.wav"
    sf.write(path, np.zeros(0, dtype=np.float32), 44100)
    with pytest.raises(AudioError) as e:
        load_audio(path, sample_rate_hz=22050)
    assert "empty" in _msg(e)


def test_too_short_says_found_and_minimum(tmp_path):
    path = tmp_path / "short.wav"
    sf.write(path, _tone(44100, 1.25), 44100)
    with pytest.raises(AudioError) as e:
        load_audio(path, sample_rate_hz=22050)
    msg = _msg(e)
    assert "too short" in msg and "1.25 s" in msg and f"{MIN_DURATION_S:g} s" in msg


def test_silence(tmp_path):
    path = tmp_path / "silent.wav"
    sf.write(path, np.zeros(44100 * 3, dtype=np.float32), 44100)
    with pytest.raises(AudioError) as e:
        load_audio(path, sample_rate_hz=22050)
    assert "is silent" in _msg(e)


def test_near_silence_below_minus_60_dbfs(tmp_path):
    path = tmp_path / "quiet.wav"
    sf.write(path, _tone(44100, 3.0, amp=10 ** (-70 / 20)), 44100, subtype="FLOAT")
    with pytest.raises(AudioError) as e:
        load_audio(path, sample_rate_hz=22050)
    assert "is silent" in _msg(e) and "dBFS" in str(e.value)


def test_quiet_but_audible_loads(tmp_path):
    path = tmp_path / "quiet_ok.wav"
    sf.write(path, _tone(44100, 3.0, amp=10 ** (-40 / 20)), 44100, subtype="FLOAT")
    y, _ = load_audio(path, sample_rate_hz=22050)
    assert np.max(np.abs(y)) > 10 ** (-45 / 20)


def test_non_finite_samples(tmp_path):
    data = _tone(44100, 3.0)
    data[1000] = np.nan
    data[2000] = np.inf
    path = tmp_path / "nan.wav"
    sf.write(path, data, 44100, subtype="FLOAT")
    with pytest.raises(AudioError) as e:
        load_audio(path, sample_rate_hz=22050)
    assert "non-finite" in _msg(e)


def test_validate_samples_rejects_2d():
    with pytest.raises(AudioError):
        validate_samples(np.zeros((100, 2)), sample_rate_hz=22050, source="x")


def test_rate_must_be_positive(tmp_path):
    path = tmp_path / "ok.wav"
    sf.write(path, _tone(22050, 3.0), 22050)
    with pytest.raises(AudioError):
        load_audio(path, sample_rate_hz=0)


def test_a_song_at_a_long_path_loads(tmp_path):
    """libsndfile refuses file names over ~1 KB that the OS opens (QA: a 4 KB path was 'not an audio file')."""
    d = tmp_path
    while len(str(d)) < 1500:
        d = d / ("d" * 200)
    d.mkdir(parents=True)
    y = (0.3 * np.sin(2 * np.pi * 220 * np.arange(3 * 22050) / 22050)).astype(np.float32)
    with open(d / "x.wav", "wb") as f:          # (soundfile's own writer refuses the path too)
        sf.write(f, y, 22050, format="WAV")
    out, sr = load_audio(d / "x.wav", sample_rate_hz=22050)
    assert sr == 22050 and out.size == y.size
