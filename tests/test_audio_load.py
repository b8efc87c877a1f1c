"""load_audio: formats, rates, channel counts and every user-caused failure as one AudioError line."""

from __future__ import annotations

import io
import logging
import os

import numpy as np
import pytest
import soundfile as sf

import robodance.audio.load as load_mod
from robodance.audio.load import (
    MAX_DURATION_S,
    MIN_DURATION_S,
    MIN_SAMPLE_RATE_HZ,
    load_audio,
    validate_samples,
)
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


def test_an_absurd_sample_is_clipped_with_a_warning(tmp_path, caplog):
    """One sample of 1e30 in a float WAV crashed the committee tracker ('Input must be finite') and
    made a click track beatless for the others (QA): it is clipped to 8 x full scale, and said so."""
    from robodance.audio.analysis import analyze

    sr = 22050
    t = np.arange(6 * sr) / sr
    clicks = (np.sin(2 * np.pi * 440 * t) * (np.mod(t, 0.5) < 0.05)).astype(np.float32)
    clicks[3 * sr] = 1e30
    path = tmp_path / "spike.wav"
    sf.write(path, clicks, sr, subtype="FLOAT")
    y, _ = load_audio(path, sample_rate_hz=sr)
    assert np.max(np.abs(y)) <= 8.0 and caplog.text.count("clipped") == 1
    caplog.clear()
    sf.write(path, clicks, 2 * sr, subtype="FLOAT")        # resampled: still one warning (review)
    load_audio(path, sample_rate_hz=sr)
    assert caplog.text.count("clipped") == 1
    for tracker in ("auto", "committee"):
        a = analyze(y, sample_rate_hz=sr, tracker=tracker)
        assert abs(a.tempo_bpm - 120.0) < 3.0 and len(a.beats_s) >= 9, tracker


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


# ---------------------------------------------------------------- QA round 9a

class _InterruptAt(io.BufferedReader):
    """A song file whose reads raise KeyboardInterrupt from byte ``at`` on, as a Ctrl-C landing
    in libsndfile's read callback does (cffi swallows it there and the read comes up short)."""

    at = 0

    def readinto(self, b):
        if self.tell() >= self.at:
            raise KeyboardInterrupt
        return super().readinto(b)


@pytest.mark.parametrize("where", ["header", "middle"])
def test_ctrl_c_while_reading_reaches_the_caller(tmp_path, monkeypatch, caplog, where):
    """QA: Ctrl-C during a long read was swallowed and a shortened song analysed (exit 0)."""
    path = tmp_path / "song.wav"
    sf.write(path, _tone(22050, 10.0), 22050)
    _InterruptAt.at = 0 if where == "header" else path.stat().st_size // 2
    monkeypatch.setattr(load_mod, "open", lambda p, mode: _InterruptAt(io.FileIO(p, mode)), raising=False)
    with caplog.at_level(logging.WARNING, logger="robodance.audio.load"), pytest.raises(KeyboardInterrupt):
        load_audio(path, sample_rate_hz=22050)
    assert "cut short" not in caplog.text
    monkeypatch.undo()  # and the next read is whole again (the hook was taken down)
    y, sr = load_audio(path, sample_rate_hz=22050)
    assert y.size == 10 * sr


def _wav_bytes(y: np.ndarray, sr: int) -> bytes:
    b = io.BytesIO()
    sf.write(b, y, sr, format="WAV", subtype="PCM_16")
    return b.getvalue()


def test_truncated_wav_warns_how_much_was_promised_and_found(tmp_path, caplog):
    raw = _wav_bytes(_tone(8000, 10.0), 8000)            # 44-byte header + 2 bytes a frame
    path = tmp_path / "cut.wav"
    path.write_bytes(raw[:44 + 2 * 8000 * 3])            # 3 s of the 10 s the header promises
    with caplog.at_level(logging.WARNING, logger="robodance.audio.load"):
        y, sr = load_audio(path, sample_rate_hz=8000)
    assert y.size == 3 * sr
    assert "cut short" in caplog.text and "promises 10.00 s" in caplog.text and "holds 3.00 s" in caplog.text


