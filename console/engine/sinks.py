"""Several feedback sinks in one session: every sink's output kept, recorded and shown.

The first sink (profile order) travels in ``Recorder.log_tick`` as before: a
``/feedback/vibration`` message without a ``sink`` key, which belongs to the first role
of the recording's ``feedback`` metadata (old recordings: their only sink). Every other
sink's output is its own ``/feedback/vibration`` message with ``"sink": role``, at the
same log time (one per tick). ``console.recording.Recording.feedback`` reads both back.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def log_other_sinks(recorder: Any, t_ns: int,
                    feedback: Mapping[str, tuple[float, float, float]]) -> None:
    """Record the outputs (Hz per axis of ``B``) of every sink but the first, by role."""
    first = True
    for role, vibration in feedback.items():
        if first:
            first = False
            continue
        recorder.log("/feedback/vibration", t_ns, {"vibration_hz": vibration, "sink": role})
