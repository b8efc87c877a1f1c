"""Song playback for the live path, and the song clock that paces the dance.

Every player has ``start()``, ``position_s()`` (seconds of the song heard so far,
monotonic non-decreasing) and ``stop()``.

* :class:`SoundDevicePlayer` plays the file on the default output device through
  ``sounddevice`` (PortAudio; Debian ``libportaudio2``). Its position is the number
  of frames handed to the device at the last callback, extrapolated with the
  monotonic clock since then, minus the device's output latency
  (``outputBufferDacTime - currentTime``), so it follows what the speaker plays.
* :class:`ClockPlayer` plays nothing: the position is the time since ``start()`` on
  the given clock (``--no-audio``, no sound device, and tests with a VirtualClock).

:func:`open_player` picks one and returns a warning when it had to fall back.
"""

from __future__ import annotations

import logging
import threading
import time

log = logging.getLogger(__name__)


class ClockPlayer:
    """Silent song clock: position = clock time since start()."""

    has_audio = False

    def __init__(self, clock) -> None:
        self.clock = clock
        self._t0 = None

    def start(self) -> None:
        self._t0 = self.clock.now_s()

    def position_s(self) -> float:
        return 0.0 if self._t0 is None else max(0.0, self.clock.now_s() - self._t0)

    def stop(self) -> None:
        pass


class SoundDevicePlayer:
    """Plays a decoded song (float32 (frames, channels)) on the default output device."""

    has_audio = True

    def __init__(self, samples, sample_rate_hz: int) -> None:
        import sounddevice  # noqa: F401  (raises OSError without PortAudio)

        self.samples = samples
        self.sr = int(sample_rate_hz)
        self._frame = 0
        self._cb_mono = None
        self._cb_frame = 0
        self._latency_s = 0.0
        self._last = 0.0
        self._lock = threading.Lock()
        self._stream = None
        self.finished = threading.Event()

    def _callback(self, outdata, frames, t, status) -> None:
        n = min(frames, len(self.samples) - self._frame)
        if n > 0:
            outdata[:n] = self.samples[self._frame:self._frame + n]
        if n < frames:
            outdata[n:] = 0
        with self._lock:
            self._cb_mono = time.monotonic()
            self._cb_frame = self._frame
            try:
                self._latency_s = max(0.0, float(t.outputBufferDacTime - t.currentTime))
            except (AttributeError, TypeError):
                pass
        self._frame += max(n, 0)
        if n < frames:
            self.finished.set()

    def start(self) -> None:
        import sounddevice as sd

        self._stream = sd.OutputStream(samplerate=self.sr, channels=self.samples.shape[1], dtype="float32",
                                       callback=self._callback)
        self._stream.start()

    def position_s(self) -> float:
        with self._lock:
            if self._cb_mono is None:
                return 0.0
            pos = self._cb_frame / self.sr + (time.monotonic() - self._cb_mono) - self._latency_s
            # between callbacks do not run ahead of what was handed to the device
            pos = min(pos, self._frame / self.sr)
        pos = max(pos, self._last, 0.0)
        self._last = pos
        return pos

    def stop(self) -> None:
        if self._stream is not None:
            try:
                self._stream.stop()
                self._stream.close()
            except Exception as e:          # a device that vanished mid-song: nothing to stop
                log.warning("audio stream did not close cleanly: %s", e)
            self._stream = None


def open_player(audio_path, *, no_audio: bool, clock) -> tuple[object, str | None]:
    """(player, warning or None). Falls back to a silent clock when no device can play."""
    if no_audio or audio_path is None:
        return ClockPlayer(clock), None
    if getattr(clock, "virtual", False):
        return ClockPlayer(clock), "a virtual clock paces the run: the song is not played"
    try:
        import sounddevice as sd
    except (ImportError, OSError) as e:
        return ClockPlayer(clock), (f"cannot play sound ({e}); dancing without music, clocked by the system clock "
                                    "(install PortAudio: Debian 'libportaudio2', and 'pip install sounddevice')")
    try:
        sd.query_devices(kind="output")
    except Exception as e:
        return ClockPlayer(clock), f"no sound output device ({e}); dancing without music, clocked by the system clock"
    try:
        import soundfile as sf

        data, sr = sf.read(str(audio_path), dtype="float32", always_2d=True)
    except Exception as e:
        return ClockPlayer(clock), f"cannot decode {audio_path} for playback ({e}); dancing without music"
    return SoundDevicePlayer(data, sr), None
