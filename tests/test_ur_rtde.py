"""The ``ur-rtde`` backend against ``teleop ur-sim`` (a real peer process on its own
loopback address), through the unmodified ``ur_rtde`` library: the backend contract, an
independent ``rtde_receive`` client seeing the commanded motion, the pose conversion against
the MuJoCo arm's FK, connection failures of ``teleop run`` before any motion, the
controller's faults latching ROBOT_FAULT, and ``teleop run --realtime`` on the simulator."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rtde_control")
pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parent.parent
PROFILE = ROOT / "profiles" / "ur5e-sim.toml"
SIM_OPTIONS = {"stale_s": 0.5}
"""The simulator is Python on a shared machine: its cycle can slip (see ur5e-sim.toml)."""


def _die_with_parent() -> None:
    """In the child: SIGTERM when the parent dies (Linux ``PR_SET_PDEATHSIG``), so a
    simulator never outlives the process that started it."""
    import ctypes

    ctypes.CDLL(None).prctl(1, signal.SIGTERM)


def _start_sim(host: str, *extra: str, duration: float = 150.0) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "console.cli", "ur-sim", "--host", host, "--duration",
         str(duration), *extra], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, preexec_fn=_die_with_parent)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.startswith("ur-sim: UR controller"), (line, proc.stderr.read()
                                                      if proc.poll() is not None else "")
    return proc


def _stop_sim(proc: subprocess.Popen) -> str:
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    return err


@pytest.fixture(scope="module")
def sim() -> Iterator[str]:
    """One simulator for the module's motion tests, on 127.0.0.21."""
    proc = _start_sim("127.0.0.21")
    yield "127.0.0.21"
    _stop_sim(proc)


def _dashboard(host: str, *commands: str) -> list[str]:
    with socket.create_connection((host, 29999), timeout=5) as s:
        f = s.makefile("rwb")
        f.readline()
        out = []
        for c in commands:
            f.write(c.encode() + b"\n")
            f.flush()
            out.append(f.readline().decode().strip())
        return out


def _backend(host: str, **options):
    from console import registry

    cls = registry().get("backend", "ur-rtde")
    return cls({"host": host, **SIM_OPTIONS, **options})


def test_backend_contract_on_the_simulator(sim: str) -> None:
    from console.testing import check_backend

    # the contract sends a command once and steps on: the RTDE watchdog (which wants a
    # command every period) is set slow enough for its 50-step stretches
    check_backend(_backend(sim).__class__, {"host": sim, **SIM_OPTIONS, "watchdog_hz": 2.0})


def test_an_independent_client_sees_the_commanded_motion(sim: str) -> None:
    import rtde_receive

    from console import Command, TaskSetup

    backend = _backend(sim)
    backend.open()
    try:
        start = backend.home(TaskSetup()).position.copy()
        probe = rtde_receive.RTDEReceiveInterface(sim, 125.0, ["timestamp", "actual_TCP_pose"])
        before = np.array(probe.getActualTCPPose()[:3])
        t_end = time.monotonic() + 0.6
        while time.monotonic() < t_end:  # 0.05 m/s along -y of B for 0.6 s
            backend.send(Command(np.array([0.0, 0.0, 0.0, 0.0, -0.05, 0.0])))
            backend.step(0.002)
        backend.send(Command.hold())
        for _ in range(100):
            backend.step(0.002)
        time.sleep(0.1)
        after = np.array(probe.getActualTCPPose()[:3])
        mine = backend.state().position
        probe.disconnect()
    finally:
        backend.close()
    moved = after - before
    assert moved[1] < -0.01, moved  # at least a third of the commanded travel, along -y
    assert abs(moved[0]) < 0.003 and abs(moved[2]) < 0.003, moved
    assert np.linalg.norm(mine - after) < 0.002, (mine, after)
    assert np.linalg.norm(start - before) < 0.002


def test_the_pose_is_the_mujoco_arms_fk_at_the_reported_joints(sim: str) -> None:
    from scipy.spatial.transform import Rotation
    from teleop_ur.frames import pose_from_ur, pose_to_ur

    from console import registry

    backend = _backend(sim)
    backend.open()
    try:
        state = backend.state()
    finally:
        backend.close()
    kin = registry().get("backend", "kinematic")({})
    kin.open()
    fk, _ = kin.kin.fk_jacobian(state.q)
    assert np.allclose(state.eef[:3, 3], fk[:3, 3], atol=2e-3), (state.eef, fk)
    assert np.allclose(state.eef[:3, :3], fk[:3, :3], atol=5e-3)
    rng = np.random.default_rng(3)
    for _ in range(20):  # UR's axis-angle against SciPy's rotation vectors
        p = np.concatenate([rng.uniform(-1, 1, 3), Rotation.random(random_state=rng).as_rotvec()])
        T = pose_from_ur(p)
        assert np.allclose(T[:3, :3], Rotation.from_rotvec(p[3:]).as_matrix(), atol=1e-12)
        assert np.allclose(pose_from_ur(pose_to_ur(T)), T, atol=1e-12)


