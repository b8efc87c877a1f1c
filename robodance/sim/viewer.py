"""Replay a simulated dance in MuJoCo's interactive viewer, in real time, with the song.

``view_live`` needs a display (DISPLAY or WAYLAND_DISPLAY; on macOS run under
``mjpython``). It returns False at once when there is none, so a caller can fall back
to :func:`robodance.sim.video.render_video`. The song, when given, plays through
``sounddevice`` (if installed) and the replay is clocked by the audio stream's time.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path

import numpy as np

from robodance.errors import InputError
from robodance.robot.profile import RobotProfile
from robodance.sim.simulate import SimResult, load_model

log = logging.getLogger(__name__)


def has_display() -> bool:
    """True when an interactive window can be opened."""
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _play_audio(audio_path: Path, start_s: float):
    """Start the song at ``start_s``; return (stream-time function, stop function) or None."""
    try:
        import sounddevice as sd
        import soundfile as sf
    except Exception as e:  # missing package or no PortAudio
        log.warning("no audio playback (%s); replaying silently", e)
        return None
    try:
        y, sr = sf.read(str(audio_path), dtype="float32", always_2d=True)
        y = y[int(max(0.0, start_s) * sr):]
        sd.play(y, sr)
    except Exception as e:  # no output device etc.
        log.warning("could not play %s (%s); replaying silently", audio_path, e)
        return None
    t_start = time.perf_counter()
    return (lambda: start_s + time.perf_counter() - t_start), sd.stop


def view_live(result: SimResult, profile: RobotProfile, *, audio_path: str | Path | None = None,
              start_s: float | None = None) -> bool:
    """Replay ``result.qpos`` in the passive viewer at real speed; False if no display.

    Plays from song time ``start_s`` (default: 0, or the first state if later) to the
    last state; closing the window stops early. Returns True when a window was shown.
    """
    if not has_display():
        log.info("no display (DISPLAY/WAYLAND_DISPLAY unset); not opening the viewer")
        return False
    if audio_path is not None and not Path(audio_path).is_file():
        raise InputError(f"song file {audio_path} not found")
    import mujoco
    import mujoco.viewer

    model = load_model(profile)
    data = mujoco.MjData(model)
    times = np.asarray(result.state_times_s)
    qpos = np.asarray(result.qpos)
    t_begin = float(max(0.0, times[0])) if start_s is None else float(start_s)
    try:
        viewer = mujoco.viewer.launch_passive(model, data)
    except Exception as e:  # GLFW cannot open a window after all
        log.warning("cannot open the MuJoCo viewer: %s", e)
        return False
    audio = _play_audio(Path(audio_path), t_begin) if audio_path is not None else None
    wall0 = time.perf_counter()
    clock = audio[0] if audio else (lambda: t_begin + time.perf_counter() - wall0)
    try:
        with viewer:
            cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "track")
            if cam >= 0:
                viewer.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
                viewer.cam.fixedcamid = cam
            while viewer.is_running():
                t = clock()
                if t > times[-1]:
                    break
                r = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1))
                data.qpos[:] = qpos[r]
                mujoco.mj_forward(model, data)
                viewer.sync()
                time.sleep(1.0 / 120.0)
    finally:
        if audio:
            audio[1]()
    return True
