"""``teleop run``'s exit codes, and SIGINT/SIGTERM sent to a real run: the loop stops, the
last governed command is zero, the trial's result and the recording's footer are written,
and the process exits 130/143 within 1 s of the signal in real time, within 3 s in
simulated time (which outruns the recording's writer: its close waits for the backlog,
1.1-1.5 s at load 9-10)."""

from __future__ import annotations

import json
import os
import re
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from console.recording import open_reader

ROOT = Path(__file__).resolve().parent.parent
MOVING = ["--profile", "demo-point", "--task", "free",  # moving back and forth until stopped
          "--set", "input.script.waypoints=[0.3,0,0.3,0.6,0,0.3]",
          "--set", "input.script.loop=true", "--json"]
RAISING_MAPPER = '''
from console import Mapper, hookimpl

class Raising(Mapper):
    name = "raising"
    description = "raises on every call"

    def reset(self, state):
        pass

    def map(self, samples, mode, state, dt):
        raise RuntimeError("broken mapper")

@hookimpl
def register_mappers(register):
    register(Raising)
'''


def _teleop(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "console.cli", "run", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _report(stdout: str) -> dict:
    return json.loads(stdout.strip().splitlines()[-1])


def test_the_exit_codes_are_in_run_help_and_the_readme() -> None:
    run = subprocess.run([sys.executable, "-m", "console.cli", "run", "--help"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    readme = (ROOT / "README.md").read_text()
    for code, says in [(0, "success"), (1, "before the loop"), (2, "usage or profile"),
                       (3, "latched"), (4, "recording"), (130, "SIGINT"), (143, "SIGTERM")]:
        assert re.search(rf"^\s*{code}\b.*{says}", run.stdout, re.M | re.I), (code, run.stdout)
        assert re.search(rf"^\|?\s*`?{code}`?\s*\|.*{says}", readme, re.M | re.I), code


def test_a_run_that_ends_well_exits_0() -> None:
    proc = _teleop("--profile", "demo-point", "--json")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0 and _report(out)["success"] is True, err


def test_an_error_before_the_loop_exits_1(tmp_path: Path) -> None:
    (tmp_path / "empty.xml").write_text("<mujoco><worldbody/></mujoco>")
    missing = _teleop("--profile", "demo-mujoco", "--set",  # an MJCF file without the arm
                      f'backend.scene="{tmp_path / "empty.xml"}"')
    out, err = missing.communicate(timeout=120)
    lines = [line for line in err.splitlines() if line.strip()]
    assert missing.returncode == 1 and len(lines) == 1 and lines[0].startswith("teleop: "), err


def test_a_latched_fault_exits_3(tmp_path: Path) -> None:
    (tmp_path / "raising.py").write_text(RAISING_MAPPER)
    proc = _teleop("--profile", "demo-point", "--plugins-dir", str(tmp_path), "--set",
                   'mapper.plugin="raising"', "--duration", "0.5",
                   "--json")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 3 and _report(out)["latched"] == ["PLUGIN_FAULT"], (out, err)


def _file_size_limit() -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # write() then fails with EFBIG
    resource.setrlimit(resource.RLIMIT_FSIZE, (70_000, resource.RLIM_INFINITY))


def test_a_failed_recording_exits_4(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    proc = _teleop(*MOVING, "--realtime", "--duration", "3", "--record", str(path),
                   preexec_fn=_file_size_limit)
    out, err = proc.communicate(timeout=120)
    report = _report(out)
    assert "File too large" in report["recording_error"], report
    assert proc.returncode == 4, err  # 4 wins over the latch the failure causes


@pytest.mark.timing
@pytest.mark.parametrize("realtime", [True, False], ids=["realtime", "headless"])
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)],
                         ids=["SIGTERM", "SIGINT"])
def test_a_signal_stops_the_robot_and_closes_the_recording(tmp_path: Path, sig: int, code: int,
                                                           realtime: bool) -> None:
    path = tmp_path / "run.mcap"
    extra = ["--realtime", "--duration", "30"] if realtime else ["--duration", "3000"]
    proc = _teleop(*MOVING, *extra, "--record", str(path))
    deadline = time.monotonic() + 60
    while not (path.exists() and path.stat().st_size > 20_000):  # the loop is running
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    time.sleep(0.5)
    t_sig = time.monotonic_ns()
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    exit_s = (time.monotonic_ns() - t_sig) / 1e9
    assert proc.returncode == code, err
    bound_s = 1.0 if realtime else 3.0  # simulated time: the writer's backlog first
    assert exit_s <= bound_s, f"exited {exit_s:.2f} s after the signal"
    report = _report(out)
    assert report["latched"] == [] and report["recording_error"] == ""
    rec = open_reader(path)
    assert rec.complete and rec.damage == [], rec.damage
    assert [r["trial"] for r in rec.results()] == [1] and rec.results()[0]["task"] == "free"
    governed = [m for m in rec.messages(["/command/governed"])]
    assert any(max(map(abs, m.payload["twist"])) > 0.01 for m in governed)  # it was moving
    assert governed[-1].payload["twist"] == [0.0] * 6
    if realtime:  # engine time is the monotonic clock: the stop came within 0.5 s
        stopped_s = (governed[-1].log_time_ns - t_sig) / 1e9
        assert stopped_s <= 0.5, f"zero command {stopped_s:.3f} s after the signal"


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)],
                         ids=["SIGINT", "SIGTERM"])
def test_a_signal_to_the_process_group_closes_the_recording(tmp_path: Path, sig: int,
                                                            code: int) -> None:
    """Ctrl-C signals the whole foreground group, the recording's writer process too, and
    a service manager (systemd's default KillMode) sends SIGTERM to every process of it."""
    path = tmp_path / "run.mcap"
    proc = _teleop(*MOVING, "--realtime", "--duration", "30", "--record", str(path),
                   start_new_session=True)
    deadline = time.monotonic() + 60
    while not (path.exists() and path.stat().st_size > 20_000):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    os.killpg(proc.pid, sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == code, err
    rec = open_reader(path)
    assert rec.complete and [r["trial"] for r in rec.results()] == [1], rec.damage
