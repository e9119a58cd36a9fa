"""One hang trial: a real-time run whose mapper, input source, backend step or task update
hangs; what the watchdog did and when (shared by ``test_hangs.py`` and ``bench/hangs.py``)."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from console.engine import Session
from console.profiles import parse_profile
from console.types import Status

PLUGINS = Path(__file__).resolve().parent / "hang_plugins.py"
STAGES = {"mapper": "mapper", "input": "input.src", "backend": "backend", "task": "task"}
"""Where each hang goes: stage -> the profile section whose plugin hangs."""


def plugins_dir(folder: Path) -> Path:
    """``folder`` with the hang plugins in it (a ``--plugins-dir``)."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(PLUGINS, folder / PLUGINS.name)
    return folder


def profile_text(stage: str, how: str, *, backend: str = "point", hang_s: float = 1.0,
                 at: int = 25) -> str:
    """A real-time profile whose ``stage`` plugin hangs ``how`` (``once`` / ``every``)."""
    hang = f'hang = "{how}"\nhang_s = {hang_s}\nat = {at}\n'
    sections = {"input.src": 'plugin = "hang-source"\n', "mapper": 'plugin = "hang-mapper"\n',
                "backend": f'plugin = "hang-{backend}"\n', "task": 'plugin = "hang-task"\n'}
    sections[STAGES[stage]] += hang
    body = "".join(f"[{name}]\n{text}\n" for name, text in sections.items())
    return (f'[operator]\nname = "hang-{stage}-{how}"\n\n[engine]\nperiod_s = 0.002\n'
            f"max_trial_s = 5.0\n\n{body}")


def hang_trial(stage: str, how: str, folder: Path, *, backend: str = "point",
               hang_s: float = 1.0, record: Path | None = None) -> dict:
    """Run one real-time trial (as ``teleop run --realtime``) with ``stage`` hanging.

    Returns (ms): ``to_hold`` (hang start -> ``backend.hold()``), ``to_zero`` (hang start
    -> the backend's commanded twist zero: the hold, or a zero ``send`` before it),
    ``to_exit`` (the watchdog's latch -> ``Session.run`` returned), ``to_closed`` (latch
    -> the session closed), ``moved_after_hold`` (the largest |twist| sent after the hold),
    the latch reason and the events.
    """
    text = profile_text(stage, how, backend=backend, hang_s=hang_s)
    profile = parse_profile(text, path=folder / "p.toml", plugins_dir=folder)
    session = Session(profile, plugins_dir=folder, realtime=True, own_process=True,
                      record=record)
    session.open()
    try:
        session.run()
        returned = time.perf_counter()
    finally:
        session.close()
    closed = time.perf_counter()
    plugin = {"mapper": session.mapper, "input": session.sources["src"],
              "backend": session.backend, "task": session.task}[stage]
    started = plugin.__dict__.get("hang_started", [])
    holds = session.backend.__dict__.get("holds", [])
    sends = session.backend.__dict__.get("sends", [])
    wd = session.watchdog
    out = {"stage": stage, "how": how, "backend": backend, "latched": sorted(
        c.name for c in session.governor.latched), "reason": session.governor.reasons.get(
        Status.PLUGIN_FAULT, ""), "events": list(session.events), "hangs": len(started)}
    if not started or not holds or wd.latched_at is None:
        return out
    t0, hold = started[0], holds[0]
    zero = min([hold] + [t for t, v in sends if t >= t0 and v == 0.0])
    out.update(to_hold=(hold - t0) * 1e3, to_zero=(zero - t0) * 1e3,
               to_exit=(returned - wd.latched_at) * 1e3, to_closed=(closed - wd.latched_at) * 1e3,
               moved_after_hold=max([v for t, v in sends if t > hold], default=0.0))
    return out
