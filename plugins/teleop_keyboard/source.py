"""The ``keyboard`` source: console key presses -> EEF twist (kind ``eef``).

A motion key (arrows: the top view's screen directions, x→ y↑; page up / down: z) sets
the linear velocity along one axis of B for ``hold_s`` after the
press (terminals repeat a held key at ~30 Hz, so holding a key moves steadily and
releasing it stops within ``hold_s``). ``g`` toggles the gripper, ``enter`` sends START.
"""

from __future__ import annotations

import numpy as np

from console import InputSource, ModeEvent, Option, Sample, SampleBounds, SourceHealth

KEYS = {
    "right": (3, +1.0), "left": (3, -1.0),       # ±x: right / left on the top view (x→)
    "up": (4, +1.0), "down": (4, -1.0),          # ±y: up / down on the top view (y↑)
    "pageup": (5, +1.0), "pagedown": (5, -1.0),  # ±z: up / down on the side view (z↑)
}
"""Key -> (twist index, sign): the arrows move the TCP in the screen directions of the
dashboard's top view (x to the right, y up), page up / down along z."""


class KeyboardSource(InputSource):
    """Arrow keys move in x/y, page up/down in z; ``g`` gripper; ``enter`` START."""

    name = "keyboard"
    description = "drive the EEF from the console keyboard (arrows, page up/down, g, enter)"
    kind = "eef"
    bounds = SampleBounds(ranges={"twist": (-0.25, 0.25), "gripper": (0.0, 1.0)},
                          shapes={"twist": (6,), "gripper": (1,)})
    """One axis at most ``speed`` (≤ 0.25 m/s), the gripper 0 or 1."""
    options = (
        Option("speed", "float", 0.05, "linear speed while a key is held (m/s)", min=0.0,
               max=0.25),
        Option("hold_s", "float", 0.15, "motion continues this long after a press (s)",
               min=0.01, max=2.0),
    )

    def open(self) -> None:
        self._twist = np.zeros(6)
        self._until_ns = 0
        self._gripper = 0.0
        self._events: list[ModeEvent] = []
        self._last_ns: int | None = None
        self._presses = 0
        self._ignored = 0

    def key(self, key: str, now_ns: int) -> bool:
        if not hasattr(self, "_twist"):
            self.open()
        if key in KEYS:
            axis, sign = KEYS[key]
            self._twist = np.zeros(6)
            self._twist[axis] = sign * self.opts["speed"]
            self._until_ns = now_ns + int(self.opts["hold_s"] * 1e9)
        elif key == "g":
            self._gripper = 1.0 - self._gripper
            self._events.append(ModeEvent.GRIPPER_CLOSE if self._gripper else
                                ModeEvent.GRIPPER_OPEN)
        elif key == "enter":
            self._events.append(ModeEvent.START)
        else:
            self._ignored += 1
            return False
        self._presses += 1
        return True

    def read(self, now_ns: int) -> Sample | None:
        if not hasattr(self, "_twist"):
            self.open()
        twist = self._twist if now_ns < self._until_ns else np.zeros(6)
        events, self._events = tuple(self._events), []
        self._last_ns = now_ns
        return Sample(now_ns, self.context.role, "eef",
                      {"twist": twist.copy(), "gripper": np.array([self._gripper])}, events)

    def health(self, now_ns: int) -> SourceHealth:
        age = float("inf") if self._last_ns is None else (now_ns - self._last_ns) * 1e-9
        return SourceHealth(self.context.role, 0.0, age, getattr(self, "_ignored", 0), True)
