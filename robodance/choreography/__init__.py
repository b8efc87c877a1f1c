"""Choreography: pick pose segments for each music segment, warp them onto the beats, join them.

Public API::

    choreograph(analysis, library, *, seed, fps, options=None, neutral_pose_m=None) -> Choreography
    ChoreographyOptions(method="rule", seam="blend", beat_align=True, ...)
    Choreography(poses, segments, beats_s, downbeats_s, beat_source, seed, options, notes)
    SegmentChoice(kind, start_s, end_s, start_beat, end_beat, move_name, beat_ratio, time_warp, energy, move_energy, move_beats)

Building blocks for the later methods (seed 002 motion graph, seed 000 AFOA/SRM):
:func:`grid.beat_grid`, :mod:`energy`, :mod:`warp`, :func:`seams.assemble`.
"""

from robodance.choreography.core import (
    Choreography,
    ChoreographyOptions,
    SegmentChoice,
    choreograph,
    default_neutral_pose,
)
from robodance.choreography.grid import BeatGrid, beat_grid

__all__ = [
    "BeatGrid",
    "Choreography",
    "ChoreographyOptions",
    "SegmentChoice",
    "beat_grid",
    "choreograph",
    "default_neutral_pose",
]
