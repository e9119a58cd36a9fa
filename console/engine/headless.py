"""``run_headless``: one trial without a UI, the ``teleop run`` report."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from console.engine.session import Session
from console.plugins import Registry
from console.plugins import registry as load_registry
from console.profiles import Profile


def run_headless(profile: Profile, *, seed: int | None = None, task: str | None = None,
                 operator: str | None = None, duration_s: float | None = None,
                 realtime: bool = False, record: str | Path | None = None,
                 plugins_dir: str | Path | None = None,
                 recorded: Mapping[str, bytes] | None = None,
                 overwrite: bool = False,
                 stop: Callable[[], bool] | None = None,
                 registry: Registry | None = None,
                 foxglove: tuple[str, int] | None = None,
                 origin_ns: int = 0) -> dict[str, Any]:
    """Run one trial without a UI and return the report (the ``teleop run --json`` object);
    ``recorded``: the attachments of the recording a replay replays; ``overwrite``: the
    recording may replace an existing file; ``stop``: polled once per tick, True ends the
    trial early (the run then closes as at its end); ``registry``: the plugins (default:
    the one for ``plugins_dir``, or the profile's); ``foxglove``: (host, port) to stream the
    run to Foxglove live; ``origin_ns``: the first simulated tick's engine time (ns)."""
    if registry is None:
        registry = load_registry(plugins_dir or profile.plugins_dir)
    if task:
        profile = profile.with_task(task, registry)
    if operator:
        profile = profile.with_operator(operator, registry)
    session = Session(profile, seed=seed, record=record, realtime=realtime,
                      registry=registry, recorded=recorded, overwrite=overwrite,
                      own_process=realtime,  # a real-time run has its process to itself
                      foxglove=foxglove)
    try:
        session.open()
        if realtime:
            session.claim_loop_thread()
        t0 = time.perf_counter()  # the trial's wall time: loading the scene is not ticking
        session.run(duration_s=duration_s, stop=stop, origin_ns=origin_ns)
        wall_s = time.perf_counter() - t0
    finally:
        session.close()
    return session.report(wall_s)
