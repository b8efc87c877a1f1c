"""MuJoCo validation of joint trajectories: simulate, check, render.

``simulate`` (robodance.sim.simulate) plays a JointTrajectory on the robot's MJCF
through the safety contract and returns a SimResult with PASS/WARN/FAIL checks;
``render_video`` (robodance.sim.video) writes an MP4 with the song; ``view_live``
(robodance.sim.viewer) replays it in the interactive viewer.

mujoco is imported lazily by those modules, never by ``import robodance.sim``.
Importing this package chooses a headless OpenGL back-end (``MUJOCO_GL``) when none is
set and no display exists, because mujoco reads the variable once, at its own import.
"""

from __future__ import annotations

import ctypes.util
import os
import sys


def _configure_headless_gl() -> None:
    """Set MUJOCO_GL for a machine without a display, before mujoco is imported."""
    if "MUJOCO_GL" in os.environ or "mujoco" in sys.modules:
        return
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or sys.platform != "linux":
        return
    if ctypes.util.find_library("OSMesa"):
        os.environ["MUJOCO_GL"] = "osmesa"
    elif ctypes.util.find_library("EGL"):
        os.environ["MUJOCO_GL"] = "egl"


_configure_headless_gl()
