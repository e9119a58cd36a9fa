"""The engine: headless runs, determinism, plugin faults, stale input, both transports."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from console.engine import (
    OperatorCommand,
    Session,
    device_interrupts,
    loop_core,
    quietest_core,
    run_headless,
    start_engine,
)
from console.errors import EngineError
from console.profiles import load_profile, parse_profile
from console.recording import open_reader
from console.types import Status

DEMO = Path("profiles/demo-point.toml")

FAULTY = '''
import time
import numpy as np
from console import Command, Mapper, Option, hookimpl

SEEN = []

class Faulty(Mapper):
    name = "faulty"
    description = "misbehaves at a given tick"
    options = (Option("how", "str", "raise", "raise | hang | spin | busy | garbage | nan | "
                      "attach-raise | attach-garbage",
                      choices=("raise", "hang", "spin", "busy", "garbage", "nan",
                               "attach-raise", "attach-garbage")),
               Option("at", "int", 50, "tick at which to misbehave", min=0))

    def reset(self, state):
        pass

    def attachments(self):
        if self.opts["how"] == "attach-raise":
            raise RuntimeError("boom")
        return {"model": b"no media type"} if self.opts["how"] == "attach-garbage" else {}

    def map(self, samples, mode, state, dt):
        self.n = getattr(self, "n", 0) + 1
        if self.n == self.opts["at"]:
            how = self.opts["how"]
            if how == "raise":
                raise RuntimeError("boom")
            if how == "hang":  # blocked
                time.sleep(0.3)
            if how in ("spin", "busy"):  # on the CPU: 0.3 s (a hang) or 5 ms (work)
                t, wall = time.thread_time(), time.perf_counter()
                while time.thread_time() - t < (0.3 if how == "spin" else 0.005):
                    pass
                SEEN.append((how, time.perf_counter() - wall))
            if how == "garbage":
                return "not a command"
            if how == "nan":
                return Command(np.full(6, np.nan))
        return Command(np.array([0, 0, 0, 0.1, 0, 0]))

@hookimpl
def register_mappers(register):
    register(Faulty)

@hookimpl
def session_started(session):
    SEEN.append(("started", session.profile.name))

@hookimpl
def session_finished(session, results):
    SEEN.append(("finished", len(results)))
'''


def test_headless_reach_succeeds_with_the_documented_keys():
    report = run_headless(load_profile(DEMO), seed=3)
    for key in ("profile", "task", "seed", "ticks", "sim_time_s", "wall_time_s",
                "realtime_factor", "deadline_misses", "tick_p50_us", "tick_p99_us",
                "safety_events", "success"):
        assert key in report, key
    assert report["success"] is True and report["task"] == "reach" and report["seed"] == 3
    assert report["realtime_factor"] > 1.0


def test_headless_runs_are_deterministic():
    a = run_headless(load_profile(DEMO), seed=5)
    b = run_headless(load_profile(DEMO), seed=5)
    c = run_headless(load_profile(DEMO), seed=6)
    assert (a["ticks"], a["total_time_s"]) == (b["ticks"], b["total_time_s"])
    assert a["total_time_s"] != c["total_time_s"]


@pytest.fixture
def faulty_dir(tmp_path: Path) -> Path:
    (tmp_path / "faulty.py").write_text(FAULTY)
    return tmp_path


def _faulty_profile(how: str, plugins_dir: Path):
    text = DEMO.read_text().replace('plugin = "passthrough"',
                                    f'plugin = "faulty"\nhow = "{how}"')
    text = text.replace('plugin = "reach"', 'plugin = "free"')
    return parse_profile(text, path=plugins_dir / "p.toml", plugins_dir=plugins_dir)


@pytest.mark.parametrize(("how", "says"), [
    ("attach-raise", "attachments() raised RuntimeError: boom"),
    ("attach-garbage", "attachments(): attachment 'model' must be (media_type: str, data: "
                       "bytes)")])
def test_bad_attachments_stop_the_session_opening_naming_the_plugin(
        how: str, says: str, faulty_dir: Path, tmp_path: Path) -> None:
    session = Session(_faulty_profile(how, faulty_dir), plugins_dir=faulty_dir,
                      record=tmp_path / "r.mcap")
    with pytest.raises(EngineError, match=re.escape(f"plugin faulty: {says}")):
        session.open()
    session.close()
    assert session.recorder is None


@pytest.mark.parametrize("how", ["raise", "hang", "garbage", "nan"])
def test_plugin_fault_latches_and_holds_the_robot(how: str, faulty_dir: Path):
    session = Session(_faulty_profile(how, faulty_dir), plugins_dir=faulty_dir)
    session.open()
    session.start_trial()
    for k in range(400):
        session.tick(k * session.period_ns)
    assert Status.PLUGIN_FAULT in session.safety.latched
    assert np.allclose(session.state.eef_twist, 0.0), "a faulted robot must be held"
    assert any("PLUGIN_FAULT" in e for e in session.events)
    held = session.state.position.copy()
    for k in range(400, 500):
        session.tick(k * session.period_ns)
    assert np.allclose(session.state.position, held)
    session.close()


@pytest.mark.parametrize("how", ["raise", "hang", "garbage", "nan"])
def test_one_fault_is_one_event_line_and_one_recorded_event(how: str, faulty_dir: Path,
                                                            tmp_path: Path):
    """The mapper fails once (a headless run, recorded): the events show it once, the
    recording holds one ``plugin_fault``, and the reason is the same in both."""
    session = Session(_faulty_profile(how, faulty_dir), plugins_dir=faulty_dir,
                      record=tmp_path / "f.mcap")
    session.open()
    session.start_trial()
    for k in range(100):
        session.tick(k * session.period_ns)
    session.close()
    lines = [e for e in session.events if "PLUGIN_FAULT" in e]
    recorded = [m.payload for m in open_reader(tmp_path / "f.mcap").messages(["/trial/events"])
                if m.payload.get("event") == "plugin_fault"]
    assert len(lines) == 1 and len(recorded) == 1, (list(session.events), recorded)
    assert "mapper faulty: map()" in recorded[0]["reason"]
    assert lines[0].startswith(f"PLUGIN_FAULT: {recorded[0]['reason']}"), (lines, recorded)


BLIND = '''
import numpy as np
from console import InputSource, Sample, SourceHealth, hookimpl

class Blind(InputSource):
    name = "blind"
    description = "a simulated operator whose eyes fail at tick 50"
    kind = "eef"

    def wants_view(self, now_ns):
        self.n = getattr(self, "n", 0) + 1
        if self.n == 50:
            raise RuntimeError("no eyes")
        return True

    def observe(self, state, view):
        self.seen = view

    def read(self, now_ns):
        return Sample(now_ns, self.context.role, "eef",
                      {"twist": np.array([0, 0, 0, 0.1, 0, 0.0])})

    def health(self, now_ns):
        return SourceHealth(self.context.role, 500.0, 0.0)

@hookimpl
def register_input_sources(register):
    register(Blind)
'''


def test_a_source_that_fails_to_say_whether_it_looks_latches_a_fault(tmp_path: Path):
    """``wants_view`` is a plugin call like any other: raising latches PLUGIN_FAULT and
    holds the robot, and the tick goes on."""
    (tmp_path / "blind.py").write_text(BLIND)
    text = DEMO.read_text().replace('plugin = "scripted"\nspeed = 0.1', 'plugin = "blind"')
    text = text.replace('plugin = "reach"', 'plugin = "free"')
    session = Session(parse_profile(text, path=tmp_path / "p.toml", plugins_dir=tmp_path),
                      plugins_dir=tmp_path)
    session.open()
    session.start_trial()
    for k in range(49):
        session.tick(k * session.period_ns)
    assert not session.safety.latched and session.sources["script"].seen.t_ns > 0
    for k in range(49, 200):
        session.tick(k * session.period_ns)
    assert Status.PLUGIN_FAULT in session.safety.latched
    assert any("no eyes" in e for e in session.events)
    assert np.allclose(session.state.eef_twist, 0.0)
    session.close()


def test_session_hooks_are_called(faulty_dir: Path):
    profile = _faulty_profile("raise", faulty_dir)
    run_headless(profile, duration_s=0.1, plugins_dir=faulty_dir)
    seen = sys.modules["teleop_local_faulty"].SEEN
    assert ("started", "p") in seen and ("finished", 1) in seen


def test_a_silent_source_goes_stale_and_the_robot_stops():
    text = DEMO.read_text().replace('plugin = "reach"', 'plugin = "free"').replace(
        "speed = 0.1", "speed = 0.1\nwaypoints = [0.7, 0.0, 0.3]")
    session = Session(parse_profile(text, path=Path("stale.toml")))
    session.open()
    session.start_trial()
    for k in range(200):
        session.tick(k * session.period_ns)
    assert np.linalg.norm(session.state.eef_twist) > 0.01
    session.sources["script"].read = lambda now_ns: None  # the device goes silent
    stops = []
    for k in range(200, 400):
        session.tick(k * session.period_ns)
        if np.linalg.norm(session.state.eef_twist) == 0 and not stops:
            stops.append(k)
    assert session.safety.code is Status.STALE_INPUT
    # silent at 200; stale after 0.1 s (50 ticks); zero within the 0.2 s budget (100 ticks)
    assert stops and stops[0] - 200 <= 50 + 100
    session.close()


def _wait(predicate, timeout_s: float, step_s: float = 0.0005):
    end = time.perf_counter() + timeout_s
    while time.perf_counter() < end:
        value = predicate()
        if value:
            return value
        time.sleep(step_s)
    return None


@pytest.mark.timing
def test_process_transport_estop_latency_p99_under_20ms():
    handle = start_engine(load_profile(DEMO), transport="process", seed=1)
    try:
        assert _wait(handle.latest, 30.0), handle.error()
        latencies = []
        for _ in range(200):
            t0 = time.perf_counter()
            handle.send(OperatorCommand("estop"))
            snap = _wait(lambda: (s := handle.latest()) and Status.ESTOP in s.safety.latched
                         and s, 2.0)
            assert snap, handle.error()
            latencies.append(time.perf_counter() - t0)
            handle.send(OperatorCommand("recover"))
            assert _wait(lambda: (s := handle.latest()) and not s.safety.latched, 2.0)
        p99 = float(np.percentile(latencies, 99))
        assert p99 <= 0.020, f"e-stop p99 {p99 * 1e3:.1f} ms"
    finally:
        handle.close()
    assert not handle.alive() and handle.error() == ""


def test_inline_transport_runs_trials_and_takes_commands():
    handle = start_engine(load_profile(DEMO), transport="inline", seed=2)
    try:
        assert _wait(handle.latest, 10.0)
        handle.send(OperatorCommand("trial"))
        assert _wait(lambda: (s := handle.latest()) and s.trial == 1, 5.0)
        assert _wait(lambda: (s := handle.latest()) and s.results, 10.0), "the reach trial ended"
        handle.send(OperatorCommand("set_scale", ("scale", 0.5)))
        assert _wait(lambda: (s := handle.latest()) and dict(s.scales)["scale"] == 0.5, 5.0)
    finally:
        handle.close()
    assert not handle.alive()


def test_commands_by_name_or_kind_are_one_and_a_bad_one_is_an_event(tmp_path):
    from console.engine import CommandKind
    from console.recording import open_reader

    assert OperatorCommand("estop") == OperatorCommand(CommandKind.ESTOP)
    assert OperatorCommand("estop").kind is CommandKind.ESTOP
    session = Session(load_profile(DEMO), record=tmp_path / "c.mcap")
    session.open()
    try:
        assert session.between_ticks([OperatorCommand("bogus", 1), OperatorCommand("quit")])
        assert list(session.events)[-2:] == ["unknown operator command 'bogus'",
                                             "unknown operator command 'quit'"]
        session.between_ticks([OperatorCommand(CommandKind.ESTOP)])
        session.tick(0)
        assert Status.ESTOP in session.safety.latched
    finally:
        session.close()
    logged = [m.payload["command"] for m in open_reader(tmp_path / "c.mcap").messages(
        ["/trial/events"]) if m.payload.get("event") == "operator"]
    assert logged == ["bogus", "quit", "estop"]  # the names, as replays read them


def test_a_first_trial_after_driving_starts_from_the_task_scene():
    """The console's operator drives before pressing ``t``: the first trial still starts
    from the scene ``open`` set (the same seeded reset, the robot homed), as every later
    trial does; with nothing ticked in between nothing is reset twice."""
    session = Session(load_profile("profiles/demo-mujoco.toml"), seed=3)
    session.open()
    try:
        scene = session.state
        for k in range(1500):  # 3 s of the oracle's driving, no trial yet
            session.tick(k * session.period_ns)
        moved = session.state
        assert np.abs(moved.eef[:3, 3] - scene.eef[:3, 3]).max() > 0.05
        session.start_trial()
        start = session.state
        assert np.array_equal(start.q, scene.q) and np.array_equal(start.eef, scene.eef)
        assert start.objects.keys() == scene.objects.keys()
        for name, pose in scene.objects.items():
            assert np.array_equal(start.objects[name], pose), name
    finally:
        session.close()
    fresh = Session(load_profile("profiles/demo-mujoco.toml"), seed=3)
    fresh.open()
    try:
        opened = fresh.state
        fresh.start_trial()
        assert fresh.state is opened  # no tick since open: the scene stands as it was set
    finally:
        fresh.close()


def test_engine_killed_gives_the_parent_a_clear_error():
    handle = start_engine(load_profile(DEMO), transport="process")
    try:
        assert _wait(handle.latest, 30.0)
        os.kill(handle.process.pid, signal.SIGKILL)
        assert _wait(lambda: not handle.alive(), 2.0)
        assert "died" in handle.error() and "9" in handle.error()
    finally:
        handle.close()


PARENT = textwrap.dedent('''
    import sys, time
    from console.engine import start_engine
    from console.profiles import load_profile
    h = start_engine(load_profile("profiles/demo-point.toml"), transport="process")
    while h.latest() is None:
        time.sleep(0.01)
    print(h.process.pid, flush=True)
    time.sleep(60)
''')


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except FileNotFoundError:
        return False
    return state not in ("Z", "X")


@pytest.mark.timing
def test_parent_killed_engine_exits_within_1s():
    parent = subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True)
    try:
        pid = int(parent.stdout.readline())
        assert _running(pid)
        parent.kill()
        t0 = time.perf_counter()
        assert _wait(lambda: not _running(pid), 3.0, 0.01)
        assert time.perf_counter() - t0 <= 1.0
    finally:
        parent.kill()
        parent.wait(5)


UNGUARDED = textwrap.dedent(f'''
    import time
    from console.engine import OperatorCommand, start_engine
    from console.profiles import load_profile
    h = start_engine(load_profile({str(DEMO.resolve())!r}), transport="process")
    t0 = time.monotonic()
    while (s := h.latest()) is None or s.ticks < 50:
        assert h.alive(), h.error()
        assert time.monotonic() - t0 < 30, "no snapshot in 30 s"
        time.sleep(0.01)
    h.send(OperatorCommand("estop"))
    while "ESTOP" not in {{c.name for c in s.safety.latched}}:
        assert h.alive() and time.monotonic() - t0 < 30, h.error() or "no e-stop"
        time.sleep(0.01)
        s = h.latest()
    h.close()
    print("estopped at tick", s.ticks, "exit", h.process.exitcode, "error", repr(h.error()))
''')


@pytest.mark.parametrize("how", ["stdin", "file"])
def test_a_script_without_a_main_guard_runs_a_process_engine(tmp_path, how):
    """The engine process imports its own module only: a script read from stdin
    (``python -``) or a file without ``if __name__ == "__main__"`` starts it as usual."""
    if how == "stdin":
        args, text = [sys.executable, "-"], UNGUARDED
    else:
        (tmp_path / "drive.py").write_text(UNGUARDED)
        args, text = [sys.executable, str(tmp_path / "drive.py")], None
    done = subprocess.run(args, input=text, capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert re.fullmatch(r"estopped at tick \d+ exit 0 error ''\n", done.stdout), done.stdout


def test_hang_past_two_deadlines_latches_in_an_engine_process(faulty_dir: Path):
    """With the process to itself, a call longer than plugin_timeout_s (2 periods) is a fault."""
    text = DEMO.read_text().replace('plugin = "passthrough"', 'plugin = "faulty"\nhow = "hang"')
    text = text.replace("f_max_n = 70.0", "f_max_n = 70.0\nplugin_timeout_s = 0.004")
    profile = parse_profile(text, path=faulty_dir / "p.toml", plugins_dir=faulty_dir)
    session = Session(profile, plugins_dir=faulty_dir, own_process=True)
    session.open()
    session.start_trial()
    for k in range(60):
        session.tick(k * session.period_ns)
    assert Status.PLUGIN_FAULT in session.safety.latched
    assert "hung" in session.safety.message and "> 4.0 ms" in session.safety.message
    session.close()


def _realtime_session(how: str, faulty_dir: Path) -> Session:
    text = DEMO.read_text().replace('plugin = "passthrough"',
                                    f'plugin = "faulty"\nhow = "{how}"\nat = 20')
    profile = parse_profile(text, path=faulty_dir / "p.toml", plugins_dir=faulty_dir)
    session = Session(profile, plugins_dir=faulty_dir, realtime=True, own_process=True)
    session.open()
    session.start_trial()
    return session


@pytest.mark.parametrize("how", ["hang", "spin"])
def test_a_call_that_sleeps_or_computes_past_the_timeout_is_a_hang_in_real_time(
        how: str, faulty_dir: Path):
    """Real-time loop, plugin_timeout_s 20 ms: blocked 300 ms, or 300 ms on the CPU."""
    session = _realtime_session(how, faulty_dir)
    session.run_realtime(until=lambda: session.ticks >= 40)
    assert Status.PLUGIN_FAULT in session.safety.latched
    assert "mapper faulty: map() hung" in session.safety.message
    assert not any(re.match(r"stall( ×\d+)?: mapper", e) for e in session.events)
    # why it is a hang: the thread waited (slept), or it computed past the timeout
    found = re.search(r"; since the tick began ([\d.]+) ms on the CPU and (\d+) voluntary "
                      r"context switch", session.safety.message)
    assert found, session.safety.message
    cpu_ms, waits = float(found[1]), int(found[2])
    assert (waits >= 1) if how == "hang" else (cpu_ms > 20.0), session.safety.message
    session.close()


STALL = """
import json, os, subprocess, sys, time
from pathlib import Path
sys.path.insert(0, os.getcwd())
from tests.test_engine import _realtime_session
core = sorted(os.sched_getaffinity(0))[0]
os.sched_setaffinity(0, {core})
session = _realtime_session("busy", Path(sys.argv[1]))
other = subprocess.Popen([sys.executable, "-c", "import time\\nt = time.monotonic()\\n"
                          "while time.monotonic() - t < 20: pass"])  # (on the same core)
