"""The song clock of the live path: fallbacks, and the sound-device player's position math
(driven by hand-made PortAudio callbacks, so no sound device is needed)."""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
import pytest

from robodance.hardware.audio_out import ClockPlayer, open_player
from robodance.hardware.clock import MonotonicClock, VirtualClock


def test_silent_player_follows_its_clock():
    c = VirtualClock(5.0)
    p = ClockPlayer(c)
    assert p.position_s() == 0.0
    p.start()
    c.advance(1.25)
    assert p.position_s() == pytest.approx(1.25)


def test_open_player_fallbacks(tmp_path):
    player, warning = open_player(tmp_path / "song.wav", no_audio=True, clock=MonotonicClock())
    assert isinstance(player, ClockPlayer) and warning is None
    player, warning = open_player(tmp_path / "song.wav", no_audio=False, clock=VirtualClock())
    assert isinstance(player, ClockPlayer) and "virtual clock" in warning
    player, warning = open_player(None, no_audio=False, clock=MonotonicClock())
    assert isinstance(player, ClockPlayer) and warning is None


def test_sound_device_position_follows_the_dac():
    sd_player = pytest.importorskip("robodance.hardware.audio_out").SoundDevicePlayer
    try:
        import sounddevice  # noqa: F401
    except OSError:
        pytest.skip("PortAudio (Debian libportaudio2) is not installed")
    sr, block, latency = 8000, 400, 0.02
    samples = np.ones((4000, 1), dtype=np.float32)
    p = sd_player(samples, sr)
    out = np.zeros((block, 1), dtype=np.float32)
    t = SimpleNamespace(outputBufferDacTime=10.0 + latency, currentTime=10.0)
    assert p.position_s() == 0.0                                  # before the first callback
    positions = []
    for k in range(12):
        p._callback(out, block, t, None)
        positions.append(p.position_s())
        time.sleep(0.002)
        positions.append(p.position_s())
    # the position is what the DAC plays: frames handed at the last callback, minus the latency
    assert positions[2] == pytest.approx(block / sr - latency, abs=0.005)
    assert all(b >= a for a, b in zip(positions, positions[1:]))  # never goes backwards
    assert max(positions) <= 12 * block / sr                      # never runs ahead of the device
    assert p.finished.is_set() and np.all(out == 0)               # the song ended: silence
