"""A user's bad input to the command line: one clear line naming the flag, file or field,
and the documented exit code (2 for usage and profile errors); ``profile check`` catches
what ``run`` would reject later (the plugins' ``validate``)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from console.cli import main

ROOT = Path(__file__).resolve().parent.parent
PROFILES = ROOT / "profiles"


def _cli(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, list[str], str]:
    """Exit code, the non-empty stderr lines and stdout of ``teleop ARGS`` run in-process."""
    code = main(list(args))
    out, err = capsys.readouterr()
    assert "Traceback" not in err, err
    return code, [line for line in err.splitlines() if line.strip()], out


def _line_of(text: str, start: str, after: str = "") -> int:
    """1-based number of the first line starting with ``start`` (after the line ``after``)."""
    lines = text.splitlines()
    first = lines.index(after) if after else 0
    return next(i for i, line in enumerate(lines[first:], first + 1) if line.startswith(start))


def _profile(tmp_path: Path, base: str, old: str, new: str, name: str = "p.toml") -> Path:
    text = (PROFILES / f"{base}.toml").read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("seed", ["-1", str(2**32)])
def test_a_seed_out_of_range_is_a_usage_error(capsys, seed: str) -> None:
    code, err, _ = _cli(capsys, "run", "--profile", "demo-point", f"--seed={seed}")
    assert code == 2 and len(err) == 1 and "--seed" in err[0] and seed in err[0], err


@pytest.mark.parametrize("duration", ["inf", "-inf", "nan", "0", "-1"])
def test_a_duration_not_finite_and_positive_is_a_usage_error(capsys, duration: str) -> None:
    code, err, _ = _cli(capsys, "run", "--profile", "demo-point", f"--duration={duration}")
    assert code == 2 and len(err) == 1 and "--duration" in err[0], err
    assert "finite" in err[0] and "> 0" in err[0]


@pytest.mark.parametrize("depth", [500, 100_000])
@pytest.mark.parametrize("action", ["check", "show"])
def test_a_profile_nested_too_deep_is_one_line_at_its_line(capsys, tmp_path, depth: int,
                                                           action: str) -> None:
    path = tmp_path / "deep.toml"
    path.write_text("[operator]\nname = \"deep\"\ndescription = " + "[" * depth + "]" * depth
                    + "\n")
    code, err, _ = _cli(capsys, "profile", action, str(path))
    assert code == 2 and err == [f"{path}:3: arrays or tables nested too deeply to read"], err


def test_a_value_nested_too_deep_in_set_names_set(capsys) -> None:
    deep = "[" * 5000 + "]" * 5000
    code, err, _ = _cli(capsys, "run", "--profile", "demo-point", "--set",
                        f"operator.description={deep}")
    assert code == 2 and len(err) == 1 and err[0].startswith("--set operator.description=")
    assert "nested too deeply" in err[0]


def test_a_scene_that_is_not_mjcf_is_named_at_its_line(capsys, tmp_path) -> None:
    path = _profile(tmp_path, "demo-mujoco", "[backend]\n", '[backend]\nscene = "/etc/passwd"\n')
    code, err, _ = _cli(capsys, "profile", "check", str(path))
    line = _line_of(path.read_text(), "scene =")
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"{path}:{line}: backend.scene: '/etc/passwd' is not an MJCF file")


def test_a_scene_given_by_set_names_set_and_run_stops_before_loading(capsys) -> None:
    code, err, _ = _cli(capsys, "run", "--profile", "demo-mujoco", "--set",
                        f'backend.scene="{PROFILES}"')
    assert code == 2 and err == [f'--set backend.scene="{PROFILES}": backend.scene: '
                                 f"'{PROFILES}': no such MJCF file (a directory)"], err


@pytest.mark.parametrize("out", ["/proc/version", "/proc/no-such-dir/study"])
def test_study_out_that_cannot_be_a_folder_is_a_usage_error(capsys, out: str) -> None:
    code, err, _ = _cli(capsys, "study", "--profile", "demo-point", "--seeds", "1", "--out", out)
    assert code == 2 and len(err) == 1 and err[0].startswith(f"teleop: --out {out}: "), err


def test_a_profile_with_a_utf8_bom_is_accepted(capsys, tmp_path) -> None:
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + (PROFILES / "demo-point.toml").read_bytes())
    code, err, out = _cli(capsys, "profile", "check", str(path))
    assert (code, err, out.strip()) == (0, [], f"{path}: ok")
    code, err, out = _cli(capsys, "profile", "show", str(path))
    assert code == 0 and 'name = "demo-point"' in out


def test_a_profile_that_is_not_utf8_names_its_line(capsys, tmp_path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes((PROFILES / "demo-point.toml").read_bytes().replace(
        b'name = "demo-point"', 'name = "démo"'.encode("latin-1")))
    code, err, _ = _cli(capsys, "profile", "check", str(path))
    line = _line_of((PROFILES / "demo-point.toml").read_text(), "name =")
    assert code == 2 and len(err) == 1 and err[0].startswith(f"{path}:{line}: not UTF-8"), err


def test_a_directory_as_profile_says_so(capsys, tmp_path) -> None:
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    for args in (("profile", "check", str(folder)), ("run", "--profile", str(folder)),
                 ("profile", "show", str(folder))):
        code, err, _ = _cli(capsys, *args)
        assert code == 2 and err == [f"{folder}: is a directory, not a profile file"], err


def test_a_fifo_as_profile_says_so_and_does_not_hang(tmp_path) -> None:
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    for args in (("profile", "check", str(fifo)), ("run", "--profile", str(fifo))):
        t0 = time.monotonic()
        run = subprocess.run([sys.executable, "-m", "console.cli", *args], capture_output=True,
                             text=True, timeout=60, cwd=ROOT)
        assert time.monotonic() - t0 < 30  # returned: nothing waited for a writer
        assert run.returncode == 2 and run.stderr.splitlines() == [
            f"{fifo}: is a FIFO, not a regular file: a profile must be a .toml file"], run.stderr


@pytest.mark.parametrize(("item", "says"), [
    ("mapper.bogus=1", "unknown key 'bogus' in [mapper]"),
    ("engine.period_s=abc", "engine.period_s: expected a number, got str 'abc'"),
    ("backend.plugin=\"nope\"", "[backend] plugin:"),
    ("input.script.waypoints=[0.3,0.1]", "input.script.waypoints: 2 numbers is not a "
                                         "multiple of 3"),
])
def test_errors_from_set_name_set_not_a_line_of_the_file(capsys, item: str, says: str) -> None:
    code, err, _ = _cli(capsys, "run", "--profile", "demo-point", "--set", item)
    assert code == 2 and len(err) == 1 and err[0].startswith(f"--set {item}: "), err
    assert says in err[0] and "demo-point.toml" not in err[0]


def test_a_file_error_beside_a_set_error_keeps_its_line(capsys, tmp_path) -> None:
    path = _profile(tmp_path, "demo-point", "speed = 0.1", "speed = 9.0")
    code, err, _ = _cli(capsys, "profile", "show", str(path))  # the file's own problem
    assert code == 2 and err[0].startswith(f"{path}:{_line_of(path.read_text(), 'speed')}: ")
    code, err, _ = _cli(capsys, "run", "--profile", str(path), "--set", "mapper.scale=99")
    assert code == 2 and len(err) == 2 and err[0].startswith("--set mapper.scale=99: ")
    assert err[1].startswith(f"{path}:{_line_of(path.read_text(), 'speed')}: "), err


# ---------------------------------------------------------------- cross-option checks


@pytest.mark.parametrize(("base", "old", "new", "key", "says"), [
    ("demo-point", "[backend]\nplugin = \"point\"\n",
     "[backend]\nplugin = \"point\"\nworkspace_min = [0.1, 0.6, 0.0]\n", "workspace_min",
     "backend.workspace_min: [0.1, 0.6, 0.0] must be below workspace_max [0.8, 0.5, 0.7]"),
    ("demo-mujoco", "[backend]\n", "[backend]\nworkspace_max = [0.85, 0.55, 0.0]\n",
     "workspace_max", "backend.workspace_min: [0.15, -0.55, 0.01] must be below "
                      "workspace_max [0.85, 0.55, 0.0]"),
    ("demo-point", "speed = 0.1", "speed = 0.1\nwaypoints = [0.3, 0.0, 0.3, 0.5]", "waypoints",
     "input.script.waypoints: 4 numbers is not a multiple of 3"),
    ("demo-leap", "plugin = \"vibrotactile\"\n",
     "plugin = \"vibrotactile\"\nf_min_hz = 300.0\n", "f_min_hz",
     "feedback.vib.f_min_hz: 300.0 Hz is above f_max_hz 250.0 Hz"),
])
def test_profile_check_catches_what_run_would_reject(capsys, tmp_path, base, old, new, key,
                                                     says) -> None:
    path = _profile(tmp_path, base, old, new)
    code, err, _ = _cli(capsys, "profile", "check", str(path))
    want_line = _line_of(path.read_text(), key)
    if key == "workspace_max":  # the problem is told at workspace_min's line or the table's
        want_line = _line_of(path.read_text(), "[backend]")
    assert code == 2 and len(err) == 1 and err[0].startswith(f"{path}:{want_line}: {says}"), err


@pytest.mark.parametrize(("file_line", "says"), [
    ("", "input.script.file: no recording given"),
    ('file = "/no/such/recording.mcap"\n',
     "input.script.file: '/no/such/recording.mcap': no such file, not a recording"),
])
def test_profile_check_catches_a_missing_replay_file(capsys, tmp_path, file_line, says) -> None:
    path = _profile(tmp_path, "demo-point", 'plugin = "scripted"\nspeed = 0.1\n',
                    f'plugin = "replay"\n{file_line}')
    code, err, _ = _cli(capsys, "profile", "check", str(path))
    line = _line_of(path.read_text(), "file =" if file_line else "[input.script]")
    assert code == 2 and len(err) == 1 and err[0].startswith(f"{path}:{line}: {says}"), err


def test_a_plugin_validate_that_raises_is_one_line(capsys, tmp_path) -> None:
    (tmp_path / "brittle.py").write_text(
        "from console import Command, Mapper, hookimpl\n"
        "class Brittle(Mapper):\n"
        "    name = 'brittle'\n"
        "    description = 'its validate raises'\n"
        "    @classmethod\n"
        "    def validate(cls, options):\n"
        "        raise KeyError('eps')\n"
        "    def map(self, samples, mode, state, dt):\n"
        "        return Command.hold()\n"
        "@hookimpl\n"
        "def register_mappers(register):\n"
        "    register(Brittle)\n")
    path = _profile(tmp_path, "demo-point", 'plugin = "passthrough"', 'plugin = "brittle"')
    code, err, _ = _cli(capsys, "profile", "--plugins-dir", str(tmp_path), "check", str(path))
    line = _line_of(path.read_text(), "[mapper]")
    assert code == 2 and err == [f"{path}:{line}: [mapper] plugin 'brittle': validate raised "
                                 f"KeyError: 'eps'"], err


def test_the_shipped_profiles_pass_their_plugins_checks(capsys) -> None:
    files = sorted(str(p) for p in PROFILES.glob("*.toml"))
    code, err, out = _cli(capsys, "profile", "check", *files)
    assert (code, err) == (0, []) and out.count(": ok") == len(files)


@pytest.mark.parametrize("arg", ["--seeds=0", "--jobs=0"])
def test_study_counts_below_one_are_usage_errors(capsys, tmp_path, arg: str) -> None:
    code, err, _ = _cli(capsys, "study", "--profile", "demo-point", arg, "--out",
                        str(tmp_path / "s"))
    assert code == 2 and len(err) == 1 and arg.partition("=")[0] in err[0], err


def test_an_operator_whose_defaults_fail_its_checks_is_a_profile_error(capsys) -> None:
    code, err, _ = _cli(capsys, "run", "--profile", "demo-point", "--operator", "replay")
    assert code == 2 and err == ["input 'replay' with its default options: file: no recording "
                                 "given (file = \"PATH.mcap\")"], err
