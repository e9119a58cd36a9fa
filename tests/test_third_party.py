"""A third party's plugins, as the README tells an author to ship them: a one-off
``--plugins-dir`` task used by ``teleop run --task`` and by ``teleop console``, a feedback
sink in its own installed package (an entry point in a ``*.dist-info`` on PYTHONPATH), and
two sinks in one profile, both recorded at the tick rate."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

ONE_OFF_TASK = '''
import numpy as np
from console import Feedback, FeedbackSink, Task, TaskSetup, TaskStatus, TaskView, TrialResult
from console import hookimpl


class Beacon(Task):
    """Nothing to do: a beacon object the operator can see."""

    name = "beacon"
    description = "a one-off task with a beacon at (0.1, 0.2, 0.3)"
    result_fields = (("beacon_m", "beacon distance (m)"),)

    def reset(self, rng):
        return TaskSetup()

    def update(self, state, safety, events):
        return TaskStatus(phase="look")

    def result(self):
        return TrialResult(task=self.name, metrics={"beacon_m": 0.25})

    def view(self, state):
        return TaskView(t_ns=state.t_ns, eef=state.position, gripper=state.gripper,
                        objects={"beacon": np.array([0.1, 0.2, 0.3])})


class Bell(FeedbackSink):
    name = "bell"
    description = "renders 100, 110, 120 Hz whatever the wrench"

    def feed(self, force, torque, safety):
        return Feedback(vibration_hz=(100.0, 110.0, 120.0))


@hookimpl
def register_tasks(register):
    register(Beacon)


@hookimpl
def register_feedback_sinks(register):
    register(Bell)
'''

BUZZ_PACKAGE = '''
from console import Feedback, FeedbackSink, Option, hookimpl


class Buzz(FeedbackSink):
    name = "buzz"
    description = "renders its option hz on every axis"
    options = (Option("hz", "float", 200.0, "frequency (Hz)", min=0.0, max=1000.0),)

    def feed(self, force, torque, safety):
        hz = self.opts["hz"]
        return Feedback(vibration_hz=(hz, hz, hz))


@hookimpl
def register_feedback_sinks(register):
    register(Buzz)
'''

BROKEN_COMMANDS = '''
from console import hookimpl


@hookimpl
def register_cli_commands(register):
    raise RuntimeError("the command table is broken")
'''

PROFILE = (ROOT / "profiles" / "demo-point.toml").read_text()


@pytest.fixture
def third_party(tmp_path: Path) -> tuple[Path, dict[str, str]]:
    """(the one-off plugins dir, an environment with the buzz package installed)."""
    plugins = tmp_path / "mine"
    plugins.mkdir()
    (plugins / "beacon.py").write_text(ONE_OFF_TASK)
    site = tmp_path / "site"
    info = site / "teleop_buzz-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: teleop-buzz\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[teleop]\nbuzz = teleop_buzz\n")
    (site / "teleop_buzz.py").write_text(BUZZ_PACKAGE)
    path = os.pathsep.join([str(site), str(ROOT), str(ROOT / "plugins")])
    return plugins, dict(os.environ, PYTHONPATH=path)


def _teleop(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "console.cli", *args], capture_output=True,
                          text=True, timeout=180, env=env, cwd=ROOT)


@pytest.mark.parametrize("before", [True, False], ids=["before-subcommand", "after"])
def test_run_task_from_plugins_dir(third_party, before: bool):
    plugins, env = third_party
    where = ["--plugins-dir", str(plugins)]
    args = [*where, "run"] if before else ["run", *where]
    run = _teleop(*args, "--profile", "demo-point", "--task", "beacon", "--duration", "0.2",
                  "--json", env=env)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert report["task"] == "beacon" and report["ticks"] == 100


def test_plugin_commands_see_plugins_dir_and_a_raising_hook_is_one_warning(tmp_path: Path):
    plugins = tmp_path / "cmds"
    plugins.mkdir()
    (plugins / "ring.py").write_text('''
from console import hookimpl

@hookimpl
def register_cli_commands(register):
    register("ring", "ring once", lambda p: None, lambda args: print("RING") or 0)
''')
    (plugins / "broken.py").write_text(BROKEN_COMMANDS)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "plugins")]))
    for args in (["--plugins-dir", str(plugins), "ring"], ["ring", "--plugins-dir", str(plugins)]):
        run = _teleop(*args, env=env)
        assert run.returncode == 0, run.stderr
        assert run.stdout.strip() == "RING"
        warnings = [line for line in run.stderr.splitlines() if line.startswith("warning:")]
        assert len(warnings) == 1 and "broken.py" in warnings[0], run.stderr
        assert "register_cli_commands raised RuntimeError: the command table is broken" in (
            warnings[0])
        assert "Traceback" not in run.stderr


def test_plugins_dir_that_is_no_folder_is_one_line(tmp_path: Path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "plugins")]))
    run = _teleop("--plugins-dir", str(tmp_path / "nowhere"), "plugins", env=env)
    assert run.returncode == 1
    assert run.stderr.strip().splitlines() == [
        f"teleop: --plugins-dir {tmp_path / 'nowhere'}: not a directory"]


def test_two_sinks_both_recorded_at_the_tick_rate(third_party, tmp_path: Path):
    from console.recording import open_reader

    plugins, env = third_party
    profile = tmp_path / "two-sinks.toml"
    profile.write_text(PROFILE + '\n[feedback.wrist]\nplugin = "buzz"\nhz = 240.0\n'
                       '\n[feedback.chest]\nplugin = "bell"\n')
    out = tmp_path / "two.mcap"
    run = _teleop("run", "--plugins-dir", str(plugins), "--profile", str(profile),
                  "--task", "beacon", "--duration", "0.5", "--record", str(out), "--json",
                  env=env)
    assert run.returncode == 0, run.stderr
    ticks = json.loads(run.stdout)["ticks"]
    assert ticks == 250
    rec = open_reader(out)
    assert rec.complete, rec.damage
    by_sink = rec.feedback()
    assert sorted(by_sink) == ["chest", "wrist"]
    assert len(by_sink["wrist"]) == len(by_sink["chest"]) == ticks
    assert {tuple(v) for _, v in by_sink["wrist"]} == {(240.0, 240.0, 240.0)}
    assert {tuple(v) for _, v in by_sink["chest"]} == {(100.0, 110.0, 120.0)}
    # each sink's message at every engine tick
    assert [t for t, _ in by_sink["chest"]] == rec.log_times("/command/raw")
    assert [t for t, _ in by_sink["wrist"]] == rec.log_times("/command/raw")
    # the report names the task's own figures as the task declares them
    report = _teleop("--plugins-dir", str(plugins), "report", str(out), env=env)
    assert report.returncode == 0, report.stderr
    assert "beacon distance (m) 0.25" in report.stdout, report.stdout


def test_one_sink_recordings_read_as_before(tmp_path: Path):
    """A recording with one sink has untagged messages: they are that sink's."""
    from console.engine import run_headless
    from console.profiles import parse_profile
    from console.recording import open_reader

    profile = parse_profile(PROFILE + '\n[feedback.hand]\nplugin = "vibrotactile"\n',
                            name="one-sink")
    out = tmp_path / "one.mcap"
    report = run_headless(profile, duration_s=0.1, record=out)
    rec = open_reader(out)
    assert list(rec.feedback()) == ["hand"]
    assert len(rec.feedback()["hand"]) == report["ticks"]
    assert all("sink" not in m.payload for m in rec.messages(["/feedback/vibration"]))


