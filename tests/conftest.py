"""Shared fixtures: short synthetic songs with known beats, the shared-data folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def click_song(duration_s: float, *, tempo_bpm: float, sample_rate_hz: int, beats_per_bar: int = 4,
               channels: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A drum-ish click track: kick on every beat (louder on downbeats), hat on off-beats,
    a bass tone per bar. Returns (samples (N, channels) float32, beat times s)."""
    sr = sample_rate_hz
    n = int(duration_s * sr)
    y = np.zeros(n, dtype=np.float64)
    period = 60.0 / tempo_bpm
    beats = np.arange(0.5, duration_s - 0.2, period)
    t = np.arange(int(0.12 * sr)) / sr
    kick = np.sin(2 * np.pi * (60 + 80 * np.exp(-t * 30)) * t) * np.exp(-t * 25)
    hat = np.random.default_rng(0).standard_normal(int(0.03 * sr)) * np.exp(-np.arange(int(0.03 * sr)) / sr * 120)
    for k, b in enumerate(beats):
        i = int(b * sr)
        amp = 1.0 if k % beats_per_bar == 0 else 0.6
        seg = kick[: max(0, min(len(kick), n - i))]
        y[i:i + len(seg)] += amp * seg
        j = int((b + period / 2) * sr)
        seg = hat[: max(0, min(len(hat), n - j))]
        y[j:j + len(seg)] += 0.2 * seg
    tt = np.arange(n) / sr
    y += 0.05 * np.sin(2 * np.pi * 110 * tt)
    y = (0.8 * y / np.abs(y).max()).astype(np.float32)
    return np.repeat(y[:, None], channels, axis=1), beats


@pytest.fixture(autouse=True)
def _own_calibration_folder(tmp_path, monkeypatch):
    """Every test reads and writes calibrations in a folder of its own: never the user's
    ~/.config/robodance (the dry run checks the robot's calibration file when there is one)."""
    monkeypatch.setenv("ROBODANCE_CALIBRATION_DIR", str(tmp_path / "calibration"))


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data folder {SHARED_DATA} is absent (it exists only on development machines)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def short_song(tmp_path_factory) -> Path:
    """A 16 s 120 bpm click song as a wav file."""
    import soundfile as sf

    y, _ = click_song(16.0, tempo_bpm=120.0, sample_rate_hz=22050)
    p = tmp_path_factory.mktemp("songs") / "click120.wav"
    sf.write(p, y, 22050)
    return p
