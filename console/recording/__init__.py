"""Session recording to MCAP (DESIGN.md §13).

One MCAP file per session: JSON messages with JSON Schema, Foxglove's
``foxglove.PoseInFrame`` (``/robot/eef``) and ``foxglove.FrameTransforms`` (``/tf``)
schemas so Foxglove shows poses and frames with no set-up, a ``teleop.session`` metadata
record and attachments (gesture model, calibration). The parts:

- ``schema``: record names, JSON Schemas, the channel table (standard library only);
- ``pack``: the console side's packing of payloads into builtin values;
- ``recorder``: ``Recorder``, the non-blocking hand-over to the writer process;
- ``writer``: the writer process (``python -m console.recording.writer``): JSON, MCAP;
- ``reader``: ``open_reader``, the tolerant, streaming reader.

Names are resolved on first use (PEP 562): the writer process, which imports this
package, loads neither NumPy nor the recorder.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "console.recording.schema": ("CHANNELS", "CHANNELS_RECORD", "CRC_KEY", "END_RECORD",
                                 "FORMAT", "INPUT_TOPICS", "SESSION_RECORD"),
    "console.recording.pack": ("_pack", "_pack_sample", "session_metadata"),
    "console.recording.recorder": ("BATCH_MESSAGES", "BATCH_S", "CHECK_NS", "STATUS_S",
                                   "Recorder", "attachments_problem", "create_file"),
    "console.recording.writer": ("TickStream", "_sample_json", "encode_message",
                                 "tick_messages"),
    "console.recording.reader": ("MAGIC", "Message", "Recording", "open_reader",
                                 "sample_from_json"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = sorted(n for n in _MODULE_OF if not n.startswith("_"))


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'console.recording' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
