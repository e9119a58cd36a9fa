"""Operator commands: what the console sends the engine (``Session.apply``)."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from enum import StrEnum
from typing import Any


class CommandKind(StrEnum):
    """What an ``OperatorCommand`` asks for; the value is its name on the wire and in
    recordings (``/trial/events`` ``operator``)."""

    ESTOP = "estop"
    RECOVER = "recover"
    TRIAL = "trial"  # toggle start/stop
    SET_SCALE = "set_scale"  # value = (name, new value)
    CLUTCH = "clutch"
    MODE_EVENT = "mode_event"  # value = a ModeEvent's value
    KEYBOARD = "keyboard"  # value = bool
    KEY = "key"  # value = key name
    QUIT = "quit"  # ends the transport's loop; the session never sees it


@dataclass(frozen=True)
class OperatorCommand:
    """A command from the operator console to the engine.

    ``kind``: a ``CommandKind`` or its name (``OperatorCommand("estop")``); a name that is
    none is kept as given, and ``Session.apply`` reports it.
    """

    kind: CommandKind | str
    value: Any = None

    def __post_init__(self) -> None:
        if not isinstance(self.kind, CommandKind):
            with contextlib.suppress(ValueError, TypeError):
                object.__setattr__(self, "kind", CommandKind(self.kind))