async def test_console_process_engine_runs_a_plugins_dir_task(third_party, tmp_path: Path,
                                                              monkeypatch):
    """``teleop console --plugins-dir D``: the registry reaches the engine's own process."""
    from console.app import create_app
    from console.plugins import registry

    plugins, env = third_party
    monkeypatch.syspath_prepend(env["PYTHONPATH"].split(os.pathsep)[0])
    profile = tmp_path / "beacon.toml"
    profile.write_text(PROFILE.replace('plugin = "reach"', 'plugin = "beacon"')
                       + '\n[feedback.wrist]\nplugin = "bell"\n'
                       + '\n[feedback.chest]\nplugin = "buzz"\n')
    app = create_app(str(profile), engine="process", registry=registry(plugins))
    async with app.run_test(size=(100, 30)) as pilot:
        t0 = time.monotonic()  # a spawn and a scene load: no latency is judged here
        while time.monotonic() - t0 < 120 and not (
                app.last is not None and all(any(hz) for _, hz in app.last.feedback)
                and len(app.last.feedback) == 2):
            await pilot.pause(0.05)
        assert app.problems == [] and app.last is not None, app.problems
        assert dict(app.last.objects)["beacon"] == (0.1, 0.2, 0.3)
        assert dict(app.last.feedback) == {"wrist": (100.0, 110.0, 120.0),
                                           "chest": (200.0, 200.0, 200.0)}, app.last.events
        await pilot.pause(0.2)
        text = "\n".join("".join(s.text for s in strip)
                         for strip in app.screen._compositor.render_strips())
        assert "wrist x 100 Hz" in text and "chest x 200 Hz" in text
        app.exit()