def _profile(tmp_path: Path, host: str) -> Path:
    text = PROFILE.read_text().replace('host = "127.0.0.1"', f'host = "{host}"')
    path = tmp_path / "ur.toml"
    path.write_text(text)
    return path


def _run(profile: Path, *extra: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "console.cli", "run", "--realtime",
                           "--profile", str(profile), "--task", "reach", "--json", *extra],
                          cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def _not_a_robot(host: str) -> Iterator[None]:
    """A server on ``host``:29999 that is not a UR dashboard: it answers every line with
    "hello" (one connection, then it ends)."""
    import threading

    srv = socket.create_server((host, 29999))
    srv.settimeout(30)

    def serve() -> None:
        try:
            conn, _ = srv.accept()
        except OSError:
            return
        with conn:
            conn.sendall(b"hello\n")
            for _ in conn.makefile("rb"):
                conn.sendall(b"hello\n")

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    yield
    srv.close()
    t.join(timeout=5)


@pytest.mark.parametrize("case", ["no server", "wrong host", "old controller",
                                  "local control"])
def test_a_connection_failure_is_one_line_before_any_motion(case: str, tmp_path: Path) -> None:
    host, sim_args, says = {
        "no server": ("127.0.0.31", None, "no UR controller at 127.0.0.31:29999"),
        "wrong host": ("127.0.0.34", None, "127.0.0.34:29999 is not a UR dashboard server"),
        "old controller": ("127.0.0.32", ["--version", "3.15.0"], "PolyScope 3.15.0: too old"),
        "local control": ("127.0.0.33", ["--local-control"], "not in remote control"),
    }[case]
    proc = _start_sim(host, *sim_args, duration=60) if sim_args is not None else None
    other = _not_a_robot(host) if case == "wrong host" else None
    if other is not None:
        next(other)
    try:
        run = _run(_profile(tmp_path, host))
    finally:
        sim_log = _stop_sim(proc) if proc is not None else ""
        if other is not None:
            next(other, None)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 1, (run.returncode, run.stderr)
    assert len(lines) == 1 and says in lines[0], lines
    assert "program rtde_control running" not in sim_log  # nothing was uploaded, nothing moved


def _documented() -> list[str]:
    """The shell commands of docs/hardware.md's UR section, in order."""
    text = (ROOT / "docs" / "hardware.md").read_text()
    section = text[text.index("## UR e-Series arm"):]
    blocks = section.split("```sh\n")[1:]
    return [line for b in blocks for line in b.split("```")[0].splitlines() if line]


def _events(path: Path) -> list[str]:
    from console.recording import open_reader

    return [str(m.payload) for m in open_reader(path).messages()
            if m.topic == "/trial/events"]