os.nice(19)  # this process: the machine gives the core to the other one
try:
    session.run_realtime(until=lambda: session.ticks >= 25)
finally:
    other.kill()
busy_s = [s for how, s in sys.modules["teleop_local_faulty"].SEEN if how == "busy"]
print(json.dumps({"latched": sorted(c.name for c in session.safety.latched),
                  "stalls": session.stalls, "events": list(session.events), "busy_s": busy_s}))
"""


def test_a_call_kept_from_its_cpu_is_a_stall_not_a_hang(faulty_dir: Path):
    """5 ms of work while another process has the core (this one at nice 19): the call
    takes far past plugin_timeout_s on the wall clock, but it neither slept nor computed
    that long, so no plugin is blamed; the stall is counted and shown."""
    run = subprocess.run([sys.executable, "-c", STALL, str(faulty_dir)], capture_output=True,
                         text=True, timeout=120, cwd=Path(__file__).resolve().parent.parent)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    (busy_s,) = out["busy_s"]  # the mapper's own clock: its call's wall time
    assert busy_s > 0.020 and out["latched"] == [] and out["stalls"] >= 1, out
    lines = [e for e in out["events"] if re.match(r"stall( ×\d+)?: ", e)]
    assert lines, out["events"]  # one line for each run of stalls, the latest in it
    took, cpu = (float(x) for x in re.findall(r"([0-9.]+) ms", lines[-1]))
    assert took > 20.0 and cpu <= 20.0, lines


SLEEP_LOADED = """
import json, os, subprocess, sys
from pathlib import Path
sys.path.insert(0, os.getcwd())
from tests.test_engine import DEMO, Session, parse_profile
core = sorted(os.sched_getaffinity(0))[0]
os.sched_setaffinity(0, {core})
other = subprocess.Popen([sys.executable, "-c", "import time\\nt = time.monotonic()\\n"
                          "while time.monotonic() - t < 60: pass"])  # (on the same core)
