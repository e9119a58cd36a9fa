"""The fault suite's fixtures: the bad plugins in a folder of their own, and profiles."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from console.cli import main
from console.profiles import parse_profile
from console.recording import open_reader

HERE = Path(__file__).resolve().parent


@pytest.fixture
def bad_dir(tmp_path: Path) -> Path:
    """A ``--plugins-dir`` holding ``bad_plugins.py`` only."""
    folder = tmp_path / "plugins"
    folder.mkdir()
    shutil.copy(HERE / "bad_plugins.py", folder / "bad_plugins.py")
    return folder


def profile_text(name: str = "bad", *, source: str = "", mapper: str = "", backend: str = "",
                 task: str = "", sink: str | None = None, safety: str = "",
                 max_trial_s: float = 2.0) -> str:
    """A profile of the bad plugins; each argument adds lines to its section."""
    text = f"""
[operator]
name = "{name}"

[engine]
period_s = 0.002
max_trial_s = {max_trial_s}

[input.src]
plugin = "bad-source"
{source}

[mapper]
plugin = "bad-mapper"
{mapper}

[backend]
plugin = "bad-point"
{backend}

[task]
plugin = "bad-task"
{task}

[safety]
{safety}
"""
    if sink is not None:
        text += f'\n[feedback.vib]\nplugin = "bad-sink"\n{sink}\n'
    return text


def bad_profile(folder: Path, **kw):
    """``profile_text(**kw)`` parsed, its plugins from ``folder``."""
    return parse_profile(profile_text(**kw), path=folder / "p.toml", plugins_dir=folder)


def teleop_run(folder: Path, text: str, *args: str, capsys) -> tuple[int, dict | None, str]:
    """``teleop run --json`` in this process: (exit code, the report or None, stderr)."""
    found = re.search(r'^name = "(.+)"', text, re.M)  # the file's stem is the profile's name
    path = folder / f"{found[1] if found else 'run'}.toml"
    path.write_text(text)
    code = main(["run", "--headless", "--profile", str(path), "--plugins-dir", str(folder),
                 "--json", *args])
    out, err = capsys.readouterr()
    lines = [line for line in out.splitlines() if line.startswith("{")]
    return code, (json.loads(lines[-1]) if lines else None), err


def recorded_events(path: Path) -> tuple[object, list[dict], list[dict], list[dict]]:
    """(the recording, its /trial/events, /safety and /trial/result payloads)."""
    rec = open_reader(path)
    events = [m.payload for m in rec.messages(["/trial/events"])]
    safety = [m.payload for m in rec.messages(["/safety"])]
    return rec, events, safety, rec.results()
