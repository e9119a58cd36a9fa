"""The mode finite-state machine shared by both schemes (DESIGN.md §7).

Initially STANDBY. START -> COARSE. STOP -> STANDBY from anywhere. CLUTCH toggles
CLUTCH (returning to the mode it left). COARSE / FINE switch scale presets. In FINE,
SINGLE_AXIS_HELD enters SINGLE_AXIS until SINGLE_AXIS_RELEASED (back to FINE).
ROTATION toggles ROTATION (returning to the mode it left). REPRODUCE starts the learned
replay, which only STOP ends. Gripper events act in every motion mode. Every
accepted event is returned as a ``Transition`` so the engine records it.
"""

from __future__ import annotations

from dataclasses import dataclass

from console.types import Mode, ModeEvent

MOTION_MODES = frozenset({Mode.COARSE, Mode.FINE, Mode.SINGLE_AXIS, Mode.ROTATION,
                          Mode.REPRODUCTION})
"""Modes in which the robot may move."""


@dataclass(frozen=True, slots=True)
class Transition:
    """One accepted event: ``old`` -> ``new`` (equal for gripper events)."""

    event: ModeEvent
    old: Mode
    new: Mode
    t_ns: int


class ModeMachine:
    """The FSM; also holds the gripper closure set by gripper events (0 open, 1 closed)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Back to STANDBY with the gripper open."""
        self.mode = Mode.STANDBY
        self.gripper = 0.0
        self._resume = Mode.COARSE

    def handle(self, event: ModeEvent, t_ns: int = 0) -> Transition | None:
        """Apply one event; return the transition, or None when the event does not apply."""
        old = self.mode
        new = self._next(event, old)
        if new is None:
            return None
        if event is ModeEvent.GRIPPER_OPEN:
            self.gripper = 0.0
        elif event is ModeEvent.GRIPPER_CLOSE:
            self.gripper = 1.0
        self.mode = new
        return Transition(event, old, new, t_ns)

    def _next(self, event: ModeEvent, mode: Mode) -> Mode | None:
        E, M = ModeEvent, Mode
        if event is E.STOP:
            return M.STANDBY if mode is not M.STANDBY else None
        if mode is M.STANDBY:
            return M.COARSE if event is E.START else None
        if event is E.START or mode is M.REPRODUCTION:
            return None
        if event in (E.GRIPPER_OPEN, E.GRIPPER_CLOSE):
            return mode
        if event is E.CLUTCH:
            if mode is M.CLUTCH:
                return self._resume
            self._resume = M.FINE if mode is M.SINGLE_AXIS else mode
            return M.CLUTCH
        if mode is M.CLUTCH:
            return None
        if event is E.COARSE:
            return M.COARSE if mode is not M.COARSE else None
        if event is E.FINE:
            return M.FINE if mode is not M.FINE else None
        if event is E.SINGLE_AXIS_HELD:
            return M.SINGLE_AXIS if mode is M.FINE else None
        if event is E.SINGLE_AXIS_RELEASED:
            return M.FINE if mode is M.SINGLE_AXIS else None
        if event is E.ROTATION:
            if mode is M.ROTATION:
                return self._resume
            self._resume = M.FINE if mode is M.SINGLE_AXIS else mode
            return M.ROTATION
        if event is E.REPRODUCE:
            return M.REPRODUCTION if mode is not M.REPRODUCTION else None
        return None
