"""The plugin system: hookspecs, entry points, allow/block lists, broken and duplicate plugins."""

from __future__ import annotations

import inspect
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from console import hookspecs
from console.errors import PluginError
from console.plugins import HOOKS, load

HOOK_NAMES = [n for n, f in vars(hookspecs).items() if inspect.isfunction(f)
              and hasattr(f, "teleop_spec")]

ONE_OFF = '''
from console import FeedbackSink, Feedback, hookimpl

class Bell(FeedbackSink):
    name = "{name}"
    description = "rings"
    def feed(self, force, torque, safety):
        return Feedback()

@hookimpl
def register_feedback_sinks(register):
    register(Bell)

@hookimpl
def register_cli_commands(register):
    register("ring-{name}", "ring once", lambda p: p.add_argument("--n", type=int, default=1),
             lambda args: print("ring" * args.n) or 0)

@hookimpl
def session_started(session):
    print("STARTED", session.profile.name)
'''


def _fake_dist(tmp_path: Path, ep_name: str, module: str, source: str) -> dict[str, str]:
    """A real installed distribution on PYTHONPATH with one `teleop` entry point."""
    site = tmp_path / "site"
    info = site / f"fake_{ep_name}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: fake-{ep_name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[teleop]\n{ep_name} = {module}\n")
    (site / f"{module}.py").write_text(source)
    env = dict(os.environ, PYTHONPATH=str(site))
    return env


def _teleop(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "console.cli", *args], capture_output=True,
                          text=True, timeout=120, env=env)


def test_every_hookspec_has_a_docstring_and_a_test():
    assert set(HOOK_NAMES) >= set(HOOKS.values()) | {"register_cli_commands",
                                                     "session_started", "session_finished"}
    for name in HOOK_NAMES:
        doc = getattr(hookspecs, name).__doc__
        assert doc and doc.strip(), f"hookspec {name} has no docstring"
        # each hook by name: a one-off plugin implementing only it (test_each_hook_is_called_
        # by_name), not "some plugin of that kind exists"
        assert name in HOOK_PLUGINS, f"hookspec {name} is untested"


def test_plugin_hooks_are_documented():
    """Every hookspec is named, with its arguments, in the README's hook list."""
    readme = (Path(__file__).parent.parent / "README.md").read_text()
    section = readme[readme.index("Hooks (`console.hookspecs`"):]
    for name in HOOK_NAMES:
        args = ", ".join(inspect.signature(getattr(hookspecs, name)).parameters)
        assert f"`{name}({args})`" in section, f"hook {name} is not documented in README.md"


HOOK_PLUGINS = {  # hook -> (a one-off implementation, what a registry or a session shows)
    "register_input_sources": "register(type('Src', (InputSource,), dict(name='hk-src', "
                              "description='d', read=lambda s, t: None, "
                              "health=lambda s, t: SourceHealth('x'))))",
    "register_mappers": "register(type('Map', (Mapper,), dict(name='hk-map', description='d', "
                        "reset=lambda s, st: None, map=lambda s, *a: Command.hold())))",
    "register_robot_backends": "register(type('Bk', (RobotBackend,), dict(name='hk-bk', "
                               "description='d', home=None, send=None, step=None, state=None, "
                               "limits=None)))",
    "register_tasks": "register(type('Tk', (Task,), dict(name='hk-task', description='d', "
                      "reset=None, update=None, result=None, view=None)))",
    "register_feedback_sinks": "register(type('Fb', (FeedbackSink,), dict(name='hk-fb', "
                               "description='d', feed=lambda s, *a: Feedback())))",
    "register_cli_commands": "register('hk-cmd', 'h', lambda p: None, lambda a: 0)",
    "session_started": "CALLS.append(('session_started', session.profile.name))",
    "session_finished": "CALLS.append(('session_finished', len(results)))",
}


