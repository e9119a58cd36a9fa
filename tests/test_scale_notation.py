"""The IMU-CWR pair is written ε_l : ε_a (linear first) wherever a user reads it: the
trial's label, the recorded ``/trial/result``, ``teleop report``; a recording made before
the order was recorded is flagged, naming the file and the field (PAPERS.md, Notation)."""

from __future__ import annotations

import argparse
from pathlib import Path

from console import report
from console.engine import Session
from console.profiles import load_profile
from console.recording import Recorder, open_reader


def _text(*files: Path) -> str:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert report.run(argparse.Namespace(files=[str(f) for f in files], json=False,
                                             plot=None)) == 0
    return buf.getvalue()


def test_a_cwr_trial_is_recorded_and_reported_linear_first(tmp_path: Path) -> None:
    path = tmp_path / "imu.mcap"
    prof = load_profile("demo-imu", overrides=[
        "mapper.eps_l=6", "mapper.eps_a=3", 'backend.plugin="point"', 'task.plugin="free"',
        "engine.period_s=0.01"])
    session = Session(prof, seed=0, record=path)
    session.open()
    try:
        session.start_trial()
        for k in range(20):
            session.tick(k * session.period_ns)
        session.stop_trial()
    finally:
        session.close()
    results = [m.payload for m in open_reader(path).messages(["/trial/result"])]
    assert results and results[0]["scale"] == "6:3"
    assert results[0]["scale_notation"] == "ε_l:ε_a"
    text = _text(path)
    assert "ratio (ε_l:ε_a)" in text and "6:3" in text and "deprecated" not in text


def test_an_old_recording_without_the_order_is_flagged(tmp_path: Path) -> None:
    path = tmp_path / "old.mcap"
    with Recorder(path, metadata={"profile_name": "demo-imu"}) as rec:
        rec.log("/trial/result", 1_000_000, {"trial": 1, "scale": "5:4",
                                             "result": {"success": True}})
    text = _text(path)
    line = next(x for x in text.splitlines() if "deprecated" in x)
    assert str(path) in line and "/trial/result field scale '5:4'" in line, line
    assert "scale_notation" in line
    assert "ratio (" not in text   # no order claimed for it