def test_streamed_wav_with_unknown_length_loads_without_warning(tmp_path, caplog):
    """ffmpeg writing to a pipe puts 0xFFFFFFFF in the data size: not a truncation."""
    raw = bytearray(_wav_bytes(_tone(8000, 3.0), 8000))
    assert raw[36:40] == b"data"
    raw[40:44] = b"\xff\xff\xff\xff"
    path = tmp_path / "streamed.wav"
    path.write_bytes(bytes(raw))
    with caplog.at_level(logging.WARNING, logger="robodance.audio.load"):
        y, sr = load_audio(path, sample_rate_hz=8000)
    assert y.size == 3 * sr and caplog.text == ""


def _no_decoding(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("decoded the samples before checking the header")
    monkeypatch.setattr(sf.SoundFile, "read", refuse)


def test_implausible_sample_rate_refused_from_the_header(tmp_path, monkeypatch):
    """QA: a header claiming 1 Hz made a 20 s file a 5-day song: MemoryError (36 GiB)."""
    path = tmp_path / "sr1.wav"
    sf.write(path, _tone(1, 500.0, freq=0.1), 1)
    _no_decoding(monkeypatch)
    with pytest.raises(AudioError) as e:
        load_audio(path, sample_rate_hz=22050)
    msg = _msg(e)
    assert "sample rate is 1 Hz" in msg and f"{MIN_SAMPLE_RATE_HZ} Hz" in msg


def test_1khz_song_still_loads(tmp_path):
    path = tmp_path / "sr1000.wav"
    sf.write(path, _tone(MIN_SAMPLE_RATE_HZ, 3.0, freq=100.0), MIN_SAMPLE_RATE_HZ)
    y, sr = load_audio(path, sample_rate_hz=22050)
    assert sr == 22050 and abs(y.size - 3 * sr) <= 2


def test_song_longer_than_the_maximum_refused_from_the_header(tmp_path, monkeypatch):
    path = tmp_path / "long.wav"                          # 1 kHz keeps the file small (~3.7 MB)
    sf.write(path, _tone(1000, MAX_DURATION_S + 60.0, freq=100.0), 1000)
    _no_decoding(monkeypatch)
    with pytest.raises(AudioError) as e:
        load_audio(path, sample_rate_hz=22050)
    msg = _msg(e)
    assert f"{(MAX_DURATION_S + 60) / 60:.1f} min long" in msg and f"at most {MAX_DURATION_S / 60:g} min" in msg


def test_phase_inverted_stereo_uses_the_loudest_channel(tmp_path, caplog):
    """QA: left = song, right = -song mixed to silence and was refused as 'silent'."""
    tone = _tone(22050, 3.0)
    path = tmp_path / "antiphase.wav"
    sf.write(path, np.stack([tone, -tone], axis=1), 22050, subtype="FLOAT")
    with caplog.at_level(logging.WARNING, logger="robodance.audio.load"):
        y, _ = load_audio(path, sample_rate_hz=22050)
    assert "channels cancel out" in caplog.text
    assert np.allclose(np.abs(y), np.abs(tone), atol=1e-6)


def test_stereo_with_one_silent_channel_is_mixed_without_warning(tmp_path, caplog):
    tone = _tone(22050, 3.0)
    path = tmp_path / "one_side.wav"
    sf.write(path, np.stack([tone, np.zeros_like(tone)], axis=1), 22050, subtype="FLOAT")
    with caplog.at_level(logging.WARNING, logger="robodance.audio.load"):
        y, _ = load_audio(path, sample_rate_hz=22050)
    assert caplog.text == "" and np.allclose(y, 0.5 * tone, atol=1e-6)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes here")
def test_a_pipe_is_refused_as_a_pipe_not_as_empty(tmp_path):
    """QA: `cat x.wav | robodance analyze /dev/stdin` said '/dev/stdin is empty (0 bytes)'."""
    fifo = tmp_path / "song.wav"
    os.mkfifo(fifo)
    with pytest.raises(AudioError) as e:       # (and without blocking: nothing opens the pipe)
        load_audio(fifo, sample_rate_hz=22050)
    msg = _msg(e)
    assert "is a pipe" in msg and "empty" not in msg


@pytest.mark.parametrize("content", ["text", "bad_header"])
def test_unreadable_file_message_names_the_users_path(tmp_path, content):
    """QA: messages said <_io.BufferedReader name='text.wav'> instead of the path."""
    path = tmp_path / "x.wav"
    if content == "text":
        path.write_text("hello this is not audio\n" * 100)
    else:
        raw = bytearray(_wav_bytes(_tone(8000, 3.0), 8000))
        raw[0:4] = b"RIFX"                                   # big-endian RIFF: 'fmt ' misparsed
        path.write_bytes(bytes(raw))
    with pytest.raises(AudioError) as e:
        load_audio(path, sample_rate_hz=22050)
    msg = _msg(e)
    assert msg.startswith(f"{path} is not an audio file") and "BufferedReader" not in msg and "<" not in msg


# ---------------------------------------------------------------- QA round 10c

_MP3_KBPS = (0, 32, 40, 48, 56, 64, 80, 96, 112, 128, 160, 192, 224, 256, 320)  # MPEG-1 layer III


def _mp3_without_length_tag(y: np.ndarray, sr: int, *, vbr: bool = True) -> bytes:
    """An mp3 by libsndfile (LAME) with its first frame - the Xing/Info tag holding the exact
    frame count - cut off, as many encoders and stream rippers write them."""
    b = io.BytesIO()
    sf.write(b, y, sr, format="MP3", subtype="MPEG_LAYER_III", bitrate_mode="VARIABLE" if vbr else "CONSTANT")
    raw = b.getvalue()
    assert raw[:2] == b"\xff\xfb" and (b"Xing" in raw[:64] or b"Info" in raw[:64])  # MPEG-1 L3, tag first
    tag_len = 144 * 1000 * _MP3_KBPS[raw[2] >> 4] // sr + (raw[2] >> 1 & 1)
    assert raw[tag_len] == 0xFF and raw[tag_len + 1] & 0xE0 == 0xE0  # the next frame starts there
    return raw[tag_len:]


def _needs_mp3():
    if "MP3" not in sf.available_formats():
        pytest.skip("this libsndfile has no MP3 support")


@pytest.mark.parametrize("start", ["loud", "silent"])
def test_vbr_mp3_without_xing_header_loads_whole(tmp_path, caplog, start):
    """QA: libsndfile guesses such an mp3's length from the first frame's bitrate and stops there:
    a loud start read a 10 s song as 1.3 s (exit 0, the dance ended before the music); a silent
    start guessed 19 s and warned the whole file was 'cut short'."""
    _needs_mp3()
    sr = 44100
    t = np.arange(10 * sr) / sr
    noise = np.random.default_rng(0).uniform(-0.5, 0.5, t.size)
    tone = 0.3 * np.sin(2 * np.pi * 440 * t)
    y = np.where(t < 0.5, noise, tone) if start == "loud" else np.where(t < 0.5, 0.0, noise)
    path = tmp_path / "vbr.mp3"
    path.write_bytes(_mp3_without_length_tag(y.astype(np.float32), sr))
    guess = sf.info(path).duration  # the defect is libsndfile's: make sure this file shows it
    assert guess < 5.0 if start == "loud" else guess > 15.0
    with caplog.at_level(logging.WARNING, logger="robodance.audio.load"):
        out, out_sr = load_audio(path, sample_rate_hz=22050)
    assert abs(out.size / out_sr - 10.0) < 0.1   # (+ ~30 ms of encoder delay and padding)
    assert caplog.text == ""


def test_mp3_without_length_tag_longer_than_the_maximum_is_refused(tmp_path):
    """Its header length is a guess, so it is decoded - and refused once past the maximum."""
    _needs_mp3()
    sr = 32000
    one = _mp3_without_length_tag(_tone(sr, 10.0), sr, vbr=False)
    path = tmp_path / "long.mp3"
    path.write_bytes(one * int(MAX_DURATION_S / 10 + 6))  # 31 min of 10 s songs back to back
    with pytest.raises(AudioError) as e:
        load_audio(path, sample_rate_hz=22050)
    assert f"at most {MAX_DURATION_S / 60:g} min" in _msg(e)
    assert f"longer than {MAX_DURATION_S / 60:g} min (decoding stopped there)" in _msg(e)   # was "30.0 min long"


def test_a_read_error_while_decoding_an_untagged_mp3_is_raised_not_a_short_song(tmp_path, monkeypatch):
    """The pipe's feeder swallowed every OSError: a disk failing part-way gave a 20 s song as 2.9 s."""
    import shutil

    _needs_mp3()
    sr = 32000
    path = tmp_path / "song.mp3"
    path.write_bytes(_mp3_without_length_tag(_tone(sr, 10.0), sr, vbr=False))

    def failing_copy(src, dst, length=0):
        dst.write(src.read(20000))
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(shutil, "copyfileobj", failing_copy)
    with pytest.raises(AudioError, match="could not be read to its end"):
        load_audio(path, sample_rate_hz=22050)


def _flac_bytes(y: np.ndarray, sr: int) -> tuple[bytes, int]:
    """FLAC bytes and where the audio frames start (after "fLaC" and the metadata blocks)."""
    b = io.BytesIO()
    sf.write(b, y, sr, format="FLAC", subtype="PCM_16")
    raw, pos = b.getvalue(), 4
    while True:  # block header: last-block flag + type (1 byte), length (3 bytes)
        last, length = raw[pos] & 0x80, int.from_bytes(raw[pos + 1:pos + 4], "big")
        pos += 4 + length
        if last:
            return raw, pos


def test_truncated_flac_loads_what_is_there_with_a_warning(tmp_path, caplog):
    """QA: a FLAC cut short (an interrupted download) was 'not an audio file ... lost sync'.
    Like a WAV shorter than its header it loads what is there, with a warning."""
    sr = 8000
    y = _tone(sr, 10.0) + 0.05 * np.random.default_rng(1).standard_normal(10 * sr).astype(np.float32)
    raw, _ = _flac_bytes(y, sr)
    path = tmp_path / "cut.flac"
    path.write_bytes(raw[:len(raw) // 2])
    with caplog.at_level(logging.WARNING, logger="robodance.audio.load"):
        out, out_sr = load_audio(path, sample_rate_hz=sr)
    assert 4.0 < out.size / out_sr < 5.1
    assert f"{path} is cut short or damaged" in caplog.text and "promises 10.00 s" in caplog.text
    whole, _ = sf.read(io.BytesIO(raw), dtype="float32")  # what decodes is the song's start, exactly
    assert np.array_equal(out, whole[:out.size])


@pytest.mark.parametrize("where", ["metadata", "first_frame"])
def test_flac_cut_before_any_audio_is_refused_as_cut_short(tmp_path, where):
    raw, audio_start = _flac_bytes(_tone(8000, 10.0), 8000)
    path = tmp_path / "cut.flac"
    path.write_bytes(raw[:30] if where == "metadata" else raw[:audio_start + 10])
    with pytest.raises(AudioError) as e:
        load_audio(path, sample_rate_hz=8000)
    msg = _msg(e)
    assert msg.startswith(f"{path} is ") and "cut short or damaged" in msg and "not an audio file" not in msg
