"""The engine (DESIGN.md §3): the fixed-rate loop and the transports that run it.

- ``session``: ``Session`` (the loop and its stages); ``headless``: ``run_headless``;
- ``sinks``: several feedback sinks' outputs in the recording;
- ``commands``: ``OperatorCommand`` and its ``CommandKind``;
- ``outputs``: the session's snapshot, report and recording set-up;
- ``guard``: the guard around every plugin call (``label``, ``construct``, ``Guarded``);
- ``validity``: INVALID_INPUT episodes and rejected samples per source (``Validity``);
- ``realtime``: the loop's core (``loop_core``), ``SCHED_FIFO``, PM QoS;
- ``loop``: the session's real-time loop (``claim_loop_thread``, ``run_realtime``);
- ``watchdog``: the thread that holds the robot while a call hangs (``Watchdog``);
- ``transport``: ``EngineHandle``, ``InlineEngine``, ``ProcessEngine``, ``start_engine``;
- ``process``: the engine's own process (``python -m console.engine.process``).
"""

from console.engine.commands import CommandKind, OperatorCommand
from console.engine.headless import run_headless
from console.engine.outputs import RING
from console.engine.realtime import (
    RT_CORE_ENV,
    IdleLatencyRequest,
    device_interrupts,
    loop_core,
    move_tasks,
    quietest_core,
)
from console.engine.session import MISS_RING, SHARED_HANG_FLOOR_S, STAGES, Session
from console.engine.transport import EngineHandle, InlineEngine, ProcessEngine, start_engine

__all__ = [
    "MISS_RING", "RING", "RT_CORE_ENV", "SHARED_HANG_FLOOR_S", "STAGES",
    "CommandKind", "EngineHandle", "IdleLatencyRequest", "InlineEngine", "OperatorCommand",
    "ProcessEngine", "Session", "device_interrupts", "loop_core", "move_tasks",
    "quietest_core", "run_headless", "start_engine",
]