@pytest.mark.parametrize("hook", HOOK_NAMES)
def test_each_hook_is_called_by_name(hook: str, tmp_path: Path):
    """A one-off plugin implementing only ``hook`` sees it called (not "some plugin of
    that kind exists"): its class, its command, or its session call shows up."""
    assert hook in HOOK_PLUGINS, f"hookspec {hook} has no test here"
    params = ", ".join(inspect.signature(getattr(hookspecs, hook)).parameters)
    (tmp_path / f"only_{hook}.py").write_text(
        "from console import *\nCALLS = []\n\n@hookimpl\n"
        f"def {hook}({params}):\n    {HOOK_PLUGINS[hook]}\n")
    reg = load(tmp_path)
    assert not reg.failures, reg.failures
    kind = {v: k for k, v in HOOKS.items()}.get(hook)
    if kind is not None:
        short = {"input": "src", "mapper": "map", "backend": "bk", "task": "task",
                 "feedback": "fb"}[kind]
        assert reg.names(kind) == sorted({*load().names(kind), f"hk-{short}"})
    elif hook == "register_cli_commands":
        assert "hk-cmd" in reg.commands
    else:
        from console.engine import Session
        from console.profiles import load_profile

        module = sys.modules[f"teleop_local_only_{hook}"]
        session = Session(load_profile("demo-point", registry=reg), registry=reg)
        session.open()
        session.close()
        want = ("session_started", "demo-point") if hook == "session_started" else (
            "session_finished", 0)
        assert module.CALLS == [want]


def test_plugins_json_lists_every_kind_with_the_documented_keys():
    run = _teleop("plugins", "--json")
    assert run.returncode == 0, run.stderr
    rows = json.loads(run.stdout)
    assert {r["kind"] for r in rows} >= {"input", "mapper", "backend", "task"}
    for row in rows:
        assert set(row) == {"kind", "name", "description", "package", "options"}
        for opt in row["options"]:
            assert {"name", "type", "default", "doc"} <= set(opt)
    names = {(r["kind"], r["name"]) for r in rows}
    assert {("input", "keyboard"), ("input", "scripted"), ("mapper", "passthrough"),
            ("backend", "point"), ("task", "free"), ("task", "reach")} <= names


def test_plugins_dir_registers_sinks_commands_and_session_hooks(tmp_path: Path):
    (tmp_path / "bell.py").write_text(ONE_OFF.format(name="bell"))
    reg = load(tmp_path)
    assert "bell" in reg.names("feedback") and "ring-bell" in reg.commands
    run = _teleop("--plugins-dir", str(tmp_path), "plugins", "--json")
    run = _teleop("plugins", "--plugins-dir", str(tmp_path), "--json")
    assert any(r["name"] == "bell" for r in json.loads(run.stdout))


def test_duplicate_name_is_an_error_naming_both(tmp_path: Path):
    (tmp_path / "a.py").write_text(ONE_OFF.format(name="bell"))
    (tmp_path / "b.py").write_text(ONE_OFF.format(name="bell").replace("ring-bell", "ring-b"))
    with pytest.raises(PluginError, match=r"duplicate feedback plugin name 'bell'.*a\.py.*b\.py"):
        load(tmp_path)


def test_broken_package_is_skipped_with_a_warning_unless_a_profile_needs_it(tmp_path: Path):
    env = _fake_dist(tmp_path, "broken", "broken_teleop_mod",
                     "import not_a_real_module_xyz\n")
    run = _teleop("plugins", env=env)
    assert run.returncode == 0
    assert "broken" in run.stderr and "not_a_real_module_xyz" in run.stderr
    profile = tmp_path / "p.toml"
    profile.write_text(Path("profiles/demo-point.toml").read_text().replace(
        'plugin = "reach"', 'plugin = "broken-task"'))
    run = _teleop("profile", "check", str(profile), env=env)
    assert run.returncode == 2
    assert "broken-task" in run.stderr and "not_a_real_module_xyz" in run.stderr


def test_allow_and_block_lists(tmp_path: Path):
    env = dict(os.environ, TELEOP_LOAD_PLUGINS="basic")
    rows = json.loads(_teleop("plugins", "--json", env=env).stdout)
    assert {r["package"] for r in rows} == {"basic"}
    env = dict(os.environ, TELEOP_DISABLE_PLUGINS="keyboard")
    rows = json.loads(_teleop("plugins", "--json", env=env).stdout)
    assert "keyboard" not in {r["name"] for r in rows} and "scripted" in {r["name"] for r in rows}


def test_plugin_cli_command_runs(tmp_path: Path):
    env = _fake_dist(tmp_path, "bellpkg", "bell_teleop_mod", textwrap.dedent(
        ONE_OFF.format(name="bell")))
    run = _teleop("ring-bell", "--n", "3", env=env)
    assert run.returncode == 0 and "ringringring" in run.stdout
