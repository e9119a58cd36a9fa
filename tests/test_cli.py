"""The command line: fast help, one clear line per user error, the run report."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

import pytest

HEAVY = ("mujoco", "pinocchio", "textual", "sklearn", "scipy", "mcap", "pylsl", "websockets")


def _teleop(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "console.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


def test_help_imports_nothing_heavy():
    probe = subprocess.run([sys.executable, "-c", (
        "import sys; from console.cli import build_parser\n"
        "try:\n    build_parser(['--help']).parse_args(['--help'])\nexcept SystemExit:\n    pass\n"
        f"print([m for m in {HEAVY!r} if m in sys.modules])")],
        capture_output=True, text=True, timeout=60)
    assert probe.stdout.strip().splitlines()[-1] == "[]", probe.stdout


@pytest.mark.timing
def test_help_is_fast():
    best = min(_timed_help() for _ in range(5))
    assert best <= 0.3, f"teleop --help took {best:.2f} s"


def _timed_help() -> float:
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, "-m", "console.cli", "--help"], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 0 and "run" in run.stdout
    return time.perf_counter() - t0


def test_run_json_last_line_has_the_platform_keys():
    run = _teleop("run", "--headless", "--profile", "profiles/demo-point.toml", "--task",
                  "reach", "--seed", "4", "--json")
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert report["success"] is True and report["seed"] == 4 and report["task"] == "reach"
    assert report["deadline_misses"] is None  # only meaningful in real time
    assert report["tick_p99_us"] > 0 and report["safety_events"] == {}


def test_user_errors_exit_nonzero_with_one_line():
    cases = [
        ("run", "--profile", "no-such-profile"),
        ("run", "--profile", "profiles/demo-point.toml", "--task", "nope"),
        ("run", "--profile", "profiles/demo-point.toml", "--operator", "nobody"),
        ("run", "--profile", "profiles/demo-point.toml", "--duration", "-1"),
        ("run", "--profile", "profiles/demo-point.toml", "--set", "mapper.bogus=1"),
        ("profile", "show", "nothing-here"),
    ]
    for args in cases:
        run = _teleop(*args)
        assert run.returncode != 0, args
        lines = [line for line in run.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and "Traceback" not in run.stderr, (args, run.stderr)


def test_profile_list_and_show():
    listed = _teleop("profile", "list")
    assert listed.returncode == 0 and "demo-point" in listed.stdout
    shown = _teleop("profile", "show", "demo-point")
    assert shown.returncode == 0 and "wall_stiffness = 5000.0" in shown.stdout


def test_help_lists_every_installed_plugin_command() -> None:
    """`teleop --help` names the plugins' commands (from their declared entry points),
    and every command an installed plugin registers is declared, so none is missing."""
    from console.plugins import registry

    registered = set(registry().commands)
    assert {"calibrate", "gestures", "ur-sim"} <= registered
    listed = _teleop("--help").stdout
    for name in registered:
        assert re.search(rf"^\s+{re.escape(name)}\s+\(from teleop_", listed, re.M), (name, listed)
