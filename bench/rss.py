"""Memory over a long session (DESIGN.md §15: "RSS flat over a 1-hour session").

One engine session (default ``demo-mujoco``) runs ``MINUTES`` (60) minutes of session time
in simulated time, recording on, trial after trial as an operator would start them (a new
trial as soon as one ends), and this process's resident set size (RSS, from
``/proc/self/statm``) and the recording writer's are read after every minute. The figure
is the growth from minute 5 (imports, models, the scene and the allocator's pools have
settled) to the end, in MB per hour, for each process, and the writer's per chunk written
(the MCAP writer keeps every chunk's index entry for the summary it writes at the end).

Run: ``.venv/bin/python bench/rss.py [PROFILE] [MINUTES]``.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

SETTLED_MIN = 5  # growth is measured from this minute on


def rss_mb(pid: int | str = "self") -> float:
    """Resident set size of a process (MB), from /proc."""
    pages = int(Path(f"/proc/{pid}/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def main(profile_name: str = "demo-mujoco", minutes: int = 60) -> dict:
    from mcap.reader import make_reader

    from console.engine import Session
    from console.profiles import load_profile
    from console.recording import open_reader

    if minutes <= SETTLED_MIN:
        raise SystemExit(f"bench/rss.py: MINUTES must be more than {SETTLED_MIN}, got {minutes}")
    folder = Path(tempfile.mkdtemp(prefix="bench-rss-"))
    path = folder / "session.mcap"
    session = Session(load_profile(profile_name), seed=0, record=path)
    session.open()
    writer = session.recorder._proc.pid
    per_minute = int(round(60 / session.period_s))
    rows = []
    t0 = time.perf_counter()
    for minute in range(1, minutes + 1):
        for _ in range(per_minute):
            session.between_ticks(())  # a trial whose task is done ends, as at the console
            if not session.trial_running:
                session.start_trial()
            session.tick(session.ticks * session.period_ns)
        rows.append((minute, rss_mb(), rss_mb(writer)))
    wall_s = time.perf_counter() - t0
    if session.trial_running:
        session.stop_trial()
    trials = len(session.results)
    session.close()
    recording = open_reader(path)
    size_mb = path.stat().st_size / 1e6
    with open(path, "rb") as f:
        chunks = len(make_reader(f).get_summary().chunk_indexes)
    shutil.rmtree(folder)
    (m0, e0, w0), (m1, e1, w1) = rows[SETTLED_MIN - 1], rows[-1]
    hours = (m1 - m0) / 60
    return {"profile": profile_name, "minutes": minutes, "trials": trials, "wall_s": wall_s,
            "rows": rows, "engine_growth_mb_per_h": (e1 - e0) / hours,
            "writer_growth_mb_per_h": (w1 - w0) / hours, "file_mb": size_mb,
            "chunks": chunks,
            # per chunk written from minute SETTLED_MIN on (their share of the session's)
            "writer_kb_per_chunk": (w1 - w0) * 1e3 / (chunks * (m1 - m0) / minutes),
            "complete": recording.complete, "damage": list(recording.damage)}


if __name__ == "__main__":
    args = sys.argv[1:]
    res = main(args[0] if args else "demo-mujoco", int(args[1]) if len(args) > 1 else 60)
    print(f"profile {res['profile']}: {res['minutes']} min of session in simulated time "
          f"({res['wall_s']:.0f} s of wall time), recording on, {res['trials']} trials")
    print("  RSS (MB) by minute, engine / recording writer:")
    for minute, engine, writer in res["rows"]:
        if minute in (1, SETTLED_MIN) or minute % 10 == 0 or minute == res["minutes"]:
            print(f"    {minute:3d}  {engine:7.1f} / {writer:5.1f}")
    print(f"  growth from minute {SETTLED_MIN}: engine {res['engine_growth_mb_per_h']:+.1f} MB "
          f"per hour, writer {res['writer_growth_mb_per_h']:+.1f} MB per hour")
    print(f"  recording {res['file_mb']:.0f} MB in {res['chunks']} chunks (the writer's "
          f"growth {res['writer_kb_per_chunk']:.1f} kB per chunk), complete {res['complete']}, "
          f"damage {res['damage'] or 'none'}")
