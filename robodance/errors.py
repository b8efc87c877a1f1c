"""The one error hierarchy of robodance.

Every error a user can cause or meet (bad file, unknown robot, unsafe dance,
servo fault) is a ``RobodanceError``; the CLI turns it into one clear line and a
non-zero exit. Messages say what was expected, what was found and what to do.
"""

from __future__ import annotations


class RobodanceError(Exception):
    """Base of every error robodance raises on purpose. ``exit_code`` is the CLI's."""

    exit_code = 2


class InputError(RobodanceError):
    """Bad input from the user: a missing or unreadable file, an invalid option or profile."""

    exit_code = 2


class AudioError(InputError):
    """A song that cannot be loaded or analysed (not audio, empty, too short, silent)."""


class MotionError(InputError):
    """A motion file that cannot be parsed or converted to the canonical skeleton."""


class ProfileError(InputError):
    """A robot profile that is unknown, malformed or inconsistent (e.g. inverted limits)."""


class SafetyError(RobodanceError):
    """A trajectory or command that the safety contract refuses."""

    exit_code = 1


class SimulationError(RobodanceError):
    """The simulator diverged or could not load the robot's model."""

    exit_code = 1


class HardwareError(RobodanceError):
    """A servo bus fault: no answer, hardware error bits, a vanished port. CLI exit 3."""

    exit_code = 3
