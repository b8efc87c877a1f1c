"""Headless video (osmesa/egl) with the song muxed in, and the live viewer's no-display path."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

import robodance.sim  # noqa: F401  (selects the headless GL back-end before mujoco loads)
from robodance.errors import InputError, RobodanceError
from robodance.robot.profile import load_profile
from robodance.sim.demo import arm_dance
from robodance.sim.simulate import load_model, simulate


@pytest.fixture(scope="module")
def op3_result():
    p = load_profile("op3")
    return p, simulate(arm_dance(p, duration_s=1.0, rate_hz=100.0), p, settle_s=0.2)


def _renderer_or_skip(model, w, h):
    from robodance.sim.video import make_renderer

    try:
        return make_renderer(model, width=w, height=h)
    except RobodanceError as e:
        pytest.skip(f"no OpenGL renderer on this machine (install libosmesa6): {e}")


def test_rendered_frame_shows_the_robot(op3_result):
    import mujoco

    p, res = op3_result
    m = load_model(p)
    r = _renderer_or_skip(m, 160, 120)
    try:
        d = mujoco.MjData(m)
        d.qpos[:] = res.qpos[-1]
        mujoco.mj_forward(m, d)
        r.update_scene(d, camera="track")
        img = r.render()
    finally:
        r.close()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    # the robot (light shell) is in the middle of the picture, not at the corners
    centre = img[40:80, 60:100].astype(float)
    assert centre.max() > 180 and img.std() > 10


def test_video_has_frames_and_the_song(op3_result, short_song, tmp_path):
    import imageio_ffmpeg

    from robodance.sim.video import render_video

    p, res = op3_result
    _renderer_or_skip(load_model(p), 16, 16).close()
    out = render_video(res, p, out_path=tmp_path / "dance.mp4", fps=10, width=160, height=120,
                       audio_path=short_song)
    assert out.is_file() and out.stat().st_size > 1000
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(out)],
                           capture_output=True, text=True).stderr
    assert "Video: h264" in probe and "Audio: aac" in probe
    frames = imageio_ffmpeg.read_frames(str(out))
    meta = next(frames)
    assert tuple(meta["size"]) == (160, 120)
    n = sum(1 for _ in frames)
    expected = int(np.floor(res.state_times_s[-1] * 10 + 1e-9)) + 1
    assert abs(n - expected) <= 1


def test_raw_qpos_needs_its_rate(op3_result, tmp_path):
    from robodance.sim.video import render_video

    p, res = op3_result
    with pytest.raises(InputError, match="qpos_rate_hz"):
        render_video(res.qpos, p, out_path=tmp_path / "x.mp4", fps=10)
    with pytest.raises(InputError, match="does not exist"):
        render_video(res, p, out_path=tmp_path / "no" / "x.mp4", fps=10)
    with pytest.raises(InputError, match="qpos must be"):
        render_video(res.qpos[:, :5], p, out_path=tmp_path / "x.mp4", fps=10, qpos_rate_hz=100.0)


def test_view_live_without_display_returns_false(op3_result, monkeypatch):
    from robodance.sim import viewer

    p, res = op3_result
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(viewer.sys, "platform", "linux")
    assert viewer.view_live(res, p) is False


def test_no_renderer_is_a_clear_robodance_error(tmp_path):
    """With the GLFW back-end and no display, make_renderer raises RobodanceError naming the fix."""
    import os
    import sys

    code = (
        "import mujoco\n"
        "from robodance.errors import RobodanceError\n"
        "from robodance.robot.profile import load_profile\n"
        "from robodance.sim.simulate import load_model\n"
        "from robodance.sim.video import make_renderer\n"
        "try:\n"
        "    make_renderer(load_model(load_profile('op3')), width=64, height=48)\n"
        "except RobodanceError as e:\n"
        "    print('RDERR', e)\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = "glfw"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert "RDERR" in out.stdout, out.stdout + out.stderr
    assert "libosmesa6" in out.stdout and "MUJOCO_GL" in out.stdout


def test_an_mp4_without_its_index_is_found(tmp_path):
    """ffmpeg's exit status is not reported by imageio-ffmpeg: on a full disk it wrote the frames but
    not the index ("Error writing trailer") and the CLI put that file in place of the user's video."""
    import imageio_ffmpeg

    from robodance.sim.video import mp4_problem

    good = tmp_path / "good.mp4"
    w = imageio_ffmpeg.write_frames(str(good), (64, 48), fps=10, macro_block_size=1, ffmpeg_log_level="error")
    w.send(None)
    for k in range(10):
        w.send(np.full((48, 64, 3), 20 * k, dtype=np.uint8))
    w.close()
    assert mp4_problem(good) == ""
    data = good.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[:-100])
    assert "cut short" in mp4_problem(cut)
    # frames but no index (what a failed trailer leaves): ftyp + mdat only
    (tmp_path / "noindex.mp4").write_bytes(b"\x00\x00\x00\x10ftypisom\x00\x00\x02\x00" + b"\x00\x00\x00\x0cmdat\x00\x00\x00\x00")
    assert mp4_problem(tmp_path / "noindex.mp4") == "no moov box"
    assert "cannot read" in mp4_problem(tmp_path / "missing.mp4")
