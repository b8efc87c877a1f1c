"""Headless MP4 of a simulated dance, with the song muxed in.

Rendering uses ``mujoco.Renderer`` off-screen. On a machine without a display,
``import robodance.sim`` selects ``MUJOCO_GL=osmesa`` (Debian ``libosmesa6``) or, without
it, ``egl``, before mujoco is imported (mujoco reads the variable once). Frames are piped
to the ffmpeg binary that the ``imageio-ffmpeg`` wheel carries (H.264, yuv420p) and the
song, when given, is muxed as AAC and cut to the video's length.

The video's clock is the song's: frame ``f`` shows the simulated state at song time
``f / fps`` (the last recorded state at or before it; the stand pose before the first).
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path

import numpy as np

import robodance.sim  # noqa: F401  (chooses the headless GL back-end before mujoco loads)
from robodance.errors import InputError, RobodanceError
from robodance.robot.profile import RobotProfile
from robodance.sim.simulate import SimResult, load_model

log = logging.getLogger(__name__)


def _states(result_or_qpos, qpos_rate_hz: float | None, model) -> tuple[np.ndarray, np.ndarray]:
    """(K, nq) qpos and (K,) song times of the states to render."""
    if isinstance(result_or_qpos, SimResult):
        return np.asarray(result_or_qpos.qpos), np.asarray(result_or_qpos.state_times_s)
    qpos = np.asarray(result_or_qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq or qpos.shape[0] < 1:
        raise InputError(f"qpos must be (K, {model.nq}) for this robot, found {qpos.shape}")
    if qpos_rate_hz is None or not qpos_rate_hz > 0:
        raise InputError("render_video of a raw qpos array needs qpos_rate_hz (the rate of its rows)")
    return qpos, np.arange(qpos.shape[0]) / float(qpos_rate_hz)


def make_renderer(model, *, width: int, height: int):
    """A ``mujoco.Renderer``, or RobodanceError saying how to get one."""
    import mujoco

    if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
        raise InputError(f"video size {width}x{height} exceeds the model's offscreen buffer "
                         f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}")
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as e:  # GL context creation failures come as several types
        backend = os.environ.get("MUJOCO_GL", "(unset: glfw)")
        raise RobodanceError(
            f"cannot create an OpenGL renderer for the video (MUJOCO_GL={backend}): {e}. "
            "On a headless Linux machine install OSMesa (Debian: apt-get install libosmesa6) and run with "
            "MUJOCO_GL=osmesa, or MUJOCO_GL=egl with a working EGL driver; the variable must be set before "
            "mujoco is imported"
        ) from None


def mp4_problem(path: str | Path) -> str:
    """What is wrong with the MP4 at ``path`` as a file ("" when nothing): its top-level boxes must
    tile the file exactly and include the media data (mdat) and the index (moov) a player needs."""
    import struct

    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            pos, kinds = 0, set()
            while pos < size:
                f.seek(pos)
                head = f.read(16)
                if len(head) < 8:
                    return f"a box header cut short at byte {pos}"
                n, kind = struct.unpack(">I4s", head[:8])
                if n == 1:
                    if len(head) < 16:
                        return f"a box header cut short at byte {pos}"
                    n = struct.unpack(">Q", head[8:16])[0]
                elif n == 0:
                    n = size - pos                       # the last box runs to the end of the file
                if n < 8 or pos + n > size:
                    return f"the {kind.decode('latin-1')!r} box at byte {pos} is cut short"
                kinds.add(kind)
                pos += n
    except OSError as e:
        return f"cannot read it: {e.strerror or e}"
    missing = [k.decode() for k in (b"mdat", b"moov") if k not in kinds]
    return f"no {' and no '.join(missing)} box" if missing else ""


def render_video(
    result_or_qpos,
    profile: RobotProfile,
    *,
    out_path: str | Path,
    fps: float,
    width: int = 640,
    height: int = 480,
    audio_path: str | Path | None = None,
    qpos_rate_hz: float | None = None,
    camera: str = "track",
    start_s: float = 0.0,
    end_s: float | None = None,
) -> Path:
    """Render the simulated motion to an MP4 and return its path.

    result_or_qpos: a SimResult (its qpos and song-clock state times), or a (K, nq)
    float64 qpos array sampled at ``qpos_rate_hz`` starting at song time 0.
    fps: video frame rate (Hz). Frames cover song time [start_s, end_s) (end_s
    defaults to the last state). audio_path: the song, muxed in (AAC), or None.
    Raises RobodanceError when no OpenGL renderer can be created, InputError for bad
    arguments.
    """
    import imageio_ffmpeg
    import mujoco

    if not (math.isfinite(fps) and fps > 0):
        raise InputError(f"fps must be positive, found {fps}")
    if audio_path is not None and not Path(audio_path).is_file():
        raise InputError(f"song file {audio_path} not found")
    out = Path(out_path)
    if not out.parent.is_dir():
        raise InputError(f"cannot write the video to {out}: folder {out.parent} does not exist")
    model = load_model(profile)
    qpos, times = _states(result_or_qpos, qpos_rate_hz, model)
    end = float(times[-1]) if end_s is None else float(end_s)
    n_frames = int(math.floor((end - start_s) * fps + 1e-9)) + 1
    if n_frames < 1:
        raise InputError(f"nothing to render between {start_s} s and {end} s")
    frame_t = start_s + np.arange(n_frames) / fps
    rows = np.clip(np.searchsorted(times, frame_t + 1e-9, side="right") - 1, 0, len(times) - 1)
    cam = camera if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) >= 0 else -1
    if cam == -1:
        log.warning("robot model has no camera %r; using the free camera", camera)
    data = mujoco.MjData(model)
    renderer = make_renderer(model, width=width, height=height)
    # macro_block_size 16 would resize odd sizes; 640x480 etc. are multiples already
    writer = imageio_ffmpeg.write_frames(
        str(out), (width, height), fps=fps, codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
        quality=7, macro_block_size=1, ffmpeg_log_level="error",
        audio_path=None if audio_path is None else str(audio_path),
        audio_codec=None if audio_path is None else "aac",
        output_params=["-shortest"] if audio_path is not None else None,
    )
    try:
        try:
            writer.send(None)
        except Exception as e:
            raise RobodanceError(f"cannot start ffmpeg to write {out}: {e}") from None
        last = -1
        frame = None
        for r in rows:
            if r != last:
                data.qpos[:] = qpos[r]
                mujoco.mj_forward(model, data)
                renderer.update_scene(data, camera=cam)
                frame = renderer.render()
                last = r
            writer.send(np.ascontiguousarray(frame))
    finally:
        writer.close()
        renderer.close()
    # imageio-ffmpeg does not report ffmpeg's exit status: a full disk left an MP4 without its index
    # ("Error writing trailer") that the CLI then put in place of the user's video (QA, session 13)
    problem = mp4_problem(out)
    if problem:
        raise RobodanceError(f"ffmpeg could not finish the video {out} ({problem}); is the disk full?")
    log.info("wrote %s: %d frames at %g fps (%dx%d)%s", out, n_frames, fps, width, height,
             " with audio" if audio_path else "")
    return out
