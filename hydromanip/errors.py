"""The exceptions of hydromanip: one root, one subclass per kind of bad input."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class HydromanipError(Exception):
    """Root of every error hydromanip raises on purpose.

    The message is one line that names the problem and what to do about it.
    """


class RobotError(HydromanipError):
    """The robot description (URDF, xacro, example-robot-data name) is unusable."""


class FrameNotFoundError(RobotError):
    """A frame name that is not in the model.

    Attributes:
        name: The name asked for.
        choices: The frame names that do exist.
    """

    def __init__(self, name: str, choices: Iterable[str], what: str = "frame"):
        self.name = name
        self.choices = tuple(choices)
        super().__init__(
            f"{what} {name!r} does not exist{closest(name, self.choices)}; "
            f"choose one of: {', '.join(self.choices)}"
        )


class InputError(HydromanipError, ValueError):
    """An array or number given to a function has the wrong shape or value."""


class ConfigError(HydromanipError):
    """The actuators TOML or a parameter value is invalid."""


class TrajectoryError(HydromanipError):
    """The task path cannot be followed (unreachable, bad numbers)."""


class FeasibilityError(HydromanipError):
    """A limit (joint, stroke, pressure) is violated and strict mode was asked for."""


class OutputError(HydromanipError):
    """The results could not be written."""


class ViewerError(HydromanipError):
    """The Meshcat viewer could not be started or reached."""


def closest(name: str, choices: Iterable[str]) -> str:
    """Return ' (did you mean X?)' for the closest of ``choices``, or ''."""
    hint = difflib.get_close_matches(name, list(choices), n=1)
    return f" (did you mean {hint[0]!r}?)" if hint else ""
