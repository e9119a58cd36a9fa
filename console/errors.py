"""Errors a user can cause; each carries a one-line message and a short title."""

from __future__ import annotations


class ConsoleError(Exception):
    """Base of every user-facing error: ``str(err)`` is the one line the CLI prints."""

    title = "error"

    def __init__(self, message: str, title: str | None = None) -> None:
        super().__init__(message)
        if title is not None:
            self.title = title


class PluginError(ConsoleError):
    """A plugin is missing, duplicated, failed to load or is misdeclared."""

    title = "plugin error"


class ProfileError(ConsoleError):
    """A profile is invalid; ``problems`` holds every ``FILE:LINE: message``."""

    title = "profile error"

    def __init__(self, problems: list[str]) -> None:
        super().__init__("\n".join(problems))
        self.problems = problems


class EngineError(ConsoleError):
    """The engine failed to start or died."""

    title = "engine error"


class DeviceError(ConsoleError):
    """A device or peer could not be reached or spoke nonsense."""

    title = "device error"


class CalibrationError(ConsoleError):
    """A calibration failed its checks (the message says what went wrong)."""

    title = "calibration error"


class RecordingError(ConsoleError):
    """A recording could not be written or read."""

    title = "recording error"


class UsageError(ConsoleError):
    """A command-line argument is out of range or names something unusable (exit 2)."""

    title = "usage error"
