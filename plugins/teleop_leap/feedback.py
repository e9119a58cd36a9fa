"""The ``vibrotactile`` feedback sink: three vibrators, frequency proportional to |F_i|.

Per axis ``i`` of ``B`` (x, y, z), the rendered frequency is

    f_i = clip(k · |F_i|, f_min, f_max)  if |F_i| ≥ deadband, else 0,   k = f_max / force_full

so it rises linearly with the contact force and saturates at ``force_full_n``
(default the 70 N stop, where the vibration is strongest); ``f_min`` is the lowest
frequency the actuator renders. What was rendered is returned (the engine shows it and
records it on ``/feedback/vibration``). No device is needed: this sink computes the
drive; a hardware driver would send ``f_i`` to the actuators in ``feed``.
"""

from __future__ import annotations

import numpy as np

from console import Feedback, FeedbackSink, Option, SafetyStatus


class VibrotactileSink(FeedbackSink):
    """Per-axis vibration frequency proportional to the contact force."""

    name = "vibrotactile"
    description = "three vibrators (x, y, z of B), frequency proportional to |F_i|"
    options = (
        Option("f_min_hz", "float", 40.0, "lowest rendered frequency (Hz)", min=0.0,
               max=1000.0),
        Option("f_max_hz", "float", 250.0, "highest rendered frequency (Hz)", min=1.0,
               max=1000.0),
        Option("force_full_n", "float", 70.0, "force at which f_max is reached (N)", min=0.1,
               max=1000.0),
        Option("deadband_n", "float", 1.0, "forces below this render nothing (N)", min=0.0,
               max=100.0),
    )

    @classmethod
    def validate(cls, options) -> list[str]:
        """``f_min_hz`` must not be above ``f_max_hz``."""
        if options["f_min_hz"] > options["f_max_hz"]:
            return [f"f_min_hz: {options['f_min_hz']} Hz is above f_max_hz "
                    f"{options['f_max_hz']} Hz"]
        return []

    def __init__(self, options=None, context=None) -> None:
        super().__init__(options, context)
        problems = self.validate(self.opts)
        if problems:
            raise ValueError(f"vibrotactile: {problems[0]}")
        self.last = Feedback()

    def frequencies(self, force: np.ndarray) -> np.ndarray:
        """``(3,)`` frequencies (Hz) for a force in ``B`` (N); non-finite axes render 0."""
        o = self.opts
        k = o["f_max_hz"] / o["force_full_n"]
        dead = max(o["deadband_n"], 1e-12)
        out = np.zeros(3)
        for i, fi in enumerate(np.asarray(force, dtype=float).reshape(-1)[:3].tolist()):
            a = abs(fi)
            if a == a and a != float("inf") and a >= dead:  # finite and above the deadband
                out[i] = min(max(k * a, o["f_min_hz"]), o["f_max_hz"])
        return out

    def feed(self, force: np.ndarray, torque: np.ndarray, safety: SafetyStatus) -> Feedback:
        hz = self.frequencies(force)
        self.last = Feedback(tuple(float(x) for x in hz))
        return self.last