def test_the_documented_commands_run_against_the_simulator(tmp_path: Path) -> None:
    """docs/hardware.md, verbatim (recorded, to tell a failure's cause): ``teleop ur-sim``,
    then ``teleop run --realtime --profile profiles/ur5e-sim.toml --task reach --json``
    reaches; the profile checks."""
    commands = _documented()
    assert commands[:2] == ["teleop ur-sim", "teleop run --realtime --profile "
                            "profiles/ur5e-sim.toml --task reach --json"], commands
    sim_args = commands[0].split()[2:]
    proc = _start_sim("127.0.0.1", *sim_args)
    try:
        run = subprocess.run([sys.executable, "-m", "console.cli", *commands[1].split()[1:],
                              "--record", str(tmp_path / "run.mcap")],
                             cwd=ROOT, capture_output=True, text=True, timeout=60)
    finally:
        sim_log = _stop_sim(proc)
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert run.returncode == 0, "\n".join([run.stderr, str(report["latched"]),
                                           *_events(tmp_path / "run.mcap"), sim_log])
    assert report["success"] is True and report["latched"] == [], report
    check = subprocess.run([sys.executable, "-m", "console.cli", *commands[2].split()[1:]],
                           cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert commands[2] == "teleop profile check profiles/ur5e.toml"
    assert check.returncode == 0, check.stderr


# ----------------------------------------------------------------------------- faults
def _session(host: str, tmp_path: Path):
    from console.engine.session import Session
    from console.profiles import load_profile

    profile = load_profile(str(_profile(tmp_path, host)))
    session = Session(profile, realtime=True)
    session.open()
    session.start_trial()
    return session


def _tick_until(session, cond, timeout_s: float = 3.0) -> float:
    """Tick at 2 ms until ``cond()``; the wall time it took (s)."""
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout_s, "timed out"
        session.tick(time.monotonic_ns())
        time.sleep(0.001)
    return time.monotonic() - t0


def _latched(session) -> bool:
    from console import Status

    return Status.ROBOT_FAULT in session.governor.latched


def _clean(session) -> bool:
    return session.state is not None and not session.state.robot_fault


@pytest.mark.parametrize("fault,words,clear", [
    ("sim protective_stop", "protective stopped", ["unlock protective stop"]),
    ("sim estop", "emergency stopped", ["sim release", "power on", "brake release"]),
    ("sim stall 1.0", "data stream stalled", []),
    ("sim drop_link", "RTDE link lost", []),
])
def test_a_controller_fault_latches_robot_fault_with_its_words(sim: str, fault, words, clear,
                                                               tmp_path: Path) -> None:
    """The fault latches with the controller's words; a recover while the controller still
    holds the stop latches again; once cleared at the pendant, the backend restarts its
    program by itself (it never unlocks anything) and a recover clears the latch."""
    from console import Status

    host = sim
    session = _session(host, tmp_path)
    try:
        _tick_until(session, lambda: session.ticks > 20)
        assert not session.governor.latched
        _dashboard(host, fault)
        _tick_until(session, lambda: _latched(session))
        assert words in session.governor.reasons[Status.ROBOT_FAULT]
        session.governor.recover()  # while the controller still holds the stop: latched again
        _tick_until(session, lambda: session.ticks > 0)
        if clear:
            _tick_until(session, lambda: _latched(session))
            assert session.state.robot_fault
            _dashboard(host, *clear)  # the operator clears it at the pendant
        _tick_until(session, lambda: _clean(session))  # the backend restarted its program
        session.governor.recover()
        session.tick(time.monotonic_ns())
        assert not session.governor.latched, session.governor.reasons
    finally:
        session.close()


def test_a_dead_console_is_stopped_by_the_rtde_watchdog(sim: str, tmp_path: Path) -> None:
    """kill -9 of ``teleop run`` mid-motion: the controller's RTDE watchdog stops the program
    within its period (1 / watchdog_hz) of the console's last command, and the arm halts."""
    import re
    import tomllib

    import rtde_receive

    host = sim
    period = 1.0 / tomllib.loads(PROFILE.read_text())["backend"]["watchdog_hz"]
    profile = _profile(tmp_path, host)  # a script moving back and forth until killed
    profile.write_text(profile.read_text().replace('plugin = "oracle"', (
        'plugin = "scripted"\nwaypoints = [0.4, -0.05, 0.3, 0.4, 0.05, 0.3]\nloop = true')))
    console = subprocess.Popen([sys.executable, "-m", "console.cli", "run", "--realtime",
                                "--profile", str(profile), "--task", "free"],
                               cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        probe = rtde_receive.RTDEReceiveInterface(host, 500.0, [
            "timestamp", "actual_TCP_speed", "robot_status_bits"])
        t0 = time.monotonic()
        while np.linalg.norm(probe.getActualTCPSpeed()[:3]) < 0.02:
            assert time.monotonic() - t0 < 30 and console.poll() is None, (
                "no motion", console.poll())
            time.sleep(0.001)
        os.kill(console.pid, signal.SIGKILL)
        killed = time.monotonic()
        while probe.getRobotStatus() & 2:  # the program-running bit
            assert time.monotonic() - killed < 5.0, "the program kept running"
            time.sleep(0.0005)
        t1 = probe.getTimestamp()
        while probe.getTimestamp() - t1 < 0.1:
            time.sleep(0.001)
        speed = float(np.linalg.norm(probe.getActualTCPSpeed()[:3]))
        probe.disconnect()
    finally:
        console.kill()
        console.wait()
    log = _dashboard(host, "sim last watchdog")[0]
    fired = re.search(r"^([\d.]+) watchdog: .*last written at ([\d.]+) s", log)
    assert fired, log
    assert float(fired.group(1)) - float(fired.group(2)) <= period + 0.0021, fired.group(0)
    assert speed < 0.002, speed