os.nice(19)  # every thread of the loop's process, the watchdog's too, waits for the core
text = DEMO.read_text().replace('plugin = "passthrough"', 'plugin = "faulty"\\nhow = "hang"\\n'
                                'at = 20').replace("f_max_n = 70.0", "f_max_n = 70.0\\n"
                                                   "watchdog_s = 10.0")
rows = []
try:
    for _ in range(int(sys.argv[2])):
        profile = parse_profile(text, path=Path(sys.argv[1]) / "p.toml", plugins_dir=sys.argv[1])
        session = Session(profile, plugins_dir=sys.argv[1], realtime=True, own_process=True)
        session.open()
        session.start_trial()
        session.run_realtime(until=lambda: session.ticks >= 25)
        rows.append({"message": session.safety.message, "stalls": session.stalls,
                     "events": list(session.events)})
        session.close()
finally:
    other.kill()
print(json.dumps(rows))
"""


def test_a_call_that_sleeps_past_the_timeout_is_a_hang_on_a_loaded_machine(faulty_dir: Path):
    """The mapper sleeps 0.3 s (plugin_timeout_s 20 ms) while another process has the
    loop's only core and the loop's process runs at nice 19, its watchdog too (its wakes
    come late): a hang every time, never a
    stall, whatever the machine did (the watchdog is set not to latch: the loop judges)."""
    run = subprocess.run([sys.executable, "-c", SLEEP_LOADED, str(faulty_dir), "3"],
                         capture_output=True, text=True, timeout=300,
                         cwd=Path(__file__).resolve().parent.parent)
    assert run.returncode == 0, run.stderr
    rows = json.loads(run.stdout.strip().splitlines()[-1])
    assert len(rows) == 3
    for row in rows:  # (the other plugins' calls may stall: the machine's, not theirs)
        assert "mapper faulty: map() hung" in row["message"], row
        assert not any(re.match(r"stall( ×\d+)?: mapper", e) for e in row["events"]), row


def test_viewer_request_on_a_backend_without_one_is_reported_not_fatal():
    handle = start_engine(load_profile(DEMO), transport="inline", viewer=True)
    try:
        snap = _wait(lambda: (s := handle.latest()) and any("viewer" in e for e in s.events)
                     and s, 10.0)
        assert snap and "backend 'point' has no viewer" in " ".join(snap.events)
        assert handle.alive()
    finally:
        handle.close()


def test_mujoco_viewer_without_a_display_is_a_clear_message(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    handle = start_engine(load_profile("profiles/demo-mujoco.toml"), transport="inline",
                          viewer=True)
    try:
        snap = _wait(lambda: (s := handle.latest()) and any("viewer" in e for e in s.events)
                     and s, 20.0)
        assert snap and "no display" in " ".join(snap.events), handle.error()
    finally:
        handle.close()


def _in_thread(fn):
    out = []
    t = __import__("threading").Thread(target=lambda: out.append(fn()))
    t.start()
    t.join()
    return out[0]


def _fifo_permitted() -> bool:
    def probe():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            return True
        except OSError:
            return False
    return _in_thread(probe)


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling API")
@pytest.mark.parametrize("prio", [50, 0])
def test_the_loop_thread_claims_its_core_and_fifo_priority_where_permitted(prio):
    profile = load_profile(DEMO, overrides=[f"engine.rt_priority={prio}"])
    session = Session(profile)

    def claim():
        note = session.claim_loop_thread()
        return (note, os.sched_getaffinity(0), os.sched_getscheduler(0),
                os.sched_getparam(0).sched_priority)

    try:
        note, cores, policy, got = _in_thread(claim)
    finally:
        session.close()  # gives the core its idle states back
    if len(os.sched_getaffinity(0)) >= 2:
        assert cores == {loop_core(os.sched_getaffinity(0))} and "loop on core" in note
    if prio and _fifo_permitted():
        assert policy == os.SCHED_FIFO and got == prio and f"SCHED_FIFO priority {prio}" in note
    else:
        assert policy == os.SCHED_OTHER
        assert ("not permitted" in note) == bool(prio)
    assert any(e.startswith("engine: ") for e in session.events) == bool(note)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the test's own thread is untouched


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling API")
@pytest.mark.parametrize("how", ["session", "teleop run"])
def test_a_closed_real_time_session_gives_its_thread_back_its_scheduling(how, capsys):
    """A thread at SCHED_RR 3 on every core runs a real-time session (its loop claims a
    core and SCHED_FIFO 50 where permitted): once the session closed, the thread's policy,
    priority and cores are the ones it had."""
    from console.cli import main as teleop

    def run():
        with __import__("contextlib").suppress(OSError):  # (where permitted)
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(3))
        before = (os.sched_getscheduler(0), os.sched_getparam(0), os.sched_getaffinity(0))
        if how == "session":
            session = Session(load_profile(DEMO, overrides=["engine.rt_priority=50"]),
                              realtime=True, own_process=True)
            session.open()
            claimed = session.claim_loop_thread()
            during = (os.sched_getscheduler(0), os.sched_getaffinity(0))
            session.start_trial()
            session.run_realtime(until=lambda: session.ticks >= 20)
            session.close()
        else:
            claimed, during = "", None
            assert teleop(["run", "--profile", "demo-point", "--realtime", "--duration", "0.1",
                           "--set", "engine.rt_priority=50", "--json"]) == 0
        after = (os.sched_getscheduler(0), os.sched_getparam(0), os.sched_getaffinity(0))
        return before, claimed, during, after

    before, claimed, during, after = _in_thread(run)
    if during is not None and _fifo_permitted():
        assert during[0] == os.SCHED_FIFO, claimed
    if during is not None and len(before[2]) >= 2:
        assert len(during[1]) == 1, claimed
    assert after == before


@pytest.mark.parametrize("ticks", [1, 7, 999, 1000, 1001, 5000, (1 << 17) + 300, 3 << 17])
def test_the_status_panels_tick_p99_is_numpys_over_the_newest_1000_ticks(ticks):
    from console.engine import RING

    session = Session(load_profile(DEMO))
    session.tick_ns[:] = np.random.default_rng(ticks).integers(50_000, 900_000, RING)
    session.ticks = ticks
    newest = [session.tick_ns[k % RING] for k in range(ticks - min(ticks, 1000), ticks)]
    assert session._recent_p99() == pytest.approx(np.percentile(newest, 99) / 1e3, rel=1e-12)
    assert session.tick_percentiles(recent=1000)[1] == pytest.approx(
        np.percentile(newest, 99) / 1e3, rel=1e-12)
    assert session.tick_percentiles()[0] == pytest.approx(np.percentile(
        [session.tick_ns[k % RING] for k in range(max(0, ticks - RING), ticks)], 50) / 1e3)


def _fake_cpus(tmp_path, monkeypatch, value: str = "0", cores=(0, 1)) -> dict[int, Path]:
    """A stand-in for /sys/devices/system/cpu: core -> its pm_qos_resume_latency_us."""
    import console.engine.realtime

    monkeypatch.setattr(console.engine.realtime, "CPU_SYSFS", tmp_path)
    files = {}
    for core in cores:
        f = tmp_path / f"cpu{core}" / "power" / "pm_qos_resume_latency_us"
        f.parent.mkdir(parents=True)
        f.write_text(value + "\n")
        files[core] = f
    return files


@pytest.mark.parametrize(("latency", "written"), [(0, "n/a"), (25, "25")])
@pytest.mark.parametrize("before", ["0", "100"])
def test_an_idle_latency_request_is_written_and_the_previous_limit_restored(
        tmp_path, monkeypatch, latency, written, before):
    from console.engine import IdleLatencyRequest

    f = _fake_cpus(tmp_path, monkeypatch, before)[1]
    req = IdleLatencyRequest(1, latency)
    assert f.read_text() == written  # "0" there would mean no limit at all
    assert f"core 1 idle exit ≤ {latency} µs" in req.note
    assert ("before: no limit" if before == "0" else f"before: {before} µs") in req.note
    req.release()
    assert f.read_text().strip() == before
    f.write_text("7")
    req.release()  # once only
    assert f.read_text() == "7"


def test_an_idle_latency_request_leaves_a_limit_it_did_not_set(tmp_path, monkeypatch):
    from console.engine import IdleLatencyRequest

    f = _fake_cpus(tmp_path, monkeypatch)[1]
    req = IdleLatencyRequest(1, 0)
    f.write_text("40")  # another process changed it meanwhile: theirs now
    req.release()
    assert f.read_text() == "40"
    f.write_text("n/a")  # already so (another loop's): not ours to give back
    req = IdleLatencyRequest(1, 0)
    req.release()
    assert f.read_text() == "n/a" and "before: 0 µs" in req.note


def test_an_idle_latency_request_not_permitted_says_so(tmp_path, monkeypatch):
    from console.engine import IdleLatencyRequest

    f = _fake_cpus(tmp_path, monkeypatch)[1]

    def refuse(self, *args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "write_text", refuse)
    req = IdleLatencyRequest(1, 0)
    assert "not taken: Permission denied" in req.note
    req.release()
    assert f.read_text() == "0\n"
    assert "not taken: No such file" in IdleLatencyRequest(5, 0).note


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux scheduling API")
@pytest.mark.parametrize("latency", [0, -1])
def test_the_loop_holds_an_idle_latency_request_on_its_core_until_close(
        tmp_path, monkeypatch, latency):
    cores = sorted(os.sched_getaffinity(0))
    files = _fake_cpus(tmp_path, monkeypatch, cores=cores)
    session = Session(load_profile(DEMO, overrides=[f"engine.rt_idle_latency_us={latency}"]),
                      realtime=True)
    session.open()
    try:
        note = _in_thread(session.claim_loop_thread)
        held = {core: f.read_text().strip() for core, f in files.items()}
        _in_thread(session.claim_loop_thread)  # a second claim takes nothing more
    finally:
        session.close()
    loop = loop_core(cores)
    others = {core: "0" for core in cores if core != loop}
    if latency == 0:
        assert held == {**others, loop: "n/a"}
        assert f"core {loop} idle exit ≤ 0 µs (PM QoS; before: no limit)" in note
        assert any("PM QoS" in e for e in session.events)
    else:
        assert held == {**others, loop: "0"} and "PM QoS" not in note
    assert {core: f.read_text().strip() for core, f in files.items()} == {c: "0" for c in cores}


def _real_qos(core: int) -> Path:
    return Path(f"/sys/devices/system/cpu/cpu{core}/power/pm_qos_resume_latency_us")


def _may_set_real_qos(core: int) -> bool:
    f = _real_qos(core)
    return f.exists() and os.access(f, os.W_OK)


def _idle_entries(core: int) -> dict[str, int]:
    """Idle-state name -> times entered, on ``core`` (cpuidle's counters)."""
    base = Path(f"/sys/devices/system/cpu/cpu{core}/cpuidle")
    return {(d / "name").read_text().strip(): int((d / "usage").read_text())
            for d in sorted(base.glob("state*"))}


@pytest.mark.sysfs
@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux scheduling API")
def test_the_kernel_keeps_a_core_held_at_0_us_out_of_its_halting_idle_states():
    core = max(os.sched_getaffinity(0))
    if not (_may_set_real_qos(core) and Path(f"/sys/devices/system/cpu/cpu{core}/cpuidle")
            .exists()):
        pytest.skip("no writable PM QoS request or no cpuidle states on this core")
    from console.engine import IdleLatencyRequest

    before = _real_qos(core).read_text()

    def idle_on_core():  # a thread on the core sleeping in 1 ms steps lets it idle
        os.sched_setaffinity(0, {core})
        a = _idle_entries(core)
        for _ in range(300):
            time.sleep(0.001)
        b = _idle_entries(core)
        return {k: b[k] - a[k] for k in a}

    req = IdleLatencyRequest(core, 0)
    try:
        held = _in_thread(idle_on_core)
    finally:
        req.release()
    assert _real_qos(core).read_text() == before
    polls = held.pop("POLL", 0)
    if polls == 0 and not any(held.values()):
        pytest.skip("the core never went idle (the machine is busy)")
    assert polls > 0 and not any(held.values()), held


def test_the_process_engine_reports_its_loop_scheduling():
    core = loop_core(os.sched_getaffinity(0))
    settable = _may_set_real_qos(core)
    before = _real_qos(core).read_text() if settable else None
    handle = start_engine(load_profile(DEMO), transport="process")
    try:
        snap = _wait(lambda: (s := handle.latest()) and any(e.startswith("engine: ")
                                                            for e in s.events) and s, 20.0)
        assert snap, handle.error()
        note = next(e for e in snap.events if e.startswith("engine: "))
        assert ("SCHED_FIFO priority 50" in note) == _fifo_permitted()
        assert "not permitted" in note or _fifo_permitted()
        assert f"core {core} idle exit ≤ 0 µs (PM QoS" in note
        assert ("not taken" in note) == (not settable)
        if settable:
            assert _real_qos(core).read_text() == "n/a\n"
    finally:
        handle.close()
    if settable:
        assert _real_qos(core).read_text() == before


@pytest.mark.sysfs
@pytest.mark.skipif(not _may_set_real_qos(loop_core(os.sched_getaffinity(0))),
                    reason="no writable PM QoS request on the engine's core")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_process_engine_ended_by_a_signal_gives_its_core_back(sig):
    """SIGTERM: the engine unwinds and gives it back itself; SIGKILL: its guard does."""
    f = _real_qos(loop_core(os.sched_getaffinity(0)))
    before = f.read_text()
    handle = start_engine(load_profile(DEMO), transport="process")
    try:
        assert _wait(lambda: f.read_text() == "n/a\n", 20.0), handle.error()
        os.kill(handle.process.pid, sig)
        handle.process.join(5.0)
        if sig == signal.SIGTERM:
            assert handle.process.exitcode == 1  # unwound by its handler, not killed
            assert f.read_text() == before  # by the engine itself
        else:
            assert _wait(lambda: f.read_text() == before, 2.0), "left behind"  # by its guard
    finally:
        handle.close()


def test_an_idle_latency_request_is_given_back_when_its_process_is_killed(tmp_path):
    f = tmp_path / "cpu1" / "power" / "pm_qos_resume_latency_us"
    f.parent.mkdir(parents=True)
    f.write_text("0\n")
    child = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import pathlib, time, console.engine.realtime as e
        e.CPU_SYSFS = pathlib.Path({str(tmp_path)!r})
        req = e.IdleLatencyRequest(1, 0)
        print(req.note, flush=True)
        time.sleep(60)
        """)], stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert "PM QoS; before: no limit" in child.stdout.readline()
        assert f.read_text() == "n/a"
        os.killpg(child.pid, signal.SIGKILL)  # the child's whole process group
        child.wait(5)
        assert _wait(lambda: f.read_text().strip() == "0", 2.0), f.read_text()
    finally:
        if child.poll() is None:
            child.kill()



def _tasks(pid: int) -> dict[int, set[int]]:
    """Every thread of ``pid`` and of its descendant processes: tid -> CPU affinity."""
    out, todo = {}, [pid]
    while todo:
        p = todo.pop()
        for tid in map(int, os.listdir(f"/proc/{p}/task")):
            out[tid] = os.sched_getaffinity(tid)
            todo.extend(map(int, Path(f"/proc/{p}/task/{tid}/children").read_text().split()))
    return out


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two cores")
def test_the_process_engines_loop_has_its_core_to_itself(tmp_path):
    last = loop_core(os.sched_getaffinity(0))
    handle = start_engine(load_profile(DEMO), transport="process", record=tmp_path / "a.mcap")
    try:
        assert _wait(lambda: (s := handle.latest()) and any(
            e.startswith("engine: ") for e in s.events), 20.0), handle.error()
        pid = handle.process.pid
        tasks = _tasks(pid)
        writer = set(tasks) - set(map(int, os.listdir(f"/proc/{pid}/task")))
        assert writer, "the recording's writer process is a child of the engine"
        assert tasks.pop(pid) == {last}  # the loop: the engine process's main thread
        assert tasks and all(last not in cores for cores in tasks.values()), tasks
    finally:
        handle.close()


def test_the_real_time_loop_keeps_what_existed_before_it_out_of_garbage_collections():
    import gc

    session = Session(load_profile(DEMO), realtime=True)
    session.open()
    before = [[]]  # a container that exists when the loop starts
    seen = []

    def until():
        if not seen:
            seen.append((gc.get_freeze_count(), any(o is before for o in gc.get_objects())))
        return session.ticks >= 20
    try:
        session.run_realtime(until)
    finally:
        session.close()
    frozen, collectable = seen[0]
    assert frozen > 10_000 and not collectable  # the modules, the plugins, ``before``
    assert gc.get_freeze_count() == 0  # given back to the collector after the loop
    assert any(o is before for o in gc.get_objects())


def test_missed_deadlines_are_kept_with_where_their_time_went():
    from console.engine import MISS_RING

    session = Session(load_profile(DEMO), realtime=True)
    session.open()
    slow = {10: 0.006, 20: 0.004}  # between() overruns at these ticks (s)
    try:
        session.run_realtime(lambda: session.ticks >= 30,
                             between=lambda: time.sleep(slow.get(session.ticks, 0.0)))
        overruns = [m for m in session.misses if m.between_us >= 4000]  # (+ host stalls)
        assert len(overruns) >= 2 and any(m.between_us >= 6000 for m in overruns)
        assert max(m.late_us for m in overruns) >= 6000 - session.period_s * 1e6
        assert len(session.misses) == session.deadline_misses  # fewer than the ring holds
        period_us = session.period_s * 1e6
        times = [m.t_ns for m in session.misses]
        assert times == sorted(set(times))
        for m in session.misses:  # the period's start to its end, less one period
            assert m.late_us > 0
            assert m.woke_us + m.tick_us + m.between_us - period_us == pytest.approx(
                m.late_us, abs=1e-3)
        assert session.snapshot().recent_misses == tuple(session.misses)
        n = session.deadline_misses  # every period late: the ring keeps the newest
        session.run_realtime(lambda: session.ticks >= 30 + MISS_RING + 10,
                             between=lambda: time.sleep(0.0025))
        assert session.deadline_misses >= n + MISS_RING + 10
        assert len(session.misses) == MISS_RING
        assert session.misses[-1].t_ns > overruns[-1].t_ns
    finally:
        session.close()


def test_task_view_on_console_keeps_every_field():
    from dataclasses import fields, replace

    from console.types import TaskView

    view = TaskView(5, np.array([0.1, 0.2, 0.3]), 0.04, {"cylinder": np.zeros(3)},
                    {"goal": np.ones(4)}, {"centre": np.ones(3)}, "carry", True,
                    np.array([1.0, 2.0, 3.0]))
    scales = {"s": 2.0}
    got = view.on_console("COARSE", scales, Status.FORCE_GATED, 3)
    want = replace(view, mode="COARSE", scales=scales, safety=Status.FORCE_GATED, trial=3)
    assert [f.name for f in fields(TaskView)][-4:] == ["mode", "scales", "safety", "trial"]
    for f in fields(TaskView):
        assert getattr(got, f.name) is getattr(want, f.name), f.name


def test_a_task_view_that_is_not_a_task_view_is_a_plugin_fault():
    session = Session(load_profile("profiles/demo-mujoco.toml"))
    session.open()
    try:
        def view(state):
            return "garbage"

        session.task.view = view
        session.start_trial()
        session.tick(0)
        assert Status.PLUGIN_FAULT in session.governor.latched
        assert "task pick-place: view() returned str, not a TaskView" in " ".join(session.events)
    finally:
        session.close()


@pytest.mark.timing
def test_snapshot_frames_never_block_the_writer_and_arrive_whole():
    import multiprocessing as mp

    from console.engine.transport import _FrameReader, _FrameWriter

    r, w = mp.Pipe(duplex=False)
    writer, reader = _FrameWriter(w), _FrameReader(r)
    big = np.arange(200_000, dtype=np.float64)  # 1.6 MB a frame: more than the pipe holds
    t0 = time.perf_counter()
    sent = [writer.put(("snapshot", (k, big))) for k in range(5)]
    assert time.perf_counter() - t0 < 1.0  # nothing waited for the reader
    assert sent[0] and not all(sent)  # frames that found the pipe busy were dropped
    got = []
    for _ in range(200):  # the reader drains; the writer finishes its pending frame
        got += reader.items()
        writer.put(("snapshot", (99, big[:10])))
    kinds = [k for k, _ in got]
    assert kinds and set(kinds) == {"snapshot"}
    ids = [item[0] for _, item in got]
    assert ids[0] == 0 and ids == sorted(ids) and ids[-1] == 99
    assert all(np.array_equal(item[1], big if item[0] < 99 else big[:10]) for _, item in got)
    writer.put_final(("error", "boom"), timeout_s=1.0)
    deadline = time.monotonic() + 2
    last = []
    while not last and time.monotonic() < deadline:
        last = [x for x in reader.items() if x[0] == "error"]
    assert last == [("error", "boom")]


INTERRUPTS = """\
           CPU0       CPU1
  1:          9          0  IO-APIC   1-edge      i8042
 36:          0    1816045  PCI-MSIX-0000:00:02.0   1-edge      virtio1-req.0
 41:      14854          7  PCI-MSIX-0000:00:05.0   0-edge      virtio3-rx
NMI:          0          0   Non-maskable interrupts
LOC:    5200133    4120870   Local timer interrupts
RES:     110433     101872   Rescheduling interrupts
ERR:          0
"""


def test_device_interrupts_count_the_numbered_lines_only():
    assert device_interrupts(INTERRUPTS) == {0: 9 + 14854, 1: 1816045 + 7}
    assert device_interrupts("") == {}


def test_the_loop_takes_the_core_devices_interrupt_least_the_last_on_a_tie():
    assert quietest_core([0, 1], {0: 14863, 1: 1816052}) == 0
    assert quietest_core([0, 1, 2], {0: 5, 1: 3, 2: 3}) == 2
    assert quietest_core([1, 2], {0: 0, 1: 9, 2: 4}) == 2  # only the process's cores
    assert quietest_core([0, 1], {0: 0}) == 1  # no count for a core: the last


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two cores")
@pytest.mark.parametrize("which", [0, -1])
def test_the_session_gives_its_core_to_the_recordings_writer(tmp_path, monkeypatch, which):
    cores = sorted(os.sched_getaffinity(0))
    monkeypatch.setenv("TELEOP_RT_CORE", str(cores[-1 - which]))  # the other: not read here
    session = Session(load_profile(DEMO), realtime=True, core=cores[which],
                      record=tmp_path / "w.mcap")
    session.open()
    try:
        writer = os.sched_getaffinity(session.recorder._proc.pid)
    finally:
        session.close()
    assert writer == set(cores) - {cores[which]}


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux scheduling API")
def test_loop_core_is_chosen_once_and_writes_no_environment(monkeypatch):
    monkeypatch.delenv("TELEOP_RT_CORE", raising=False)
    cores = sorted(os.sched_getaffinity(0))
    core = loop_core(cores)
    assert core in cores and loop_core(cores) == core  # chosen once in this process
    assert "TELEOP_RT_CORE" not in os.environ  # passed on explicitly, not by the environment
    monkeypatch.setenv("TELEOP_RT_CORE", str(cores[0]))
    assert loop_core(cores) == cores[0]  # the user's choice stands
    for bad in ("99", "one", "-1"):
        monkeypatch.setenv("TELEOP_RT_CORE", bad)
        with pytest.raises(EngineError, match="TELEOP_RT_CORE"):
            loop_core(cores)
